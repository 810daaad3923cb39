//! Systems of any size: a learned model of `S` state components driven by `A` actions, and
//! random-shooting MPC over it (Alg. 1's π_MPC, eq. 2.6-2.7), for the systems the arm's
//! fixed layout does not describe (a cart-pole, a half-cheetah, a user's MJCF model).
//!
//! Read bottom-up:
//! * [`features`]: which numbers the model sees, as data ([`Feature`], [`FeatureMap`]): a
//!   state component as it is, an angle as its cosine and sine, an action. A component no
//!   feature names (a cheetah's forward position, which the dynamics do not depend on) is
//!   still predicted, never an input.
//! * [`model`]: [`SystemModel`], and f_θ for such a system ([`DeltaModel`]): the same
//!   normalized-delta MLP as the arm's (eq. 2.2-2.4), its layout given by a `FeatureMap`.
//! * [`shooting`]: [`RandomShooting`], K uniform action sequences over H steps through the
//!   model, scored by a [`StageCost`], optionally kept within a [`Constraint`] on the
//!   predicted states; the first action of the cheapest one.
//! * [`imagined`]: Alg. 2's filter, [`ImaginedFilter`]: K trajectories a Gaussian policy
//!   ([`SystemPolicy`], [`PolicyNet`]) draws through the model, the first that stays within
//!   the [`Constraint`] applied, N_r new sets when none does.
//! * [`rail`]: a cart kept on its rail whatever the plan proposes ([`Rail`]): a robust
//!   control invariant set under plant bounds, proved in its documentation, and the shield
//!   that applies a proposal only when its period stays in it.
//!
//! Everything is allocation-free and fixed-size; a step refuses a non-finite state or an
//! invalid model with a [`StepError`](crate::error::StepError). The planner's choice does not
//! depend on the SIMD width: every candidate has its own generator, and the block kernel
//! gives the single-input kernel's bits (`crate::mlp`'s arithmetic contract).

pub mod features;
pub mod imagined;
pub mod model;
pub mod rail;
pub mod shooting;

#[cfg(test)]
mod imagined_tests;
#[cfg(test)]
mod rail_tests;
#[cfg(test)]
mod tests;

pub use features::{Feature, FeatureMap};
pub use imagined::{
    ImaginedConfig, ImaginedDecision, ImaginedFilter, ImaginedStatus, PolicyNet, SystemPolicy,
};
pub use model::{DeltaModel, SystemModel};
pub use rail::{Rail, RailConfig, RailConstraint, RailDecision, RailPlant, RailStatus};
pub use shooting::{
    Constraint, RandomShooting, ShootingConfig, ShootingDecision, StageCost, Unconstrained, candidate_rng,
};
