//! The planners: one call per control step, caller-owned fixed-size workspace.
//!
//! * [`RandomShooting`] (stage 1, eq. 2.6-2.7): K uniform random action sequences over H,
//!   rolled out through f_θ, scored by a [`TrajectoryCost`]; the first action of the argmin.
//! * [`SafeSampler`] (stage 3, eq. 2.10-2.13, Alg. 2 lines 6-23): K trajectories sampled from
//!   the Gaussian policy through f_θ*, filtered by G(τ) with the boundary layer, one safe one
//!   chosen uniformly at random; up to N_r resampling rounds; otherwise
//!   [`Status::NoSafeTrajectory`] and the [`brake`] fallback.
//!
//! # Random streams
//! Each control round draws one `u64` from the caller's generator; candidate `j` then runs
//! its own xoshiro256++ seeded from it and `j`. So what a candidate samples does not depend
//! on how candidates are grouped into SIMD blocks ([`LANES`] differs per target), and the
//! same seed gives the same decisions on the desktop and on the controller.
//!
//! # Exploration with π_primary
//! With probability ρ a candidate's **whole trajectory** is drawn from π_primary instead of
//! π_TRPO (per trajectory, not per action: each imagined trajectory is then a coherent
//! rollout of one policy, so its safety verdict speaks for a plan that policy would follow,
//! and the applied action is a draw from the mixture ρ·π_primary + (1−ρ)·π_TRPO conditioned
//! on safety).
//!
//! # Ensembles
//! [`SafeSampler::step_ensemble`] also checks every trajectory under further models (an
//! ensemble, Kurutach et al. 2018; the thesis' future work): the candidate's action sequence,
//! proposed closed-loop through the controller's own f_θ*, is replayed open-loop through each
//! member, and the candidate is safe only if G(τ) = 0 under f_θ* **and** every member. A
//! member's check is skipped once a candidate is rejected. With no members it is
//! [`SafeSampler::step`], bit for bit.
//!
//! # Lazy evaluation
//! Choosing uniformly among the safe members of K i.i.d. candidates gives the same
//! distribution as taking a uniformly chosen safe member of the first chunk of a lazily
//! generated i.i.d. stream that has one (both are "a candidate conditioned on being safe"),
//! and failing after K·(N_r+1) candidates fails with the same probability
//! (1 − p)^{K(N_r+1)}. [`Evaluation::Lazy`] generates [`LAZY_CHUNK`] candidates at a time and
//! stops at the first chunk with a safe one: far less work in open space, the same hard worst
//! case. The chunk size is a constant (a multiple of every target's `LANES`), so lazy
//! decisions do not depend on the target either.

use crate::arm::Action;
use crate::arm::{ActionBounds, Task};
use crate::arm::{ArmState, Trig, min_nan, trig, trig_block};
use crate::controller::Controller;
use crate::dynamics::{LearnedDynamics, Model};
use crate::error::{ConfigError, StepError};
use crate::mlp::LANES;
use crate::plant::PlantBounds;
use crate::policy::{GaussianPolicy, MeanPolicy, PolicyStd, gaussian_from};
use crate::rng::{ControlRng, Rng, SeedableRng, below, bernoulli, normal_pairs};
use crate::safety::{BoundaryLayer, SafetyFilter, StopBox, SweepConfig, Verdict};
use crate::zeroable::Zeroable;

/// Candidates generated per lazy chunk.
pub const LAZY_CHUNK: usize = 32;

/// The brake tail's checks per step, in trajectories' worth of the sweep's `max_checks`
/// (the deployed mode: 32 × 32 clearance evaluations at most).
pub const TAIL_BUDGET_CHUNKS: u32 = 32;
const _: () = assert!(LAZY_CHUNK.is_multiple_of(LANES));

mod backup;
mod cost;
mod decision;
mod rollouts;
mod sampler;
mod shooting;
#[cfg(test)]
mod tests;

pub use backup::*;
pub use cost::*;
pub use decision::*;
pub use rollouts::*;
pub use sampler::*;
pub use shooting::*;
