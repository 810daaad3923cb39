//! The planar arm simulator: gymnasium's Reacher-v5 arm as closed-form f64 equations
//! (see `docs/reacher-physics.md`), matching MuJoCo's `mj_step` to ~1e-7 rad over
//! 200 env steps; and its trajectories as CSV ([`trajectory`], `hcmpc-train simulate`).

mod batch;
mod dynamics;
mod integrate;
mod limit;
mod params;
pub mod parity;
pub mod trajectory;

pub use dynamics::{Arm, ArmState};
pub use params::{ArmParams, ParamError};

#[cfg(test)]
mod tests;
