//! gymnasium 1.4.0's InvertedPendulum-v5 (`gymnasium/envs/mujoco/inverted_pendulum_v5.py`,
//! default arguments).

use super::{Noise, Reset, System, Transition};

/// The pole's angle beyond which the episode ends, rad.
const ANGLE_LIMIT: f64 = 0.2;

/// InvertedPendulum-v5: observation `(qpos, qvel)` = (cart x, pole angle, their rates);
/// reward 1 per step whose state is not terminal, 0 on the terminating step (v5's
/// `int(not terminated)`); terminated when the observation is not finite or |angle| > 0.2;
/// reset `U(-0.01, 0.01)` on every `qpos` and `qvel` entry around 0; frame skip 2 (40 ms);
/// 1000 steps.
pub fn inverted_pendulum() -> System {
    System {
        name: "InvertedPendulum-v5",
        model_file: "inverted_pendulum.xml",
        mjcf: include_str!("../../../models/inverted_pendulum.xml"),
        frame_skip: 2,
        nq: 2,
        nv: 2,
        nu: 1,
        obs_size: 4,
        action_low: vec![-3.0],
        action_high: vec![3.0],
        observe,
        reward,
        terminated,
        reset: Reset {
            qpos_center: vec![0.0; 2],
            qpos_noise: Noise::Uniform { half_width: 0.01 },
            qvel_center: vec![0.0; 2],
            qvel_noise: Noise::Uniform { half_width: 0.01 },
        },
        episode_steps: 1000,
        rail_half_length: Some(1.0),
    }
}

fn observe(qpos: &[f64], qvel: &[f64], obs: &mut Vec<f64>) {
    obs.clear();
    obs.extend_from_slice(qpos);
    obs.extend_from_slice(qvel);
}

fn terminated(obs: &[f64]) -> bool {
    !obs.iter().all(|x| x.is_finite()) || obs.get(1).is_none_or(|a| a.abs() > ANGLE_LIMIT)
}

fn reward(t: &Transition<'_>) -> f64 {
    if terminated(t.obs) { 0.0 } else { 1.0 }
}
