//! One system, stepped: reset, step, the episode's end.

use super::{System, SystemError, Transition};
use crate::engine::{EngineError, MujocoSim};

/// The result of one env step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Vec<f64>,
    /// The step's reward.
    pub reward: f64,
    /// The state is terminal (the system's termination).
    pub terminated: bool,
    /// The episode reached the system's `episode_steps` (both can hold at once, as in
    /// gymnasium's `TimeLimit`).
    pub truncated: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// No state to step from: before the first reset, or after a divergence.
    Unset,
    Running,
    Over,
}

/// A [`System`] with one MuJoCo simulation of its model.
#[derive(Debug)]
pub struct Env {
    system: System,
    sim: MujocoSim,
    dt: f64,
    steps: usize,
    phase: Phase,
    qpos_before: Vec<f64>,
}

impl Env {
    /// Compiles the system's model (checked against the description) and makes its
    /// simulation; `reset` before the first `step`.
    pub fn new(system: System) -> Result<Self, SystemError> {
        let model = system.model()?;
        let sim = MujocoSim::new(&model)?;
        let dt = model.timestep() * system.frame_skip as f64;
        let qpos_before = vec![0.0; system.nq];
        Ok(Self { system, sim, dt, steps: 0, phase: Phase::Unset, qpos_before })
    }

    /// The description.
    pub fn system(&self) -> &System {
        &self.system
    }

    /// One env step's duration, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Env steps since the last reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The current generalized coordinates.
    pub fn qpos(&self) -> &[f64] {
        self.sim.qpos()
    }

    /// The current generalized velocities.
    pub fn qvel(&self) -> &[f64] {
        self.sim.qvel()
    }

    /// The current observation.
    pub fn observation(&self) -> Vec<f64> {
        self.system.observation(self.sim.qpos(), self.sim.qvel())
    }

    /// Starts an episode from the system's reset distribution, drawn from `seed`; returns the
    /// first observation.
    pub fn reset(&mut self, seed: u64) -> Result<Vec<f64>, SystemError> {
        let (qpos, qvel) = self.system.reset.draw(seed);
        self.reset_to(&qpos, &qvel)
    }

    /// Starts an episode from `(qpos, qvel)` (MuJoCo's data reset first: time, controls and the
    /// solver's warm start); returns the first observation. On an error nothing changes.
    pub fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, SystemError> {
        self.sim.reset(qpos, qvel)?;
        self.steps = 0;
        self.phase = Phase::Running;
        Ok(self.observation())
    }

    /// Holds `action` for the system's frame skip. A wrong length, a non-finite entry, a step
    /// before `reset` or after the episode's end is refused before anything runs; a
    /// diverging state is [`SystemError::Diverged`], after which the env needs a `reset`.
    pub fn step(&mut self, action: &[f64]) -> Result<Step, SystemError> {
        match self.phase {
            Phase::Unset => return Err(SystemError::NotReset),
            Phase::Over => return Err(SystemError::EpisodeOver { steps: self.steps }),
            Phase::Running => {}
        }
        if action.len() != self.system.nu {
            return Err(SystemError::ActionLength { expected: self.system.nu, got: action.len() });
        }
        if let Some(index) = action.iter().position(|a| !a.is_finite()) {
            return Err(SystemError::ActionNonFinite { index });
        }
        self.qpos_before.copy_from_slice(self.sim.qpos());
        let step = self.steps + 1;
        match self.sim.step(action, self.system.frame_skip) {
            Ok(()) => {}
            Err(EngineError::Unstable { what, .. }) => {
                self.phase = Phase::Unset;
                return Err(SystemError::Diverged { step, what });
            }
            Err(e) => return Err(e.into()),
        }
        let obs = self.observation();
        let reward = (self.system.reward)(&Transition {
            qpos_before: &self.qpos_before,
            qpos: self.sim.qpos(),
            qvel: self.sim.qvel(),
            action,
            obs: &obs,
            dt: self.dt,
        });
        if !reward.is_finite() {
            self.phase = Phase::Unset;
            return Err(SystemError::Diverged { step, what: "reward" });
        }
        let terminated = (self.system.terminated)(&obs);
        self.steps = step;
        let truncated = step >= self.system.episode_steps;
        if terminated || truncated {
            self.phase = Phase::Over;
        }
        Ok(Step { obs, reward, terminated, truncated })
    }
}
