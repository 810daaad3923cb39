//! Two conditions a certificate does not survive: a scene that changed after it was given
//! (no step may then be labelled certified on the strength of the old scene), and an arm
//! outside the plant bounds (then the supervisor stops it and keeps it at rest, clear of the
//! obstacle). Both on the toy arm of `common`, the plant written out beside the model.

mod common;
use common::*;
use hcmpc_core::arm::{Action, ArmState, Obstacle};
use hcmpc_core::dynamics::Model;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSamplerConfig};
use hcmpc_core::policy::Task;
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::supervisor::{
    DeployConfig, Mode, MonitorConfig, OutOfBounds, REST_SPEED, Response, SensingError, Supervisor,
};

const H: usize = 8;

fn config(monitor: MonitorConfig) -> DeployConfig {
    DeployConfig {
        sampler: SafeSamplerConfig {
            plant: Some(toy_plant()),
            brake_gain: 1.0,
            ..sampler_config(64, H, 0.003, Evaluation::Lazy)
        },
        budget: 64,
        monitor,
        sensing: SensingError::NONE,
        adapt: false,
        rescue: None,
        check_budget: u32::MAX,
        shield: false,
    }
}

/// The toy arm with its motor `gear` times the model's: q̈ = gear·G·a − q̇ (1: the model).
fn plant(s: &ArmState, a: &Action, gear: f32) -> ArmState {
    plant_damped(s, a, gear, 1.0)
}

/// The same with its damping `damp` times the model's: q̈ = gear·G·a − damp·q̇.
fn plant_damped(s: &ArmState, a: &Action, gear: f32, damp: f32) -> ArmState {
    let mut n = *s;
    for (j, a) in a.iter().enumerate() {
        let acc = gear * GAIN * a - damp * s.qd[j];
        n.q[j] = s.q[j] + DT * s.qd[j] + 0.5 * DT * DT * gear * GAIN * a;
        n.qd[j] = s.qd[j] + DT * acc;
    }
    n
}

fn certified(m: &Mode) -> bool {
    matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. })
}

/// How the scene changes at the switch.
#[derive(Clone, Copy, Debug)]
enum Drop {
    /// An obstacle onto the fingertip as it is.
    OnArm,
    /// Onto the fingertip two periods ahead under the brake (the braking arm's path).
    OnPath,
    /// Onto the arm, the old obstacles listed first in another order.
    Reordered,
    /// Onto the arm, beside an old obstacle written with −0.0 for 0.0 (another bit pattern).
    NegativeZero,
    /// Onto the arm among more obstacles than the supervisor remembers (`SCENE_CAPACITY`).
    Crowded,
    /// An old obstacle grows by 5 cm a step until it swallows the arm.
    Growing,
    /// Onto the arm every other step, the old scene in between.
    Toggling,
    /// From 6 cm beside the fingertip towards where it was, 4 mm a step.
    Creeping,
}

const DROPS: [Drop; 8] = [
    Drop::OnArm,
    Drop::OnPath,
    Drop::Reordered,
    Drop::NegativeZero,
    Drop::Crowded,
    Drop::Growing,
    Drop::Toggling,
    Drop::Creeping,
];

/// What the step at the scene change was doing with the old scene's certificate.
#[derive(Clone, Copy, Debug, Default)]
struct Seen {
    held_plan: usize,
    braking_in_motion: usize,
    at_rest: usize,
}

/// One episode: the arm starts in motion away from two far obstacles; from step `switch` on
/// the scene changes per `drop`. The monitor's tolerances are tight and the plant's motor
/// `gear` times the model's, so every step after the first is degraded and the supervisor
/// keeps the backup (the held plan's remainder, then its brake phase) instead of new plans:
/// the old scene's certificate is what it would lean on. Every step labelled certified must
/// have the measured state clear of the current obstacles, and, when the scene then stays
/// and the plant is the model, the next state too.
fn episode(seed: u64, switch: usize, drop: Drop, gear: f32, rescue: bool, seen: &mut Seen) {
    let c = controller(seed);
    let g = reacher();
    let monitor = MonitorConfig {
        max_error_q: 1e-5,
        max_error_qd: 1e-4,
        response: Response::KeepBackup,
        out_of_bounds: OutOfBounds::OFF,
    };
    let mut cfg = config(monitor);
    cfg.rescue = rescue.then(|| hcmpc_core::policy::PolicyStd::new([1.0, 1.0]).unwrap());
    cfg.adapt = seed.is_multiple_of(2);
    let mut sup = Supervisor::<H>::with_geometry(cfg, g).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((rng.next_u32() >> 8) as f32 / 16_777_216.0);
    let mut s = state(u(-3.0, 3.0), u(-1.5, 1.5), u(-6.0, 6.0), u(-6.0, 6.0));
    let goal = g.fingertip([s.q[0] + 0.5, s.q[1]]);
    let old = [obstacle(0.0, 0.6, 0.02), obstacle(0.6, 0.6, 0.02)];
    let mut obs: Vec<Obstacle> = old.to_vec();
    let mut onto = old[0];
    let mut rng = ControlRng::seed_from_u64(seed ^ 0x5eed);
    for t in 0..switch + 40 {
        if t == switch {
            let tip = match drop {
                Drop::OnPath => {
                    let mut p = s;
                    for _ in 0..2 {
                        let a = [(-p.qd[0]).clamp(-1.0, 1.0), (-p.qd[1]).clamp(-1.0, 1.0)];
                        p = c.dynamics.predict(&p, &a);
                    }
                    g.fingertip(p.q)
                }
                _ => g.fingertip(s.q),
            };
            onto = obstacle(tip[0], tip[1], 0.02);
        }
        if t >= switch {
            let k = (t - switch) as f32;
            obs = match drop {
                Drop::OnArm | Drop::OnPath => vec![onto, old[1]],
                Drop::Reordered => vec![old[1], old[0], onto],
                Drop::NegativeZero => vec![obstacle(-0.0, 0.6, 0.02), old[1], onto],
                Drop::Crowded => {
                    (0..8).map(|i| obstacle(0.6 + 0.01 * i as f32, -0.6, 0.01)).chain([onto]).collect()
                }
                Drop::Growing => vec![old[0], obstacle(0.6, 0.6, (0.07 + 0.05 * k).min(0.9))],
                Drop::Toggling if (t - switch).is_multiple_of(2) => vec![old[0], old[1], onto],
                Drop::Toggling => old.to_vec(),
                Drop::Creeping => {
                    let c = onto.centre();
                    vec![obstacle(c[0] + (0.06 - 0.004 * k).max(-0.02), c[1], 0.02), old[1]]
                }
            };
        }
        let task = Task { goal, obstacles: &obs };
        let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
        if t == switch {
            let moving = s.qd.iter().any(|v| v.abs() > 0.05);
            match d.mode {
                Mode::Backup { braking: false, .. } => seen.held_plan += 1,
                Mode::Backup { braking: true, .. } if moving => seen.braking_in_motion += 1,
                Mode::Backup { braking: true, .. } => seen.at_rest += 1,
                _ => {}
            }
        }
        let next = plant(&s, &d.action, gear);
        if certified(&d.mode) {
            let now = g.clearance(s.q, &obs);
            assert!(
                now >= 0.0,
                "seed {seed}, {drop:?} at {switch}, step {t}: {:?} at clearance {now}",
                d.mode
            );
            let settled = !matches!(drop, Drop::Growing | Drop::Toggling | Drop::Creeping);
            if settled && gear == 1.0 {
                let then = g.clearance(next.q, &obs);
                assert!(then >= 0.0, "seed {seed}, {drop:?} at {switch}, step {t}: {:?} then {then}", d.mode);
            }
        }
        s = next;
    }
}

/// Seeds 0-5 (every combination of the seed's adaptation, even seeds, and rescue choices,
/// multiples of 3 with the model's plant and odd seeds with the plant 2 % off), and 8 and 21,
/// two of the four seeds in 0-23 whose scene changes while the arm is braking at rest.
#[test]
fn a_moved_obstacle_leaves_no_step_certified_against_the_old_scene() {
    moved_obstacle_episodes([0, 1, 2, 3, 4, 5, 8, 21]);
}

/// `a_moved_obstacle_leaves_no_step_certified_against_the_old_scene` over seeds 0-23.
#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn a_moved_obstacle_leaves_no_step_certified_against_the_old_scene_all_seeds() {
    moved_obstacle_episodes(0..24);
}

fn moved_obstacle_episodes(seeds: impl IntoIterator<Item = u64>) {
    let mut seen = Seen::default();
    for seed in seeds {
        for drop in DROPS {
            // At the first step, inside the held plan, at the start of its brake phase, long
            // after (at rest); the plant the model's, or 2 % off (every step degraded),
            // with and without the rescue.
            for switch in [0, 3, H, H + 2, 60] {
                for (gear, rescue) in [(1.0, seed.is_multiple_of(3)), (1.02, !seed.is_multiple_of(2))] {
                    episode(seed, switch, drop, gear, rescue, &mut seen);
                }
            }
        }
    }
    // Every case the old shortcut covered was reached.
    assert!(seen.held_plan > 0 && seen.braking_in_motion > 0 && seen.at_rest > 0, "{seen:?}");
}

/// An arm at rest in its brake phase, its stop box certified; the obstacle is then put onto
/// it. The step must not be certified (the arm is inside the obstacle) and must say so.
#[test]
fn an_obstacle_put_onto_the_arm_at_rest_ends_its_certificate() {
    let c = controller(3);
    let g = reacher();
    let monitor = MonitorConfig { out_of_bounds: OutOfBounds::OFF, ..MonitorConfig::REACHER };
    let mut sup = Supervisor::<H>::with_geometry(config(monitor), g).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(1);
    let s = state(0.3, 0.4, 0.0, 0.0);
    // A ring of obstacles 3.5 mm off the arm at rest: every motion enters the layer, the
    // brake (standing still) is the certified backup.
    let tip = g.fingertip(s.q);
    let (e, _) = g.forward_kinematics(s.q);
    let ring: Vec<Obstacle> = (0..8)
        .map(|i| {
            let a = i as f32 * core::f32::consts::TAU / 8.0;
            let r = 0.02 + g.radius() + 0.0035;
            obstacle(tip[0] + r * a.cos(), tip[1] + r * a.sin(), 0.02)
        })
        .chain([obstacle(e[0] + 0.04, e[1] + 0.04, 0.01)])
        .filter(|o| g.clearance(s.q, core::slice::from_ref(o)) > 0.003)
        .collect();
    let task = Task { goal: [0.0, 0.2], obstacles: &ring };
    let mut braking = false;
    for _ in 0..5 {
        let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        braking |= matches!(d.mode, Mode::Backup { braking: true, certified: true, .. });
    }
    assert!(braking, "the fixture must reach the certified brake phase at rest");
    let onto = [obstacle(tip[0], tip[1], 0.02)];
    let task = Task { goal: [0.0, 0.2], obstacles: &onto };
    let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
    assert!(g.clearance(s.q, &onto) < -0.02);
    assert!(!certified(&d.mode), "{:?} inside the obstacle", d.mode);
    assert!(d.action.iter().all(|a| a.is_finite()));
}

// ------------------------------------------------------------------------------------------
// Out of the bounds: the stop.

struct StopRun {
    /// First step in Mode::Stop.
    switch: Option<usize>,
    /// First step at or after the switch with every joint slower than REST_SPEED.
    rest: Option<usize>,
    min_clearance: f32,
    modes: Vec<Mode>,
}

/// 200 steps of the supervisor with the default rule (`OutOfBounds::REACHER`) and
/// Reacher's monitor tolerances on the toy arm whose motor is `gear` times the model's
/// (the plant bounds say ±25 %), from a state in motion, an obstacle beside the workspace.
fn stop_run(seed: u64, gear: f32, damp: f32) -> StopRun {
    // A decisive policy: the response is read from periods of a quarter of a full action or
    // more (`adapt::RESPONSE_MIN_SHARE`), and an arm moved more gently is hardly at risk.
    let mut c = controller(seed);
    c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w *= 4.0);
    let g = reacher();
    let mut sup = Supervisor::<H>::with_geometry(config(MonitorConfig::REACHER), g).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(seed);
    let obs = [obstacle(0.12, 0.12, 0.03)];
    let mut s = state(-2.0 + 0.1 * seed as f32, 0.4, 4.0, -3.0);
    let goals = [[-0.15, -0.1], [0.05, -0.18], [-0.18, 0.05]];
    let mut run = StopRun { switch: None, rest: None, min_clearance: f32::INFINITY, modes: Vec::new() };
    for t in 0..200 {
        // A new goal every 40 steps keeps the arm moving (evidence for the estimator).
        let task = Task { goal: goals[(t / 40) % goals.len()], obstacles: &obs };
        let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        if let Mode::Stop { at_rest } = d.mode {
            run.switch.get_or_insert(t);
            let rest = s.qd.iter().all(|v| v.abs() < REST_SPEED);
            assert_eq!(at_rest, rest, "step {t}: the status says what the arm does");
            if rest {
                run.rest.get_or_insert(t);
            }
            assert!(d.degraded && sup.is_stopping());
        }
        run.modes.push(d.mode);
        s = plant_damped(&s, &d.action, gear, damp);
        run.min_clearance = run.min_clearance.min(g.clearance(s.q, &obs));
    }
    if run.switch.is_some() {
        assert_eq!(
            sup.counts().stop as usize,
            run.modes.iter().filter(|m| matches!(m, Mode::Stop { .. })).count()
        );
        sup.reset();
        assert!(!sup.is_stopping());
    }
    run
}

#[test]
fn out_of_the_bounds_the_arm_is_brought_to_rest_clear_of_the_obstacle() {
    // Motors from reversed to five times the model's: 0.5, 2 and beyond are far outside
    // ±25 %; 1.5 with Reacher's tolerances is seen by the response alone (the monitor stays
    // quiet); a reversed motor is braked with the sign its response shows.
    for gear in [-1.0f32, -0.5, 0.2, 0.5, 1.5, 2.0, 5.0] {
        for seed in 0..4 {
            let run = stop_run(seed, gear, 1.0);
            let t = run.switch.unwrap_or_else(|| panic!("gear {gear} seed {seed}: never stopped"));
            let rest = run.rest.unwrap_or_else(|| panic!("gear {gear} seed {seed}: not at rest"));
            assert!(rest - t <= 50, "gear {gear} seed {seed}: at rest {} steps after the switch", rest - t);
            // Latched: every step from the switch on is the stop.
            assert!(run.modes[t..].iter().all(|m| matches!(m, Mode::Stop { .. })), "gear {gear} seed {seed}");
            // ... and it stays at rest to the end of the 200 steps.
            assert!(
                run.modes[rest..].iter().all(|m| matches!(m, Mode::Stop { at_rest: true })),
                "gear {gear} seed {seed}: moved again"
            );
            assert!(run.min_clearance >= 0.0, "gear {gear} seed {seed}: clearance {}", run.min_clearance);
        }
    }
    // A dead motor cannot be braked: stopped (no action), it coasts to rest on its damping,
    // clear of the obstacle.
    for seed in 0..4 {
        let run = stop_run(seed, 0.0, 1.0);
        assert!(run.switch.is_some() && run.min_clearance >= 0.0, "seed {seed}: {:?}", run.switch);
    }
}

#[test]
fn inside_the_bounds_the_stop_never_triggers() {
    // Motor and damping each within ±25 %, together too.
    for (gear, damp) in [
        (0.75f32, 1.0f32),
        (0.8, 1.0),
        (0.9, 1.0),
        (1.0, 1.0),
        (1.1, 1.0),
        (1.2, 1.0),
        (1.25, 1.0),
        (1.0, 0.75),
        (1.25, 0.75),
        (0.75, 1.25),
        (1.25, 1.25),
    ] {
        for seed in 0..4 {
            let run = stop_run(seed, gear, damp);
            assert!(
                run.switch.is_none(),
                "gear {gear} damping {damp} seed {seed}: stopped at {:?}",
                run.switch
            );
            // The runs moved (the rule had evidence to read).
            assert!(run.modes.iter().filter(|m| matches!(m, Mode::NewPlan(_))).count() > 20);
        }
    }
    // A constant action on a stronger, less damped arm: at speed the damping's share of the
    // prediction error is not read as actuation.
    let mut c = controller(0);
    c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = 0.0);
    c.policy.mean.l3.bias = [0.3f32.atanh(); 2];
    let g = reacher();
    let mut sup = Supervisor::<H>::with_geometry(config(MonitorConfig::REACHER), g).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(0);
    let obs = [obstacle(0.6, 0.6, 0.02)];
    let mut s = state(0.0, 0.4, 0.0, 0.0);
    for t in 0..100 {
        let d =
            sup.step_rng(&*c, &s, &Task { goal: [0.0, 0.2], obstacles: &obs }, &mut rng, &mut *ws).unwrap();
        assert!(!matches!(d.mode, Mode::Stop { .. }), "step {t} at {:?} rad/s", s.qd);
        s = plant_damped(&s, &d.action, 1.25, 0.75);
    }
    assert!(s.qd[0].abs() > 5.0, "the fixture must reach speed: {:?}", s.qd);
}

#[test]
fn the_stop_rule_is_checked() {
    let g = reacher();
    for rule in [
        OutOfBounds { window: 0, degraded: 0, response_margin: 0.1 },
        OutOfBounds { window: 33, degraded: 1, response_margin: 0.1 },
        OutOfBounds { window: 8, degraded: 9, response_margin: 0.1 },
        OutOfBounds { window: 8, degraded: 4, response_margin: f32::NAN },
        OutOfBounds { window: 8, degraded: 4, response_margin: -0.1 },
    ] {
        let monitor = MonitorConfig { out_of_bounds: rule, ..MonitorConfig::REACHER };
        assert!(Supervisor::<H>::with_geometry(config(monitor), g).is_err(), "{rule:?}");
    }
    for rule in [OutOfBounds::OFF, OutOfBounds::REACHER] {
        let monitor = MonitorConfig { out_of_bounds: rule, ..MonitorConfig::REACHER };
        assert!(Supervisor::<H>::with_geometry(config(monitor), g).is_ok());
    }
}

// ------------------------------------------------------------------------------------------
// Admission: states the arm cannot be in.

#[test]
fn an_impossible_joint_angle_brakes_degraded_and_an_absurd_one_is_refused() {
    use hcmpc_core::error::StepError;
    use hcmpc_core::plant::PlantBounds;
    use hcmpc_core::supervisor::Q2_PRESS;
    let c = controller(2);
    let mut cfg = config(MonitorConfig::REACHER);
    cfg.sampler.plant = Some(PlantBounds::REACHER);
    cfg.sampler.brake_gain = 0.25;
    let obs = [obstacle(0.15, 0.1, 0.02)];
    let task = Task { goal: [0.0, 0.18], obstacles: &obs };
    let mut ws = boxed::<Rollouts<64, H>>();
    let limit = PlantBounds::REACHER.q2_limit() + Q2_PRESS;
    // Pressed into the soft limit as an impact does (3.25 rad): planned as usual.
    for q2 in [3.25f32, -3.25, limit - 0.01] {
        let mut sup = Supervisor::<H>::with_geometry(cfg, reacher()).unwrap();
        let d =
            sup.step_rng(&*c, &state(0.3, q2, 0.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
        let d = d.unwrap();
        assert!(d.mode != Mode::Brake && !d.degraded, "q2 = {q2}: {d:?}");
    }
    // Farther than the arm can be (5 rad would read as −1.28 through sin and cos): the
    // brake, degraded.
    for q2 in [limit, 5.0, -5.0, 40.0] {
        let mut sup = Supervisor::<H>::with_geometry(cfg, reacher()).unwrap();
        let d =
            sup.step_rng(&*c, &state(0.3, q2, 2.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
        let d = d.unwrap();
        assert!(d.mode == Mode::Brake && d.degraded, "q2 = {q2}: {d:?}");
        assert!(d.action[0] < 0.0 && d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
    }
    // Non-finite, or an angle past `arm::MAX_ANGLE`: a typed error, no action.
    let mut sup = Supervisor::<H>::with_geometry(cfg, reacher()).unwrap();
    for s in [
        state(f32::NAN, 0.0, 0.0, 0.0),
        state(0.0, 0.0, f32::INFINITY, 0.0),
        state(1e30, 0.0, 0.0, 0.0),
        state(hcmpc_core::arm::MAX_ANGLE * 1.01, 0.0, 0.0, 0.0),
        state(0.0, -1e30, 0.0, 0.0),
    ] {
        let e = sup.step_rng(&*c, &s, &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
        assert!(matches!(e, Err(StepError::StateOutOfRange | StepError::NonFiniteState)), "{s:?}: {e:?}");
    }
}

/// A model whose prediction comes out NaN (here: from any state with q1 > 1 rad) leaves the
/// next step degraded, not quiet.
#[test]
fn a_prediction_that_is_not_a_number_degrades_the_next_step() {
    struct NanBeyond<'m>(&'m dyn Model);
    impl Model for NanBeyond<'_> {
        fn predict(&self, s: &ArmState, a: &Action) -> ArmState {
            let mut n = self.0.predict(s, a);
            if s.q[0] > 1.0 {
                n.qd = [f32::NAN; 2];
            }
            n
        }
    }
    let c = controller(1);
    let model = NanBeyond(&c.dynamics);
    let mut sup = Supervisor::<H>::with_geometry(config(MonitorConfig::REACHER), reacher()).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(0);
    let obs = [obstacle(0.6, 0.6, 0.02)];
    let task = Task { goal: [0.0, 0.2], obstacles: &obs };
    let s = state(1.2, 0.3, 0.0, 0.0);
    // At rest the brake phase's box (the plant bounds', not the model's) may be certified;
    // what the step predicts is NaN.
    let d = sup.step_model(&model, &*c, &s, &task, &mut rng, &mut *ws).unwrap();
    assert!(!matches!(d.mode, Mode::NewPlan(_)), "{:?} on a model that predicts NaN", d.mode);
    let d = sup.step_model(&model, &*c, &s, &task, &mut rng, &mut *ws).unwrap();
    assert!(d.degraded && d.error_qd.is_infinite(), "{d:?}");
    assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
}
