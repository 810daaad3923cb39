//! The constraint function G(τ) (eq. 2.12) with the boundary layer δ (2.2.3.3, fig. 2.6),
//! made conservative over the whole motion, not only at the predicted samples, and, with
//! plant bounds, over the real arm's motion.
//!
//! # What is checked
//! The thesis sums g over ŝ_{t+1} … ŝ_{t+H−1}; here **every one of the H predicted states**
//! ŝ_{t+1} … ŝ_{t+H} is checked (the last one too: it is as much a prediction as the others),
//! and so is the motion between consecutive states, starting at the measured s_t.
//!
//! # Guarantee about the prediction
//! Let c(q) be the arm's signed clearance ([`ArmGeometry::clearance`], exact for joint angles
//! of any finite size). A trajectory is accepted only if
//! 1. every predicted state is finite and has c(ŝ_{t+i}) ≥ δ_i, and
//! 2. along the motion from ŝ_{t+i−1} to ŝ_{t+i}, the configuration at fraction λ has
//!    c ≥ (1 − λ)·δ_{i−1} + λ·δ_i, and
//! 3. the first motion, out of the measured s_t: an arm **outside** the layer
//!    (c(s_t) ≥ δ_1) is held to δ_1 throughout, so it is never accepted into the layer; an
//!    arm that model mismatch pushed **inside** may only leave: its first motion keeps
//!    c ≥ max(0, c(s_t) − tol) and its first predicted state must be outside (rule 1),
//!
//! where δ_i is the [`BoundaryLayer`]'s δ for horizon step i (one δ for all, by default: then
//! every requirement above is simply δ), each up to f32 rounding, covered by a slack of
//! [`FP_SLACK`] per metre of the scene's extent (at least [`FP_SLACK`]; see
//! [`SafetyFilter::slack`]). Without plant bounds "the motion" is the joint-space straight
//! line between the samples (the thesis' filter). The motion check uses the Lipschitz bound
//! B = L1·(l1+l2) + L2·l2 for joint path lengths L ([`ArmGeometry::sweep_bound`]): on a piece
//! with end clearances c_a, c_b, every configuration has c ≥ (c_a + c_b − B)/2. A piece whose
//! bound is short of the requirement is bisected (new checked configurations) until it is
//! certified, or until B/2 ≤ `tol` (then it is rejected), or the trajectory's budget of extra
//! checks is spent (rejected). So the filter rejects every trajectory whose swept clearance
//! is < δ and, given the checks it needs, accepts every one whose swept clearance is
//! ≥ δ + tol (a spent budget refuses: fewer plans, never a weaker certificate); in between it may do
//! either (with a per-step layer, the margin for acceptance also includes the change
//! |δ_i − δ_{i−1}| across the last bisected interval). Nothing is ever accepted on a NaN.
//!
//! With [`SweepConfig::second_order`] a piece (or stop-box cell) the Lipschitz bound leaves
//! open is tried with a bound of second order before it is split: each link–obstacle distance
//! is convex in the obstacle's position in the link's frame, so one evaluation of every such
//! distance and its joint-space gradient at the piece's ends bounds the clearance below by two
//! parabolas whose error shrinks with the square of the piece (the derivation is with
//! `Jet`, below). Every such evaluation counts as a check; the piece is then split where that
//! bound is smallest (within its middle half), so a motion that dips below the requirement
//! meets a failing sample early. The same guarantees hold; a piece is still rejected only when
//! both bounds fail at the resolution, at the depth limit, or out of checks.
//!
//! # Guarantee about the arm ([`SafetyFilter::with_plant`])
//! The real arm does not move on the straight line between the samples: within a period it
//! accelerates by up to a few hundred rad/s², which bends its path by up to A·dt²/8 ≈ 0.01 rad
//! (mm at the fingertip) away from the chord. With [`PlantBounds`]:
//! * **Curved motion.** Each motion is checked along the parabola through both samples whose
//!   curvature is the mean acceleration the predicted velocities imply, ā = (q̇_b − q̇_a)/dt.
//!   The real path's error against it vanishes at both ends and its second derivative is
//!   q̈ − ā, at most the acceleration's spread W over the period, so the real path lies in a
//!   tube of half-width W·dt²/8 ([`PlantBounds::tube`]); the tube's clearance cost
//!   B(tube)·4u(1−u) is added to the requirement along the motion. Away from joint 2's limit
//!   W comes from how fast the acceleration can change under a held action (damping,
//!   Coriolis, inertia: a few rad/s², a tube of 0.1–0.5 mm); near the limit, whose reaction
//!   switches on abruptly, W is twice the largest acceleration there (a wide tube: fast
//!   motions into the limit next to an obstacle are refused).
//! * **A stop box after the plan.** The last predicted state must have its [`StopBox`] clear
//!   of the layer: the joint box that holds the path of the brake `a = clip(−gain·q̇)` until
//!   rest, under the bounds ([`stop_box`]; joint 2's soft limit included). So every accepted
//!   plan ends in a state from which the arm can be stopped safely.
//!
//! If the arm moves within the plant bounds and the model predicts the sampled states
//! exactly, an accepted plan keeps the **arm's** clearance ≥ δ along its real path, and the
//! brake after it keeps it ≥ δ until rest. Model error at the samples is what δ is sized for;
//! [`crate::supervisor`] monitors it. [`SafetyFilter::admits`] is the same argument without
//! any model: one period under a given action, then the brake.

use crate::arm::{ArmGeometry, ArmState, Obstacle, Point, Trig, min_nan, reduced_pose, segment_closest};
use crate::error::ConfigError;
use crate::plant::{Law, PlantBounds};

#[cfg(test)]
mod brake_tube_tests;
mod filter;
mod jet;
mod layer;
mod motion;
mod stop;
#[cfg(test)]
mod tests;

pub use jet::MAX_JET_OBSTACLES;
pub use layer::{BoundaryLayer, SweepConfig};
use motion::*;
use stop::*;
pub use stop::{MAX_BOX_DEPTH, StopBox, stop_box};
pub(crate) use stop::{angle_diff, limit_aware_stop};

/// Slack (m) per metre of scene extent added to every requirement, to cover f32 rounding of
/// the clearance and of the sweep bound (sums of a few products of the scene's magnitudes).
/// Reacher's scene (extent < 1 m) gets exactly this.
pub const FP_SLACK: f32 = 2e-6;

/// Deepest bisection of one interval (2^12 pieces).
pub const MAX_DEPTH: usize = 12;

/// Most horizon steps a [`BoundaryLayer`] can give their own δ.
pub const MAX_LAYER_STEPS: usize = 32;

/// Per-trajectory result of the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Verdict {
    /// G(τ) = 0 and every motion certified (and, with plant bounds, the stop box too).
    pub safe: bool,
    /// Minimum clearance over the predicted states checked (all of them when safe; up to
    /// the first failure otherwise). NaN when a non-finite state was met.
    pub min_clearance: f32,
    /// Clearance evaluations spent beyond the predicted states (bisection midpoints, boxes).
    pub sweep_checks: u32,
    /// With plant bounds: the stop box certified around the last predicted state (zero
    /// half-widths without plant bounds, ∞ when it was not certified).
    pub stop: StopBox,
    /// Predicted states whose clearance and motion from the state before were certified
    /// (all of them when safe): the longest prefix a plan cut short could be certified on
    /// (the brake tail, `planner`), checked again as a plan of its own.
    pub passed: u32,
}

/// What the filter needs of the plant to certify the real arm, not only the prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plant {
    bounds: PlantBounds,
    brake_gain: f32,
}

/// G(τ) over a trajectory with a boundary layer, for a fixed set of obstacles.
#[derive(Clone, Copy, Debug)]
pub struct SafetyFilter<'a> {
    geometry: ArmGeometry,
    obstacles: &'a [Obstacle],
    layer: BoundaryLayer,
    sweep: SweepConfig,
    slack: f32,
    /// Added to every requirement, but not to the test of whether the start is outside the
    /// layer (see [`SafetyFilter::with_margin`]).
    margin: f32,
    plant: Option<Plant>,
    /// A candidate plan is also held to [`admits_brake_tube`](Self::admits_brake_tube) of
    /// its first action ([`with_shield`](Self::with_shield)).
    shield: bool,
}
