//! The core's controllers on the simulated arm, as the trainer runs them: the deployed mode's
//! settings (`hcmpc_core::supervisor`, the mode the firmware ships: [`Settings`],
//! [`supervisor`]), the planners' cost ([`cost`]), episodes acting through the core
//! ([`episodes`]), the export of the trained networks into the core ([`export`]), and held-out
//! episodes in the deployed mode, scored ([`play`]: what stage 3's selection and `evaluate`
//! judge by). The decisions are the core's; this module only chooses their settings and moves
//! states between the simulator and the core.

pub mod cost;
pub mod episodes;
pub mod export;
pub mod play;
mod settings;

pub use settings::{Deployed, Settings, TRAINING_MONITOR, budget_for, evaluation_monitor, mark, supervisor};
