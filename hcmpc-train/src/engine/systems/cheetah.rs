//! gymnasium 1.4.0's HalfCheetah-v5 (`gymnasium/envs/mujoco/half_cheetah_v5.py`, default
//! arguments).

use super::{Noise, Reset, System, Transition};

/// `forward_reward_weight`.
const FORWARD_WEIGHT: f64 = 1.0;
/// `ctrl_cost_weight`.
const CTRL_COST_WEIGHT: f64 = 0.1;

/// HalfCheetah-v5: observation `(qpos[1..], qvel)` (17 values: the torso's x is left out,
/// `exclude_current_positions_from_observation=True`); reward
/// `1.0 · (x_after − x_before) / dt − 0.1 · |a|²` with `dt` = 50 ms and `a` the action as given;
/// never terminates; reset `U(-0.1, 0.1)` on `qpos`, `0.1 · N(0, 1)` on `qvel`, around 0;
/// frame skip 5 (50 ms); 1000 steps.
pub fn half_cheetah() -> System {
    System {
        name: "HalfCheetah-v5",
        model_file: "half_cheetah.xml",
        mjcf: include_str!("../../../models/half_cheetah.xml"),
        frame_skip: 5,
        nq: 9,
        nv: 9,
        nu: 6,
        obs_size: 17,
        action_low: vec![-1.0; 6],
        action_high: vec![1.0; 6],
        observe,
        reward,
        terminated,
        reset: Reset {
            qpos_center: vec![0.0; 9],
            qpos_noise: Noise::Uniform { half_width: 0.1 },
            qvel_center: vec![0.0; 9],
            qvel_noise: Noise::Normal { std: 0.1 },
        },
        episode_steps: 1000,
        rail_half_length: None,
    }
}

fn observe(qpos: &[f64], qvel: &[f64], obs: &mut Vec<f64>) {
    obs.clear();
    obs.extend_from_slice(qpos.get(1..).unwrap_or_default());
    obs.extend_from_slice(qvel);
}

fn terminated(_obs: &[f64]) -> bool {
    false
}

fn reward(t: &Transition<'_>) -> f64 {
    let x = |q: &[f64]| q.first().copied().unwrap_or(f64::NAN);
    let x_velocity = (x(t.qpos) - x(t.qpos_before)) / t.dt;
    let forward = FORWARD_WEIGHT * x_velocity;
    let ctrl_cost = CTRL_COST_WEIGHT * t.action.iter().map(|a| a * a).sum::<f64>();
    forward - ctrl_cost
}
