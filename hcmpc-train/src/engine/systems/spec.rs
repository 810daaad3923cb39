//! What a system is, as data.

use super::{Reset, SystemError};
use crate::engine::MujocoModel;

/// The observation of a state: `obs` is cleared and filled with `(qpos, qvel)`'s observation.
pub type ObserveFn = fn(qpos: &[f64], qvel: &[f64], obs: &mut Vec<f64>);

/// The reward of one env step.
pub type RewardFn = fn(&Transition<'_>) -> f64;

/// Whether an observation ends the episode (a terminal state, not the time limit).
pub type TerminatedFn = fn(obs: &[f64]) -> bool;

/// One env step, as the reward sees it.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// `qpos` before the step.
    pub qpos_before: &'a [f64],
    /// `qpos` after it.
    pub qpos: &'a [f64],
    /// `qvel` after it.
    pub qvel: &'a [f64],
    /// The action as given (MuJoCo clamps the control to the actuators' range; costs on the
    /// action see it unclamped, as gymnasium's and dm_control's do).
    pub action: &'a [f64],
    /// The observation after the step.
    pub obs: &'a [f64],
    /// The env step's duration: timestep × frame skip, s.
    pub dt: f64,
}

/// A system: its MuJoCo model and everything that makes it an environment.
#[derive(Clone, Debug)]
pub struct System {
    /// A short name, e.g. `InvertedPendulum-v5`.
    pub name: &'static str,
    /// The model's file under `hcmpc-train/models/`.
    pub model_file: &'static str,
    /// The model's MJCF text (that file, compiled into the crate).
    pub mjcf: &'static str,
    /// Integrator steps per env step (the action is held over them).
    pub frame_skip: usize,
    /// Generalized coordinates (`qpos`).
    pub nq: usize,
    /// Degrees of freedom (`qvel`).
    pub nv: usize,
    /// Action size (the model's actuators).
    pub nu: usize,
    /// Observation size.
    pub obs_size: usize,
    /// Lower bound of each action entry (the actuators' `ctrlrange`).
    pub action_low: Vec<f64>,
    /// Upper bound of each action entry.
    pub action_high: Vec<f64>,
    /// The observation of a state.
    pub observe: ObserveFn,
    /// The reward of a step.
    pub reward: RewardFn,
    /// Whether an observation is terminal.
    pub terminated: TerminatedFn,
    /// Where episodes start.
    pub reset: Reset,
    /// Env steps after which an episode is truncated.
    pub episode_steps: usize,
    /// Half the travel of a cart on a rail (its slide joint's range is `±rail_half_length`), m;
    /// `None` for a system without one.
    pub rail_half_length: Option<f64>,
}

impl System {
    /// Compiles the model and checks the description against it: `nq`, `nv`, `nu`, the action
    /// bounds' and reset centres' lengths, `obs_size` (what `observe` gives), a frame skip and
    /// an episode length of at least 1.
    pub fn model(&self) -> Result<MujocoModel, SystemError> {
        let model = MujocoModel::from_xml_str(self.mjcf)?;
        for (what, expected, got) in
            [("nq", self.nq, model.nq()), ("nv", self.nv, model.nv()), ("nu", self.nu, model.nu())]
        {
            if expected != got {
                return Err(SystemError::Model { system: self.name, what, expected, got });
            }
        }
        let sizes = [
            ("action_low", self.nu, self.action_low.len()),
            ("action_high", self.nu, self.action_high.len()),
            ("reset.qpos_center", self.nq, self.reset.qpos_center.len()),
            ("reset.qvel_center", self.nv, self.reset.qvel_center.len()),
        ];
        for (what, expected, got) in sizes {
            if expected != got {
                return Err(SystemError::Model { system: self.name, what, expected, got });
            }
        }
        let obs = self.observation(&self.reset.qpos_center, &self.reset.qvel_center).len();
        if obs != self.obs_size {
            return Err(SystemError::Model {
                system: self.name,
                what: "obs_size",
                expected: obs,
                got: self.obs_size,
            });
        }
        if self.frame_skip == 0 || self.episode_steps == 0 {
            let what = if self.frame_skip == 0 { "frame_skip" } else { "episode_steps" };
            return Err(SystemError::Model { system: self.name, what, expected: 1, got: 0 });
        }
        Ok(model)
    }

    /// The observation of `(qpos, qvel)`.
    pub fn observation(&self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        let mut obs = Vec::with_capacity(self.obs_size);
        (self.observe)(qpos, qvel, &mut obs);
        obs
    }
}
