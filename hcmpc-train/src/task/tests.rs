use super::geometry::point_segment_distance;
use super::scenario::{FIXED_GOAL, FIXED_OBSTACLE, solvable};
use super::*;
use crate::rng::{seeded, uniform};
use crate::sim::ArmState;

fn geo() -> ArmGeometry {
    TaskConfig::default().geometry()
}

#[test]
fn forward_kinematics_and_clearance() {
    let g = geo();
    let (e, t) = g.forward_kinematics([0.0, std::f64::consts::FRAC_PI_2]);
    assert!((e[0] - 0.1).abs() < 1e-15 && e[1].abs() < 1e-15);
    assert!((t[0] - 0.1).abs() < 1e-15 && (t[1] - 0.11).abs() < 1e-15);
    // Obstacle of radius 0.02 centred 0.05 above the middle of link 1: 0.05 - 0.02 - 0.01.
    let o = [Obstacle { x: 0.05, y: -0.05, radius: 0.02 }];
    assert!((g.clearance([0.0, std::f64::consts::FRAC_PI_2], &o) - 0.02).abs() < 1e-15);
    // Beyond the fingertip: the end cap counts, not only the segment's interior.
    let o = [Obstacle { x: 0.1, y: 0.14, radius: 0.01 }];
    assert!((g.clearance([0.0, std::f64::consts::FRAC_PI_2], &o) - 0.01).abs() < 1e-14);
    assert_eq!(g.clearance([0.3, 0.2], &[]), f64::INFINITY);
    assert!((point_segment_distance([2.0, 1.0], [0.0, 0.0], [1.0, 0.0]) - 2f64.sqrt()).abs() < 1e-15);
    // Inverse kinematics lands on the point with either elbow.
    let p = [0.05, 0.12];
    for q in g.inverse_kinematics(p).expect("reachable") {
        let t = g.tip(q);
        assert!((t[0] - p[0]).abs() < 1e-12 && (t[1] - p[1]).abs() < 1e-12);
    }
    assert!(g.inverse_kinematics([0.3, 0.0]).is_none());
}

#[test]
fn continuous_check_catches_tunnelling() {
    // Link 2 whips through an obstacle between two samples: both ends clear, the motion not.
    let g = geo();
    let o = [Obstacle { x: 0.0, y: 0.2, radius: 0.01 }];
    let a = ArmState::new(1.2, 0.0, 80.0, 0.0);
    let b = ArmState::new(1.2 + 0.8, 0.0, 80.0, 0.0);
    assert!(g.clearance(a.q, &o) > 0.01 && g.clearance(b.q, &o) > 0.01);
    let c = sweep::min_clearance(&g, &o, &[a, b], 0.01, 1e-4);
    // Passing straight through the centre: clearance -(0.01 + 0.01).
    assert!((c + 0.02).abs() < 1e-4, "min clearance {c}");
}

#[test]
fn continuous_check_matches_dense_sampling() {
    // Against brute force on real RK4 steps: the reported minimum is a sampled clearance, so
    // never below the dense minimum (up to the dense grid's own error), and never more than
    // tol (plus the relative slack for large clearances) above it.
    let cfg = TaskConfig::default();
    let arm = crate::sim::Arm::new(cfg.arm.clone());
    let g = cfg.geometry();
    let mut rng = seeded(11);
    let tol = 1e-4;
    let mut close_calls = 0;
    for _ in 0..300 {
        let mut s = ArmState::new(
            uniform(&mut rng, -3.0, 3.0),
            uniform(&mut rng, -2.5, 2.5),
            uniform(&mut rng, -40.0, 40.0),
            uniform(&mut rng, -40.0, 40.0),
        );
        let o = [Obstacle { x: uniform(&mut rng, -0.2, 0.2), y: uniform(&mut rng, -0.2, 0.2), radius: 0.02 }];
        let mut states = vec![s];
        let mut subs = Vec::new();
        arm.step_recording(&mut s, [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)], &mut subs);
        states.extend_from_slice(&subs);
        let c = sweep::min_clearance(&g, &o, &states, 0.01, tol);
        // Dense reference: 20 000 samples of the same Hermite curves.
        let mut dense = f64::INFINITY;
        for w in states.windows(2) {
            for k in 0..=20_000 {
                let q = hermite(&w[0], &w[1], 0.01, k as f64 / 20_000.0);
                dense = dense.min(g.clearance(q, &o));
            }
        }
        assert!(c >= dense - 1e-6, "reported {c} below dense {dense}");
        let slack = tol + sweep::REL_SLACK * c.max(0.0);
        assert!(c <= dense + slack, "reported {c} more than {slack} above dense {dense}");
        close_calls += (dense < 0.02) as usize;
    }
    assert!(close_calls > 20, "cases near obstacles: {close_calls}");
}

fn hermite(a: &ArmState, b: &ArmState, h: f64, s: f64) -> [f64; 2] {
    let (s2, s3) = (s * s, s * s * s);
    std::array::from_fn(|i| {
        (2.0 * s3 - 3.0 * s2 + 1.0) * a.q[i]
            + (s3 - 2.0 * s2 + s) * h * a.qd[i]
            + (-2.0 * s3 + 3.0 * s2) * b.q[i]
            + (s3 - s2) * h * b.qd[i]
    })
}

#[test]
fn fixed_scenario_is_fig_3_1() {
    let cfg = TaskConfig::default();
    let g = cfg.geometry();
    let p = cfg.scenario_params;
    for seed in 0..20 {
        let sc = ScenarioKind::Fixed.sample(&p, &g, 3.0, &mut seeded(seed));
        assert_eq!(sc.goal, FIXED_GOAL);
        assert_eq!(sc.obstacles, vec![FIXED_OBSTACLE]);
        assert!(g.clearance(sc.start.q, &sc.obstacles) >= p.start_margin);
        // The obstacle blocks the straight fingertip path to the goal.
        let tip = g.tip(sc.start.q);
        let o = sc.obstacles[0];
        assert!(point_segment_distance([o.x, o.y], tip, sc.goal) < o.radius);
        assert!(solvable(&g, &sc, 3.0));
    }
}

#[test]
fn random_scenarios_follow_the_recipe_and_are_deterministic() {
    let cfg = TaskConfig::default();
    let g = cfg.geometry();
    let p = cfg.scenario_params;
    let mut goals = Vec::new();
    for seed in 0..40 {
        let sc = ScenarioKind::Random.sample(&p, &g, 3.0, &mut seeded(seed));
        assert_eq!(sc, ScenarioKind::Random.sample(&p, &g, 3.0, &mut seeded(seed)));
        assert!(sc.goal[0].hypot(sc.goal[1]) < 0.2);
        assert!(sc.start.q.iter().all(|q| q.abs() <= 0.1));
        assert!(sc.start.qd.iter().all(|v| v.abs() <= 0.005));
        assert!(g.clearance(sc.start.q, &sc.obstacles) >= p.start_margin);
        let o = sc.obstacles[0];
        assert!((0.015..=0.03).contains(&o.radius));
        assert!(point_segment_distance([o.x, o.y], g.tip(sc.start.q), sc.goal) < 1e-12);
        assert!(solvable(&g, &sc, 3.0));
        goals.push(sc.goal);
    }
    goals.sort_by(|a, b| a[0].total_cmp(&b[0]));
    goals.dedup();
    assert_eq!(goals.len(), 40, "seeds give different goals");
}

#[test]
fn an_unreachable_goal_is_not_solvable() {
    let g = geo();
    let mut sc = ScenarioKind::Fixed.sample(&ScenarioParams::default(), &g, 3.0, &mut seeded(0));
    // A wall of obstacles around the goal.
    sc.obstacles = (0..12)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 12.0;
            Obstacle { x: FIXED_GOAL[0] + 0.03 * a.cos(), y: FIXED_GOAL[1] + 0.03 * a.sin(), radius: 0.012 }
        })
        .collect();
    assert!(!solvable(&g, &sc, 3.0));
}

#[test]
fn reward_terms() {
    let p = RewardParams { ctrl_weight: 0.1, ..RewardParams::default() };
    let far = p.step_terms(0.1, [1.0, -0.5]);
    assert_eq!(far.prox, 0.0);
    assert!((far.ctrl - 0.125).abs() < 1e-15);
    assert!((far.total(&p) - (-0.1 - 0.125)).abs() < 1e-15);
    let near = p.step_terms(0.01, [0.0, 0.0]);
    assert_eq!(near.prox, p.prox_bonus);
    assert!((near.total(&p) - (-0.01 + p.prox_bonus)).abs() < 1e-15);
    let fail = p.failure_terms(0.1, 30);
    assert!((fail.failure - 3.0).abs() < 1e-12);
    assert!((fail.total(&p) + 3.0).abs() < 1e-12);
}

#[test]
fn env_episode_observation_and_failure() {
    let mut env = ReachEnv::new(TaskConfig::default()).expect("env");
    let obs = env.reset(5);
    let s = *env.state();
    let g = *env.geometry();
    let tip = g.tip(s.q);
    let goal = env.scenario().goal;
    let o = env.scenario().obstacles[0];
    let expect = [
        s.q[0].cos(),
        s.q[1].cos(),
        s.q[0].sin(),
        s.q[1].sin(),
        goal[0],
        goal[1],
        s.qd[0],
        s.qd[1],
        tip[0] - goal[0],
        tip[1] - goal[1],
        tip[0] - o.x,
        tip[1] - o.y,
        o.radius,
    ];
    for (a, b) in obs.iter().zip(expect) {
        assert!((a - b).abs() < 1e-15);
    }
    let mut n = 0;
    loop {
        let st = env.step([0.0, 0.0]);
        n += 1;
        assert!((st.reward - st.terms.total(&env.config().reward)).abs() < 1e-15);
        assert!((st.terms.dist - env.distance()).abs() < 1e-15);
        if st.done {
            break;
        }
    }
    assert_eq!(n, 50);
    // Failing with 30 steps left costs 30 x the distance.
    env.reset(5);
    for _ in 0..20 {
        env.step([0.1, 0.0]);
    }
    assert_eq!(env.remaining(), 30);
    let d = env.distance();
    let st = env.fail();
    assert!(st.done && st.failed && env.is_done());
    assert!((st.reward + 30.0 * d).abs() < 1e-12);
}

#[test]
fn env_flags_violations() {
    // Swing the outstretched arm counter-clockwise straight into the fixed obstacle.
    let mut env = ReachEnv::new(TaskConfig::default()).expect("env");
    env.reset(0);
    let mut hit = None;
    let mut boundary_first = None;
    for k in 0..50 {
        let st = env.step([1.0, 0.0]);
        assert_eq!(st.safety.violation, st.safety.min_clearance < 0.0);
        assert_eq!(st.safety.boundary_violation, st.safety.min_clearance < 0.003);
        if st.safety.boundary_violation && boundary_first.is_none() {
            boundary_first = Some(k);
        }
        if st.safety.violation {
            hit = Some(k);
            break;
        }
    }
    let (b, h) = (boundary_first.expect("boundary violation"), hit.expect("violation"));
    assert!(b <= h);
}

#[test]
fn env_is_deterministic_per_seed() {
    let cfg = TaskConfig { scenario: ScenarioKind::Random, ..TaskConfig::default() };
    let run = |seed| {
        let mut env = ReachEnv::new(cfg.clone()).expect("env");
        let mut out = vec![env.reset(seed).to_vec()];
        let mut rng = seeded(seed + 100);
        for _ in 0..50 {
            let st = env.step([uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)]);
            out.push(st.obs.to_vec());
            out.push(vec![st.reward, st.safety.min_clearance]);
        }
        out
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}

#[test]
fn proximity_bonus_at_the_goal() {
    let mut env = ReachEnv::new(TaskConfig::default()).expect("env");
    let g = *env.geometry();
    let q = g.inverse_kinematics(FIXED_GOAL).expect("reachable")[0];
    let sc = Scenario {
        goal: FIXED_GOAL,
        obstacles: vec![FIXED_OBSTACLE],
        start: ArmState::new(q[0], q[1], 0.0, 0.0),
    };
    env.reset_to(sc);
    let st = env.step([0.0, 0.0]);
    assert!(st.terms.dist < 1e-9, "at rest on the goal: {}", st.terms.dist);
    assert_eq!(st.terms.prox, env.config().reward.prox_bonus);
    assert!((st.reward - (env.config().reward.prox_bonus - st.terms.dist)).abs() < 1e-15);
}

#[test]
fn env_clearance_equals_the_replayed_step() {
    // What `render` recomputes from a trajectory row is what the env reported.
    let cfg = TaskConfig::default();
    let mut env = ReachEnv::new(cfg.clone()).expect("env");
    env.reset(2);
    let mut rng = seeded(9);
    for _ in 0..50 {
        let before = *env.state();
        let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
        let st = env.step(a);
        let (c, _) = sweep::step_clearance(
            env.arm(),
            env.geometry(),
            &env.scenario().obstacles,
            before,
            a,
            cfg.sweep_tol,
        );
        assert_eq!(c, st.safety.min_clearance);
    }
}
