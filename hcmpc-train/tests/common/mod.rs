//! Shared fixtures of the stage-3 tests.
#![allow(dead_code)]

use hcmpc_core::controller::Controller;
use hcmpc_core::mlp::{Activation, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::policy::ObservationKind;
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
pub use hcmpc_train::learn::nn::boxed_zeroed as boxed;

pub type Ctl = Controller<13, 8, 8, 16, 16>;

/// Reacher's arm is close to q̈ = 200a − q̇ (armature is 99.9% of the inertia): that, one
/// explicit step per 0.02 s, as an identity-activation network (mismatch to the true RK4 arm
/// is a few mm per step at most, which δ covers), and a small random tanh policy standing in
/// for φ*.
pub fn controller(seed: u64) -> Box<Ctl> {
    let mut c = boxed::<Ctl>();
    *c = Ctl::ZERO;
    let dt = 0.02f32;
    let d = &mut c.dynamics;
    d.net = Mlp::ZERO;
    for i in 0..8 {
        d.net.l1.weight[i][i] = 1.0;
        d.net.l2.weight[i][i] = 1.0;
    }
    let w = &mut d.net.l3.weight;
    w[0][4] = dt - 0.5 * dt * dt;
    w[0][6] = 0.5 * dt * dt * 200.0;
    w[1][5] = dt - 0.5 * dt * dt;
    w[1][7] = 0.5 * dt * dt * 200.0;
    w[2][4] = -dt;
    w[2][6] = dt * 200.0;
    w[3][5] = -dt;
    w[3][7] = dt * 200.0;
    let mut rng = ControlRng::seed_from_u64(seed);
    let p = &mut c.policy;
    p.obs = ObservationKind::Reacher13;
    p.mean.hidden = Activation::Tanh;
    p.mean.output = Activation::Tanh;
    let mut u = move || ((rng.next_u32() >> 8) as f32 / 16_777_216.0 - 0.5) * 0.6;
    p.mean.l1.weight.iter_mut().flatten().for_each(|w| *w = u());
    p.mean.l2.weight.iter_mut().flatten().for_each(|w| *w = u());
    p.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = u());
    p.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).unwrap();
    c.policy_std = [0.6, 0.6];
    c.check().unwrap();
    c
}
