//! Safety of the arm, not only of the prediction: regression tests of large joint angles, the
//! first motion out of the layer, recursive feasibility and the deadline (the curved motion
//! between samples is tested against the simulator in the workspace's top-level `tests/`),
//! and properties of the deployed mode with a perfect model.

mod common;
use common::*;
use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::error::StepError;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, SafeSamplerConfig, Status};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::PolicyStd;
use hcmpc_core::policy::Task;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_core::supervisor::{
    DeployConfig, Mode, MonitorConfig, OutOfBounds, Response, SensingError, Supervisor,
};
use proptest::prelude::*;

fn deploy(k: usize, h: usize, delta: f32, budget: u32) -> DeployConfig {
    DeployConfig {
        sampler: SafeSamplerConfig {
            plant: Some(toy_plant()),
            brake_gain: 1.0,
            ..sampler_config(k, h, delta, Evaluation::Lazy)
        },
        budget,
        monitor: MonitorConfig {
            max_error_q: 1e-4,
            max_error_qd: 1e-3,
            response: Response::KeepBackup,
            out_of_bounds: OutOfBounds::OFF,
        },
        sensing: SensingError::NONE,
        adapt: false,
        rescue: None,
        check_budget: u32::MAX,
        shield: false,
    }
}

// ------------------------------------------------------------------------------------------
// Angles of any finite size.

/// f64 clearance of the pose the f32 angles name (their exact values, reduced in f64).
fn exact_clearance(q: [f32; 2], obs: &[Obstacle]) -> f64 {
    let q = [q[0] as f64, q[1] as f64];
    // q1 + q2 is exact in f64 for the magnitudes used here (|q1| ≤ 1e6, q2's ulp ≥ 2^-30).
    oracle_clearance(&reacher(), [q[0].rem_euclid(core::f64::consts::TAU), q[1]], obs, 4000)
}

#[test]
fn large_joint_angle_checks_the_given_pose() {
    // q1 = 1e6, the arm 0.4 mm inside the obstacle.
    let q = [1e6f32, 0.031];
    let g = reacher();
    let tip = {
        let q = [q[0] as f64, q[1] as f64];
        let e = [0.1 * q[0].cos(), 0.1 * q[0].sin()];
        [e[0] + 0.11 * (q[0] + q[1]).cos(), e[1] + 0.11 * (q[0] + q[1]).sin()]
    };
    // An obstacle of radius 2 cm whose surface is 0.4 mm inside the fingertip sphere.
    let dir = [tip[0] / (tip[0].hypot(tip[1])), tip[1] / (tip[0].hypot(tip[1]))];
    let d = 0.02 + 0.01 - 0.0004;
    let obs = [obstacle((tip[0] + d * dir[0]) as f32, (tip[1] + d * dir[1]) as f32, 0.02)];
    let truth = exact_clearance(q, &obs);
    assert!((truth + 0.0004).abs() < 2e-5, "fixture: {truth}");
    let c = g.clearance(q, &obs);
    assert!((c as f64 - truth).abs() < 1e-5, "core {c} vs exact {truth}");
    let f = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEFAULT).unwrap();
    assert!(!f.state_is_safe(&state(q[0], q[1], 0.0, 0.0)));
}

#[test]
fn wrapped_keeps_small_angles_and_the_pose_of_large_ones() {
    for q in [0.0f32, 1.0, -3.1, core::f32::consts::PI, -core::f32::consts::PI] {
        assert_eq!(state(q, q, 1.0, 2.0).wrapped(), state(q, q, 1.0, 2.0));
    }
    for q in [4096.0f32, -1e6, 1e6, 3.2e38, 7.0] {
        let w = state(q, -q, 1.0, 2.0).wrapped();
        assert!(w.q[0].abs() <= core::f32::consts::PI + 1e-6, "{w:?}");
        // Joint 2 is limited: its angle keeps its side of the limit.
        assert_eq!((w.q[1], w.qd), (-q, [1.0, 2.0]));
        let (s, c) = ((q as f64).sin(), (q as f64).cos());
        assert!(((w.q[0] as f64).sin() - s).abs() < 1e-6 && ((w.q[0] as f64).cos() - c).abs() < 1e-6);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Clearance of the pose the angles name, to 10 µm, for |q| up to 1e6 rad.
    #[test]
    fn clearance_is_exact_for_angles_up_to_1e6(
        q1 in -1e6f32..1e6, q2 in -1e6f32..1e6,
        ox in -0.25f32..0.25, oy in -0.25f32..0.25, r in 0.0f32..0.05,
    ) {
        let obs = [obstacle(ox, oy, r)];
        let q = [q1, q2];
        // Reduce both in f64: q2's sum with q1 may not be exact for |q2| that large.
        let ex = oracle_clearance(
            &reacher(),
            [(q1 as f64).rem_euclid(core::f64::consts::TAU), (q2 as f64).rem_euclid(core::f64::consts::TAU)],
            &obs,
            4000,
        );
        let c = reacher().clearance(q, &obs) as f64;
        // The oracle samples the links at 4000 points: it can be high by ≤ 0.11/4000/2·... ≈ 1e-5 m.
        prop_assert!(c <= ex + 1e-5 && c >= ex - 3e-5, "core {} oracle {}", c, ex);
    }

    /// A step from a state with a large q1 (up to `arm::MAX_ANGLE`, 652 turns) makes the same
    /// decision as from its reduced twin; beyond it the state is refused.
    #[test]
    fn step_with_huge_angle_equals_step_with_reduced_angle(turns in -651i32..651, q1 in -3.0f32..3.0, seed in 0u64..1000) {
        let c = controller(seed);
        let obs = [obstacle(0.12, 0.1, 0.02)];
        let task = Task { goal: [0.0, 0.15], obstacles: &obs };
        let big = (q1 as f64 + turns as f64 * core::f64::consts::TAU) as f32;
        let s_big = state(big, 0.4, 1.0, -1.0);
        let s_red = s_big.wrapped();
        let sampler = SafeSampler::new(sampler_config(32, 6, 0.003, Evaluation::Lazy)).unwrap();
        let mut ws = boxed::<Rollouts<32, 6>>();
        let d1 = sampler.step(&*c, None, &s_big, &task, &mut ControlRng::seed_from_u64(seed), &mut *ws).unwrap();
        let d2 = sampler.step(&*c, None, &s_red, &task, &mut ControlRng::seed_from_u64(seed), &mut *ws).unwrap();
        prop_assert_eq!(d1, d2);
        let beyond = (q1 as f64 + (700 + turns.abs()) as f64 * core::f64::consts::TAU) as f32;
        for q in [beyond, -beyond] {
            for s in [state(q, 0.4, 1.0, -1.0), state(0.3, q, 1.0, -1.0)] {
                let e = sampler.step(&*c, None, &s, &task, &mut ControlRng::seed_from_u64(seed), &mut *ws);
                prop_assert_eq!(e.err(), Some(StepError::StateOutOfRange));
            }
        }
    }
}

// ------------------------------------------------------------------------------------------
// An arm outside the layer is never accepted into it.

/// A first motion that rotates the arm past an obstacle: clearance 3.07 mm at both ends,
/// 2.59 mm at the middle (δ = 3 mm).
fn grazing() -> ([Obstacle; 1], ArmState, ArmState) {
    let g = reacher();
    let mid = [0.3f32, 0.0];
    let tip = g.fingertip(mid);
    let r = (tip[0] * tip[0] + tip[1] * tip[1]).sqrt();
    let d = r + 0.01 + 0.02 + 0.00259;
    let obs = [obstacle(tip[0] / r * d, tip[1] / r * d, 0.02)];
    // The rotation ±θ about the middle pose at which the clearance is 3.07 mm.
    let (mut lo, mut hi) = (0.0f32, 0.2f32);
    for _ in 0..60 {
        let m = 0.5 * (lo + hi);
        if g.clearance([mid[0] + m, 0.0], &obs) < 0.00307 { lo = m } else { hi = m }
    }
    let a = state(mid[0] - hi, 0.0, 0.0, 0.0);
    let b = state(mid[0] + hi, 0.0, 0.0, 0.0);
    (obs, a, b)
}

#[test]
fn first_motion_never_enters_the_layer() {
    let g = reacher();
    let (obs, a, b) = grazing();
    let ca = g.clearance(a.q, &obs);
    let cb = g.clearance(b.q, &obs);
    let swept = oracle_sweep(&g, a.q, b.q, &obs, 2000);
    assert!((ca - 0.00307).abs() < 5e-5 && (cb - 0.00307).abs() < 5e-5, "{ca} {cb}");
    assert!((swept - 0.00259).abs() < 2e-5, "{swept}");
    let f = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEFAULT).unwrap();
    // The former rule accepted this (the first motion was held only to c(s_t) − tol = 2.07 mm).
    assert!(!f.check(&a, [b].iter()).safe);
    // The same motion with a layer it keeps is accepted: the rejection is the layer's.
    let thin = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.001).unwrap(), SweepConfig::DEFAULT).unwrap();
    assert!(thin.check(&a, [b].iter()).safe);
}

#[test]
fn an_arm_inside_the_layer_may_only_leave_it() {
    let g = reacher();
    // The obstacle on the x axis beyond the stretched arm: clearance = gap − radii.
    let obs = [obstacle(0.21 + 0.01 + 0.02 + 0.0025, 0.0, 0.02)];
    let inside = state(0.0, 0.0, 0.0, 0.0);
    assert!((g.clearance(inside.q, &obs) - 0.0025).abs() < 1e-6);
    let f = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEFAULT).unwrap();
    // Folding the elbow moves the tip away: clearance rises to ~3.6 mm and beyond.
    let away = state(0.0, 0.6, 0.0, 0.0);
    assert!(g.clearance(away.q, &obs) > 0.004);
    assert!(f.check(&inside, [away].iter()).safe);
    // Staying inside is not leaving: the first predicted state must be outside.
    let stay = state(0.0, 0.01, 0.0, 0.0);
    assert!(g.clearance(stay.q, &obs) < 0.003);
    assert!(!f.check(&inside, [stay].iter()).safe);
}

// ------------------------------------------------------------------------------------------
// Recursive feasibility.

/// Closed loop with plant = model (the toy model): the arm starts fast at the obstacle.
fn run_closed_loop(supervised: bool, h: usize, seed: u64, steps: usize) -> (f32, usize, Vec<Mode>) {
    let c = controller(seed);
    // Link 1 cannot pass this obstacle whatever the elbow does.
    let obs = [obstacle(0.0, 0.07, 0.02)];
    let task = Task { goal: [-0.1, 0.15], obstacles: &obs };
    let mut s = state(-1.5, 0.3, 12.0, 0.0);
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut ws = boxed::<Rollouts<64, 10>>();
    let mut min_c = f32::INFINITY;
    let mut fails = 0;
    let mut modes = Vec::new();
    let g = reacher();
    if supervised {
        let mut sup = Supervisor::<10>::with_geometry(deploy(64, h, 0.003, 64), g).unwrap();
        for _ in 0..steps {
            let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
            modes.push(d.mode);
            s = c.dynamics.predict(&s, &d.action);
            min_c = min_c.min(g.clearance(s.q, &obs));
        }
    } else {
        let sampler = SafeSampler::new(sampler_config(64, h, 0.003, Evaluation::Full)).unwrap();
        for _ in 0..steps {
            let d = sampler.step(&*c, None, &s, &task, &mut rng, &mut *ws).unwrap();
            fails += matches!(d.status, Status::NoSafeTrajectory) as usize;
            s = c.dynamics.predict(&s, &d.action);
            min_c = min_c.min(g.clearance(s.q, &obs));
        }
    }
    (min_c, fails, modes)
}

#[test]
fn a_certified_step_is_followed_by_a_certified_action() {
    // The thesis' filter with H = 3: "safe" plans run the arm into a state from which it
    // cannot stop, and it collides (reproduced on the toy model).
    let (min_c, fails, _) = run_closed_loop(false, 3, 7, 60);
    assert!(fails > 0 && min_c < 0.0, "fixture too easy: min clearance {min_c}, {fails} fallbacks");
    // The deployed mode, same start, same H: never closer than δ, every step certified.
    let (min_c, _, modes) = run_closed_loop(true, 3, 7, 60);
    assert!(min_c >= 0.003 - 1e-5, "min clearance {min_c}");
    let first = modes.iter().position(|m| matches!(m, Mode::NewPlan(_))).expect("a plan");
    for (t, m) in modes.iter().enumerate().skip(first) {
        assert!(
            matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. }),
            "step {t}: {m:?} after a certified step"
        );
    }
}

/// The brake tail: where no candidate of the round is certified over the whole horizon, the
/// one chosen on its first m < H states is exactly what the filter certifies over those m
/// states (the same verdict, the same stop box), and without the tail that step has no safe
/// trajectory at all. Starts at rest and in motion, fast policies (Σ = 1.3 on the toy arm).
#[test]
fn a_plan_cut_short_by_the_brake_tail_is_what_the_filter_certifies_over_its_prefix() {
    let g = reacher();
    let h = 10;
    let cfg = |tail| SafeSamplerConfig {
        plant: Some(toy_plant()),
        brake_gain: 1.0,
        resample_rounds: 0,
        brake_tail: tail,
        std: PolicyStd::new([0.1, 0.1]).unwrap(),
        ..sampler_config(16, h, 0.003, Evaluation::Full)
    };
    let (with, without) = (SafeSampler::new(cfg(true)).unwrap(), SafeSampler::new(cfg(false)).unwrap());
    let mut ws = boxed::<Rollouts<64, 10>>();
    let (mut cut, mut from_rest, mut full) = (0, 0, 0);
    for case in 0..240u64 {
        // A saturating policy: every candidate near full torque, too fast to stop at H.
        let mut c = controller(case);
        c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w *= 30.0);
        let u = |k: u64| ((case.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (8 * k)) & 0xff) as f32 / 255.0;
        let obs = [obstacle(0.16 * u(0) - 0.08, 0.16 * u(1) - 0.08 + 0.12, 0.02 + 0.02 * u(2))];
        let task = Task { goal: [0.0, -0.15], obstacles: &obs };
        let rest = case % 2 == 0;
        let v = if rest { [0.0; 2] } else { [6.0 * u(3) - 3.0, 6.0 * u(4) - 3.0] };
        let s = state(6.0 * u(5) - 3.0, 4.0 * u(6) - 2.0, v[0], v[1]);
        let filter = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEFAULT)
            .unwrap()
            .with_plant(toy_plant(), 1.0)
            .unwrap();
        if !filter.state_is_safe(&s) {
            continue;
        }
        let d = with.step(&*c, None, &s, &task, &mut ControlRng::seed_from_u64(case), &mut *ws).unwrap();
        let Status::Safe(ch) = d.status else { continue };
        let m = ch.plan_len as usize;
        assert!((1..=h).contains(&m), "case {case}: plan length {m}");
        if m == h {
            full += 1;
            continue;
        }
        let j = ch.index as usize;
        let v = filter.check(&s, ws.trajectory(j, m));
        assert!(v.safe, "case {case}: the tail's plan of {m} states is not certified");
        assert_eq!(Some(&v.stop), ws.stop.get(j), "case {case}: another stop box");
        assert_eq!(ws.len.get(j), Some(&ch.plan_len));
        let again =
            without.step(&*c, None, &s, &task, &mut ControlRng::seed_from_u64(case), &mut *ws).unwrap();
        assert_eq!(again.status, Status::NoSafeTrajectory, "case {case}: a whole plan was there");
        cut += 1;
        from_rest += rest as usize;
    }
    assert!(
        cut >= 10 && from_rest >= 5 && full >= 10,
        "fixture: {cut} cut ({from_rest} from rest), {full} whole"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Under plant = model, once a step is certified every later step is (the theorem of
    /// `supervisor`), and the arm keeps δ at every state it reaches; with the brake tail
    /// (plans cut short) as without.
    #[test]
    fn recursive_feasibility_under_the_model(
        seed in 0u64..10_000,
        q1 in -3.1f32..3.1, q2 in -2.5f32..2.5, v1 in -8.0f32..8.0, v2 in -8.0f32..8.0,
        ox in -0.2f32..0.2, oy in -0.2f32..0.2, r in 0.01f32..0.05,
        h in 2usize..10, budget_chunks in 1u32..3, tail in any::<bool>(),
    ) {
        let c = controller(seed);
        let obs = [obstacle(ox, oy, r)];
        let task = Task { goal: [-oy, ox], obstacles: &obs };
        let g = reacher();
        let mut cfg = deploy(64, h, 0.003, 32 * budget_chunks);
        cfg.sampler.brake_tail = tail;
        let mut sup = Supervisor::<10>::with_geometry(cfg, g).unwrap();
        let mut ws = boxed::<Rollouts<64, 10>>();
        let mut rng = ControlRng::seed_from_u64(seed);
        let mut s = state(q1, q2, v1, v2);
        let mut certified = false;
        for t in 0..40 {
            let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
            let ok = matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. });
            prop_assert!(!certified || ok, "step {}: {:?} after a certified step", t, d.mode);
            prop_assert!(d.telemetry.candidates <= 32 * budget_chunks);
            prop_assert!(!d.degraded, "plant = model, yet degraded at {}: {} {}", t, d.error_q, d.error_qd);
            certified |= ok;
            s = c.dynamics.predict(&s, &d.action);
            if certified {
                prop_assert!(g.clearance(s.q, &obs) >= 0.003, "step {}: clearance {}", t, g.clearance(s.q, &obs));
            }
        }
    }
}

// ------------------------------------------------------------------------------------------
// A deadline counted in candidates.

#[test]
fn the_step_never_exceeds_its_candidate_budget() {
    let c = controller(3);
    // An obstacle over the shoulder: nothing is ever safe, every round is spent.
    let obs = [obstacle(0.0, 0.0, 0.05)];
    let task = Task { goal: [0.0, 0.15], obstacles: &obs };
    let s = state(0.3, 0.2, 1.0, 1.0);
    let mut ws = boxed::<Rollouts<128, 10>>();
    // Training's sampler pays K per round, every round: 3 x 128.
    let sampler = SafeSampler::new(sampler_config(128, 10, 0.003, Evaluation::Full)).unwrap();
    let d = sampler.step(&*c, None, &s, &task, &mut ControlRng::seed_from_u64(1), &mut *ws).unwrap();
    assert_eq!(d.telemetry.candidates, 384);
    // The deployed mode stops at its budget and falls back.
    for budget in [32u32, 64, 96, 256] {
        let mut sup = Supervisor::<10>::with_geometry(deploy(128, 10, 0.003, budget), reacher()).unwrap();
        let d = sup.step_rng(&*c, &s, &task, &mut ControlRng::seed_from_u64(1), &mut *ws).unwrap();
        assert_eq!(d.telemetry.candidates, budget);
        assert!(d.telemetry.budget_spent);
        assert_eq!(d.mode, Mode::Brake);
        assert_eq!(sup.counts().deadline, 1);
    }
}

#[test]
fn deployment_settings_are_checked() {
    let g = reacher();
    assert!(Supervisor::<10>::with_geometry(deploy(64, 10, 0.003, 64), g).is_ok());
    for budget in [0u32, 16, 48] {
        assert!(Supervisor::<10>::with_geometry(deploy(64, 10, 0.003, budget), g).is_err(), "{budget}");
    }
    let mut no_plant = deploy(64, 10, 0.003, 64);
    no_plant.sampler.plant = None;
    assert!(Supervisor::<10>::with_geometry(no_plant, g).is_err());
    let mut long = deploy(64, 10, 0.003, 64);
    long.sampler.horizon = 11;
    assert!(Supervisor::<10>::with_geometry(long, g).is_err());
    let mut bad = deploy(64, 10, 0.003, 64);
    bad.monitor.max_error_q = f32::NAN;
    assert!(Supervisor::<10>::with_geometry(bad, g).is_err());
    let mut bad = deploy(64, 10, 0.003, 64);
    bad.sensing.obstacle = -1.0;
    assert!(Supervisor::<10>::with_geometry(bad, g).is_err());
    // A brake gain the bounds cannot certify.
    let mut bad = deploy(64, 10, 0.003, 64);
    bad.sampler.brake_gain = 40.0;
    assert!(Supervisor::<10>::with_geometry(bad, g).is_err());
    // A candidate count of 2^32 (0 as u32) must not divide by zero, and a
    // widening that overflows the layer is refused up front, not at a degraded step.
    let mut huge = deploy(64, 10, 0.003, 64);
    huge.sampler.candidates = 1usize << 32;
    let _ = Supervisor::<10>::with_geometry(huge, g);
    let mut over = deploy(64, 10, f32::MAX, 64);
    over.monitor.response = Response::WidenLayer(f32::MAX);
    assert!(Supervisor::<10>::with_geometry(over, g).is_err());
}

#[test]
fn a_controller_for_another_arm_is_refused() {
    let mut c = controller(1);
    let obs = [obstacle(0.1, 0.1, 0.02)];
    let task = Task { goal: [0.0, 0.15], obstacles: &obs };
    let mut sup = Supervisor::<10>::with_geometry(deploy(64, 10, 0.003, 64), reacher()).unwrap();
    let mut ws = boxed::<Rollouts<64, 10>>();
    c.geometry = hcmpc_core::arm::ArmGeometry::new(0.1, 0.12, 0.01).unwrap();
    let e = sup.step_rng(&*c, &state(0.0, 0.0, 0.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws);
    assert_eq!(
        e,
        Err(hcmpc_core::error::StepError::Config(hcmpc_core::error::ConfigError::GeometryMismatch))
    );
}

#[test]
fn the_monitor_flags_a_model_that_is_off_and_applies_its_response() {
    let c = controller(4);
    let obs = [obstacle(0.15, 0.1, 0.02)];
    let task = Task { goal: [0.0, 0.18], obstacles: &obs };
    for response in [Response::KeepBackup, Response::WidenLayer(0.01), Response::Stop] {
        let mut cfg = deploy(64, 8, 0.003, 64);
        cfg.monitor.response = response;
        let mut sup = Supervisor::<10>::with_geometry(cfg, reacher()).unwrap();
        let mut ws = boxed::<Rollouts<64, 10>>();
        let mut rng = ControlRng::seed_from_u64(2);
        let mut s = state(-1.0, 0.3, 0.0, 0.0);
        let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        assert!(matches!(d.mode, Mode::NewPlan(_)) && !d.degraded);
        // The arm moved more than the model said: a 2x stronger motor.
        let pred = c.dynamics.predict(&s, &d.action);
        s = ArmState { q: pred.q, qd: [pred.qd[0] * 2.0 + 0.5, pred.qd[1] * 2.0 + 0.5] };
        let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
        assert!(d.degraded && d.error_qd > 0.4, "{d:?}");
        match response {
            Response::KeepBackup => assert!(matches!(d.mode, Mode::Backup { .. })),
            Response::WidenLayer(_) => assert!(!matches!(d.mode, Mode::Brake)),
            Response::Stop => assert_eq!(d.mode, Mode::Brake),
        }
        assert_eq!(sup.counts().degraded, 1);
        assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
    }
}

#[test]
fn a_speed_outside_the_plant_bounds_brakes_and_says_so() {
    let c = controller(5);
    let obs = [obstacle(0.15, 0.1, 0.02)];
    let task = Task { goal: [0.0, 0.18], obstacles: &obs };
    let mut sup = Supervisor::<10>::with_geometry(deploy(64, 8, 0.003, 64), reacher()).unwrap();
    let mut ws = boxed::<Rollouts<64, 10>>();
    let d = sup
        .step_rng(&*c, &state(0.0, 0.0, 61.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws)
        .unwrap();
    assert_eq!(d.mode, Mode::Brake);
    assert!(d.degraded);
    assert!(d.action[0] < 0.0);
}

#[test]
fn the_first_step_brakes_uncertified_only_without_any_plan_and_reset_forgets() {
    let c = controller(6);
    let obs = [obstacle(0.0, 0.0, 0.05)];
    let task = Task { goal: [0.0, 0.15], obstacles: &obs };
    let mut sup = Supervisor::<10>::with_geometry(deploy(64, 8, 0.003, 64), reacher()).unwrap();
    let mut ws = boxed::<Rollouts<64, 10>>();
    let d = sup
        .step_rng(&*c, &state(0.0, 0.0, 1.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws)
        .unwrap();
    assert_eq!(d.mode, Mode::Brake);
    assert!(!sup.has_plan());
    let far = [obstacle(0.5, 0.5, 0.01)];
    let task = Task { goal: [0.0, 0.15], obstacles: &far };
    let d = sup
        .step_rng(&*c, &state(0.0, 0.0, 1.0, 0.0), &task, &mut ControlRng::seed_from_u64(0), &mut *ws)
        .unwrap();
    assert!(matches!(d.mode, Mode::NewPlan(ch) if ch.index == 0), "the mean is safe here: {:?}", d.mode);
    assert!(sup.has_plan());
    sup.reset();
    assert!(!sup.has_plan());
    assert_eq!(sup.counts().steps, 2);
}

// ------------------------------------------------------------------------------------------
// Safe MPC: the cheapest certified sequence.

#[test]
fn safe_shooting_applies_the_cheapest_certified_sequence() {
    use hcmpc_core::planner::{ReacherCost, SafeShooting, SafeShootingConfig};
    let c = controller(8);
    let obs = [obstacle(0.1, 0.1, 0.03)];
    let g = reacher();
    let cost = ReacherCost::new(g, [0.0, 0.2], 0.0).unwrap();
    let shooting =
        SafeShooting::new(SafeShootingConfig { candidates: 128, horizon: 8, brake_gain: 1.0 }).unwrap();
    let filter = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEFAULT)
        .unwrap()
        .with_plant(toy_plant(), 1.0)
        .unwrap();
    let mut ws = boxed::<Rollouts<128, 8>>();
    let mut found = 0;
    for seed in 0..30u64 {
        let s = state(-0.4 + 0.05 * seed as f32, 0.3, 2.0, 0.0);
        let d = shooting
            .step(&c.dynamics, &c.bounds, &cost, &s, &filter, &mut ControlRng::seed_from_u64(seed), &mut *ws)
            .unwrap();
        // Brute force over the same workspace: every sequence's cost and verdict.
        let mut best: Option<(usize, f32)> = None;
        for j in 0..128 {
            let cj: f32 = ws
                .trajectory(j, 8)
                .zip(ws.action_sequence(j, 8))
                .map(|(s, a)| {
                    use hcmpc_core::planner::TrajectoryCost;
                    cost.stage(s, a)
                })
                .sum();
            if filter.check(&s, ws.trajectory(j, 8)).safe && best.is_none_or(|(_, b)| cj < b) {
                best = Some((j, cj));
            }
        }
        assert_eq!(d.best.map(|j| j as usize), best.map(|b| b.0), "seed {seed}");
        if let Some((j, cj)) = best {
            found += 1;
            assert_eq!(d.cost, cj);
            assert_eq!(d.action, ws.actions[0][j]);
        } else {
            assert!(d.action.iter().all(|a| a.abs() <= 1.0));
        }
    }
    assert!(found > 10, "{found}");
}

#[test]
fn deployed_safe_mpc_keeps_its_plans_certified_under_the_model() {
    use hcmpc_core::planner::ReacherCost;
    let c = controller(9);
    let obs = [obstacle(0.0, 0.07, 0.02)];
    let task = Task { goal: [-0.1, 0.15], obstacles: &obs };
    let g = reacher();
    let cost = ReacherCost::new(g, task.goal, 0.0).unwrap();
    let mut sup = Supervisor::<10>::with_geometry(deploy(64, 6, 0.003, 64), g).unwrap();
    let mut ws = boxed::<Rollouts<64, 10>>();
    let mut rng = ControlRng::seed_from_u64(3);
    let mut s = state(-1.5, 0.3, 10.0, 0.0);
    let mut certified = false;
    for t in 0..60 {
        let d = sup.step_shooting(&c.dynamics, g, c.bounds, &cost, &s, &task, &mut rng, &mut *ws).unwrap();
        let ok = matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. });
        assert!(!certified || ok, "step {t}: {:?}", d.mode);
        certified |= ok;
        s = c.dynamics.predict(&s, &d.action);
        if certified {
            assert!(g.clearance(s.q, &obs) >= 0.003, "step {t}");
        }
    }
    assert!(certified);
    // K above the budget is refused.
    let mut sup = Supervisor::<10>::with_geometry(deploy(128, 6, 0.003, 64), g).unwrap();
    assert!(sup.step_shooting(&c.dynamics, g, c.bounds, &cost, &s, &task, &mut rng, &mut *ws).is_err());
}

/// Found by fuzzing `safety_filter` (large-angle bisection midpoints, fuzz/FINDINGS.md,
/// finding 2): at q1 ≈ 7.6e5 rad the f32 grid is 0.0625 rad, so bisection midpoints computed
/// at that size named other configurations and a motion through the obstacle was accepted.
/// The filter now bisects around the reduced pose.
#[test]
fn a_motion_at_a_huge_angle_is_checked_where_it_is() {
    let g = reacher();
    let obs = [Obstacle::new([-0.21110305, -0.05704826], 0.0023375857).unwrap()];
    let f = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.0).unwrap(), SweepConfig::DEFAULT).unwrap();
    let a = ArmState { q: [758075.8, -0.30495194], qd: [0.0; 2] };
    let b = ArmState { q: [758076.44, -0.30495194], qd: [0.0; 2] };
    // The same motion from the reduced pose: it passes through the obstacle.
    let aw = a.wrapped();
    let bw = ArmState { q: [aw.q[0] + (b.q[0] - a.q[0]), b.q[1]], qd: [0.0; 2] };
    assert!(oracle_sweep(&g, aw.q, bw.q, &obs, 4000) < 0.0);
    assert!(!f.check(&aw, [bw].iter()).safe);
    assert!(!f.check(&a, [b].iter()).safe, "accepted at the huge angle");
    // And with plant bounds (the curve and the stop box around the reduced pose too).
    let fp = f.with_plant(PlantBounds::REACHER, 0.25).unwrap();
    assert!(!fp.check(&a, [b].iter()).safe);
}

/// A new plan is certified with a margin above the layer; an arm between the layer and
/// layer + margin used to be taken for "inside" and allowed a first motion 1 mm deep
/// into the layer. Whether the start is outside is now decided against the layer itself.
#[test]
fn a_certification_margin_does_not_move_the_layer_boundary() {
    let g = reacher();
    let mid = [0.3f32, 0.0];
    let tip = g.fingertip(mid);
    let r = (tip[0] * tip[0] + tip[1] * tip[1]).sqrt();
    let d = r + 0.01 + 0.02 + 0.0026;
    let obs = [obstacle(tip[0] / r * d, tip[1] / r * d, 0.02)];
    let (mut lo, mut hi) = (0.0f32, 0.2f32);
    for _ in 0..60 {
        let m = 0.5 * (lo + hi);
        if g.clearance([mid[0] + m, 0.0], &obs) < 0.003 + 6e-6 { lo = m } else { hi = m }
    }
    let a = state(mid[0] - hi, 0.0, 0.0, 0.0);
    let b = state(mid[0] + hi, 0.0, 0.0, 0.0);
    let c0 = g.clearance(a.q, &obs);
    assert!((0.003 + FP..0.003 + 1e-5).contains(&c0), "{c0}");
    assert!(oracle_sweep(&g, a.q, b.q, &obs, 2000) < 0.0027);
    let f = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEFAULT).unwrap();
    assert!(!f.check(&a, [b].iter()).safe);
    assert!(!f.with_margin(18e-6).unwrap().check(&a, [b].iter()).safe);
    assert!(f.with_margin(-1.0).is_err() && f.with_margin(f32::NAN).is_err());
}
const FP: f32 = hcmpc_core::safety::FP_SLACK;
