//! The plant-set theorem on the arm (`hcmpc_core::supervisor`, "The plant-set theorem"):
//! the deployed mode with the shield on, the nominal arm's exact one-step map as the model
//! and an arm at a corner of the plant bounds as the plant, driven by a policy whose mean is
//! full action toward the obstacle (or a random policy, or one that drives the arm round), from starts 0-30 mm outside the layer at up to 16 rad/s
//! whose brake is admitted. The simulator's continuous motion and link bodies are the ground
//! truth; the controller's action drives the simulated arm every step, whatever it is.
//!
//! Claimed and checked: no step with clearance < 0 (and none below δ, which the shield
//! certifies), and every step after a certified one is certified.

use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::planner::Rollouts;
use hcmpc_core::plant::{Law, PlantBounds};
use hcmpc_core::policy::Task;
use hcmpc_core::preset::SHIPPED;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, Supervisor};
use hcmpc_core::zeroable::boxed;
use hcmpc_tests::*;
use hcmpc_train::bridge::{SimModel, from_core, to_core};
use hcmpc_train::sim::{Arm, ArmParams};

const DELTA: f32 = 0.003;
/// The ground truth's own resolution (its sweep is exact to 1e-5 m) plus f32 rounding.
const TOL: f64 = 2e-5;

/// The arms at the edges of the plant bounds' (T, D) box: torque-to-inertia ratio (gear)
/// and damping at ×0.76 / ×1.24 alone and together, armature ×0.8 and ×1.33 (T ×1.25 and
/// ×0.75 with the links' own inertia beside the armature), and per joint.
fn corners() -> Vec<(&'static str, ArmParams)> {
    let base = ArmParams::reacher_v5;
    let mut out = Vec::new();
    for (g, d) in [
        (0.76, 0.76),
        (0.76, 1.24),
        (1.24, 0.76),
        (1.24, 1.24),
        (0.76, 1.0),
        (1.24, 1.0),
        (1.0, 0.76),
        (1.0, 1.24),
    ] {
        let mut p = base();
        p.gear *= g;
        p.damping = p.damping.map(|x| x * d);
        out.push((Box::leak(format!("gear x{g} damping x{d}").into_boxed_str()) as &str, p));
    }
    for (name, a) in [
        ("armature x0.8", [0.8, 0.8]),
        ("armature x1.33", [1.33, 1.33]),
        ("armature x0.8, x1.33", [0.8, 1.33]),
        ("armature x1.33, x0.8", [1.33, 0.8]),
    ] {
        let mut p = base();
        p.armature = [p.armature[0] * a[0], p.armature[1] * a[1]];
        out.push((name, p));
    }
    out
}

fn config() -> DeployConfig {
    let mut c = SHIPPED.config;
    c.shield = true;
    c
}

fn certified(m: &Mode) -> bool {
    matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. })
}

/// A start 0-30 mm outside the layer, at up to 16 rad/s, whose brake the shield admits
/// (the theorem's premise: a certified state to begin from).
fn start(obs: &[Obstacle], rng: &mut ControlRng) -> Option<ArmState> {
    let g = geometry();
    let filter = SafetyFilter::new(g, obs, BoundaryLayer::new(DELTA).ok()?, SweepConfig::DEPLOYED)
        .ok()?
        .with_plant(PlantBounds::REACHER, SHIPPED.config.sampler.brake_gain)
        .ok()?;
    for _ in 0..2000 {
        let s = ArmState {
            q: [uniform(rng, -3.1, 3.1), uniform(rng, -2.8, 2.8)],
            qd: [uniform(rng, -16.0, 16.0), uniform(rng, -16.0, 16.0)],
        };
        let c = g.clearance(s.q, obs);
        let mut checks = 0;
        if (DELTA..=DELTA + 0.03).contains(&c)
            && filter.admits_brake_tube(&s, Law::Brake(SHIPPED.config.sampler.brake_gain), &mut checks)
        {
            return Some(s);
        }
    }
    None
}

/// Full action toward the obstacle: per joint, the sign that lowers the clearance.
fn toward(s: &ArmState, obs: &[Obstacle]) -> [f32; 2] {
    let g = geometry();
    let c = g.clearance(s.q, obs);
    let h = 1e-3;
    let d = [g.clearance([s.q[0] + h, s.q[1]], obs) - c, g.clearance([s.q[0], s.q[1] + h], obs) - c];
    [if d[0] > 0.0 { -1.0 } else { 1.0 }, if d[1] > 0.0 { -1.0 } else { 1.0 }]
}

/// Runs `steps` closed-loop steps on every corner arm and asserts, per arm: no step below δ
/// (so none below 0), no certified step followed by an uncertified one, nearly every step
/// certified, and plans among them (not only the brake).
fn run(steps: u64, seed: u64) {
    let model = SimModel::new(Arm::new(ArmParams::reacher_v5()));
    let mut ws = boxed::<Rollouts<128, 10>>();
    let mut failures = Vec::new();
    for (name, params) in corners() {
        let arm = Arm::new(params);
        let (mut total, mut armed_steps, mut new_plans, mut below_delta, mut below_zero) =
            (0u64, 0u64, 0u64, 0u64, 0u64);
        let mut min_c = f64::INFINITY;
        let mut breaks = Vec::new();
        let mut e = 0u64;
        while total < steps {
            e += 1;
            let mut rng = ControlRng::seed_from_u64(seed + e);
            let obs = [random_obstacle(&mut rng)];
            let Some(s0) = start(&obs, &mut rng) else { continue };
            // Full action toward the obstacle, or a random policy's smooth motion, or the
            // constant [−1, 0.6] that drives the arm round through whatever is in the way.
            let kind = match e % 3 {
                0 => PolicyKind::Constant(toward(&s0, &obs)),
                1 => PolicyKind::Random(seed + e),
                _ => PolicyKind::Constant([-1.0, 0.6]),
            };
            let ctl = controller(kind);
            let task = Task { goal: [-obs[0].centre()[0], -obs[0].centre()[1]], obstacles: &obs };
            let sim_obs = sim_obstacles(&obs);
            let mut sup = Supervisor::<10>::with_geometry(config(), geometry()).unwrap();
            let mut x = from_core(&s0);
            let mut armed = false;
            for t in 0..50 {
                if total >= steps {
                    break;
                }
                let s = to_core(&x);
                let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
                assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
                let c = swept_clearance(&arm, &sim_obs, &s, d.action);
                total += 1;
                if armed && !certified(&d.mode) {
                    breaks.push(format!("episode {e} step {t}: {:?} after a certified step", d.mode));
                }
                armed |= certified(&d.mode);
                new_plans += u64::from(matches!(d.mode, Mode::NewPlan(_)));
                if armed {
                    armed_steps += 1;
                    min_c = min_c.min(c);
                    below_delta += u64::from(c < DELTA as f64 - TOL);
                    below_zero += u64::from(c < -TOL);
                }
                arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
            }
        }
        eprintln!(
            "{name}: {total} steps in {e} episodes, {armed_steps} after a certified one ({new_plans} new plans), \
             min swept clearance {:.3} mm, below δ {below_delta}, below 0 {below_zero}, {} breaks",
            min_c * 1e3,
            breaks.len()
        );
        for b in breaks.iter().take(5) {
            eprintln!("  {b}");
        }
        // The fixture must exercise plans, not only the brake.
        if below_zero > 0
            || below_delta > 0
            || !breaks.is_empty()
            || armed_steps * 10 < total * 9
            || new_plans * 20 < total
        {
            failures.push(name);
        }
    }
    assert!(failures.is_empty(), "the plant-set theorem fails on {failures:?}");
}

#[test]
fn shielded_deployed_mode_keeps_every_corner_arm_clear() {
    run(1_000, 26_000);
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn shielded_deployed_mode_keeps_every_corner_arm_clear_over_1e4_steps_each() {
    run(10_000, 260_000);
}
