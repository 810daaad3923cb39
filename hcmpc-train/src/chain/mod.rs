//! Planar serial arms of 1 to [`MAX_LINKS`] revolute joints, described in a TOML file
//! (`docs/arm-description.md`) and simulated with MuJoCo's semantics: the same equations,
//! its RK4, its soft joint limits (several active at once), checked against MuJoCo 3.17.0's
//! `mj_step` through the MJCF model [`mjcf::to_mjcf`] writes (`tests/chain_parity.rs`).
//! The two-link [`crate::sim`] stays Reacher's closed form; its preset here,
//! [`ArmDescription::reacher`], runs the same trajectories to rounding.

// Loops over the first n entries of fixed arrays, indexed as the equations are written.
#![allow(clippy::needless_range_loop)]

mod description;
mod dynamics;
mod integrate;
mod kinematics;
mod limit;
mod linalg;
pub mod mjcf;
pub mod parity;
pub mod urdf;

pub use description::{
    ArmDescription, DEFAULT_SOLIMP, DEFAULT_SOLREF, DescriptionError, HARD_SOLIMP, IMPEDANCE_RANGE, Joint,
    Limit, Link, MAX_LINKS, SoftLimit,
};
pub use dynamics::{Chain, ChainError, ChainState};

#[cfg(test)]
mod tests;
