//! Typed errors. Every fallible entry point of the core returns one of these; nothing panics.

/// Why a configuration, a parameter set or an input was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    /// `k` is zero or above the workspace's capacity `K`.
    Candidates,
    /// `h` is zero or above the workspace's capacity `H`.
    Horizon,
    /// The boundary layer δ is negative or not finite.
    BoundaryLayer,
    /// The sweep tolerance is not finite and positive.
    SweepTolerance,
    /// The exploration probability ρ is outside [0, 1].
    ExplorationProbability,
    /// A policy standard deviation is not finite and positive.
    PolicyStd,
    /// The actuator range is empty or not finite.
    ActionBounds,
    /// Link lengths or capsule radius are not finite and positive.
    Geometry,
    /// An obstacle has a non-finite centre or a negative / non-finite radius.
    Obstacle,
    /// More obstacles than the fixed capacity.
    TooManyObstacles,
    /// A normalizer has a non-finite mean, a negative or non-finite std, or ε <= 0.
    Normalizer,
    /// A weight or bias is not finite.
    Weights,
    /// The observation layout does not have the policy's input size.
    ObservationSize,
    /// A cost weight is not finite.
    Cost,
    /// The brake gain of the fallback is negative or not finite, or (with plant bounds)
    /// one whose braking the bounds cannot certify.
    BrakeGain,
    /// Plant bounds with a non-finite, negative or out-of-range value.
    PlantBounds,
    /// A deployment setting was refused; the [`DeployError`] says which.
    Deployment(DeployError),
    /// The controller's arm geometry is not the one expected: the blob's is not the arm the
    /// firmware loads for, or a step's controller is not of the arm its supervisor serves.
    GeometryMismatch,
    /// A shape of a scene was refused; the [`ShapeError`] says which field.
    Shape(ShapeError),
    /// More shapes than the scene's fixed capacity.
    TooManyShapes,
    /// A link of a planar chain has a length not finite and in (0, 100) m, or a capsule
    /// radius not finite and in [0, 100) m; `link` is the first such link (0 is the one at the
    /// base). A chain of no link is refused with `link` 0.
    ChainLink {
        /// The first refused link.
        link: usize,
    },
    /// A joint range has a NaN bound or `lo >= hi`; `joint` is the first such joint.
    JointRange {
        /// The first refused joint.
        joint: usize,
    },
    /// A system model's input feature names a state or action component beyond the system's
    /// size; `index` is the first such feature.
    Feature {
        /// The first refused feature.
        index: usize,
    },
    /// A rail's half length less its layer is not finite or shorter than its plant bounds'
    /// smallest invariant set ([`crate::system::Rail`]).
    Rail,
}

/// Which condition of the deployed mode ([`crate::supervisor::Supervisor`]) a configuration
/// failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DeployError {
    /// The sampler has no plant bounds: the deployed mode certifies the real arm, and needs them.
    NoPlantBounds,
    /// The sampler's horizon is above the supervisor's capacity `H`, or `H` above 255.
    Horizon,
    /// The candidate budget is not a positive multiple of [`crate::planner::LAZY_CHUNK`], or,
    /// with the rescue, below two chunks.
    Budget,
    /// Safe MPC's K is above the candidate budget.
    ShootingCandidates,
    /// A monitor tolerance, or the widening of the layer, is negative or not finite.
    Monitor,
    /// The out-of-bounds rule's window is not in 1 … 32, its count of degraded steps above the
    /// window, or its response margin negative or NaN.
    OutOfBoundsRule,
    /// A sensing error is negative, not finite, or 1 (rad or m) or more.
    Sensing,
    /// The controller's control period differs, bit for bit, from the plant bounds' period
    /// (at construction), or from the period of the controller the supervisor was built with
    /// (at a step).
    Period,
    /// The sampler's ρ, resampling rounds or evaluation are not 0, 0 and lazy: the deployed
    /// mode never explores, derives its rounds from the budget and evaluates lazily.
    SamplerSettings,
    /// The boundary layer shrinks along the horizon: recursive feasibility needs δ_{i+1} ≥ δ_i.
    LayerSchedule,
}

impl core::fmt::Display for DeployError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            DeployError::NoPlantBounds => "the sampler has no plant bounds",
            DeployError::Horizon => "the horizon is above the supervisor's capacity H (or H above 255)",
            DeployError::Budget => {
                "the candidate budget is not a positive multiple of the lazy chunk (two chunks with the rescue)"
            }
            DeployError::ShootingCandidates => "safe MPC's candidate count is above the budget",
            DeployError::Monitor => "a monitor tolerance or the layer's widening is negative or not finite",
            DeployError::OutOfBoundsRule => {
                "the out-of-bounds rule's window, degraded count or response margin is out of range"
            }
            DeployError::Sensing => "a sensing error is negative, not finite, or 1 or more",
            DeployError::Period => "the controller's period differs from the plant bounds' period",
            DeployError::SamplerSettings => {
                "rho, resampling rounds or evaluation differ from the deployed mode's (0, 0, lazy)"
            }
            DeployError::LayerSchedule => "the boundary layer shrinks along the horizon",
        })
    }
}

/// Why a control step did not run. The planner never returns an action with these:
/// the caller must apply its own safe reaction (or [`crate::planner::brake`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StepError {
    /// The measured state has a NaN or infinite component.
    NonFiniteState,
    /// A joint angle of the measured state is beyond [`crate::arm::MAX_ANGLE`] (4096 rad):
    /// a sensor fault, not a pose.
    StateOutOfRange,
    /// The goal has a NaN or infinite component.
    NonFiniteGoal,
    /// A goal coordinate is [`crate::arm::MAX_COORD`] (1 km) or more from the arm's base, the
    /// bound of an obstacle's centre: far beyond any arm's reach, and from about 1e36 m on
    /// the H-step sums of fingertip distances overflow to ∞, so that every plan looks alike.
    GoalOutOfRange,
    /// The planner configuration was refused.
    Config(ConfigError),
}

impl From<ConfigError> for StepError {
    fn from(e: ConfigError) -> Self {
        StepError::Config(e)
    }
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let s = match self {
            ConfigError::Candidates => "candidate count k is 0 or above the workspace capacity",
            ConfigError::Horizon => "horizon h is 0 or above the workspace capacity",
            ConfigError::BoundaryLayer => "boundary layer delta is negative or not finite",
            ConfigError::SweepTolerance => "sweep tolerance is not finite and positive",
            ConfigError::ExplorationProbability => "exploration probability rho is not in [0, 1]",
            ConfigError::PolicyStd => "policy standard deviation is not finite and positive",
            ConfigError::ActionBounds => "actuator range is empty or not finite",
            ConfigError::Geometry => "arm link lengths or radius are not finite and positive",
            ConfigError::Obstacle => "obstacle centre or radius is not finite, or radius < 0",
            ConfigError::TooManyObstacles => "more obstacles than the fixed capacity",
            ConfigError::Normalizer => "normalizer mean/std not finite, std < 0 or eps <= 0",
            ConfigError::Weights => "a network weight or bias is not finite",
            ConfigError::ObservationSize => "observation layout size differs from policy input",
            ConfigError::Cost => "a cost weight is not finite",
            ConfigError::BrakeGain => {
                "brake gain is negative, not finite, or not certifiable under the plant bounds"
            }
            ConfigError::PlantBounds => "plant bounds have a non-finite, negative or out-of-range value",
            ConfigError::Deployment(e) => return write!(f, "deployment settings refused: {e}"),
            ConfigError::GeometryMismatch => "arm geometry differs from the one expected",
            ConfigError::Shape(e) => return write!(f, "scene shape refused: {e}"),
            ConfigError::TooManyShapes => "more shapes than the scene's fixed capacity",
            ConfigError::ChainLink { link } => {
                return write!(
                    f,
                    "chain link {link}: length not finite and in (0, 100) m, or radius not finite and in [0, 100) m"
                );
            }
            ConfigError::JointRange { joint } => {
                return write!(f, "joint {joint}: range bound is NaN or lo >= hi");
            }
            ConfigError::Rail => "rail half length less the layer is shorter than its plant bounds allow",
            ConfigError::Feature { index } => {
                return write!(
                    f,
                    "feature {index} names a state or action component beyond the system's size"
                );
            }
        };
        f.write_str(s)
    }
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::NonFiniteState => f.write_str("measured state is not finite"),
            StepError::StateOutOfRange => f.write_str("a joint angle is beyond 4096 rad"),
            StepError::NonFiniteGoal => f.write_str("goal is not finite"),
            StepError::GoalOutOfRange => f.write_str("goal is 1 km or more from the arm's base"),
            StepError::Config(e) => write!(f, "configuration refused: {e}"),
        }
    }
}

impl core::error::Error for ConfigError {}
impl core::error::Error for StepError {}
impl core::error::Error for DeployError {}

/// Any error of the core: what firmware code that uses `?` across the blob, the configuration
/// and the step returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Error {
    /// A weight blob was refused.
    Blob(crate::blob::BlobError),
    /// A configuration or a parameter was refused.
    Config(ConfigError),
    /// A control step did not run.
    Step(StepError),
}

impl From<crate::blob::BlobError> for Error {
    fn from(e: crate::blob::BlobError) -> Self {
        Error::Blob(e)
    }
}

impl From<ConfigError> for Error {
    fn from(e: ConfigError) -> Self {
        Error::Config(e)
    }
}

impl From<StepError> for Error {
    fn from(e: StepError) -> Self {
        Error::Step(e)
    }
}

impl From<DeployError> for ConfigError {
    fn from(e: DeployError) -> Self {
        ConfigError::Deployment(e)
    }
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Blob(e) => write!(f, "weight blob refused: {e}"),
            Error::Config(e) => write!(f, "configuration refused: {e}"),
            Error::Step(e) => write!(f, "control step refused: {e}"),
        }
    }
}

impl core::error::Error for Error {}

/// Which field of a scene's shape ([`crate::scene::Shape`]) was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ShapeError {
    /// A disc's centre is not finite or a coordinate is [`crate::arm::MAX_COORD`] (1 km) or more.
    DiscCentre,
    /// A disc's radius is not finite and in [0, 1000) m.
    DiscRadius,
    /// A capsule's end is not finite or a coordinate is 1 km or more.
    CapsuleEnd,
    /// A capsule's radius is not finite and in [0, 1000) m.
    CapsuleRadius,
    /// A half-plane's normal is not finite or its length differs from 1 by more than
    /// [`crate::scene::HalfPlane::NORMAL_TOLERANCE`] (a zero normal among them).
    HalfPlaneNormal,
    /// A half-plane's offset is not finite or is 1 km or more.
    HalfPlaneOffset,
}

impl core::fmt::Display for ShapeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ShapeError::DiscCentre => "disc centre is not finite or 1 km or more from the base",
            ShapeError::DiscRadius => "disc radius is not finite and in [0, 1000) m",
            ShapeError::CapsuleEnd => "capsule end is not finite or 1 km or more from the base",
            ShapeError::CapsuleRadius => "capsule radius is not finite and in [0, 1000) m",
            ShapeError::HalfPlaneNormal => "half-plane normal is not finite or not of unit length",
            ShapeError::HalfPlaneOffset => "half-plane offset is not finite or 1 km or more",
        })
    }
}

impl core::error::Error for ShapeError {}
