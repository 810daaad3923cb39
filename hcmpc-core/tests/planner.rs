//! The planners: determinism, fail-closed behaviour, soundness of "safe", lazy = full in law.

mod common;
use common::*;
use hcmpc_core::arm::Obstacle;
use hcmpc_core::error::{ConfigError, StepError};
use hcmpc_core::planner::{
    Evaluation, RandomShooting, RandomShootingConfig, ReacherCost, Rollouts, SafeSampler, Status,
    TrajectoryCost,
};
use hcmpc_core::policy::{ActionBounds, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};

type Ws = Rollouts<128, 10>;

fn task(obs: &[Obstacle]) -> Task<'_> {
    Task { goal: [0.0, 0.15], obstacles: obs }
}

#[test]
fn same_seed_same_decision_and_chosen_is_really_safe() {
    let c = controller(1);
    let obs = [obstacle(0.12, 0.12, 0.03)];
    let sampler = SafeSampler::new(sampler_config(100, 10, 0.005, Evaluation::Full)).unwrap();
    let mut ws1 = boxed::<Ws>();
    let mut ws2 = boxed::<Ws>();
    let mut safe_steps = 0;
    for seed in 0..40u64 {
        let s = state(0.3 * seed as f32 - 6.0, 0.5, 2.0, -1.0);
        let d1 = sampler
            .step(&*c, None, &s, &task(&obs), &mut ControlRng::seed_from_u64(seed), &mut *ws1)
            .unwrap();
        let d2 = sampler
            .step(&*c, None, &s, &task(&obs), &mut ControlRng::seed_from_u64(seed), &mut *ws2)
            .unwrap();
        assert_eq!(d1, d2);
        assert!(d1.action.iter().all(|a| a.is_finite() && (-1.0..=1.0).contains(a)));
        if let Status::Safe(ch) = d1.status {
            safe_steps += 1;
            // Re-check the chosen trajectory with a fresh filter: "safe" is never a lie.
            let f =
                SafetyFilter::new(c.geometry, &obs, BoundaryLayer::new(0.005).unwrap(), SweepConfig::DEFAULT)
                    .unwrap();
            let slot = ch.index as usize; // Full mode: slot = index
            // The rollouts start from the state with its angles reduced (q1 reaches 5.7 here).
            assert!(f.check(&s.wrapped(), ws1.trajectory(slot, 10)).safe);
            assert_eq!(ws1.actions[0][slot], d1.action);
            assert!(ch.safe_candidates >= 1 && ch.safe_candidates <= 100);
            assert_eq!(d1.telemetry.candidates, 100 * (ch.round + 1));
        }
    }
    assert!(safe_steps > 20, "fixture too hard: {safe_steps}");
}

#[test]
fn no_safe_trajectory_brakes() {
    let c = controller(2);
    // An obstacle ring around the whole workspace leaves nothing safe but the start itself;
    // the start is in the boundary layer of a huge obstacle touching the fingertip.
    let obs = [obstacle(0.0, 0.0, 0.0)]; // at the shoulder: every configuration penetrates
    let sampler = SafeSampler::new(sampler_config(64, 5, 0.0, Evaluation::Full)).unwrap();
    let mut ws = boxed::<Ws>();
    let s = state(0.0, 1.0, 8.0, -12.0);
    let d = sampler.step(&*c, None, &s, &task(&obs), &mut ControlRng::seed_from_u64(3), &mut *ws).unwrap();
    assert_eq!(d.status, Status::NoSafeTrajectory);
    assert_eq!(d.action, [-1.0, 1.0], "brake opposes the velocities");
    assert_eq!(d.telemetry.rounds, 3);
    assert_eq!(d.telemetry.rejected, 64 * 3);
    assert!(d.telemetry.best_min_clearance < 0.0);
}

#[test]
fn fails_closed_on_bad_input() {
    let c = controller(3);
    let mut ws = boxed::<Ws>();
    let sampler = SafeSampler::new(sampler_config(16, 4, 0.0, Evaluation::Full)).unwrap();
    let mut rng = ControlRng::seed_from_u64(0);
    for bad in [f32::NAN, f32::INFINITY] {
        let s = state(bad, 0.0, 0.0, 0.0);
        assert_eq!(
            sampler.step(&*c, None, &s, &task(&[]), &mut rng, &mut *ws),
            Err(StepError::NonFiniteState)
        );
        let t = Task { goal: [bad, 0.0], obstacles: &[] };
        assert_eq!(
            sampler.step(&*c, None, &state(0.0, 0.0, 0.0, 0.0), &t, &mut rng, &mut *ws),
            Err(StepError::NonFiniteGoal)
        );
    }
    // A goal 1 km or more away (every cost would be ∞) is refused, not braked for; just
    // inside, the step runs.
    for far in [[1e3, 0.0], [0.0, -1e3], [1e38, 1e38], [-f32::MAX, 0.2]] {
        let t = Task { goal: far, obstacles: &[] };
        assert_eq!(
            sampler.step(&*c, None, &state(0.0, 0.0, 0.0, 0.0), &t, &mut rng, &mut *ws),
            Err(StepError::GoalOutOfRange),
            "goal {far:?}"
        );
        assert_eq!(
            hcmpc_core::planner::ReacherCost::new(c.geometry, far, 0.0).err(),
            Some(StepError::GoalOutOfRange)
        );
    }
    let near = Task { goal: [999.9, -999.9], obstacles: &[] };
    assert!(sampler.step(&*c, None, &state(0.0, 0.0, 0.0, 0.0), &near, &mut rng, &mut *ws).is_ok());
    assert_eq!(
        SafeSampler::new(sampler_config(0, 4, 0.0, Evaluation::Full)).err(),
        Some(ConfigError::Candidates)
    );
    assert_eq!(
        SafeSampler::new(sampler_config(4, 0, 0.0, Evaluation::Full)).err(),
        Some(ConfigError::Horizon)
    );
    let mut cfg = sampler_config(4, 4, 0.0, Evaluation::Full);
    cfg.rho = 1.5;
    assert_eq!(SafeSampler::new(cfg).err(), Some(ConfigError::ExplorationProbability));
    // Above the workspace capacity.
    let big = SafeSampler::new(sampler_config(129, 4, 0.0, Evaluation::Full)).unwrap();
    let r = big.step(&*c, None, &state(0.0, 0.0, 0.0, 0.0), &task(&[]), &mut rng, &mut *ws);
    assert_eq!(r, Err(StepError::Config(ConfigError::Candidates)));
    let long = SafeSampler::new(sampler_config(4, 11, 0.0, Evaluation::Full)).unwrap();
    let r = long.step(&*c, None, &state(0.0, 0.0, 0.0, 0.0), &task(&[]), &mut rng, &mut *ws);
    assert_eq!(r, Err(StepError::Config(ConfigError::Horizon)));
}

#[test]
fn a_model_that_predicts_nan_is_never_safe() {
    let mut c = controller(4);
    c.dynamics.net.l3.bias[0] = f32::MAX; // Δq1 = MAX; then q overflows to inf -> NaN features
    c.dynamics.net.l3.weight[0][0] = f32::MAX;
    let sampler = SafeSampler::new(sampler_config(32, 5, 0.0, Evaluation::Full)).unwrap();
    let mut ws = boxed::<Ws>();
    let d = sampler
        .step(
            &*c,
            None,
            &state(0.0, 0.0, 0.0, 0.0),
            &task(&[obstacle(1.0, 1.0, 0.01)]),
            &mut ControlRng::seed_from_u64(1),
            &mut *ws,
        )
        .unwrap();
    assert_eq!(d.status, Status::NoSafeTrajectory);
    assert_eq!(d.action, [0.0, 0.0]);
}

#[test]
fn primary_policy_is_used_with_probability_rho() {
    let c = controller(5);
    let primary = controller(6).policy.clone();
    let mut cfg = sampler_config(128, 3, 0.0, Evaluation::Full);
    cfg.rho = 0.3;
    let sampler = SafeSampler::new(cfg).unwrap();
    let mut ws = boxed::<Ws>();
    let mut n_primary = 0usize;
    for seed in 0..20u64 {
        sampler
            .step(
                &*c,
                Some(&primary),
                &state(0.1, 0.2, 0.0, 0.0),
                &task(&[]),
                &mut ControlRng::seed_from_u64(seed),
                &mut *ws,
            )
            .unwrap();
        n_primary += ws.primary.iter().filter(|p| **p).count();
        // A primary candidate's first mean is π_primary's, the others π_TRPO's.
        let s = state(0.1, 0.2, 0.0, 0.0);
        let mp = primary.mean_action(&c.geometry, &s, &task(&[]));
        let mt = c.policy.mean_action(&c.geometry, &s, &task(&[]));
        for j in 0..128 {
            assert_eq!(ws.first_mean[j], if ws.primary[j] { mp } else { mt });
        }
    }
    let frac = n_primary as f64 / (20.0 * 128.0);
    assert!((frac - 0.3).abs() < 0.03, "{frac}");
}

/// Full and lazy evaluation choose from the same law: compare the chosen first actions
/// (binned) and the failure rates with a chi-square two-sample test.
#[test]
fn lazy_and_full_choose_the_same_distribution() {
    let c = controller(7);
    // An obstacle that rejects roughly half of the candidates.
    let obs = [obstacle(0.2, 0.07, 0.03)];
    let s = state(0.0, 0.0, 0.0, 0.0);
    let mut ws = boxed::<Ws>();
    let bins = 6;
    let mut hist = [[0u64; 7]; 2];
    let mut work = [0u64; 2];
    let n = 3000u64;
    for (m, ev) in [Evaluation::Full, Evaluation::Lazy].into_iter().enumerate() {
        let mut cfg = sampler_config(64, 6, 0.005, ev);
        cfg.resample_rounds = 0;
        let sampler = SafeSampler::new(cfg).unwrap();
        let mut rng = ControlRng::seed_from_u64(100 + m as u64);
        for _ in 0..n {
            let d = sampler.step(&*c, None, &s, &task(&obs), &mut rng, &mut *ws).unwrap();
            work[m] += d.telemetry.candidates as u64;
            let b = match d.status {
                Status::Safe(_) => (((d.action[0] + 1.0) / 2.0 * bins as f32) as usize).min(bins - 1),
                Status::NoSafeTrajectory => bins,
            };
            hist[m][b] += 1;
        }
    }
    // Chi-square two-sample statistic over 7 cells (6 dof); 99.9% quantile = 22.46.
    let mut chi2 = 0.0;
    for (x, y) in hist[0].iter().zip(&hist[1]) {
        let (x, y) = (*x as f64, *y as f64);
        if x + y > 0.0 {
            chi2 += (x - y).powi(2) / (x + y);
        }
    }
    assert!(chi2 < 22.46, "chi2 {chi2}, full {:?} lazy {:?}", hist[0], hist[1]);
    assert!(hist[0][bins] < n / 2, "fixture must be mostly feasible");
    assert!(hist[0].iter().take(bins).filter(|c| **c > 50).count() >= 3, "fixture must spread actions");
    assert!(work[1] * 3 / 2 < work[0], "lazy should do less work: {work:?}");
}

#[test]
fn random_shooting_takes_the_argmin_first_action() {
    let c = controller(8);
    let cost = ReacherCost::new(c.geometry, [0.05, 0.18], 0.01).unwrap();
    let rs =
        RandomShooting::new(RandomShootingConfig { candidates: 100, horizon: 8, brake_gain: 0.25 }).unwrap();
    let mut ws = boxed::<Ws>();
    let s = state(0.2, 0.4, 1.0, 0.0);
    let d = rs
        .step(&c.dynamics, &ActionBounds::UNIT, &cost, &s, &mut ControlRng::seed_from_u64(9), &mut *ws)
        .unwrap();
    // Recompute every candidate's cost with the single-input model from its actions.
    let mut best = (usize::MAX, f32::INFINITY);
    for j in 0..100 {
        let mut x = s;
        let mut total = 0.0f32;
        for t in 0..8 {
            let a = ws.actions[t][j];
            assert!(a.iter().all(|v| (-1.0..1.0).contains(v)));
            x = c.dynamics.predict(&x, &a);
            assert_eq!(x, ws.states[t][j], "block rollout equals single rollout bitwise");
            total += cost.stage(&x, &a);
        }
        if total < best.1 {
            best = (j, total);
        }
    }
    assert_eq!(d.best, Some(best.0 as u32));
    assert_eq!(d.cost, best.1);
    assert_eq!(d.action, ws.actions[0][best.0]);
    // Same seed, same result; K = 0 refused.
    let d2 = rs
        .step(&c.dynamics, &ActionBounds::UNIT, &cost, &s, &mut ControlRng::seed_from_u64(9), &mut *ws)
        .unwrap();
    assert_eq!(d, d2);
    assert!(
        RandomShooting::new(RandomShootingConfig { candidates: 0, horizon: 8, brake_gain: 0.0 }).is_err()
    );
    assert_eq!(
        rs.step(
            &c.dynamics,
            &ActionBounds::UNIT,
            &cost,
            &state(f32::NAN, 0.0, 0.0, 0.0),
            &mut ControlRng::seed_from_u64(9),
            &mut *ws
        ),
        Err(StepError::NonFiniteState)
    );
}

#[test]
fn random_shooting_moves_towards_the_goal() {
    // Closed loop on the toy model: MPC must bring the fingertip near the goal.
    let c = controller(9);
    let goal = [0.0, 0.15];
    let cost = ReacherCost::new(c.geometry, goal, 0.0).unwrap();
    let rs =
        RandomShooting::new(RandomShootingConfig { candidates: 128, horizon: 10, brake_gain: 0.25 }).unwrap();
    let mut ws = boxed::<Ws>();
    let mut s = state(-1.0, 0.3, 0.0, 0.0);
    let mut rng = ControlRng::seed_from_u64(10);
    let d0 = {
        let t = c.geometry.fingertip(s.q);
        ((t[0] - goal[0]).powi(2) + (t[1] - goal[1]).powi(2)).sqrt()
    };
    for _ in 0..60 {
        let d = rs.step(&c.dynamics, &ActionBounds::UNIT, &cost, &s, &mut rng, &mut *ws).unwrap();
        s = c.dynamics.predict(&s, &d.action);
    }
    let t = c.geometry.fingertip(s.q);
    let d1 = ((t[0] - goal[0]).powi(2) + (t[1] - goal[1]).powi(2)).sqrt();
    assert!(d1 < 0.02 && d1 < d0 / 5.0, "distance {d0} -> {d1}");
}
