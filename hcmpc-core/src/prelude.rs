//! What firmware needs for the deployed mode, in one `use`:
//!
//! ```
//! use hcmpc_core::prelude::*;
//! # fn main() -> Result<(), Error> {
//! # let mut controller = Box::new(EmbeddedController::ZERO);
//! # controller.geometry = ArmGeometry::REACHER;
//! # controller.dt = 0.02;
//! # controller.policy.obs = hcmpc_core::policy::ObservationKind::Reacher13;
//! let mut supervisor = Supervisor::<10>::new(SHIPPED.config, &controller, 1)?;  // once
//! let mut workspace = Box::new(Rollouts::<128, 10>::ZERO);
//! let obstacles = [Obstacle::new([0.1, 0.1], 0.02)?];
//! let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
//! let state = ArmState::from_array([-1.0, 0.5, 0.0, 0.0]);
//! let decided = supervisor.step(&controller, &state, &task, &mut workspace)?;  // every period
//! assert!(decided.action.iter().all(|a| (-1.0..=1.0).contains(a)));
//! supervisor.reset();                                                           // new episode
//! # Ok(())
//! # }
//! ```

pub use crate::arm::{Action, ArmGeometry, ArmState, Obstacle, Task};
pub use crate::blob::{BlobError, BlobView};
pub use crate::controller::{Controller, EmbeddedController};
pub use crate::error::{ConfigError, DeployError, Error, StepError};
pub use crate::planner::Rollouts;
pub use crate::plant::PlantBounds;
pub use crate::policy::PolicyStd;
pub use crate::preset::{Preset, SHIPPED};
pub use crate::safety::BoundaryLayer;
pub use crate::supervisor::{DeployConfig, Mode, Supervised, Supervisor};
