//! MuJoCo itself (feature `mujoco`): any MJCF model loaded and stepped by the engine, through
//! the `mujoco-rs` binding of its C library (MuJoCo 3.17.0; install and linking:
//! `docs/mujoco.md`). The closed-form arm of [`crate::sim`] is the Reacher; this is how the
//! trainer runs systems that have no closed form (a cart-pole, a half-cheetah).
//!
//! [`MujocoModel`] is a compiled model, [`MujocoSim`] one simulation of it. Every size is
//! checked against the model and every input for finiteness before it reaches the engine, and
//! MuJoCo's own detection of a diverging simulation (which resets the state silently) comes back
//! as [`EngineError::Unstable`]: nothing here panics or aborts on bad input.
//!
//! ```no_run
//! # use hcmpc_train::engine::{MujocoModel, MujocoSim};
//! # fn main() -> Result<(), hcmpc_train::engine::EngineError> {
//! let model = MujocoModel::from_xml_file("hcmpc-train/models/reacher.xml")?;
//! let mut sim = MujocoSim::new(&model)?;
//! sim.reset(&[0.5, -1.0], &[0.0, 0.0])?;
//! sim.step(&[0.3, -0.2], 2)?; // one Reacher-v5 env step: 2 RK4 steps of 10 ms
//! println!("{:?} {:?}", sim.qpos(), sim.qvel());
//! # Ok(())
//! # }
//! ```

mod error;
mod sim;
pub mod systems;

pub use error::EngineError;
pub use sim::{Inertial, MUJOCO_VERSION, MujocoModel, MujocoSim};
