//! Red team of the brake tail on the simulated arm (plant = the model's exact one-step map):
//! the deployed mode with brake_tail = true and the deployed sweep budget. Regression tests
//! of the review that found the tail's stop box certified with a check budget of its own
//! (717 certified steps followed by uncertified ones in 298k, 52 in 59.6k with the exported
//! controller): a cut plan is now certified by `check` over its prefix, and these hold.

use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::dynamics::Model;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSamplerConfig};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, MonitorConfig, SensingError, Supervisor};
use hcmpc_tests::*;
use hcmpc_train::bridge::SimModel;
use hcmpc_train::sim::{Arm, ArmParams};

const DELTA: f32 = 0.003;
const TOL: f64 = 2e-5;

fn deploy(k: usize, h: usize, budget: u32, max_checks: u32, gain: f32) -> DeployConfig {
    DeployConfig {
        sampler: SafeSamplerConfig {
            candidates: k,
            horizon: h,
            resample_rounds: 0,
            layer: BoundaryLayer::new(DELTA).unwrap(),
            sweep: SweepConfig { tolerance: 1e-3, max_checks },
            std: PolicyStd::new([0.6, 0.6]).unwrap(),
            rho: 0.0,
            brake_gain: gain,
            evaluation: Evaluation::Lazy,
            plant: Some(PlantBounds::REACHER),
            brake_tail: true,
        },
        budget,
        monitor: MonitorConfig::REACHER,
        sensing: SensingError::NONE,
    }
}

fn certified(m: &Mode) -> bool {
    matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. })
}

/// A start for episode `e`: mostly random, one in four next to the obstacle and moving at
/// it, one in four at joint 2's limit moving into it.
fn start(e: u32, obs: &[Obstacle], rng: &mut ControlRng) -> Option<ArmState> {
    let g = geometry();
    for _ in 0..200 {
        let q = [uniform(rng, -3.1, 3.1), uniform(rng, -2.8, 2.8)];
        let v = [uniform(rng, -8.0, 8.0), uniform(rng, -8.0, 8.0)];
        let s = match e % 4 {
            1 => {
                // Close, moving at it: clearance falls along v.
                let c = g.clearance(q, obs);
                let ahead = g.clearance([q[0] + 1e-3 * v[0], q[1] + 1e-3 * v[1]], obs);
                if !(c > DELTA + 0.002 && c < DELTA + 0.02 && ahead < c) {
                    continue;
                }
                ArmState { q, qd: v }
            }
            2 => {
                let side = if rng.next_u32() & 1 == 0 { 1.0 } else { -1.0 };
                ArmState {
                    q: [q[0], side * uniform(rng, 2.85, 2.99)],
                    qd: [v[0], side * uniform(rng, 1.0, 8.0)],
                }
            }
            _ => ArmState { q, qd: v },
        };
        if g.clearance(s.q, obs) > DELTA + 0.002 {
            return Some(s);
        }
    }
    None
}

/// Episodes of the deployed mode with the tail: H and the sweep budget vary per episode.
/// Counts contacts / δ violations (ground truth) and certified -> uncertified transitions.
#[test]
fn deployed_tail_on_the_simulated_arm() {
    let arm = Arm::new(ArmParams::reacher_v5());
    let model = SimModel::new(arm.clone());
    let mut ws = boxed::<Rollouts<64, 10>>();
    let episodes: u32 = std::env::var("RT_EPISODES").ok().and_then(|v| v.parse().ok()).unwrap_or(300);
    let e0: u32 = std::env::var("RT_E0").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let plant = PlantBounds::REACHER;
    let ok: Vec<f32> =
        (1..4000).map(|i| i as f32 * 0.002).filter(|k| plant.check_brake(*k).is_ok()).collect();
    let gains = if std::env::var("RT_GAINS").is_ok() {
        vec![0.25, ok[0], *ok.last().unwrap(), ok[0] * 1.01, ok.last().unwrap() * 0.99]
    } else {
        vec![0.25]
    };
    eprintln!("certifiable gains [{}, {}]", ok[0], ok.last().unwrap());
    let mut tally = Tally::new();
    let (mut broken, mut tails, mut steps) = (Vec::new(), 0u64, 0u64);
    for e in e0 + 1..=e0 + episodes {
        let mut rng = ControlRng::seed_from_u64(7000 + e as u64);
        let obs = [random_obstacle(&mut rng)];
        let Some(mut s) = start(e, &obs, &mut rng) else { continue };
        let kind = match e % 3 {
            0 => PolicyKind::Random(e as u64),
            1 => PolicyKind::Constant([1.0, 1.0]),
            _ => PolicyKind::Constant([-1.0, 0.6]),
        };
        let ctl = controller(kind);
        let goal = [-obs[0].centre()[0], -obs[0].centre()[1]];
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        let h = 1 + (e as usize * 7) % 10;
        let max_checks = [32u32, 32, 16, 8][(e / 3 % 4) as usize];
        let budget = 32 * (1 + e % 2);
        let gain = gains[(e as usize / 12) % gains.len()];
        let mut sup = Supervisor::<10>::new(deploy(64, h, budget, max_checks, gain), geometry()).unwrap();
        let mut armed = false;
        let mut prev = None;
        for t in 0..100 {
            let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            steps += 1;
            if let Mode::NewPlan(ch) = d.mode {
                tails += ((ch.plan_len as usize) < h) as u64;
            }
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            if armed && !certified(&d.mode) {
                broken.push(format!(
                    "e {e} h {h} mc {max_checks} gain {gain} t {t}: {:?} after {:?}",
                    d.mode, prev
                ));
            }
            armed |= certified(&d.mode);
            if armed {
                let c0 = geometry().clearance(s.q, &obs) as f64;
                if c0 >= DELTA as f64 {
                    tally.add(c, DELTA as f64, TOL);
                    if c < DELTA as f64 - TOL {
                        broken
                            .push(format!("e {e} h {h} mc {max_checks} t {t}: clearance {c} ({:?})", d.mode));
                    }
                }
            }
            prev = Some(d.mode);
            s = model.predict(&s, &d.action).wrapped();
        }
    }
    eprintln!(
        "{steps} steps, {tails} tail plans, certified steps {} min swept {:.3} mm, δ violations {}, actual {}; {} breaks",
        tally.steps,
        tally.min_clearance * 1e3,
        tally.boundary,
        tally.actual,
        broken.len()
    );
    for b in broken.iter().take(20) {
        eprintln!("  {b}");
    }
    assert!(tails >= 10, "fixture: only {tails} tail plans");
    assert!(broken.is_empty() && tally.actual == 0 && tally.boundary == 0);
}

/// The exported controller's policy in the firmware's deployed configuration
/// (`scenario::deploy_config`: SweepConfig::DEPLOYED, K = 128, H = 10, budget 64, with the tail on),
/// planning through the simulator's exact one-step map, on random obstacles and starts.
#[test]
fn exported_controller_deployed_on_the_simulated_arm() {
    use hcmpc_firmware_controller::CONTROLLER;
    use hcmpc_firmware_scenario as scenario;
    let arm = Arm::new(ArmParams::reacher_v5());
    let model = SimModel::new(arm.clone());
    let ctl = &CONTROLLER;
    let mut ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    let episodes: u32 = std::env::var("RT_EPISODES").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
    let mut tally = Tally::new();
    let (mut broken, mut tails, mut steps) = (Vec::new(), 0u64, 0u64);
    let mut worst_checks = 0u32;
    for e in 1..=episodes {
        let mut rng = ControlRng::seed_from_u64(9000 + e as u64);
        let obs = [random_obstacle(&mut rng)];
        let Some(mut s) = start(e, &obs, &mut rng) else { continue };
        let goal = [uniform(&mut rng, -0.2, 0.2), uniform(&mut rng, -0.2, 0.2)];
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        // The firmware's configuration with the tail turned on (it deploys without).
        let mut cfg = scenario::deploy_config(ctl.policy_std).unwrap();
        cfg.sampler.brake_tail = true;
        let mut sup = Supervisor::<{ scenario::H }>::new(cfg, geometry()).unwrap();
        let mut armed = false;
        let mut prev = None;
        for t in 0..100 {
            let d = sup.step_model(&model, ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            steps += 1;
            worst_checks = worst_checks.max(d.telemetry.sweep_checks);
            if let Mode::NewPlan(ch) = d.mode {
                tails += ((ch.plan_len as usize) < scenario::H) as u64;
            }
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            if armed && !certified(&d.mode) {
                broken.push(format!("e {e} t {t}: {:?} after {:?}", d.mode, prev));
            }
            armed |= certified(&d.mode);
            if armed && geometry().clearance(s.q, &obs) as f64 >= DELTA as f64 {
                tally.add(c, DELTA as f64, TOL);
                if c < DELTA as f64 - TOL {
                    broken.push(format!("e {e} t {t}: clearance {c} ({:?})", d.mode));
                }
            }
            prev = Some(d.mode);
            s = model.predict(&s, &d.action).wrapped();
        }
    }
    eprintln!(
        "exported controller: {steps} steps, {tails} tail plans, certified steps {} min swept {:.3} mm, δ violations {}, actual {}; {} breaks; most sweep checks in a step {worst_checks}",
        tally.steps,
        tally.min_clearance * 1e3,
        tally.boundary,
        tally.actual,
        broken.len()
    );
    for b in broken.iter().take(10) {
        eprintln!("  {b}");
    }
    assert!(tails >= 10, "fixture: only {tails} tail plans");
    assert!(broken.is_empty() && tally.actual == 0 && tally.boundary == 0);
}
