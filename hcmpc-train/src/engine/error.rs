//! What the engine refuses, named.

use std::fmt;

/// A model that does not load, an input that does not fit the model, or a simulation that
/// diverged.
#[derive(Clone, Debug, PartialEq)]
pub enum EngineError {
    /// The MuJoCo library found at run time is not the version the binding was generated for
    /// (their structs would not agree).
    Version {
        /// `mj_version()` of the loaded library (e.g. 3017000).
        linked: u32,
        /// The version of the binding's headers.
        expected: u32,
    },
    /// MuJoCo did not compile the model.
    Load {
        /// The file, or `<string>` for a model given as text.
        source: String,
        /// MuJoCo's message.
        message: String,
    },
    /// MuJoCo could not allocate the simulation data of a model.
    Alloc,
    /// A slice of the wrong length for the model.
    Length {
        /// Which argument: `qpos`, `qvel`, `ctrl`.
        field: &'static str,
        /// The model's size (`nq`, `nv`, `nu`).
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A NaN or infinite input.
    NonFinite {
        /// Which argument.
        field: &'static str,
        /// Its first non-finite element.
        index: usize,
    },
    /// `step` with a frame skip of 0.
    FrameSkip,
    /// The state diverged during a step: MuJoCo found a NaN or a value above its limit (1e10)
    /// and reset the simulation to the model's initial state, or the state is not finite.
    /// `reset` before stepping again.
    Unstable {
        /// The integrator step, within the call, that diverged (0-based).
        substep: usize,
        /// What diverged: `qpos`, `qvel` or `qacc`.
        what: &'static str,
    },
}

impl fmt::Display for EngineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Version { linked, expected } => write!(
                f,
                "MuJoCo library version {linked} loaded, the binding needs {expected} (docs/mujoco.md)"
            ),
            Self::Load { source, message } => write!(f, "{source}: MuJoCo: {message}"),
            Self::Alloc => write!(f, "MuJoCo could not allocate the simulation data"),
            Self::Length { field, expected, got } => {
                write!(f, "{field}: {got} values, the model has {expected}")
            }
            Self::NonFinite { field, index } => write!(f, "{field}[{index}] is not finite"),
            Self::FrameSkip => write!(f, "frame_skip must be at least 1"),
            Self::Unstable { substep, what } => write!(
                f,
                "simulation diverged ({what} not finite or beyond MuJoCo's limit) at integrator step \
                 {substep}; MuJoCo reset the state"
            ),
        }
    }
}

impl std::error::Error for EngineError {}
