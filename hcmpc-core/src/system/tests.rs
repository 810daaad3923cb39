use super::*;
use crate::error::{ConfigError, StepError};
use crate::mlp::{Activation, LANES, Mlp};
use crate::norm::{EPSILON, Normalizer};
use crate::planner::candidate_rng;
use crate::rng::{ControlRng, Rng, SeedableRng, uniform};

fn fill(rng: &mut ControlRng, xs: &mut [f32], scale: f32) {
    xs.iter_mut().for_each(|x| *x = uniform(rng, -scale, scale));
}

/// A pendulum-like layout: `[x, cos θ, sin θ, ẋ, θ̇, a]` over `(x, θ, ẋ, θ̇)`.
const CART: [Feature; 6] = [
    Feature::State(0),
    Feature::Cos(1),
    Feature::Sin(1),
    Feature::State(2),
    Feature::State(3),
    Feature::Action(0),
];

fn random_model(seed: u64) -> DeltaModel<4, 1, 6, 16, 12> {
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut net = Mlp::<6, 16, 12, 4>::ZERO;
    fill(&mut rng, net.l1.weight.as_flattened_mut(), 0.6);
    fill(&mut rng, &mut net.l1.bias, 0.1);
    fill(&mut rng, net.l2.weight.as_flattened_mut(), 0.4);
    fill(&mut rng, &mut net.l2.bias, 0.1);
    fill(&mut rng, net.l3.weight.as_flattened_mut(), 0.4);
    fill(&mut rng, &mut net.l3.bias, 0.1);
    net.hidden = Activation::Relu;
    let mut mean = [0.0; 6];
    let mut std = [0.0; 6];
    fill(&mut rng, &mut mean, 1.0);
    fill(&mut rng, &mut std, 2.0);
    std.iter_mut().for_each(|s| *s = s.abs() + 0.1);
    let input = Normalizer::new(mean, std, EPSILON).unwrap();
    let delta = Normalizer::new([0.01, -0.02, 0.0, 0.1], [0.05, 0.05, 0.5, 0.7], EPSILON).unwrap();
    DeltaModel::new(net, input, delta, FeatureMap::new(CART, 4, 1).unwrap()).unwrap()
}

#[test]
fn a_layout_names_components_of_the_system() {
    static MAP: FeatureMap<6> = match FeatureMap::new(CART, 4, 1) {
        Ok(m) => m,
        Err(_) => panic!("refused"),
    };
    assert_eq!(MAP.features(), &CART);
    assert!(MAP.fits(4, 1) && !MAP.fits(3, 1) && !MAP.fits(4, 0));
    let mut bad = CART;
    bad[4] = Feature::Sin(4);
    assert_eq!(FeatureMap::new(bad, 4, 1), Err(ConfigError::Feature { index: 4 }));
    bad[2] = Feature::Action(1);
    assert_eq!(FeatureMap::new(bad, 4, 1), Err(ConfigError::Feature { index: 2 }));
    assert_eq!(
        MAP.raw(&[0.5, 1.0, -2.0, 3.0], &[0.25]),
        [0.5, libm::cosf(1.0), libm::sinf(1.0), -2.0, 3.0, 0.25]
    );
    extern crate std;
    let text = std::format!("{}", ConfigError::Feature { index: 4 });
    assert!(text.contains("feature 4"), "{text}");
}

#[test]
fn a_model_predicts_the_state_plus_its_denormalized_delta() {
    let m = random_model(1);
    let (s, a) = ([0.3, -2.5, 0.7, -4.0], [0.6]);
    let x = m.input().normalize(&m.features().raw(&s, &a));
    let y = m.net().forward(&x);
    let next = m.predict(&s, &a);
    for i in 0..4 {
        assert_eq!(next[i].to_bits(), (s[i] + m.delta_stats().denormalize_one(i, y[i])).to_bits());
    }
    // The angle enters only through its cosine and sine: a full turn changes the delta by
    // libm's rounding of cos/sin at most, and here not at all in the features' bits or not
    // by much in the prediction.
    let turned = m.predict(&[0.3, -2.5 + core::f32::consts::TAU, 0.7, -4.0], &a);
    for i in [0, 2, 3] {
        assert!((turned[i] - next[i]).abs() < 1e-4, "{i}: {} vs {}", turned[i], next[i]);
    }
}

#[test]
fn the_block_prediction_is_the_single_one_bit_for_bit() {
    let m = random_model(2);
    let mut rng = ControlRng::seed_from_u64(3);
    for _ in 0..50 {
        let mut s = [[0.0f32; 4]; LANES];
        let mut a = [[0.0f32; 1]; LANES];
        for (s, a) in s.iter_mut().zip(a.iter_mut()) {
            fill(&mut rng, s, 6.0);
            fill(&mut rng, a, 3.0);
        }
        let mut out = [[0.0f32; 4]; LANES];
        m.predict_block(&s, &a, &mut out);
        for l in 0..LANES {
            let one = m.predict(&s[l], &a[l]);
            assert_eq!(out[l].map(f32::to_bits), one.map(f32::to_bits), "lane {l}");
        }
    }
}

#[test]
fn a_model_with_a_bad_weight_or_layout_is_refused() {
    let m = random_model(4);
    let mut net = m.net().clone();
    net.l2.weight[3][1] = f32::NAN;
    let fm = *m.features();
    assert_eq!(
        DeltaModel::<4, 1, 6, 16, 12>::new(net.clone(), m.input().clone(), m.delta_stats().clone(), fm),
        Err(ConfigError::Weights)
    );
    // A layout of a larger system, handed to a model of this one.
    let wide = FeatureMap::new([Feature::State(4); 6], 5, 1).unwrap();
    assert_eq!(
        DeltaModel::<4, 1, 6, 16, 12>::new(m.net().clone(), m.input().clone(), m.delta_stats().clone(), wide),
        Err(ConfigError::Feature { index: 0 })
    );
    // In place: a refused layout changes nothing; a bad weight written in place makes the
    // model invalid, which the planner refuses at its step.
    let mut boxed = m.clone();
    assert_eq!(
        boxed.set_layout(Normalizer::IDENTITY, Normalizer::IDENTITY, wide),
        Err(ConfigError::Feature { index: 0 })
    );
    assert_eq!(boxed, m);
    boxed.set_layout(Normalizer::IDENTITY, m.delta_stats().clone(), fm).unwrap();
    assert_eq!(boxed.input(), &Normalizer::IDENTITY);
    *boxed.net_mut() = net;
    assert!(!boxed.is_valid());
    let plan = RandomShooting::new(config(32, 5)).unwrap();
    let r = plan.step(&boxed, &Goal(0.0), &Unconstrained, &[0.0; 4], &mut ControlRng::seed_from_u64(0));
    assert_eq!(r, Err(StepError::Config(ConfigError::Weights)));
}

fn config(k: usize, h: usize) -> ShootingConfig<1> {
    ShootingConfig { candidates: k, horizon: h, hold: 1, low: [-1.0], high: [1.0], fallback: [0.0] }
}

/// A double integrator (position, velocity; dt = 0.1), exact: a perfect model of itself.
struct Integrator;
const DT: f32 = 0.1;
impl SystemModel<2, 1> for Integrator {
    fn predict(&self, s: &[f32; 2], a: &[f32; 1]) -> [f32; 2] {
        [s[0] + DT * s[1], s[1] + DT * a[0]]
    }
}
/// The same on the 4-state layout (the cart's x, ẋ in components 0 and 2).
impl SystemModel<4, 1> for Integrator {
    fn predict(&self, s: &[f32; 4], a: &[f32; 1]) -> [f32; 4] {
        [s[0] + DT * s[2], s[1], s[2] + DT * a[0], s[3]]
    }
}

/// Squared distance of the position to a goal, plus a little velocity.
struct Goal(f32);
impl<const S: usize> StageCost<S, 1> for Goal {
    fn stage(&self, _: &[f32; S], _: &[f32; 1], next: &[f32; S]) -> f32 {
        let v = if S == 2 { next[1] } else { next[2] };
        (next[0] - self.0) * (next[0] - self.0) + 0.01 * v * v
    }
}

/// `x <= limit`.
struct Wall(f32);
impl Constraint<2> for Wall {
    fn margin(&self, s: &[f32; 2]) -> f32 {
        self.0 - s[0]
    }
}

/// The planner's rule written out candidate by candidate, one prediction at a time.
fn reference<const S: usize, M: SystemModel<S, 1>, C: StageCost<S, 1>, G: Constraint<S>>(
    model: &M,
    cost: &C,
    constraint: &G,
    cfg: &ShootingConfig<1>,
    state: &[f32; S],
    round_seed: u64,
) -> ShootingDecision<1> {
    let mut best: Option<(usize, f32, f32, [f32; 1])> = None;
    let mut refused = 0;
    for j in 0..cfg.candidates {
        let mut r = candidate_rng(round_seed, j);
        let (mut s, mut c, mut m, mut ended, mut first) = (*state, 0.0f32, f32::INFINITY, false, [0.0]);
        let mut a = [0.0];
        for t in 0..cfg.horizon {
            if t % cfg.hold == 0 {
                a = [uniform(&mut r, cfg.low[0], cfg.high[0])];
            }
            if t == 0 {
                first = a;
            }
            let n = model.predict(&s, &a);
            if !ended {
                c += cost.stage(&s, &a, &n);
                ended = cost.terminal(&n);
            }
            let g = constraint.margin(&n);
            if g.is_nan() || !n.iter().all(|x| x.is_finite()) {
                m = f32::NAN;
            } else if g < m {
                m = g;
            }
            s = n;
        }
        if !(c.is_finite() && m >= 0.0) {
            refused += 1;
        } else if best.is_none_or(|(_, b, _, _)| c < b) {
            best = Some((j, c, m, first));
        }
    }
    match best {
        Some((j, c, m, a)) => {
            ShootingDecision { action: a, best: Some(j as u32), cost: c, min_margin: m, refused }
        }
        None => ShootingDecision {
            action: cfg.fallback,
            best: None,
            cost: f32::INFINITY,
            min_margin: f32::NEG_INFINITY,
            refused,
        },
    }
}

#[test]
fn a_step_is_the_rule_candidate_by_candidate_whatever_the_block_width() {
    let m = random_model(5);
    // K not a multiple of the block: the last block's idle lanes count for nothing.
    // Held draws too: a hold that divides H, one that does not, one of all H.
    for (k, h, hold, seed) in [
        (1, 1, 1, 1u64),
        (LANES + 3, 4, 1, 2),
        (3 * LANES - 1, 7, 1, 3),
        (100, 10, 1, 4),
        (37, 10, 5, 5),
        (37, 10, 3, 6),
        (9, 6, 6, 7),
    ] {
        let cfg = ShootingConfig { hold, ..config(k, h) };
        let plan = RandomShooting::new(cfg).unwrap();
        for trial in 0..5u64 {
            let mut rng = ControlRng::seed_from_u64(seed * 100 + trial);
            let state = [0.1 * trial as f32, 3.0, -0.5, 1.0];
            let round_seed = rng.clone().next_u64();
            let got = plan.step(&m, &Goal(0.5), &Unconstrained, &state, &mut rng).unwrap();
            let want = reference(&m, &Goal(0.5), &Unconstrained, &cfg, &state, round_seed);
            assert_eq!(got, want, "k {k} h {h} hold {hold} trial {trial}");
            assert!(got.best.is_some() && got.refused == 0 && got.min_margin == f32::INFINITY);
            // One draw of the caller's generator per step.
            let mut after = ControlRng::seed_from_u64(seed * 100 + trial);
            after.next_u64();
            assert_eq!(rng.next_u64(), after.next_u64());
        }
    }
}

#[test]
fn mpc_on_a_perfect_model_reaches_its_goal() {
    let plan = RandomShooting::new(config(256, 15)).unwrap();
    let mut rng = ControlRng::seed_from_u64(7);
    let mut s = [-1.0f32, 0.0];
    let mut costs = 0.0;
    for t in 0..120 {
        let d = plan.step(&Integrator, &Goal(1.0), &Unconstrained, &s, &mut rng).unwrap();
        assert!(d.best.is_some() && (-1.0..=1.0).contains(&d.action[0]));
        s = Integrator.predict(&s, &d.action);
        if t >= 80 {
            costs += (s[0] - 1.0).abs();
        }
    }
    // From 2 m away and at rest: settled within a few cm over the last 40 steps.
    assert!(costs / 40.0 < 0.05, "mean |x - goal| over the last 40 steps: {}", costs / 40.0);
    assert!(s[1].abs() < 0.2, "velocity at the end: {}", s[1]);
}

#[test]
fn a_constrained_step_keeps_every_predicted_state_within_the_constraint() {
    // The goal lies just before the wall: the cheapest acceptable plans press toward the
    // wall and none crosses it. The constraint alone is not recursively feasible (from a state moving fast
    // toward the wall no sampled sequence may stay within): the episode applies planned
    // actions only and ends at the first step without one, which is what the status is for.
    let plan = RandomShooting::new(config(256, 12)).unwrap();
    let mut rng = ControlRng::seed_from_u64(8);
    let wall = Wall(0.5);
    let mut s = [0.2f32, 0.0];
    let (mut closest, mut planned) = (f32::INFINITY, 0);
    for _ in 0..150 {
        let round_seed = rng.clone().next_u64();
        let d = plan.step(&Integrator, &Goal(0.45), &wall, &s, &mut rng).unwrap();
        assert_eq!(d, reference(&Integrator, &Goal(0.45), &wall, plan.config(), &s, round_seed));
        let Some(j) = d.best else {
            assert_eq!((d.action, d.cost, d.min_margin), ([0.0], f32::INFINITY, f32::NEG_INFINITY));
            assert_eq!(d.refused, 256);
            break;
        };
        assert!(d.min_margin >= 0.0);
        // The chosen candidate, replayed: all its states within, its smallest margin the one
        // reported.
        let mut r = candidate_rng(round_seed, j as usize);
        let (mut x, mut least) = (s, f32::INFINITY);
        for _ in 0..12 {
            x = Integrator.predict(&x, &[uniform(&mut r, -1.0, 1.0)]);
            least = least.min(wall.margin(&x));
        }
        assert_eq!(least, d.min_margin);
        s = Integrator.predict(&s, &d.action);
        assert!(s[0] <= 0.5, "crossed the wall: {s:?}");
        closest = closest.min(0.5 - s[0]);
        planned += 1;
    }
    assert!(planned >= 100 && closest < 0.1, "{planned} planned steps, closest {closest}");
    // Beyond the wall already: nothing is acceptable, the fallback with its status.
    let d = plan.step(&Integrator, &Goal(1.0), &wall, &[0.7, 0.0], &mut rng).unwrap();
    assert_eq!((d.best, d.refused, d.action, d.cost), (None, 256, [0.0], f32::INFINITY));
    // A NaN margin refuses as a violated one does.
    struct Nan;
    impl Constraint<2> for Nan {
        fn margin(&self, _: &[f32; 2]) -> f32 {
            f32::NAN
        }
    }
    let d = plan.step(&Integrator, &Goal(1.0), &Nan, &[0.0, 0.0], &mut rng).unwrap();
    assert_eq!((d.best, d.refused), (None, 256));
}

#[test]
fn a_terminal_state_ends_a_candidates_cost() {
    // One unit of cost per step until the position passes 0 (the episode's end): the plans
    // that get there first are the cheapest, and their cost counts the steps to get there.
    struct Reach;
    impl StageCost<2, 1> for Reach {
        fn stage(&self, _: &[f32; 2], _: &[f32; 1], _: &[f32; 2]) -> f32 {
            1.0
        }
        fn terminal(&self, next: &[f32; 2]) -> bool {
            next[0] > 0.0
        }
    }
    let cfg = config(200, 10);
    let plan = RandomShooting::new(cfg).unwrap();
    let mut rng = ControlRng::seed_from_u64(9);
    let s = [-0.05f32, 0.3];
    let round_seed = rng.clone().next_u64();
    let d = plan.step(&Integrator, &Reach, &Unconstrained, &s, &mut rng).unwrap();
    assert_eq!(d, reference(&Integrator, &Reach, &Unconstrained, &cfg, &s, round_seed));
    // At 0.3 m/s and dt 0.1 the position passes 0 within 2 steps whatever the actions.
    assert!(d.cost <= 2.0 && d.cost >= 1.0, "{}", d.cost);
}

#[test]
fn refused_settings_and_inputs() {
    for (k, h, e) in [(0, 5, ConfigError::Candidates), (5, 0, ConfigError::Horizon)] {
        assert_eq!(RandomShooting::new(config(k, h)), Err(e));
    }
    for hold in [0, 6] {
        assert_eq!(
            RandomShooting::new(ShootingConfig { hold, ..config(8, 5) }),
            Err(ConfigError::Horizon),
            "{hold}"
        );
    }
    assert_eq!(RandomShooting::new(config(shooting::MAX_EXTENT + 1, 5)), Err(ConfigError::Candidates));
    for (low, high, fallback) in [
        ([1.0], [-1.0], [0.0]),
        ([f32::NAN], [1.0], [0.0]),
        ([-1.0], [f32::INFINITY], [0.0]),
        ([-1.0], [1.0], [1.5]),
        ([-1.0], [1.0], [f32::NAN]),
    ] {
        let cfg = ShootingConfig { candidates: 8, horizon: 2, hold: 1, low, high, fallback };
        assert_eq!(RandomShooting::new(cfg), Err(ConfigError::ActionBounds), "{low:?} {high:?} {fallback:?}");
    }
    let plan = RandomShooting::new(config(8, 2)).unwrap();
    let mut rng = ControlRng::seed_from_u64(0);
    for bad in [[f32::NAN, 0.0], [0.0, f32::INFINITY], [f32::NEG_INFINITY, 0.0]] {
        assert_eq!(
            plan.step(&Integrator, &Goal(0.0), &Unconstrained, &bad, &mut rng),
            Err(StepError::NonFiniteState)
        );
    }
    assert_eq!(plan.macs(100), 8 * 2 * 100);
    // A model that predicts NaN: every candidate refused, the fallback.
    struct Blowup;
    impl SystemModel<2, 1> for Blowup {
        fn predict(&self, _: &[f32; 2], _: &[f32; 1]) -> [f32; 2] {
            [f32::NAN, 0.0]
        }
    }
    let d = plan.step(&Blowup, &Goal(0.0), &Unconstrained, &[0.0, 0.0], &mut rng).unwrap();
    assert_eq!((d.best, d.refused, d.action), (None, 8, [0.0]));
}

#[test]
fn the_learned_model_plans_on_the_cart_layout() {
    // The learned model and an exact one through the same planner on the 4-state layout:
    // both give a decision within the range, and equal to the rule candidate by candidate.
    let m = random_model(6);
    let cfg = config(64, 8);
    let plan = RandomShooting::new(cfg).unwrap();
    let mut rng = ControlRng::seed_from_u64(10);
    let s = [0.2f32, 3.1, -0.4, 0.0];
    let round_seed = rng.clone().next_u64();
    let exact = plan.step(&Integrator, &Goal(0.0), &Unconstrained, &s, &mut rng).unwrap();
    assert_eq!(exact, reference(&Integrator, &Goal(0.0), &Unconstrained, &cfg, &s, round_seed));
    // Toward the goal at 0 from x = 0.2: a negative first push.
    assert!(exact.action[0] < 0.0, "{:?}", exact.action);
    let learned = plan.step(&m, &Goal(0.0), &Unconstrained, &s, &mut rng).unwrap();
    assert!(learned.best.is_some() && learned.cost.is_finite());
}
