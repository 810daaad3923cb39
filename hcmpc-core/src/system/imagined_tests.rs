use super::*;
use crate::error::{ConfigError, StepError};
use crate::mlp::{Activation, Mlp};
use crate::norm::{EPSILON, Normalizer};
use crate::rng::{ControlRng, Rng, SeedableRng, normal_pair};

/// A double integrator (position, velocity; dt = 0.1), exact.
struct Integrator;
const DT: f32 = 0.1;
impl SystemModel<2, 1> for Integrator {
    fn predict(&self, s: &[f32; 2], a: &[f32; 1]) -> [f32; 2] {
        [s[0] + DT * s[1], s[1] + DT * a[0]]
    }
}

/// `x <= limit`.
struct Wall(f32);
impl Constraint<2> for Wall {
    fn margin(&self, s: &[f32; 2]) -> f32 {
        self.0 - s[0]
    }
}

/// Full push toward the wall, whatever the state.
struct Push(f32);
impl SystemPolicy<2, 1> for Push {
    fn mean(&self, _: &[f32; 2]) -> [f32; 1] {
        [self.0]
    }
}

/// A proportional law on the velocity: the mean depends on the imagined state.
struct Damp;
impl SystemPolicy<2, 1> for Damp {
    fn mean(&self, s: &[f32; 2]) -> [f32; 1] {
        [-2.0 * s[1]]
    }
}

fn filter(k: usize, h: usize, rounds: usize, std: f32) -> ImaginedFilter<1> {
    ImaginedFilter::new(ImaginedConfig {
        candidates: k,
        horizon: h,
        resample_rounds: rounds,
        std: [std],
        low: [-1.0],
        high: [1.0],
    })
    .unwrap()
}

/// Alg. 2 written out: every trajectory of every set drawn in order, each action clipped,
/// unsafe when a predicted state leaves the set; the first safe one's first action.
fn reference<M: SystemModel<2, 1>, P: SystemPolicy<2, 1>, G: Constraint<2>>(
    f: &ImaginedFilter<1>,
    model: &M,
    policy: &P,
    g: &G,
    s0: [f32; 2],
    seed: u64,
) -> Option<(usize, f32, f32)> {
    let c = f.config();
    for j in 0..c.candidates * (c.resample_rounds + 1) {
        let mut r = candidate_rng(seed, j);
        let (mut s, mut first, mut draw0, mut safe) = (s0, 0.0, 0.0, true);
        for t in 0..c.horizon {
            let d = policy.mean(&s)[0] + c.std[0] * normal_pair(&mut r)[0];
            let a = d.clamp(-1.0, 1.0);
            if t == 0 {
                (first, draw0) = (a, d);
            }
            s = model.predict(&s, &[a]);
            if !(g.margin(&s) >= 0.0) {
                safe = false;
                break;
            }
        }
        if safe {
            return Some((j, first, draw0));
        }
    }
    None
}

#[test]
fn the_first_safe_trajectory_is_chosen_as_written_out() {
    let mut found = [0usize; 3];
    for trial in 0..400u64 {
        let f = filter(8, 10, 2, 0.8);
        let mut rng = ControlRng::seed_from_u64(trial);
        let seed = rng.clone().next_u64();
        // Starts closer and faster toward the wall as the trial grows: fewer safe ones.
        let s0 = [0.9 - 0.002 * trial as f32, 0.5 + 0.01 * (trial % 50) as f32];
        let d = f.step(&Integrator, &Damp, &Wall(1.0), &s0, &mut rng).unwrap();
        assert_eq!(d.mean, Damp.mean(&s0));
        match reference(&f, &Integrator, &Damp, &Wall(1.0), s0, seed) {
            Some((j, a, draw)) => {
                let ImaginedStatus::Safe { round, index } = d.status else { panic!("{trial}: {d:?}") };
                assert_eq!((round as usize, index as usize), (j / 8, j % 8), "{trial}");
                assert_eq!(d.action[0].to_bits(), a.to_bits());
                assert_eq!(d.draw[0].to_bits(), draw.to_bits());
                assert_eq!(d.rejected as usize, j);
                assert!(d.min_margin >= 0.0);
                found[if j == 0 { 0 } else { 1 }] += 1;
            }
            None => {
                assert_eq!(d.status, ImaginedStatus::Failure, "{trial}");
                assert_eq!(d.rejected, 24);
                assert_eq!(d.action, [d.mean[0].clamp(-1.0, 1.0)]);
                found[2] += 1;
            }
        }
    }
    // Every branch ran: a first trajectory safe, a later one (resampled too), none.
    assert!(found.iter().all(|&n| n > 10), "{found:?}");
}

#[test]
fn the_chosen_trajectory_replayed_stays_within_the_constraint() {
    let f = filter(16, 12, 3, 0.5);
    for trial in 0..200u64 {
        let mut rng = ControlRng::seed_from_u64(1000 + trial);
        let seed = rng.clone().next_u64();
        let s0 = [0.5, 0.4 + 0.005 * trial as f32];
        let d = f.step(&Integrator, &Push(1.0), &Wall(1.0), &s0, &mut rng).unwrap();
        let ImaginedStatus::Safe { round, index } = d.status else { continue };
        let mut r = candidate_rng(seed, (round * 16 + index) as usize);
        let mut s = s0;
        let mut lowest = f32::INFINITY;
        for t in 0..12 {
            let a = (1.0 + 0.5 * normal_pair(&mut r)[0]).clamp(-1.0, 1.0);
            if t == 0 {
                assert_eq!(a.to_bits(), d.action[0].to_bits());
            }
            s = Integrator.predict(&s, &[a]);
            assert!(s[0] <= 1.0, "trial {trial}, t {t}: x = {}", s[0]);
            lowest = lowest.min(1.0 - s[0]);
        }
        assert_eq!(lowest.to_bits(), d.min_margin.to_bits());
    }
}

#[test]
fn a_step_refuses_what_it_cannot_use_and_settings_are_checked() {
    let f = filter(4, 5, 0, 0.3);
    let mut rng = ControlRng::seed_from_u64(0);
    assert_eq!(
        f.step(&Integrator, &Damp, &Wall(1.0), &[f32::NAN, 0.0], &mut rng),
        Err(StepError::NonFiniteState)
    );
    struct Broken;
    impl SystemPolicy<2, 1> for Broken {
        fn mean(&self, _: &[f32; 2]) -> [f32; 1] {
            [0.0]
        }
        fn is_valid(&self) -> bool {
            false
        }
    }
    assert_eq!(
        f.step(&Integrator, &Broken, &Wall(1.0), &[0.0, 0.0], &mut rng),
        Err(StepError::Config(ConfigError::Weights))
    );
    // A policy whose mean is NaN fails closed: every trajectory unsafe, the action in range.
    let d = f.step(&Integrator, &Push(f32::NAN), &Wall(1.0), &[0.0, 0.0], &mut rng).unwrap();
    assert_eq!((d.status, d.action, d.rejected), (ImaginedStatus::Failure, [0.0], 4));
    let ok = *f.config();
    let bad = [
        (ImaginedConfig { candidates: 0, ..ok }, ConfigError::Candidates),
        (ImaginedConfig { resample_rounds: super::shooting::MAX_EXTENT, ..ok }, ConfigError::Candidates),
        (ImaginedConfig { horizon: 0, ..ok }, ConfigError::Horizon),
        (ImaginedConfig { std: [0.0], ..ok }, ConfigError::PolicyStd),
        (ImaginedConfig { std: [f32::INFINITY], ..ok }, ConfigError::PolicyStd),
        (ImaginedConfig { low: [1.0], high: [-1.0], ..ok }, ConfigError::ActionBounds),
        (ImaginedConfig { high: [f32::NAN], ..ok }, ConfigError::ActionBounds),
    ];
    for (c, e) in bad {
        assert_eq!(ImaginedFilter::new(c), Err(e), "{c:?}");
    }
}

#[test]
fn a_policy_net_reads_the_state_through_its_layout() {
    let mut net = Mlp::<3, 4, 4, 1>::ZERO;
    net.l1.weight[0] = [1.0, 0.0, 0.0];
    net.l1.weight[1] = [0.0, 1.0, 0.0];
    net.l1.weight[2] = [0.0, 0.0, 1.0];
    net.l2.weight[0] = [1.0, 1.0, 1.0, 0.0];
    net.l3.weight[0] = [2.0, 0.0, 0.0, 0.0];
    net.hidden = Activation::Identity;
    let layout = FeatureMap::new([Feature::Cos(0), Feature::Sin(0), Feature::State(1)], 2, 0).unwrap();
    let input = Normalizer::new([0.0, 0.0, 1.0], [1.0, 1.0, 2.0], EPSILON).unwrap();
    let p = PolicyNet::<2, 3, 4, 4, 1>::new(net.clone(), input.clone(), layout).unwrap();
    let s = [0.7f32, 3.0];
    let want = 2.0 * (libm::cosf(0.7) + libm::sinf(0.7) + (3.0 - 1.0) / libm::sqrtf(4.0 + EPSILON));
    assert!((p.mean(&s)[0] - want).abs() < 1e-5, "{} vs {want}", p.mean(&s)[0]);
    // A layout that reads an action, or a state beyond S, is refused.
    let reads_action = FeatureMap::new([Feature::Cos(0), Feature::Sin(0), Feature::Action(0)], 2, 1).unwrap();
    assert_eq!(
        PolicyNet::<2, 3, 4, 4, 1>::new(net.clone(), input.clone(), reads_action).err(),
        Some(ConfigError::Feature { index: 2 })
    );
    let mut broken = net;
    broken.l3.bias[0] = f32::NAN;
    assert_eq!(PolicyNet::<2, 3, 4, 4, 1>::new(broken, input, layout).err(), Some(ConfigError::Weights));
}
