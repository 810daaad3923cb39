//! The mathematics of TRPO (Schulman et al. 2015) as the thesis uses it (2.2.3.1, eq. 2.14),
//! independent of any network: vectors are flat parameter vectors, the policy enters through
//! closures (surrogate, KL, Fisher-vector product).
//!
//! * [`cg`]: conjugate gradient on Fisher-vector products, `F x = g`.
//! * [`natural_step`]: the natural-gradient step scaled to the KL bound δ_TRPO, then a
//!   backtracking line search that accepts only an improving step inside the trust region.
//! * [`gae`]: discounted returns and generalized advantage estimates.
//! * [`baseline`]: rllab's linear feature baseline (the thesis' generation of code used it).
//! * [`gaussian`]: log-density and KL of diagonal Gaussians; for a Gaussian policy with fixed
//!   Σ, F = Jᵀ Σ⁻¹ J with J the Jacobian of the mean, so no second derivative is needed.

// `!(x > 0.0)` is meant to be true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod baseline;
pub mod cg;
pub mod gae;
pub mod gaussian;
mod step;

pub use step::{LineSearch, StepOutcome, TrustRegion, natural_step};

/// `a · b`.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
