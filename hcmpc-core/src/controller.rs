//! One trained controller: everything the weight blob carries.

use crate::arm::ActionBounds;
use crate::arm::ArmGeometry;
use crate::dynamics::LearnedDynamics;
use crate::error::ConfigError;
use crate::policy::{GaussianPolicy, PolicyStd};
use crate::zeroable::Zeroable;

/// The learned model f_θ*, the policy π_φ, and the contract they were trained under.
/// `O`: observation size; `H1, H2`: dynamics hidden sizes; `P1, P2`: policy hidden sizes.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct Controller<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize> {
    /// f_θ*.
    pub dynamics: LearnedDynamics<H1, H2>,
    /// π_φ.
    pub policy: GaussianPolicy<O, P1, P2>,
    /// Σ's standard deviations the policy was trained with (a default for the planner).
    pub policy_std: [f32; 2],
    /// Arm the model was learned on.
    pub geometry: ArmGeometry,
    /// Actuator range.
    pub bounds: ActionBounds,
    /// Control period, s, that one model step spans (Reacher: 0.02).
    pub dt: f32,
}

// SAFETY: every field is Zeroable or plain f32.
unsafe impl<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize> Zeroable
    for Controller<O, H1, H2, P1, P2>
{
}

/// The embedded profile: Reacher13 observation, dynamics 2x64, policy 2x32.
pub type EmbeddedController = Controller<13, 64, 64, 32, 32>;

impl<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>
    Controller<O, H1, H2, P1, P2>
{
    /// Zero weights, Reacher geometry, unit actuator range: storage to load a blob into.
    pub const ZERO: Self = Self {
        dynamics: LearnedDynamics::ZERO,
        policy: GaussianPolicy::ZERO,
        policy_std: [1.0; 2],
        geometry: ArmGeometry::REACHER,
        bounds: ActionBounds::UNIT,
        dt: 0.02,
    };

    /// Every consistency check the planners rely on.
    pub fn check(&self) -> Result<(), ConfigError> {
        if !self.dynamics.is_finite() {
            return Err(ConfigError::Weights);
        }
        self.policy.check()?;
        PolicyStd::new(self.policy_std)?;
        Ok(())
    }
}
