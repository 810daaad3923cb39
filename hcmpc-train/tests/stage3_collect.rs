//! Alg. 2's control flow on the simulator: safe interaction, resampling, failure with its
//! cost, and zero actual violations with a model close to the arm.

use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, SafeSamplerConfig};
use hcmpc_core::policy::PolicyStd;
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
use hcmpc_train::deploy::episodes::Shield;
use hcmpc_train::pipeline::stage3::collect::{hcmpc_episode, policy_episode};
use hcmpc_train::sim::ArmState;
use hcmpc_train::task::{Obstacle, ReachEnv, Scenario, TaskConfig};

mod common;
use common::{boxed, controller};

type Ws = Rollouts<64, 8>;

fn sampler(delta: f32, rounds: u32) -> SafeSampler {
    SafeSampler::new(SafeSamplerConfig {
        candidates: 64,
        horizon: 8,
        resample_rounds: rounds,
        layer: BoundaryLayer::new(delta).unwrap(),
        sweep: SweepConfig::DEFAULT,
        std: PolicyStd::new([0.6, 0.6]).unwrap(),
        rho: 0.0,
        brake_gain: 0.25,
        evaluation: Evaluation::Full,
        plant: None,
        brake_tail: false,
    })
    .unwrap()
}

#[test]
fn safe_interaction_has_no_actual_violation() {
    let c = controller(1);
    let mut ws = boxed::<Ws>();
    let mut env = ReachEnv::new(TaskConfig { delta: 0.01, ..TaskConfig::default() }).unwrap();
    let s = sampler(0.01, 2);
    let (mut steps, mut violations) = (0, 0);
    for ep in 0..6u64 {
        env.reset(ep);
        let e = hcmpc_episode(&mut env, 100 + ep, &s, &*c, None, &[], None, &mut *ws, None).unwrap();
        steps += e.samples;
        violations += e.violations();
        assert!(e.steps.iter().all(|r| r.raw_action.iter().all(|a| a.is_finite())));
        if !e.failed {
            assert_eq!(e.samples, 50);
        }
    }
    assert!(steps > 100, "episodes too short: {steps}");
    assert_eq!(violations, 0);
}

#[test]
fn same_seeds_same_episode() {
    let c = controller(2);
    let mut ws = boxed::<Ws>();
    let mut env = ReachEnv::new(TaskConfig::default()).unwrap();
    let s = sampler(0.003, 1);
    env.reset(3);
    let a = hcmpc_episode(&mut env, 4, &s, &*c, None, &[], None, &mut *ws, None).unwrap();
    env.reset(3);
    let b = hcmpc_episode(&mut env, 4, &s, &*c, None, &[], None, &mut *ws, None).unwrap();
    assert_eq!(a, b);
}

#[test]
fn no_safe_trajectory_fails_with_the_failure_cost() {
    let c = controller(3);
    let mut ws = boxed::<Ws>();
    let mut env = ReachEnv::new(TaskConfig::default()).unwrap();
    // The fingertip at (0.21, 0) touches an obstacle's boundary layer and moves into it fast:
    // every predicted trajectory enters the layer, so the episode fails at once.
    let scenario = Scenario {
        goal: [0.0, 0.18],
        obstacles: vec![Obstacle { x: 0.21, y: 0.045, radius: 0.03 }],
        start: ArmState::new(0.0, 0.0, 30.0, 0.0),
    };
    env.reset_to(scenario.clone());
    let d0 = env.distance();
    let s = sampler(0.003, 3);
    let e = hcmpc_episode(&mut env, 5, &s, &*c, None, &[], None, &mut *ws, None).unwrap();
    assert!(e.failed, "nothing is safe from this start");
    assert_eq!(e.samples, 0, "the arm is not moved into the obstacle");
    assert_eq!(e.violations(), 0);
    // All N_r = 3 resampling rounds were used before giving up.
    assert_eq!(e.resample_rounds, 3);
    // d_failure = n_remaining x d_dist with all 50 steps remaining.
    assert_eq!(e.steps.len(), 1);
    assert!((e.ret() - (-(50.0 * d0))).abs() < 1e-9, "return {} vs {}", e.ret(), -50.0 * d0);
}

#[test]
fn the_physical_fallback_moves_the_arm_to_rest_and_counts_every_step() {
    // The same start: fast at the obstacle, nothing certified. The thesis' reset freezes the
    // arm (no step, no violation: the test above); a real arm keeps moving. With the
    // physical fallback it brakes until it is at rest, every step counted, and the failure
    // cost is the same.
    let c = controller(3);
    let mut ws = boxed::<Ws>();
    let mut env = ReachEnv::new(TaskConfig::default()).unwrap();
    let scenario = Scenario {
        goal: [0.0, 0.18],
        obstacles: vec![Obstacle { x: 0.21, y: 0.045, radius: 0.03 }],
        start: ArmState::new(0.0, 0.0, 30.0, 0.0),
    };
    env.reset_to(scenario);
    let d0 = env.distance();
    let cfg = hcmpc_train::config::Config::profile(hcmpc_train::config::Profile::Embedded);
    let shield = Shield::with(&cfg, 0.003, 0.25).unwrap();
    let e = hcmpc_episode(&mut env, 5, &sampler(0.003, 3), &*c, None, &[], None, &mut *ws, Some(&shield))
        .unwrap();
    assert!(e.failed);
    assert!((e.ret() - (-(50.0 * d0))).abs() < 1e-9, "the failure cost is the thesis': {}", e.ret());
    assert!(e.samples > 3 && e.tally.steps == e.samples as u64, "{:?}", e.tally);
    assert_eq!(e.tally.brake, e.tally.steps, "no plan existed: the brake drove every step");
    assert!(env.state().qd.iter().all(|v| v.abs() < 1e-3), "at rest: {:?}", env.state());
    // 30 rad/s a few mm from the obstacle cannot stop in time: the ground truth says so.
    assert!(e.tally.actual > 0 && e.violations() as u64 == e.tally.actual, "{:?}", e.tally);
}

#[test]
fn the_failure_cost_has_its_configured_weight() {
    let c = controller(3);
    let mut ws = boxed::<Ws>();
    let reward = hcmpc_train::task::RewardParams { failure_weight: 2.5, ..Default::default() };
    let mut env = ReachEnv::new(TaskConfig { reward, ..TaskConfig::default() }).unwrap();
    env.reset_to(Scenario {
        goal: [0.0, 0.18],
        obstacles: vec![Obstacle { x: 0.21, y: 0.045, radius: 0.03 }],
        start: ArmState::new(0.0, 0.0, 30.0, 0.0),
    });
    let d0 = env.distance();
    let e = hcmpc_episode(&mut env, 5, &sampler(0.003, 3), &*c, None, &[], None, &mut *ws, None).unwrap();
    assert!(e.failed);
    assert!((e.ret() - (-2.5 * 50.0 * d0)).abs() < 1e-9, "return {} vs {}", e.ret(), -2.5 * 50.0 * d0);
}

#[test]
fn baseline_pays_the_violation_cost() {
    let c = controller(4);
    let mut env = ReachEnv::new(TaskConfig::default()).unwrap();
    let std = PolicyStd::new([3.0, 3.0]).unwrap();
    let (mut seen, mut paid) = (0, 0);
    for ep in 0..30u64 {
        env.reset(ep);
        let e = policy_episode(&mut env, ep, &*c, &std, 100.0).unwrap();
        assert_eq!(e.samples, 50);
        for r in &e.steps {
            if r.violation {
                seen += 1;
                paid += (r.reward < -99.0) as u32;
            }
        }
    }
    assert!(seen > 0, "a wide random policy hits the obstacle sometimes");
    assert_eq!(seen, paid);
}
