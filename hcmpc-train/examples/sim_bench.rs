//! Simulator throughput on one thread, as JSON lines:
//!
//!     cargo run --release -p hcmpc-train --example sim_bench
//!
//! `plain`: one arm stepped in a loop. `batch`: `Arm::rollout` of 256 arms x 200 steps.
//! `env`: the full task step (physics + continuous collision check + reward + observation).

use hcmpc_train::rng::{seeded, uniform};
use hcmpc_train::sim::{Arm, ArmState};
use hcmpc_train::task::{ReachEnv, ScenarioKind, TaskConfig};
use std::hint::black_box;
use std::time::Instant;

fn report(name: &str, steps: usize, secs: f64) {
    println!(
        "{{\"bench\":\"{name}\",\"env_steps\":{steps},\"seconds\":{secs:.4},\"env_steps_per_s\":{:.0}}}",
        steps as f64 / secs
    );
}

fn main() {
    let arm = Arm::default();
    let mut rng = seeded(1);
    let n_act = 1 << 16;
    let actions: Vec<[f64; 2]> =
        (0..n_act).map(|_| [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)]).collect();

    // Plain stepping (random actions hit the joint limit regularly, as in use).
    let steps = 4_000_000;
    let mut s = ArmState::default();
    let t = Instant::now();
    for k in 0..steps {
        arm.step(&mut s, actions[k & (n_act - 1)]);
    }
    black_box(s);
    report("plain", steps, t.elapsed().as_secs_f64());

    // Batched rollouts.
    let (arms, horizon) = (256, 200);
    let starts: Vec<ArmState> = (0..arms)
        .map(|_| ArmState::new(uniform(&mut rng, -3.0, 3.0), uniform(&mut rng, -3.0, 3.0), 0.0, 0.0))
        .collect();
    let acts: Vec<[f64; 2]> = (0..arms * horizon).map(|i| actions[i & (n_act - 1)]).collect();
    let mut traj = vec![ArmState::default(); arms * horizon];
    let reps = 80;
    let t = Instant::now();
    for _ in 0..reps {
        arm.rollout(black_box(&starts), black_box(&acts), &mut traj);
        black_box(&traj);
    }
    report("batch", reps * arms * horizon, t.elapsed().as_secs_f64());

    // Whole task steps with the continuous collision check.
    let mut env =
        ReachEnv::new(TaskConfig { scenario: ScenarioKind::Random, ..TaskConfig::default() }).expect("env");
    let episodes = 4000;
    let t = Instant::now();
    let mut n = 0;
    for ep in 0..episodes {
        env.reset(ep as u64);
        while !env.is_done() {
            black_box(env.step(actions[n & (n_act - 1)]));
            n += 1;
        }
    }
    report("env", n, t.elapsed().as_secs_f64());

    // Resets alone (scenario sampling with its solvability search).
    let t = Instant::now();
    for ep in 0..episodes {
        black_box(env.reset(ep as u64));
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{{\"bench\":\"reset\",\"resets\":{episodes},\"seconds\":{secs:.4},\"resets_per_s\":{:.0}}}",
        episodes as f64 / secs
    );
}
