//! The constrained reaching task of the thesis (chapter 3, appendix A.1): reach a goal with
//! the arm's fingertip without touching circular obstacles, 50 steps per episode.

mod env;
pub mod geometry;
pub mod observation;
pub mod reward;
pub mod scenario;
pub mod sweep;

pub use env::{ReachEnv, Safety, Step};
pub use geometry::{ArmGeometry, Obstacle};
pub use observation::{Observation, REACHER_OBS_DIM};
pub use reward::{RewardParams, RewardTerms};
pub use scenario::{Scenario, ScenarioKind, ScenarioParams};

use crate::sim::ArmParams;

/// Everything that defines the task; the defaults are the thesis' setting on Reacher-v5.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskConfig {
    /// The simulated (true) arm.
    pub arm: ArmParams,
    /// Radius of both link capsules, m (Reacher-v5: 0.01).
    pub capsule_radius: f64,
    /// Fixed (fig. 3.1) or random goals and obstacles.
    pub scenario: ScenarioKind,
    /// Bounds of the random scenario.
    pub scenario_params: ScenarioParams,
    /// Steps per episode (Reacher-v5: 50).
    pub episode_len: usize,
    /// Boundary layer δ, m: a clearance below it is a boundary violation (thesis: 0.003).
    pub delta: f64,
    /// Continuous-check tolerance, m: the reported minimum clearance `c` of a step is never
    /// below the exact one and at most `sweep_tol + 5% of c` above it (see [`sweep`]).
    pub sweep_tol: f64,
    /// The reward's terms and weights.
    pub reward: RewardParams,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            arm: ArmParams::default(),
            capsule_radius: 0.01,
            scenario: ScenarioKind::Fixed,
            scenario_params: ScenarioParams::default(),
            episode_len: 50,
            delta: 0.003,
            sweep_tol: 1e-4,
            reward: RewardParams::default(),
        }
    }
}

impl TaskConfig {
    /// The arm's shape as the constraint sees it.
    pub fn geometry(&self) -> ArmGeometry {
        ArmGeometry { l1: self.arm.l1, l2: self.arm.l2, capsule_radius: self.capsule_radius }
    }
}

#[cfg(test)]
mod tests;
