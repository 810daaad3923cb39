//! Scenes of several obstacle shapes and the planar serial chain of `N` revolute joints that
//! moves among them: kinematics, clearance, sweep bound, joint ranges.
//!
//! This generalises [`crate::arm`] (one 2-link arm, sphere obstacles) and reproduces it bit
//! for bit: a [`ChainGeometry<2>`] from an [`ArmGeometry`](crate::arm::ArmGeometry) has the
//! arm's kinematics, clearance to discs and sweep bound.
//!
//! - Shapes ([`Shape`]): [`Disc`] (a sphere obstacle seen in the plane), [`Capsule`] (a
//!   segment with a radius: a bar, a table's edge), [`HalfPlane`] (a wall, the floor). Each
//!   is checked on construction (`const fn`, so a firmware's scene is checked at compile
//!   time) and gives the signed distance from a link's capsule to it.
//! - [`Scene`]: up to `M` shapes inline ([`MAX_SHAPES`] = 8 by default, [`Scene8`]);
//!   [`Scene::from_obstacles`] maps today's obstacle lists onto scenes.
//! - [`ChainGeometry`]: link lengths and radii; [`chain_trig`] once per pose, then
//!   [`points`](ChainGeometry::points), [`clearance`](ChainGeometry::clearance) (with
//!   [`clearance_nearest`](ChainGeometry::clearance_nearest), which shape and link bind) and
//!   [`sweep_bound`](ChainGeometry::sweep_bound).
//! - [`JointRanges`]: each joint's limits and the pose's [`margin`](JointRanges::margin) to
//!   them, a constraint beside the shapes.
//!
//! Every shape's clearance is 1-Lipschitz in the points of the capsule's axis: if no point of
//! the axis moves by more than `B`, the clearance changes by at most `B` (a distance between
//! sets changes by at most the distance either set moved; `n·p` with `|n| = 1` by at most
//! `|Δp|`). So the one sweep bound of the axes serves every shape, as the bisection of a
//! motion needs.
//!
//! Everything here is allocation-free, `dyn`-free and panic-free; the per-pose functions are
//! `#[inline]`, for the filter's hot path (a clearance per bisection midpoint of every
//! candidate trajectory). NaN in gives NaN out, which callers treat as unsafe.

mod chain;
mod range;
mod set;
mod shape;

pub use chain::{ChainGeometry, ChainTrig, Contact, Nearest, chain_trig};
pub use range::{JointRange, JointRanges};
pub use set::{MAX_SHAPES, Scene, Scene8};
pub use shape::{Capsule, Disc, HalfPlane, Shape, segment_segment_distance};

#[cfg(test)]
mod tests;
