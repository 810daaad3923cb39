//! The SafeSampler over an ensemble of dynamics models: a trajectory is safe only if it is
//! safe under the controller's f_θ* and every member.

mod common;
use common::*;
use hcmpc_core::arm::Obstacle;
use hcmpc_core::dynamics::LearnedDynamics;
use hcmpc_core::error::{ConfigError, StepError};
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, Status};
use hcmpc_core::policy::Task;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};

type Ws = Rollouts<128, 10>;
type Dyn = LearnedDynamics<8, 8>;

fn task(obs: &[Obstacle]) -> Task<'_> {
    Task { goal: [0.0, 0.15], obstacles: obs }
}

/// The controller's model, but every step also turns joint 1 by `drift` rad: a member that
/// disagrees with f_θ* the way a second fit of the same data might.
fn drifting(base: &Dyn, drift: f32) -> Box<Dyn> {
    let mut m = boxed::<Dyn>();
    (*m).clone_from(base);
    m.net.l3.bias[0] += drift;
    m
}

#[test]
fn members_equal_to_the_controllers_model_change_nothing() {
    let c = controller(11);
    let obs = [obstacle(0.12, 0.12, 0.03)];
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let sampler = SafeSampler::new(sampler_config(100, 10, 0.005, evaluation)).unwrap();
        let (mut ws1, mut ws2) = (boxed::<Ws>(), boxed::<Ws>());
        let mut safe = 0;
        for seed in 0..30u64 {
            let s = state(0.3 * seed as f32 - 4.0, 0.5, 2.0, -1.0);
            let mut r1 = ControlRng::seed_from_u64(seed);
            let mut r2 = ControlRng::seed_from_u64(seed);
            let plain = sampler.step(&*c, None, &s, &task(&obs), &mut r1, &mut *ws1).unwrap();
            let members = [&c.dynamics, &c.dynamics];
            let ens =
                sampler.step_ensemble(&*c, &members, None, &s, &task(&obs), &mut r2, &mut *ws2).unwrap();
            assert_eq!(plain.action, ens.action);
            assert_eq!(plain.status, ens.status);
            assert_eq!(plain.telemetry.candidates, ens.telemetry.candidates);
            assert_eq!(plain.telemetry.rejected, ens.telemetry.rejected);
            safe += matches!(plain.status, Status::Safe(_)) as u32;
        }
        assert!(safe > 15, "fixture too hard: {safe}");
    }
}

#[test]
fn a_disagreeing_member_vetoes_and_what_is_chosen_is_safe_under_every_model() {
    let c = controller(12);
    let obs = [obstacle(0.12, 0.12, 0.03)];
    let delta = 0.005;
    let member = drifting(&c.dynamics, 0.1);
    let sampler = SafeSampler::new(sampler_config(128, 10, delta, Evaluation::Full)).unwrap();
    let f = SafetyFilter::new(c.geometry, &obs, BoundaryLayer::new(delta).unwrap(), SweepConfig::DEFAULT)
        .unwrap();
    let (mut ws1, mut ws2) = (boxed::<Ws>(), boxed::<Ws>());
    let (mut fewer, mut chosen) = (0, 0);
    for seed in 0..40u64 {
        let s = state(0.03 * seed as f32 - 0.9, 0.0, 0.0, 0.0);
        let mut r1 = ControlRng::seed_from_u64(seed);
        let mut r2 = ControlRng::seed_from_u64(seed);
        let plain = sampler.step(&*c, None, &s, &task(&obs), &mut r1, &mut *ws1).unwrap();
        let d = sampler.step_ensemble(&*c, &[&*member], None, &s, &task(&obs), &mut r2, &mut *ws2).unwrap();
        // Same round seeds, same candidates: the ensemble can only reject more.
        assert!(
            d.telemetry.rejected >= plain.telemetry.rejected || d.telemetry.rounds > plain.telemetry.rounds
        );
        if d.telemetry.rounds == 1
            && plain.telemetry.rounds == 1
            && d.telemetry.rejected > plain.telemetry.rejected
        {
            fewer += 1;
        }
        if let Status::Safe(ch) = d.status {
            chosen += 1;
            let j = ch.index as usize;
            assert!(f.check(&s, ws2.trajectory(j, 10)).safe, "unsafe under f_θ*");
            // Replay the chosen actions through the member, one state at a time.
            let mut cur = s;
            let mut path = Vec::new();
            for a in ws2.action_sequence(j, 10) {
                cur = member.predict(&cur, a);
                path.push(cur);
            }
            assert!(f.check(&s, &path).safe, "unsafe under the member");
        }
    }
    assert!(chosen > 10, "fixture too hard: {chosen}");
    assert!(fewer > 10, "the member never disagreed: {fewer} (chosen {chosen})");
}

#[test]
fn a_member_predicting_nonsense_leaves_nothing_safe() {
    let c = controller(13);
    let obs = [obstacle(0.12, 0.12, 0.03)];
    let sampler = SafeSampler::new(sampler_config(64, 8, 0.0, Evaluation::Lazy)).unwrap();
    let mut ws = boxed::<Ws>();
    // Overflows to ∞ (then NaN) in the first prediction: finite weights, absurd output.
    let mut wild = drifting(&c.dynamics, 0.0);
    wild.net.l3.bias[0] = 3e38;
    wild.delta = hcmpc_core::norm::Normalizer::new([0.0; 4], [10.0; 4], 1e-8).unwrap();
    let s = state(-1.0, 0.4, 0.0, 0.0);
    let plain =
        sampler.step(&*c, None, &s, &task(&obs), &mut ControlRng::seed_from_u64(1), &mut *ws).unwrap();
    assert!(matches!(plain.status, Status::Safe(_)));
    let d = sampler
        .step_ensemble(
            &*c,
            &[&c.dynamics, &*wild],
            None,
            &s,
            &task(&obs),
            &mut ControlRng::seed_from_u64(1),
            &mut *ws,
        )
        .unwrap();
    assert_eq!(d.status, Status::NoSafeTrajectory);
    assert!(d.action.iter().all(|a| a.is_finite()));
    // A member with a non-finite weight is refused outright.
    let mut broken = drifting(&c.dynamics, 0.0);
    broken.net.l2.weight[3][5] = f32::NAN;
    let e = sampler
        .step_ensemble(&*c, &[&*broken], None, &s, &task(&obs), &mut ControlRng::seed_from_u64(1), &mut *ws)
        .unwrap_err();
    assert_eq!(e, StepError::Config(ConfigError::Weights));
}
