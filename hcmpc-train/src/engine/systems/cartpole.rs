//! A cart-pole swing-up: dm_control 1.0.54's `cartpole.swingup` (`dm_control/suite/cartpole.py`
//! and `cartpole.xml`, one pole), with the rail's half length a field of the description.

use super::{Noise, Reset, Sigmoid, System, Tolerance, ToleranceError, Transition};
use std::f64::consts::PI;

/// The rail's half length of the model (the slide joint's range `±1.8` m, dm_control's).
pub const SWINGUP_RAIL_HALF_LENGTH: f64 = 1.8;

/// `centered`: the cart within 2 m of the middle (gaussian, 0.1 at the margin).
const CENTERED: Tolerance =
    tolerance(Tolerance::new(0.0, 0.0, 2.0, Sigmoid::Gaussian, Tolerance::DEFAULT_VALUE_AT_MARGIN));
/// `small_control`: quadratic in the action, 0 at |u| = 1.
const SMALL_CONTROL: Tolerance = tolerance(Tolerance::new(0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.0));
/// `small_velocity`: the pole's rate within 5 rad/s (gaussian, 0.1 at the margin).
const SMALL_VELOCITY: Tolerance =
    tolerance(Tolerance::new(0.0, 0.0, 5.0, Sigmoid::Gaussian, Tolerance::DEFAULT_VALUE_AT_MARGIN));

/// Unwraps at compile time: a bad constant fails the build, never a run.
const fn tolerance(t: Result<Tolerance, ToleranceError>) -> Tolerance {
    match t {
        Ok(t) => t,
        Err(_) => panic!("invalid tolerance constant"),
    }
}

/// The swing-up: a 1 kg cart on a rail of half length 1.8 m, a 1 m, 0.1 kg pole on a hinge
/// without a limit (angle 0 upright, π hanging). Observation dm_control's, flattened:
/// `(x, cos θ, sin θ, ẋ, θ̇)`; reward [`swingup_reward`]; never terminates; reset as
/// dm_control's: x = 0.01 · N, θ = π + 0.01 · N, each rate 0.01 · N; frame skip 1 (10 ms);
/// 1000 steps (dm_control's 10 s).
pub fn cartpole_swingup() -> System {
    System {
        name: "cartpole-swingup",
        model_file: "cartpole_swingup.xml",
        mjcf: include_str!("../../../models/cartpole_swingup.xml"),
        frame_skip: 1,
        nq: 2,
        nv: 2,
        nu: 1,
        obs_size: 5,
        action_low: vec![-1.0],
        action_high: vec![1.0],
        observe,
        reward,
        terminated,
        reset: Reset {
            qpos_center: vec![0.0, PI],
            qpos_noise: Noise::Normal { std: 0.01 },
            qvel_center: vec![0.0; 2],
            qvel_noise: Noise::Normal { std: 0.01 },
        },
        episode_steps: 1000,
        rail_half_length: Some(SWINGUP_RAIL_HALF_LENGTH),
    }
}

fn observe(qpos: &[f64], qvel: &[f64], obs: &mut Vec<f64>) {
    obs.clear();
    let (x, theta) = (qpos.first().copied(), qpos.get(1).copied());
    let (x, theta) = (x.unwrap_or(f64::NAN), theta.unwrap_or(f64::NAN));
    obs.extend_from_slice(&[x, theta.cos(), theta.sin()]);
    obs.extend_from_slice(qvel);
}

fn terminated(_obs: &[f64]) -> bool {
    false
}

fn reward(t: &Transition<'_>) -> f64 {
    let get = |s: &[f64], i: usize| s.get(i).copied().unwrap_or(f64::NAN);
    swingup_reward(get(t.qpos, 0), get(t.qpos, 1).cos(), get(t.qvel, 1), get(t.action, 0))
}

/// dm_control's smooth swing-up reward, `upright · small_control · small_velocity · centered`,
/// of the cart's position `x`, the pole's `cos θ`, its rate `theta_dot` and the action `u`:
/// `upright = (cos θ + 1) / 2`, `centered = (1 + tol(x, margin 2)) / 2`,
/// `small_control = (4 + tol_quadratic(u, margin 1, 0 at the margin)) / 5`,
/// `small_velocity = (1 + tol(θ̇, margin 5)) / 2`, each `tol` with bounds (0, 0). In [0, 1]:
/// 1 only upright, centred, at rest and without force.
pub fn swingup_reward(x: f64, cos_theta: f64, theta_dot: f64, u: f64) -> f64 {
    let upright = (cos_theta + 1.0) / 2.0;
    let centered = (1.0 + CENTERED.eval(x)) / 2.0;
    let small_control = (4.0 + SMALL_CONTROL.eval(u)) / 5.0;
    let small_velocity = (1.0 + SMALL_VELOCITY.eval(theta_dot)) / 2.0;
    upright * small_control * small_velocity * centered
}
