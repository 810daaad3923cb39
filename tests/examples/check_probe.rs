//! Where the filter's checks go on the firmware's deployed loops with both networks in int16
//! (as the firmware's bin `fixed` runs them: f_θ and μ_φ quantized on the same synthetic
//! inputs, the plant the int16 model), on the host: per step its mode, candidates, refusals
//! and filter checks, then the loop's totals, its modes, the smallest clearance, the goal
//! distance and a hash of the actions (two budgets decide alike when the hashes are equal).
//!
//!     cargo run --release -p hcmpc-tests --example check_probe -- [--second-order] [-v] [BUDGET [CHECKS [easy|adversarial]]]
//!
//! BUDGET is the candidates per step (128: one whole round of K; default), CHECKS the
//! step-wide check budget (`DeployConfig::check_budget`; default none), `--second-order` the
//! filter's bound of second order (`SweepConfig::ROUND`; default the deployed filter,
//! `SweepConfig::DEPLOYED`), `-v` one line per step. This is how
//! `scenario::ROUND_CHECK_BUDGET` was chosen.

use hcmpc_core::arm::{ArmGeometry, ArmState};
use hcmpc_core::dynamics::Model;
use hcmpc_core::mlp::fixed::QMlp;
use hcmpc_core::mlp::{Activation::*, Mlp};
use hcmpc_core::planner::Rollouts;
use hcmpc_core::policy::Task;
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::qpolicy::QuantizedPolicy;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::supervisor::{Mode, Supervisor};
use hcmpc_core::zeroable::boxed;
use hcmpc_firmware_scenario as scenario;
use scenario::fixed::{self, INPUTS, RELU_SCALE, TANH_SCALE};

fn main() -> Result<(), String> {
    let all: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| all.iter().any(|a| a == f);
    let (second_order, verbose) = (flag("--second-order"), flag("-v"));
    let args: Vec<&String> = all.iter().filter(|a| !a.starts_with('-')).collect();
    let number = |i: usize, default: u32| -> Result<u32, String> {
        args.get(i).map_or(Ok(default), |a| a.parse().map_err(|e| format!("argument {}: {a:?}: {e}", i + 1)))
    };
    let budget = number(0, scenario::K as u32)?;
    let cap = number(1, u32::MAX)?;
    let sc = match args.get(2).map(|a| a.as_str()) {
        None | Some("adversarial") => scenario::ADVERSARIAL,
        Some("easy") => scenario::EASY,
        Some(other) => return Err(format!("argument 3: {other:?}: easy or adversarial")),
    };
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let ctl = &hcmpc_firmware_controller::CONTROLLER;
    let mut m1 = boxed::<Mlp<8, 64, 64, 4>>();
    let mut q1 = boxed::<QMlp<8, 64, 64, 4>>();
    let mut x1 = [[0.0f32; 8]; INPUTS];
    fixed::run(&mut m1, &mut q1, &mut x1, 1, RELU_SCALE, (Relu, Identity), |f| {
        f();
        0
    });
    let mut m2 = boxed::<Mlp<13, 32, 32, 2>>();
    let mut q2 = boxed::<QMlp<13, 32, 32, 2>>();
    let mut x2 = [[0.0f32; 13]; INPUTS];
    fixed::run(&mut m2, &mut q2, &mut x2, 2, TANH_SCALE, (Tanh, Tanh), |f| {
        f();
        0
    });
    let qd = QuantizedDynamics::<64, 64>::quantize(&ctl.dynamics, &x1).map_err(|e| format!("f_θ: {e:?}"))?;
    let qp = QuantizedPolicy::<13, 32, 32>::quantize(&ctl.policy, &x2).map_err(|e| format!("μ_φ: {e:?}"))?;
    let mut ws = boxed::<Rollouts<128, 10>>();
    let mut config = scenario::deploy_config();
    config.budget = budget;
    config.check_budget = cap;
    if second_order {
        config.sampler.sweep = hcmpc_core::safety::SweepConfig::ROUND;
    }
    let mut sup = Supervisor::<{ scenario::H }>::with_geometry(config, ArmGeometry::REACHER)
        .map_err(|e| format!("budget {budget}: {e:?}"))?;
    let obstacles = scenario::obstacles().map_err(|e| format!("{e:?}"))?;
    let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(scenario::PLANNER_SEED);
    let mut state = ArmState::from_array(sc.start);
    let (mut total, mut worst, mut modes) = (0u32, 0u32, [0u32; 4]);
    let mut min_c = f32::INFINITY;
    for step in 0..sc.steps {
        let d = sup
            .step_with(&qd, &qp, ctl, &state, &task, &mut rng, &mut ws)
            .map_err(|e| format!("step {step}: {e:?}"))?;
        let t = d.telemetry;
        let (mode, m) = match d.mode {
            Mode::NewPlan(_) => ("new", 0),
            Mode::Backup { certified: true, .. } => ("backup", 1),
            Mode::Backup { .. } => ("UNCERT", 2),
            Mode::Brake | Mode::Stop { .. } => ("brake", 3),
        };
        modes[m] += 1;
        total += t.sweep_checks;
        worst = worst.max(t.sweep_checks);
        for v in d.action {
            hash = (hash ^ v.to_bits() as u64).wrapping_mul(0x100_0000_01b3);
        }
        state = qd.predict(&state, &d.action);
        let c = ArmGeometry::REACHER.clearance(state.q, &obstacles);
        min_c = min_c.min(c);
        if verbose {
            println!(
                "step {step:2} {mode:7} cand {:3} rej {:3} checks {:5} clearance {:.4}",
                t.candidates, t.rejected, t.sweep_checks, c
            );
        }
    }
    let tip = ArmGeometry::REACHER.fingertip(state.q);
    let gd = ((tip[0] - scenario::GOAL[0]).powi(2) + (tip[1] - scenario::GOAL[1]).powi(2)).sqrt();
    println!(
        "{} budget {budget} checks/step {cap} second order {second_order}: checks total {total} worst {worst}; new/backup/uncert/brake {modes:?}; min clearance {:.2} mm; goal distance {:.2} mm; actions {hash:016x}",
        sc.name,
        min_c * 1e3,
        gd * 1e3
    );
    Ok(())
}
