//! The MuJoCo systems the trainer learns on besides the arm: each a [`System`] (what the system
//! is, as data: its MJCF model, frame skip, sizes, action range, observation, reward,
//! termination, reset distribution and episode length) and an [`Env`] that steps one.
//!
//! * [`inverted_pendulum`]: gymnasium 1.4.0's InvertedPendulum-v5;
//! * [`half_cheetah`]: gymnasium 1.4.0's HalfCheetah-v5;
//! * [`cartpole_swingup`]: dm_control 1.0.54's `cartpole.swingup`, the pole free to turn and
//!   the rail's half length a field of the description;
//! * [`CartPoleRail`]: the cart-pole's cart kept on a rail by the core's rail shield, its
//!   plant bounds derived from the compiled model.
//!
//! Their definitions, sources and checks: `docs/systems.md`.
//!
//! ```no_run
//! # use hcmpc_train::engine::systems::{Env, half_cheetah};
//! # fn main() -> Result<(), hcmpc_train::engine::systems::SystemError> {
//! let mut env = Env::new(half_cheetah())?;
//! let obs = env.reset(7)?; // qpos[1..], qvel after the seeded reset noise
//! let step = env.step(&[0.1, -0.2, 0.3, 0.0, 0.5, -1.0])?;
//! println!("{obs:?} {} {} {}", step.reward, step.terminated, step.truncated);
//! # Ok(())
//! # }
//! ```

mod cartpole;
mod cheetah;
mod draw;
mod env;
mod error;
mod pendulum;
mod rail;
mod spec;
mod tolerance;

pub use cartpole::{SWINGUP_RAIL_HALF_LENGTH, cartpole_swingup, swingup_reward};
pub use cheetah::half_cheetah;
pub use draw::{Noise, Reset, SplitMix64};
pub use env::{Env, Step};
pub use error::SystemError;
pub use pendulum::inverted_pendulum;
pub use rail::{CartPoleRail, PlanConstraint, RailSettings};
pub use spec::{ObserveFn, RewardFn, System, TerminatedFn, Transition};
pub use tolerance::{Sigmoid, Tolerance, ToleranceError};
