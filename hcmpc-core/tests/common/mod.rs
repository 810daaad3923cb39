//! Shared fixtures: a linear "learned" model that behaves like the arm, and policies.
#![allow(dead_code)]

use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::controller::Controller;
use hcmpc_core::mlp::{Activation, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::planner::{Evaluation, SafeSamplerConfig};
use hcmpc_core::policy::{ObservationKind, PolicyStd};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};

pub const DT: f32 = 0.02;
/// Acceleration per unit action of the toy model [rad/s²].
pub const GAIN: f32 = 40.0;

pub type TestController = Controller<13, 8, 8, 16, 16>;

pub use hcmpc_core::zeroable::boxed;

/// Δq = dt·q̇ + ½dt²·G·a, Δq̇ = dt·(G·a − q̇): a damped double integrator written as a
/// network with identity activations (features [c1 s1 c2 s2 qd1 qd2 a1 a2] -> Δ).
pub fn linear_dynamics(c: &mut TestController) {
    let d = &mut c.dynamics;
    d.net = Mlp::ZERO;
    d.net.hidden = Activation::Identity;
    d.net.output = Activation::Identity;
    for i in 0..8 {
        d.net.l1.weight[i][i] = 1.0;
        d.net.l2.weight[i][i] = 1.0;
    }
    let w = &mut d.net.l3.weight;
    w[0][4] = DT;
    w[0][6] = 0.5 * DT * DT * GAIN;
    w[1][5] = DT;
    w[1][7] = 0.5 * DT * DT * GAIN;
    w[2][6] = DT * GAIN;
    w[2][4] = -DT;
    w[3][7] = DT * GAIN;
    w[3][5] = -DT;
    d.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).unwrap();
    d.delta = Normalizer::new([0.0; 4], [1.0; 4], 1e-8).unwrap();
}

/// A policy with random weights (tanh output so the mean stays in range).
pub fn random_policy(c: &mut TestController, seed: u64) {
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut u = || ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * 0.4;
    let p = &mut c.policy;
    p.obs = ObservationKind::Reacher13;
    p.mean.hidden = Activation::Tanh;
    p.mean.output = Activation::Tanh;
    p.mean.l1.weight.iter_mut().flatten().for_each(|w| *w = u());
    p.mean.l2.weight.iter_mut().flatten().for_each(|w| *w = u());
    p.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = u());
    p.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).unwrap();
}

pub fn controller(seed: u64) -> Box<TestController> {
    let mut c = boxed::<TestController>();
    *c = TestController::ZERO;
    linear_dynamics(&mut c);
    random_policy(&mut c, seed);
    c.check().unwrap();
    c
}

pub fn sampler_config(k: usize, h: usize, delta: f32, evaluation: Evaluation) -> SafeSamplerConfig {
    SafeSamplerConfig {
        candidates: k,
        horizon: h,
        resample_rounds: 2,
        layer: BoundaryLayer::new(delta).unwrap(),
        sweep: SweepConfig::DEFAULT,
        std: PolicyStd::new([1.3, 1.3]).unwrap(),
        rho: 0.0,
        brake_gain: 0.25,
        evaluation,
        plant: None,
        brake_tail: false,
    }
}

/// The toy model's plant: q̈ = 40·a − q̇ (the fixture's damped double integrator), ±25 %.
pub fn toy_plant() -> hcmpc_core::plant::PlantBounds {
    hcmpc_core::plant::PlantBounds::new(
        DT,
        [GAIN; 2],
        [1.0; 2],
        0.0,
        0.0,
        0.25,
        60.0,
        f32::INFINITY,
        0.0,
        0.0,
    )
    .unwrap()
}

pub fn obstacle(x: f32, y: f32, r: f32) -> Obstacle {
    Obstacle::new([x, y], r).unwrap()
}

pub fn reacher() -> ArmGeometry {
    ArmGeometry::REACHER
}

pub fn state(q1: f32, q2: f32, qd1: f32, qd2: f32) -> ArmState {
    ArmState::from_array([q1, q2, qd1, qd2])
}

/// Brute-force clearance in f64: dense points along both capsules' axes.
pub fn oracle_clearance(g: &ArmGeometry, q: [f64; 2], obstacles: &[Obstacle], points: usize) -> f64 {
    let (l1, l2, r) = (g.l1() as f64, g.l2() as f64, g.radius() as f64);
    let elbow = [l1 * q[0].cos(), l1 * q[0].sin()];
    let tip = [elbow[0] + l2 * (q[0] + q[1]).cos(), elbow[1] + l2 * (q[0] + q[1]).sin()];
    let mut best = f64::INFINITY;
    for o in obstacles {
        let c = [o.centre()[0] as f64, o.centre()[1] as f64];
        for k in 0..=points {
            let t = k as f64 / points as f64;
            for (a, b) in [([0.0, 0.0], elbow), (elbow, tip)] {
                let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
                best = best.min(d - o.radius() as f64 - r);
            }
        }
    }
    best
}

/// Minimum over the straight line a -> b of (oracle clearance − requirement), the requirement
/// running linearly from `ra` at a to `rb` at b; sampled densely, both ends included.
#[allow(clippy::too_many_arguments)]
pub fn oracle_sweep_margin(
    g: &ArmGeometry,
    a: [f32; 2],
    b: [f32; 2],
    ra: f64,
    rb: f64,
    obstacles: &[Obstacle],
    steps: usize,
) -> f64 {
    let mut best = f64::INFINITY;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let q =
            [a[0] as f64 + t * (b[0] as f64 - a[0] as f64), a[1] as f64 + t * (b[1] as f64 - a[1] as f64)];
        best = best.min(oracle_clearance(g, q, obstacles, 200) - (ra + t * (rb - ra)));
    }
    best
}

/// Minimum oracle clearance over the joint-space straight line a -> b, sampled densely.
pub fn oracle_sweep(g: &ArmGeometry, a: [f32; 2], b: [f32; 2], obstacles: &[Obstacle], steps: usize) -> f64 {
    let mut best = f64::INFINITY;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let q =
            [a[0] as f64 + t * (b[0] as f64 - a[0] as f64), a[1] as f64 + t * (b[1] as f64 - a[1] as f64)];
        best = best.min(oracle_clearance(g, q, obstacles, 200));
    }
    best
}
