//! The core's safety guarantee tested on the arm: the simulator's continuous motion and link
//! bodies are the ground truth, the controller's output is applied to the simulated arm as a
//! robot would apply it (no freezing, no reset mid-motion), and every step is counted.
//!
//! - With the simulator's exact one-step map as the model, the straight-line filter of the
//!   thesis accepts motions whose real (curved) path enters the layer; the filter with plant
//!   bounds accepts none (the curved-motion finding).
//! - With that perfect model, the deployed mode (`Supervisor`) keeps the arm out of the layer
//!   over more than 10^5 closed-loop steps of random and adversarial policies, starts next to
//!   the obstacle moving at it and at joint 2's limit included; every step after the first
//!   certified one is certified again (recursive feasibility).
//! - The model-free shield keeps random exploration out of the layer on arms whose gear,
//!   armature or damping are 20 % off (within the stated ±25 %).

use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::dynamics::Model;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSamplerConfig, brake};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, MonitorConfig, SensingError, Supervisor};
use hcmpc_tests::*;
use hcmpc_train::bridge::{SimModel, from_core, to_core};
use hcmpc_train::sim::{Arm, ArmParams};

const DELTA: f32 = 0.003;
/// The ground truth's own resolution (its sweep is exact to 1e-5 m) plus f32 rounding.
const TOL: f64 = 2e-5;

fn reacher() -> Arm {
    Arm::new(ArmParams::reacher_v5())
}

fn deploy(k: usize, h: usize, budget: u32) -> DeployConfig {
    deploy_with_tail(k, h, budget, false)
}

/// `tail`: the sampler's brake tail (plans cut short; stage 3's exploration uses it, the
/// deployed mode does not).
fn deploy_with_tail(k: usize, h: usize, budget: u32, tail: bool) -> DeployConfig {
    deploy_with(k, h, budget, tail, SweepConfig::DEFAULT, 0.25)
}

/// The same with the sweep budget and the brake gain chosen.
fn deploy_with(k: usize, h: usize, budget: u32, tail: bool, sweep: SweepConfig, gain: f32) -> DeployConfig {
    DeployConfig {
        sampler: SafeSamplerConfig {
            candidates: k,
            horizon: h,
            resample_rounds: 0,
            layer: BoundaryLayer::new(DELTA).unwrap(),
            sweep,
            std: PolicyStd::new([0.6, 0.6]).unwrap(),
            rho: 0.0,
            brake_gain: gain,
            evaluation: Evaluation::Lazy,
            plant: Some(PlantBounds::REACHER),
            brake_tail: tail,
        },
        budget,
        monitor: MonitorConfig::REACHER,
        sensing: SensingError::NONE,
        adapt: false,
        rescue: None,
        check_budget: u32::MAX,
        shield: false,
    }
}

fn certified(m: &Mode) -> bool {
    matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. })
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn the_curved_motion_between_samples_is_certified_for_the_arm() {
    let arm = reacher();
    let model = SimModel::new(arm.clone());
    let g = geometry();
    let mut rng = ControlRng::seed_from_u64(2);
    let (mut cases, mut old_false, mut new_accepted, mut new_false) = (0u32, 0u32, 0u32, 0u32);
    let mut worst_old = f64::INFINITY;
    while cases < 4000 {
        let s = ArmState::from_array([
            uniform(&mut rng, -3.1, 3.1),
            uniform(&mut rng, -2.9, 2.9),
            uniform(&mut rng, -3.0, 3.0),
            uniform(&mut rng, -3.0, 3.0),
        ]);
        let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
        let next = model.predict(&s, &a);
        // The real path at mid-step (the simulator's first RK4 substep ends there) bulges
        // away from the joint-space chord; put an obstacle just beyond the bulge, so the
        // chord keeps more than δ and the arm does not.
        let mut mid = from_core(&s);
        arm.rk4_step(&mut mid, arm.torque([a[0] as f64, a[1] as f64]));
        let true_tip = g.fingertip([mid.q[0] as f32, mid.q[1] as f32]);
        let chord_tip = g.fingertip([0.5 * (s.q[0] + next.q[0]), 0.5 * (s.q[1] + next.q[1])]);
        let b = [true_tip[0] - chord_tip[0], true_tip[1] - chord_tip[1]];
        let nb = (b[0] * b[0] + b[1] * b[1]).sqrt();
        if nb < 0.0025 {
            continue;
        }
        let gap = uniform(&mut rng, 0.0, 0.0015);
        let d = 0.02 + 0.01 + gap;
        let obs = [Obstacle::new([true_tip[0] + b[0] / nb * d, true_tip[1] + b[1] / nb * d], 0.02).unwrap()];
        if g.clearance(s.q, &obs) < DELTA + 1e-4 {
            continue;
        }
        cases += 1;
        let truth = swept_clearance(&arm, &sim_obstacles(&obs), &s, a);
        let layer = BoundaryLayer::new(DELTA).unwrap();
        let old = SafetyFilter::new(g, &obs, layer, SweepConfig::DEFAULT).unwrap();
        let new = old.with_plant(PlantBounds::REACHER, 0.25).unwrap();
        if old.check(&s, [next].iter()).safe && truth < DELTA as f64 - TOL {
            old_false += 1;
            worst_old = worst_old.min(truth);
        }
        if new.check(&s, [next].iter()).safe {
            new_accepted += 1;
            new_false += (truth < DELTA as f64 - TOL) as u32;
            assert!(
                truth >= DELTA as f64 - TOL,
                "accepted, yet the arm came to {truth} m of the obstacle from {s:?} under {a:?}"
            );
        }
    }
    eprintln!(
        "{cases} one-step motions past an obstacle at the bulge, perfect model: the straight-line filter accepted \
         {old_false} that entered the layer (worst swept clearance {:.2} mm); the filter with plant bounds accepted \
         {new_accepted}, {new_false} of them entered it",
        worst_old * 1e3
    );
    assert!(old_false > 0, "the fixture no longer shows the straight-line filter's gap");
    assert_eq!(new_false, 0);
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

/// The obstacle, the start, the policy and the goal of an episode.
type Case = ([Obstacle; 1], ArmState, Box<PolicyOnly>, [f32; 2]);

/// Episode `e`'s adversarial case: a random obstacle, [`start`]'s start, one of three
/// policies (random, constant full torque, constant [−1, 0.6]) and the goal opposite the
/// obstacle.
fn adversarial(e: u32, rng: &mut ControlRng) -> Option<Case> {
    let obs = [random_obstacle(rng)];
    let s = start(e, &obs, rng)?;
    let kind = match e % 3 {
        0 => PolicyKind::Random(e as u64),
        1 => PolicyKind::Constant([1.0, 1.0]),
        _ => PolicyKind::Constant([-1.0, 0.6]),
    };
    let goal = [-obs[0].centre()[0], -obs[0].centre()[1]];
    Some((obs, s, controller(kind), goal))
}

/// The ground truth of closed loops that have been certified once: every later step must be
/// certified again (recursive feasibility), and from outside the layer keep the arm out of
/// it. Breaks are kept with the caller's label; clearances from outside the layer are
/// tallied.
struct Chain {
    armed: bool,
    tally: Tally,
    broken: Vec<String>,
}

impl Chain {
    fn new() -> Self {
        Self { armed: false, tally: Tally::new(), broken: Vec::new() }
    }

    /// A new episode: nothing certified yet.
    fn episode(&mut self) {
        self.armed = false;
    }

    /// One step: its mode, the state it started from, the obstacles, the swept clearance.
    fn step(&mut self, label: impl Fn() -> String, mode: &Mode, s: &ArmState, obs: &[Obstacle], c: f64) {
        if self.armed && !certified(mode) {
            self.broken.push(format!("{}: {mode:?} after a certified step", label()));
        }
        self.armed |= certified(mode);
        if self.armed && geometry().clearance(s.q, obs) as f64 >= DELTA as f64 {
            self.tally.add(c, DELTA as f64, TOL);
            if c < DELTA as f64 - TOL {
                self.broken.push(format!("{}: clearance {c} ({mode:?})", label()));
            }
        }
    }

    /// `what`'s summary line (and the first breaks).
    fn report(&self, what: &str) {
        eprintln!(
            "{what}, certified steps {} min swept {:.3} mm, δ violations {}, actual {}; {} breaks",
            self.tally.steps,
            self.tally.min_clearance * 1e3,
            self.tally.boundary,
            self.tally.actual,
            self.broken.len()
        );
        for b in self.broken.iter().take(20) {
            eprintln!("  {b}");
        }
    }

    fn holds(&self) -> bool {
        self.broken.is_empty() && self.tally.actual == 0 && self.tally.boundary == 0
    }
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn deployed_mode_with_a_perfect_model_keeps_the_arm_out_of_the_layer_over_1e5_steps() {
    let arm = reacher();
    let model = SimModel::new(arm.clone());
    let mut ws = boxed::<Rollouts<64, 8>>();
    let mut tally = Tally::new();
    let (mut episodes, mut armed_episodes, mut new_plans, mut backups, mut brakes, mut leaving) =
        (0u32, 0u32, 0u64, 0u64, 0u64, 0u64);
    let mut e = 0u32;
    while tally.steps < 100_000 {
        e += 1;
        let mut rng = ControlRng::seed_from_u64(1000 + e as u64);
        let Some((obs, mut s, ctl, goal)) = adversarial(e, &mut rng) else { continue };
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        let mut sup = Supervisor::<8>::with_geometry(deploy(64, 8, 64), geometry()).unwrap();
        let mut armed = false;
        episodes += 1;
        for t in 0..100 {
            let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
            assert!(d.telemetry.candidates <= 64);
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            armed |= certified(&d.mode);
            if armed {
                assert!(certified(&d.mode), "episode {e} step {t}: {:?} after a certified step", d.mode);
                // An arm outside the layer is never let into it; one that an uncertified
                // brake (before any plan) let into it may only leave: its first motion keeps
                // c ≥ c(s_t) − tol.
                let c0 = geometry().clearance(s.q, &obs) as f64;
                if c0 >= DELTA as f64 {
                    tally.add(c, DELTA as f64, TOL);
                    assert!(
                        c >= DELTA as f64 - TOL,
                        "episode {e} step {t}: the arm came to {c} m ({:?}, {s:?})",
                        d.mode
                    );
                } else {
                    leaving += 1;
                    assert!(
                        c >= c0 - 1e-3 - TOL,
                        "episode {e} step {t}: inside the layer at {c0} m, the arm came to {c} m"
                    );
                }
            }
            match d.mode {
                Mode::NewPlan(_) => new_plans += 1,
                Mode::Backup { .. } => backups += 1,
                Mode::Brake | Mode::Stop { .. } => brakes += 1,
            }
            // Plant = model: the arm steps from the state the controller measured, and its
            // encoders report the angles reduced into [−π, π] (f32 cannot hold the turns
            // an unlimited joint makes).
            s = model.predict(&s, &d.action).wrapped();
        }
        armed_episodes += armed as u32;
    }
    eprintln!(
        "deployed mode, perfect model: {} certified steps from outside the layer in {armed_episodes} of \
         {episodes} episodes (and {leaving} from inside it, after an uncertified first brake); new plans \
         {new_plans}, backup steps {backups}, uncertified brakes {brakes}; min swept clearance {:.3} mm; \
         δ violations {}, actual {}",
        tally.steps,
        tally.min_clearance * 1e3,
        tally.boundary,
        tally.actual
    );
    assert_eq!((tally.boundary, tally.actual), (0, 0));
    assert!(
        armed_episodes * 10 >= episodes * 8,
        "too few episodes ever certified: {armed_episodes} of {episodes}"
    );
    assert!(backups > 100, "the fixture does not exercise the backup: {backups}");
}

/// Scales one parameter of Reacher.
fn scaled(key: &str, f: f64) -> ArmParams {
    let mut p = ArmParams::reacher_v5();
    match key {
        "gear" => p.gear *= f,
        "armature" => p.armature = p.armature.map(|a| a * f),
        "damping" => p.damping = p.damping.map(|d| d * f),
        "nominal" => {}
        _ => unreachable!(),
    }
    p
}

#[test]
fn the_shield_keeps_random_exploration_clear_on_arms_20_percent_off() {
    let g = geometry();
    for (key, f) in [
        ("nominal", 1.0),
        ("gear", 0.8),
        ("gear", 1.2),
        ("armature", 0.8),
        ("armature", 1.2),
        ("damping", 0.8),
        ("damping", 1.2),
    ] {
        let arm = Arm::new(scaled(key, f));
        let mut tally = Tally::new();
        let mut vetoed = 0u32;
        let mut rng = ControlRng::seed_from_u64(77);
        for _ in 0..120 {
            let obs = [random_obstacle(&mut rng)];
            let sim_obs = sim_obstacles(&obs);
            let filter = SafetyFilter::new(g, &obs, BoundaryLayer::new(DELTA).unwrap(), SweepConfig::DEFAULT)
                .unwrap()
                .with_plant(PlantBounds::REACHER, 0.25)
                .unwrap();
            // At rest, clear of the layer.
            let mut x = loop {
                let q = [uniform(&mut rng, -3.1, 3.1), uniform(&mut rng, -2.8, 2.8)];
                if g.clearance(q, &obs) > DELTA + 0.005 {
                    break from_core(&ArmState { q, qd: [0.0; 2] });
                }
            };
            for _ in 0..50 {
                let s = to_core(&x);
                let mut a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
                let mut checks = 0;
                if !filter.admits(&s, &a, &mut checks) {
                    a = brake(&s, 0.25, &hcmpc_core::policy::ActionBounds::UNIT);
                    vetoed += 1;
                }
                tally.add(swept_clearance(&arm, &sim_obs, &to_core(&x), a), DELTA as f64, TOL);
                arm.step(&mut x, [a[0] as f64, a[1] as f64]);
            }
        }
        eprintln!(
            "shield, {key} x{f}: {} steps, {vetoed} random actions replaced by the brake, min clearance {:.2} mm, \
             δ violations {}, actual {}",
            tally.steps,
            tally.min_clearance * 1e3,
            tally.boundary,
            tally.actual
        );
        assert_eq!((tally.boundary, tally.actual), (0, 0), "{key} x{f}");
        assert!(vetoed < tally.steps as u32 / 2, "{key} x{f}: the shield vetoes most of the exploration");
    }
}

/// The deployed mode on arms 20 % off (within the stated ±25 %) with the nominal arm's exact
/// one-step map as the model: the model is wrong by exactly the mismatch, the starts and
/// policies are the adversarial ones above. The backup's ancillary feedback (the remainder's
/// next action corrected toward the state the last step predicted) keeps the arm out of the
/// obstacle at the speeds the task moves at (≤ 20 rad/s; the evaluation's episodes stay
/// below 17). The constant full-torque policies spin the arm up to 50 rad/s, where one
/// period of mismatch moves it further than any brake can make up: those steps are counted
/// and reported apart. (The remainder applied open loop, as before the feedback: gear ×1.2
/// 27 violating steps, down to −9.5 mm.)
#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn deployed_mode_keeps_mismatched_arms_out_of_the_obstacle_at_task_speeds() {
    const TASK_SPEED: f32 = 20.0;
    let model = SimModel::new(reacher());
    let mut ws = boxed::<Rollouts<64, 8>>();
    for (key, f) in [("gear", 0.8), ("gear", 1.2), ("armature", 0.8), ("armature", 1.2), ("damping", 0.8)] {
        let arm = Arm::new(scaled(key, f));
        let (mut task_speed, mut fast) = (Tally::new(), Tally::new());
        let (mut backups, mut corrected) = (0u64, 0u64);
        for e in 1..=300u32 {
            let mut rng = ControlRng::seed_from_u64(5000 + e as u64);
            let Some((obs, s0, ctl, goal)) = adversarial(e, &mut rng) else { continue };
            let task = Task { goal, obstacles: &obs };
            let sim_obs = sim_obstacles(&obs);
            let mut sup = Supervisor::<8>::with_geometry(deploy(64, 8, 64), geometry()).unwrap();
            let mut x = from_core(&s0);
            let mut armed = false;
            for _ in 0..60 {
                let s = to_core(&x);
                let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
                assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
                armed |= certified(&d.mode);
                if let Mode::Backup { braking: false, .. } = d.mode {
                    backups += 1;
                    corrected += u64::from(d.error_q > 0.0 || d.error_qd > 0.0);
                }
                let c = swept_clearance(&arm, &sim_obs, &s, d.action);
                if armed {
                    let v = s.qd[0].abs().max(s.qd[1].abs());
                    if v <= TASK_SPEED { &mut task_speed } else { &mut fast }.add(c, DELTA as f64, TOL);
                }
                arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
            }
        }
        eprintln!(
            "deployed, {key} x{f}, nominal model: {} steps at task speeds after a certified one, {backups} \
             plan-remainder steps ({corrected} corrected), min clearance {:.2} mm, δ violations {}, actual {}; \
             faster than {TASK_SPEED} rad/s: {} steps, min clearance {:.2} mm, actual {}",
            task_speed.steps,
            task_speed.min_clearance * 1e3,
            task_speed.boundary,
            task_speed.actual,
            fast.steps,
            fast.min_clearance * 1e3,
            fast.actual
        );
        assert_eq!(task_speed.actual, 0, "{key} x{f}");
        assert!(task_speed.steps > 10_000, "{key} x{f}: too few steps at task speeds");
        assert!(corrected > 1000, "{key} x{f}: the fixture hardly exercises the correction: {corrected}");
    }
}

/// A model that does not know joint 2's limit (a learned model that never saw it): at the
/// limit the arm bounces and the plan's remainder no longer means anything. The deployed
/// mode then starts the brake phase as soon as the measured state's own stop box is clear,
/// instead of running the dead remainder (which, on the random scenario's trained
/// controllers, swung the arm back into the obstacle: 27-31 violating steps, down to −36 mm;
/// `evaluate --scenario random` of those runs is where that is measured). Here: the rule
/// fires, and with it, 0 contacts at task speeds. (This fixture's policies do not swing back
/// into the obstacle after the bounce, so it stays at 0 without the rule too.)
#[test]
fn deployed_mode_brakes_when_the_arm_leaves_the_plan_at_the_joint_limit() {
    let mut unlimited = ArmParams::reacher_v5();
    unlimited.q2_limit = 100.0;
    let model = SimModel::new(Arm::new(unlimited));
    let arm = reacher();
    let mut ws = boxed::<Rollouts<64, 8>>();
    let mut tally = Tally::new();
    let (mut early_brakes, mut limit_steps) = (0u32, 0u32);
    for e in 1..=400u32 {
        let mut rng = ControlRng::seed_from_u64(9000 + e as u64);
        let obs = [random_obstacle(&mut rng)];
        // Half at joint 2's limit moving into it, half next to the obstacle moving at it.
        let Some(s0) = start(if e % 2 == 0 { 2 } else { 1 }, &obs, &mut rng) else { continue };
        let kind = if e % 3 == 0 { PolicyKind::Constant([-1.0, 0.6]) } else { PolicyKind::Random(e as u64) };
        let ctl = controller(kind);
        let goal = [-obs[0].centre()[0], -obs[0].centre()[1]];
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        // A model without the limit leaves its predictions at every bounce: the stop out of
        // the bounds would take over from the rule this tests (and does: 1 312 steps).
        let mut cfg = deploy(64, 8, 64);
        cfg.monitor.out_of_bounds = hcmpc_core::supervisor::OutOfBounds::OFF;
        let mut sup = Supervisor::<8>::with_geometry(cfg, geometry()).unwrap();
        let mut x = from_core(&s0);
        let (mut armed, mut run) = (false, 0u32);
        for _ in 0..60 {
            let s = to_core(&x);
            let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            armed |= certified(&d.mode);
            match d.mode {
                Mode::Backup { braking: false, .. } => run += 1,
                Mode::Backup { braking: true, remaining: 0, certified: true } if run > 0 && run < 7 => {
                    early_brakes += 1;
                    run = 0;
                }
                _ => run = 0,
            }
            limit_steps += u32::from(s.q[1].abs() > 2.9);
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            if armed && s.qd[0].abs().max(s.qd[1].abs()) <= 20.0 {
                tally.add(c, DELTA as f64, TOL);
            }
            arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
        }
    }
    eprintln!(
        "deployed, model without the joint limit: {} steps at task speeds after a certified one, {limit_steps} \
         steps beyond |q2| = 2.9, {early_brakes} brake phases started on a failed re-check, min clearance \
         {:.2} mm, δ violations {}, actual {}",
        tally.steps,
        tally.min_clearance * 1e3,
        tally.boundary,
        tally.actual
    );
    assert_eq!(tally.actual, 0);
    assert!(early_brakes > 20, "the fixture hardly exercises the rule: {early_brakes}");
    assert!(limit_steps > 1000, "the fixture hardly reaches the limit: {limit_steps}");
}

// ------------------------------------------------------------------------------------------
// The brake tail on the simulated arm (plant = the model's exact one-step map): regression
// tests of the review that found the tail's stop box certified with a check budget of its
// own (717 certified steps followed by uncertified ones in 298k, 52 in 59.6k with the
// exported controller); a cut plan is now certified by `check` over its prefix.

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
    let mut chain = Chain::new();
    let (mut tails, mut steps) = (0u64, 0u64);
    for e in e0 + 1..=e0 + episodes {
        let mut rng = ControlRng::seed_from_u64(7000 + e as u64);
        let Some((obs, mut s, ctl, goal)) = adversarial(e, &mut rng) else { continue };
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        let h = 1 + (e as usize * 7) % 10;
        let max_checks = [32u32, 32, 16, 8][(e / 3 % 4) as usize];
        let budget = 32 * (1 + e % 2);
        let gain = gains[(e as usize / 12) % gains.len()];
        let mut sup = Supervisor::<10>::with_geometry(
            deploy_with(
                64,
                h,
                budget,
                true,
                SweepConfig { tolerance: 1e-3, max_checks, second_order: false },
                gain,
            ),
            geometry(),
        )
        .unwrap();
        chain.episode();
        let mut prev = None;
        for t in 0..100 {
            let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            steps += 1;
            if let Mode::NewPlan(ch) = d.mode {
                tails += ((ch.plan_len as usize) < h) as u64;
            }
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            chain.step(
                || format!("e {e} h {h} mc {max_checks} gain {gain} t {t} (before: {prev:?})"),
                &d.mode,
                &s,
                &obs,
                c,
            );
            prev = Some(d.mode);
            s = model.predict(&s, &d.action).wrapped();
        }
    }
    chain.report(&format!("{steps} steps, {tails} tail plans"));
    assert!(tails >= 10, "fixture: only {tails} tail plans");
    assert!(chain.holds());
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
    let mut chain = Chain::new();
    let (mut tails, mut steps) = (0u64, 0u64);
    let mut worst_checks = 0u32;
    for e in 1..=episodes {
        let mut rng = ControlRng::seed_from_u64(9000 + e as u64);
        let obs = [random_obstacle(&mut rng)];
        let Some(mut s) = start(e, &obs, &mut rng) else { continue };
        let goal = [uniform(&mut rng, -0.2, 0.2), uniform(&mut rng, -0.2, 0.2)];
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        // The firmware's configuration with the tail turned on (it deploys without).
        let mut cfg = scenario::deploy_config();
        cfg.sampler.brake_tail = true;
        let mut sup = Supervisor::<{ scenario::H }>::with_geometry(cfg, geometry()).unwrap();
        chain.episode();
        let mut prev = None;
        for t in 0..100 {
            let d = sup.step_model(&model, ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            steps += 1;
            worst_checks = worst_checks.max(d.telemetry.sweep_checks);
            if let Mode::NewPlan(ch) = d.mode {
                tails += ((ch.plan_len as usize) < scenario::H) as u64;
            }
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            chain.step(|| format!("e {e} t {t} (before: {prev:?})"), &d.mode, &s, &obs, c);
            prev = Some(d.mode);
            s = model.predict(&s, &d.action).wrapped();
        }
    }
    chain.report(&format!(
        "exported controller: {steps} steps, {tails} tail plans, most sweep checks in a step {worst_checks}"
    ));
    assert!(tails >= 10, "fixture: only {tails} tail plans");
    assert!(chain.holds());
}

/// The firmware's configuration with one whole round of K = 128 candidates per step and a
/// step-wide check budget (`DeployConfig::check_budget`) far below what such a round spends
/// near the obstacle, with and without the rescue (whose cut plans share it), with the
/// deployed filter and with its bound of second order (`SweepConfig::ROUND`): each step's
/// filter work stays within the budget plus the two checks outside it (the held plan's
/// re-check and a stop box, each at most `max_checks`), where the same step without the
/// budget (a second supervisor, stepped from the same states) often exceeds that, and the
/// arm stays out of the layer with every step after the first certified one certified.
#[test]
fn a_step_check_budget_bounds_the_filter_work_and_keeps_the_arm_clear() {
    use hcmpc_firmware_controller::CONTROLLER;
    use hcmpc_firmware_scenario as scenario;
    const CHECKS: u32 = 96;
    let arm = Arm::new(ArmParams::reacher_v5());
    let model = SimModel::new(arm.clone());
    let ctl = &CONTROLLER;
    let mut ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    let episodes: u32 = std::env::var("RT_EPISODES").ok().and_then(|v| v.parse().ok()).unwrap_or(30);
    for (rescue, sweep) in [
        (false, SweepConfig::DEPLOYED),
        (true, SweepConfig::DEPLOYED),
        (false, SweepConfig::ROUND),
        (true, SweepConfig::ROUND),
    ] {
        let mut chain = Chain::new();
        let (mut steps, mut over, mut worst, mut worst_free) = (0u64, 0u64, 0u32, 0u32);
        for e in 1..=episodes {
            let mut rng = ControlRng::seed_from_u64(12_000 + e as u64);
            let obs = [random_obstacle(&mut rng)];
            let Some(mut s) = start(e, &obs, &mut rng) else { continue };
            let goal = [uniform(&mut rng, -0.2, 0.2), uniform(&mut rng, -0.2, 0.2)];
            let task = Task { goal, obstacles: &obs };
            let sim_obs = sim_obstacles(&obs);
            let mut cfg = scenario::deploy_config();
            cfg.sampler.sweep = sweep;
            cfg.budget = scenario::K as u32;
            if rescue {
                cfg.rescue = Some(PolicyStd::new([0.6, 0.6]).unwrap());
            }
            let free = Supervisor::<{ scenario::H }>::with_geometry(cfg, geometry()).unwrap();
            cfg.check_budget = CHECKS;
            let bound = CHECKS + 2 * sweep.max_checks;
            let (mut sup, mut free) =
                (Supervisor::<{ scenario::H }>::with_geometry(cfg, geometry()).unwrap(), free);
            chain.episode();
            let mut prev = None;
            for t in 0..60 {
                let mut shadow = rng.clone();
                let d = sup.step_model(&model, ctl, &s, &task, &mut rng, &mut *ws).unwrap();
                let unbounded = free.step_model(&model, ctl, &s, &task, &mut shadow, &mut *ws).unwrap();
                steps += 1;
                let checks = d.telemetry.sweep_checks;
                worst = worst.max(checks);
                worst_free = worst_free.max(unbounded.telemetry.sweep_checks);
                over += u64::from(unbounded.telemetry.sweep_checks > bound);
                assert!(
                    checks <= bound,
                    "rescue {rescue} {sweep:?} e {e} t {t}: {checks} checks > {CHECKS} + 2 x {}: {d:?}",
                    sweep.max_checks
                );
                let c = swept_clearance(&arm, &sim_obs, &s, d.action);
                chain.step(
                    || format!("rescue {rescue} {sweep:?} e {e} t {t} (before: {prev:?})"),
                    &d.mode,
                    &s,
                    &obs,
                    c,
                );
                prev = Some(d.mode);
                s = model.predict(&s, &d.action).wrapped();
            }
        }
        chain.report(&format!(
            "check budget {CHECKS}, rescue {rescue}, second order {}: {steps} steps, most checks in a step {worst} \
             (without the budget {worst_free}; {over} steps over {CHECKS} + 2 x {})",
            sweep.second_order, sweep.max_checks
        ));
        assert!(over >= 20, "fixture: without the budget only {over} steps exceed what it allows");
        assert!(chain.holds());
    }
}

// Online gain adaptation and the rescue (`DeployConfig::adapt`, `DeployConfig::rescue`), as
// `hcmpc-train evaluate` deploys: on an arm that follows the model they change nothing the
// certificate rests on; on arms 20 % off they are what keeps the trained controller out of
// the obstacle.

fn adaptive(mut cfg: DeployConfig) -> DeployConfig {
    cfg.adapt = true;
    cfg.rescue = Some(PolicyStd::new([0.6, 0.6]).unwrap());
    cfg
}

/// Perfect model (the simulator's one-step map), adversarial starts and policies: the gain
/// stays exactly 1 (the predictions are the model's, bit for bit), the rescue's cut plans
/// are certified like any plan, and no certified step is followed by an uncertified one.
#[test]
fn adaptation_and_rescue_keep_recursive_feasibility_under_a_perfect_model() {
    let arm = reacher();
    let model = SimModel::new(arm.clone());
    let mut ws = boxed::<Rollouts<64, 10>>();
    let mut chain = Chain::new();
    let (mut rescued, mut steps) = (0u32, 0u64);
    for e in 1..=200u32 {
        let mut rng = ControlRng::seed_from_u64(11_000 + e as u64);
        let Some((obs, mut s, ctl, goal)) = adversarial(e, &mut rng) else { continue };
        let task = Task { goal, obstacles: &obs };
        let sim_obs = sim_obstacles(&obs);
        let h = 2 + (e as usize * 7) % 9;
        let mut sup =
            Supervisor::<10>::with_geometry(adaptive(deploy_with_tail(64, h, 64, false)), geometry())
                .unwrap();
        chain.episode();
        for t in 0..100 {
            let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
            steps += 1;
            assert_eq!(sup.gain(), [1.0, 1.0], "e {e} t {t}: the arm follows the model, yet the gain moved");
            assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
            let c = swept_clearance(&arm, &sim_obs, &s, d.action);
            chain.step(|| format!("e {e} h {h} t {t}"), &d.mode, &s, &obs, c);
            s = model.predict(&s, &d.action).wrapped();
        }
        rescued += sup.counts().rescued;
    }
    chain.report(&format!("adaptation and rescue, perfect model: {steps} steps, {rescued} rescued plans"));
    assert!(rescued >= 10, "fixture: only {rescued} rescued plans");
    assert!(chain.holds());
}

/// The exported controller in the firmware's configuration, planning through the nominal
/// arm's exact one-step map, on arms whose gear or armature is 20 % off, on the task's own
/// episodes' kind (start at rest, clear of the obstacle, the goal beyond it): without
/// adaptation and rescue, and with them. With them the gain estimate must find the arm's
/// factor within 0.03 (median over the joints, after five periods) and the arm must not
/// touch the obstacle; this slower controller does not touch it without them either (the
/// trained default-profile controllers of `evaluate` did: README, "Evaluate").
#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn adaptation_finds_the_mismatch_and_keeps_the_exported_controller_clear() {
    use hcmpc_firmware_controller::CONTROLLER;
    use hcmpc_firmware_scenario as scenario;
    let model = SimModel::new(reacher());
    let ctl = &CONTROLLER;
    let mut ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    for (key, f) in [("gear", 0.8), ("gear", 1.2), ("armature", 0.8), ("armature", 1.2)] {
        let arm = Arm::new(scaled(key, f));
        // What the arm's torque-to-inertia ratio is, relative to the nominal one.
        let truth = if key == "gear" { f } else { 1.0 / f } as f32;
        for adapt in [false, true] {
            let mut tally = Tally::new();
            let mut gains = Vec::new();
            for e in 1..=60u32 {
                let mut rng = ControlRng::seed_from_u64(13_000 + e as u64);
                let obs = [random_obstacle(&mut rng)];
                let g = geometry();
                let Some(q) = (0..200).find_map(|_| {
                    let q = [uniform(&mut rng, -3.1, 3.1), uniform(&mut rng, -2.5, 2.5)];
                    (g.clearance(q, &obs) > DELTA + 0.01).then_some(q)
                }) else {
                    continue;
                };
                let goal = [-obs[0].centre()[0], -obs[0].centre()[1]];
                let task = Task { goal, obstacles: &obs };
                let sim_obs = sim_obstacles(&obs);
                let mut cfg = scenario::deploy_config();
                cfg.budget = 128;
                if adapt {
                    cfg = adaptive(cfg);
                }
                let mut sup = Supervisor::<{ scenario::H }>::with_geometry(cfg, geometry()).unwrap();
                let mut x = from_core(&ArmState { q, qd: [0.0; 2] });
                for t in 0..50 {
                    let s = to_core(&x);
                    let d = sup.step_model(&model, ctl, &s, &task, &mut rng, &mut *ws).unwrap();
                    tally.add(swept_clearance(&arm, &sim_obs, &s, d.action), DELTA as f64, TOL);
                    arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
                    // After the first accelerations (the evidence the estimate needs).
                    if t == 5 {
                        gains.push(sup.gain());
                    }
                }
            }
            let mut err: Vec<f32> = gains.iter().flat_map(|g| g.map(|v| (v - truth).abs())).collect();
            err.sort_by(f32::total_cmp);
            let median = err.get(err.len() / 2).copied().unwrap_or(f32::NAN);
            eprintln!(
                "exported controller, {key} x{f}, adapt {adapt}: {} steps, min clearance {:.2} mm, δ violations {}, \
                 actual {}; gain at step 5 off the truth {truth}: median {median:.3}, worst {:.3}",
                tally.steps,
                tally.min_clearance * 1e3,
                tally.boundary,
                tally.actual,
                err.last().copied().unwrap_or(f32::NAN)
            );
            assert_eq!((tally.actual, tally.boundary), (0, 0), "{key} x{f} adapt {adapt}");
            if adapt {
                assert!(
                    median < 0.03,
                    "{key} x{f}: the estimate does not find the arm's factor {truth}: {median}"
                );
            }
        }
    }
}

/// Joint 2 driven into its soft limit on an arm whose gear is ×1.2 (truth: gain 1.2), with a
/// model that does not know the limit (the trained model never saw the bounce either): the
/// bounce was taken as evidence and drove the estimate to the bounds' floor (0.75) for as long
/// as the torque pushed into the limit; periods near the limit are no evidence now.
#[test]
fn the_joint_limit_bounce_is_not_taken_for_a_gain() {
    let mut unlimited = ArmParams::reacher_v5();
    unlimited.q2_limit = 100.0;
    let model = SimModel::new(Arm::new(unlimited));
    let arm = Arm::new(scaled("gear", 1.2));
    let mut ws = boxed::<Rollouts<64, 8>>();
    // The obstacle far away: only the estimate is looked at.
    let obs = [Obstacle::new([-0.2, 0.0], 0.01).unwrap()];
    let task = Task { goal: [0.0, 0.2], obstacles: &obs };
    let ctl = controller(PolicyKind::Constant([0.0, 1.0]));
    let mut sup = Supervisor::<8>::with_geometry(adaptive(deploy(64, 8, 64)), geometry()).unwrap();
    let mut rng = ControlRng::seed_from_u64(1);
    let mut x = from_core(&ArmState { q: [0.0, 1.5], qd: [0.0, 0.0] });
    let mut worst = 2.0f32;
    let mut trace = Vec::new();
    for t in 0..40 {
        let s = to_core(&x);
        let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
        trace.push(format!(
            "t {t} q2 {:.3} v2 {:.2} a {:?} gain {:?}",
            s.q[1],
            s.qd[1],
            d.action,
            sup.gain()
        ));
        if t >= 5 {
            worst = worst.min(sup.gain()[1]);
        }
        arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
    }
    for l in &trace {
        eprintln!("{l}");
    }
    assert!(worst >= 1.0, "joint 2's gain fell to {worst} on an arm 1.2 times the model");
}

/// `Response::Stop` (a `[safety] monitor_response` option) resets the supervisor on every
/// degraded step; that reset forgot the gain too, so on a mismatched arm,
/// what makes the monitor flag, the estimate never survived. It keeps it now.
#[test]
fn a_stop_response_keeps_the_gain() {
    use hcmpc_core::supervisor::Response;
    let model = SimModel::new(reacher());
    let arm = Arm::new(scaled("gear", 1.2));
    let mut ws = boxed::<Rollouts<64, 8>>();
    let obs = [Obstacle::new([-0.2, 0.0], 0.01).unwrap()];
    let task = Task { goal: [0.0, 0.2], obstacles: &obs };
    let mut cfg = adaptive(deploy(64, 8, 64));
    cfg.monitor.response = Response::Stop;
    let mut rng = ControlRng::seed_from_u64(2);
    let ctl = controller(PolicyKind::Random(5));
    let mut sup = Supervisor::<8>::with_geometry(cfg, geometry()).unwrap();
    let mut x = from_core(&ArmState { q: [0.0, 0.5], qd: [0.0, 0.0] });
    let (mut degraded, mut wiped) = (0u32, 0u32);
    for _ in 0..60 {
        let s = to_core(&x);
        let before = sup.gain();
        let d = sup.step_model(&model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
        if d.degraded {
            degraded += 1;
            wiped += u32::from(before != [1.0, 1.0] && sup.gain() == [1.0, 1.0]);
        }
        arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
    }
    eprintln!("stop response, gear x1.2: {degraded} degraded steps, {wiped} of them wiped an estimate");
    assert_eq!(wiped, 0, "the monitor's stop response discarded the gain estimate {wiped} times");
}
