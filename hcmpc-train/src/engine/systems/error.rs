//! What an environment refuses, named.

use crate::engine::EngineError;
use std::fmt;

/// A description that does not fit its model, an action that does not fit the system, a step
/// out of turn, or a simulation that diverged.
#[derive(Clone, Debug, PartialEq)]
pub enum SystemError {
    /// The engine refused (the model does not compile, a reset state of the wrong length or not
    /// finite).
    Engine(EngineError),
    /// The description and its compiled model disagree.
    Model {
        /// The system.
        system: &'static str,
        /// Which size: `nq`, `nv`, `nu`, `action_low`, `reset.qpos_center`, ...
        what: &'static str,
        /// The size it must have.
        expected: usize,
        /// The size it has.
        got: usize,
    },
    /// An action of the wrong length.
    ActionLength {
        /// The system's `nu`.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A NaN or infinite action entry.
    ActionNonFinite {
        /// Its index.
        index: usize,
    },
    /// `step` before the first `reset`, or after a divergence.
    NotReset,
    /// `step` after the episode ended (terminated or truncated); `reset` first.
    EpisodeOver {
        /// Env steps the episode had.
        steps: usize,
    },
    /// A rail's bounds or settings were refused (the core's reason).
    Rail(hcmpc_core::error::ConfigError),
    /// The state diverged during env step `step` (1-based); `reset` before stepping again.
    Diverged {
        /// The env step.
        step: usize,
        /// What the engine found: `qpos`, `qvel`, `qacc`, or `reward` (a non-finite reward).
        what: &'static str,
    },
}

impl fmt::Display for SystemError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Engine(e) => write!(f, "{e}"),
            Self::Model { system, what, expected, got } => {
                write!(f, "{system}: {what} is {got}, the model needs {expected}")
            }
            Self::ActionLength { expected, got } => {
                write!(f, "action: {got} values, the system has {expected}")
            }
            Self::ActionNonFinite { index } => write!(f, "action[{index}] is not finite"),
            Self::NotReset => write!(f, "step before reset (or after a divergence)"),
            Self::EpisodeOver { steps } => {
                write!(f, "the episode ended after {steps} steps; reset before stepping")
            }
            Self::Rail(e) => write!(f, "rail refused: {e}"),
            Self::Diverged { step, what } => {
                write!(f, "the simulation diverged ({what}) at env step {step}; reset")
            }
        }
    }
}

impl std::error::Error for SystemError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Engine(e) => Some(e),
            _ => None,
        }
    }
}

impl From<EngineError> for SystemError {
    fn from(e: EngineError) -> Self {
        Self::Engine(e)
    }
}
