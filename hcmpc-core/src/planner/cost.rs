//! The trajectory cost C(τ) the shooting planners minimise.

use super::*;

/// C(τ) = Σ_{t'} c(ŝ_{t'+1}, a_{t'}): a cost per predicted step.
pub trait TrajectoryCost {
    /// Cost of reaching `next` with action `a`.
    fn stage(&self, next: &ArmState, a: &Action) -> f32;
}

/// The reaching cost: fingertip-goal distance of every predicted state, plus an optional
/// control cost `w·|a|²` (Reacher's own reward terms, as a cost).
#[derive(Clone, Copy, Debug)]
pub struct ReacherCost {
    geometry: crate::arm::ArmGeometry,
    goal: crate::arm::Point,
    control_weight: f32,
}

impl ReacherCost {
    /// Checked: a goal [`check_goal`](crate::arm::check_goal) accepts (finite, within 1 km), a
    /// finite weight.
    pub fn new(
        geometry: crate::arm::ArmGeometry,
        goal: crate::arm::Point,
        control_weight: f32,
    ) -> Result<Self, StepError> {
        crate::arm::check_goal(goal)?;
        if !control_weight.is_finite() {
            return Err(StepError::Config(ConfigError::Cost));
        }
        Ok(Self { geometry, goal, control_weight })
    }
}

impl TrajectoryCost for ReacherCost {
    #[inline]
    fn stage(&self, next: &ArmState, a: &Action) -> f32 {
        let tip = self.geometry.fingertip(next.q);
        let d = libm::hypotf(tip[0] - self.goal[0], tip[1] - self.goal[1]);
        d + self.control_weight * (a[0] * a[0] + a[1] * a[1])
    }
}
