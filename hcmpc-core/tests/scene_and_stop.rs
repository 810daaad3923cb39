//! Two conditions a certificate does not survive: a scene that changed after it was given
//! (no step may then be labelled certified on the strength of the old scene), and an arm
//! outside the plant bounds (then the supervisor stops it and keeps it at rest, clear of the
//! obstacle). Both on the toy arm of `common`, the plant written out beside the model.

mod common;
use common::*;
use hcmpc_core::arm::{Action, ArmState, Obstacle};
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
    }
}

/// The toy arm with its motor `gear` times the model's: q̈ = gear·G·a − q̇ (1: the model).
fn plant(s: &ArmState, a: &Action, gear: f32) -> ArmState {
    let mut n = *s;
    for (j, a) in a.iter().enumerate() {
        let acc = gear * GAIN * a - s.qd[j];
        n.q[j] = s.q[j] + DT * s.qd[j] + 0.5 * DT * DT * gear * GAIN * a;
        n.qd[j] = s.qd[j] + DT * acc;
    }
    n
}

fn certified(m: &Mode) -> bool {
    matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. })
}

/// Where the obstacle goes when the scene changes.
#[derive(Clone, Copy, Debug)]
enum Drop {
    /// Onto the fingertip as it is.
    OnArm,
    /// Onto the fingertip two periods ahead under the brake (the braking arm's path).
    OnPath,
}

/// What the step at the scene change was doing with the old scene's certificate.
#[derive(Clone, Copy, Debug, Default)]
struct Seen {
    held_plan: usize,
    braking_in_motion: usize,
    at_rest: usize,
}

/// One episode: the arm starts in motion away from a far obstacle; after `switch` steps the
/// obstacle is moved per `drop`. The monitor's tolerances are tight and the plant's motor 2 %
/// off, so every step after the first is degraded and the supervisor keeps the backup (the
/// held plan's remainder, then its brake phase) instead of new plans: the old scene's
/// certificate is what it would lean on. Every step labelled certified must have the
/// measured state and the model's next state clear of the current obstacle.
fn episode(seed: u64, switch: usize, drop: Drop, seen: &mut Seen) {
    let c = controller(seed);
    let g = reacher();
    let monitor = MonitorConfig {
        max_error_q: 1e-5,
        max_error_qd: 1e-4,
        response: Response::KeepBackup,
        out_of_bounds: OutOfBounds::OFF,
    };
    let mut sup = Supervisor::<H>::new(config(monitor), g).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((rng.next_u32() >> 8) as f32 / 16_777_216.0);
    let mut s = state(u(-3.0, 3.0), u(-1.5, 1.5), u(-6.0, 6.0), u(-6.0, 6.0));
    let goal = g.fingertip([s.q[0] + 0.5, s.q[1]]);
    let far = [obstacle(0.6, 0.6, 0.02)];
    let mut obs: Vec<Obstacle> = far.to_vec();
    let mut rng = ControlRng::seed_from_u64(seed ^ 0x5eed);
    for t in 0..switch + 40 {
        if t == switch {
            let tip = match drop {
                Drop::OnArm => g.fingertip(s.q),
                Drop::OnPath => {
                    let mut p = s;
                    for _ in 0..2 {
                        let a = [(-p.qd[0]).clamp(-1.0, 1.0), (-p.qd[1]).clamp(-1.0, 1.0)];
                        p = c.dynamics.predict(&p, &a);
                    }
                    g.fingertip(p.q)
                }
            };
            obs = vec![obstacle(tip[0], tip[1], 0.02)];
        }
        let task = Task { goal, obstacles: &obs };
        let d = sup.step(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        if t == switch {
            let moving = s.qd.iter().any(|v| v.abs() > 0.05);
            match d.mode {
                Mode::Backup { braking: false, .. } => seen.held_plan += 1,
                Mode::Backup { braking: true, .. } if moving => seen.braking_in_motion += 1,
                Mode::Backup { braking: true, .. } => seen.at_rest += 1,
                _ => {}
            }
        }
        if certified(&d.mode) {
            let next = c.dynamics.predict(&s, &d.action);
            let (now, then) = (g.clearance(s.q, &obs), g.clearance(next.q, &obs));
            assert!(
                now >= 0.0 && then >= 0.0,
                "seed {seed}, {drop:?} at {switch}, step {t}: {:?} with clearance {now} -> {then}",
                d.mode
            );
        }
        s = plant(&s, &d.action, 1.02);
    }
}

#[test]
fn a_moved_obstacle_leaves_no_step_certified_against_the_old_scene() {
    let mut seen = Seen::default();
    for seed in 0..24 {
        for drop in [Drop::OnArm, Drop::OnPath] {
            // Inside the held plan, at the start of its brake phase, long after (at rest).
            for switch in [3, H, H + 2, 60] {
                episode(seed, switch, drop, &mut seen);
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
    let mut sup = Supervisor::<H>::new(config(monitor), g).unwrap();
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
        let d = sup.step(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        braking |= matches!(d.mode, Mode::Backup { braking: true, certified: true, .. });
    }
    assert!(braking, "the fixture must reach the certified brake phase at rest");
    let onto = [obstacle(tip[0], tip[1], 0.02)];
    let task = Task { goal: [0.0, 0.2], obstacles: &onto };
    let d = sup.step(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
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
fn stop_run(seed: u64, gear: f32) -> StopRun {
    // A decisive policy: the response is read from periods of a quarter of a full action or
    // more (`adapt::RESPONSE_MIN_SHARE`), and an arm moved more gently is hardly at risk.
    let mut c = controller(seed);
    c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w *= 4.0);
    let g = reacher();
    let mut sup = Supervisor::<H>::new(config(MonitorConfig::REACHER), g).unwrap();
    let mut ws = boxed::<Rollouts<64, H>>();
    let mut rng = ControlRng::seed_from_u64(seed);
    let obs = [obstacle(0.12, 0.12, 0.03)];
    let mut s = state(-2.0 + 0.1 * seed as f32, 0.4, 4.0, -3.0);
    let goals = [[-0.15, -0.1], [0.05, -0.18], [-0.18, 0.05]];
    let mut run = StopRun { switch: None, rest: None, min_clearance: f32::INFINITY, modes: Vec::new() };
    for t in 0..200 {
        // A new goal every 40 steps keeps the arm moving (evidence for the estimator).
        let task = Task { goal: goals[(t / 40) % goals.len()], obstacles: &obs };
        let d = sup.step(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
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
        s = plant(&s, &d.action, gear);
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
    // Motor at half, 1.5 and twice the model's: 0.5 and 2 are far outside ±25 %; 1.5 with
    // Reacher's tolerances is seen by the response alone (the monitor stays quiet).
    for gear in [0.5f32, 1.5, 2.0] {
        for seed in 0..4 {
            let run = stop_run(seed, gear);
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
}

#[test]
fn inside_the_bounds_the_stop_never_triggers() {
    for gear in [0.75f32, 0.8, 0.9, 1.0, 1.1, 1.2, 1.25] {
        for seed in 0..4 {
            let run = stop_run(seed, gear);
            assert!(run.switch.is_none(), "gear {gear} seed {seed}: stopped at {:?}", run.switch);
            // The runs moved (the rule had evidence to read).
            assert!(run.modes.iter().filter(|m| matches!(m, Mode::NewPlan(_))).count() > 20);
        }
    }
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
        assert!(Supervisor::<H>::new(config(monitor), g).is_err(), "{rule:?}");
    }
    for rule in [OutOfBounds::OFF, OutOfBounds::REACHER] {
        let monitor = MonitorConfig { out_of_bounds: rule, ..MonitorConfig::REACHER };
        assert!(Supervisor::<H>::new(config(monitor), g).is_ok());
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
        let mut sup = Supervisor::<H>::new(cfg, reacher()).unwrap();
        let d = sup.step(&*c, &state(0.3, q2, 0.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
        let d = d.unwrap();
        assert!(d.mode != Mode::Brake && !d.degraded, "q2 = {q2}: {d:?}");
    }
    // Farther than the arm can be (5 rad would read as −1.28 through sin and cos): the
    // brake, degraded.
    for q2 in [limit, 5.0, -5.0, 40.0] {
        let mut sup = Supervisor::<H>::new(cfg, reacher()).unwrap();
        let d = sup.step(&*c, &state(0.3, q2, 2.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
        let d = d.unwrap();
        assert!(d.mode == Mode::Brake && d.degraded, "q2 = {q2}: {d:?}");
        assert!(d.action[0] < 0.0 && d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
    }
    // Non-finite, or an angle past `arm::MAX_ANGLE`: a typed error, no action.
    let mut sup = Supervisor::<H>::new(cfg, reacher()).unwrap();
    for s in [
        state(f32::NAN, 0.0, 0.0, 0.0),
        state(0.0, 0.0, f32::INFINITY, 0.0),
        state(1e30, 0.0, 0.0, 0.0),
        state(hcmpc_core::arm::MAX_ANGLE * 1.01, 0.0, 0.0, 0.0),
        state(0.0, -1e30, 0.0, 0.0),
    ] {
        let e = sup.step(&*c, &s, &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
        assert!(matches!(e, Err(StepError::StateOutOfRange | StepError::NonFiniteState)), "{s:?}: {e:?}");
    }
}
