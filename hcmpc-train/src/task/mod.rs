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
    /// What only the ground truth sees: the real capsules' radius and the real obstacles'
    /// positions, when they differ from what the scenario states ([`RealWorld::STATED`]).
    pub real: RealWorld,
}

/// How the real world differs from the one the scenario states (and the controller is told
/// of): the ground truth's clearance, its violations and the pictures use the real one; the
/// scenario's sampling, the observation and the controller keep the stated one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RealWorld {
    /// The real link capsules' radius over [`TaskConfig::capsule_radius`] (1: as stated).
    pub radius_factor: f64,
    /// Where every real obstacle is relative to the scenario's, m (0, 0: where stated).
    pub obstacle_offset: [f64; 2],
}

impl RealWorld {
    /// The world as the scenario states it.
    pub const STATED: Self = Self { radius_factor: 1.0, obstacle_offset: [0.0, 0.0] };

    /// The real obstacles of the stated `obstacles`: each displaced by the offset.
    pub fn obstacles(&self, obstacles: &[Obstacle]) -> Vec<Obstacle> {
        let [dx, dy] = self.obstacle_offset;
        obstacles.iter().map(|o| Obstacle { x: o.x + dx, y: o.y + dy, ..*o }).collect()
    }

    /// The real scenario of the stated `scenario` (goal and start as stated).
    pub fn scenario(&self, scenario: &Scenario) -> Scenario {
        Scenario { obstacles: self.obstacles(&scenario.obstacles), ..scenario.clone() }
    }
}

impl Default for RealWorld {
    fn default() -> Self {
        Self::STATED
    }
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
            real: RealWorld::STATED,
        }
    }
}

impl TaskConfig {
    /// The simulated arm's links with the stated capsule radius: what the scenarios are
    /// drawn with, and the fingertip's kinematics.
    pub fn geometry(&self) -> ArmGeometry {
        ArmGeometry { l1: self.arm.l1, l2: self.arm.l2, capsule_radius: self.capsule_radius }
    }

    /// The real arm's shape as the ground truth's clearance sees it: the simulated arm's
    /// links, the capsules' radius times [`RealWorld::radius_factor`].
    pub fn truth_geometry(&self) -> ArmGeometry {
        ArmGeometry { capsule_radius: self.capsule_radius * self.real.radius_factor, ..self.geometry() }
    }
}

#[cfg(test)]
mod tests;
