//! Physical parameters of the planar two-link arm.
//!
//! The defaults are gymnasium 1.4.0's `reacher.xml` as compiled by MuJoCo 3.17.0 and 4.0.1 (see
//! `docs/reacher-physics.md`). Every value is configuration so that other arms, and
//! deliberately mismatched ones (the thesis' model-mismatch problem), run through the same code.

/// Raw physical description of the arm, as a model file would state it.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmParams {
    /// Length of link 1 (shoulder to elbow), m.
    pub l1: f64,
    /// Distance elbow to fingertip, m (what the fingertip position uses).
    pub l2: f64,
    /// Mass of link 1, kg.
    pub m1: f64,
    /// Shoulder to centre of mass of link 1, m.
    pub lc1: f64,
    /// Moment of inertia of link 1 about its COM (z axis), kg m^2.
    pub i1: f64,
    /// Mass of link 2 with the welded fingertip, kg.
    pub m2: f64,
    /// Elbow to centre of mass of link 2, m.
    pub lc2: f64,
    /// Moment of inertia of link 2 about its COM (z axis), kg m^2.
    pub i2: f64,
    /// Viscous joint damping, N m s / rad.
    pub damping: [f64; 2],
    /// Rotor armature added to the diagonal of the mass matrix, kg m^2.
    pub armature: [f64; 2],
    /// Motor gear: joint j's torque = `gear * joint_gear[j] * clamped control`.
    pub gear: f64,
    /// Per-joint factors on `gear` (Reacher-v5: 1, 1; both motors have gear 200).
    pub joint_gear: [f64; 2],
    /// Controls are clamped to `[-ctrl_limit, ctrl_limit]`.
    pub ctrl_limit: f64,
    /// Joint 2 is limited to `|q2| <= q2_limit` (rad) by a soft constraint.
    pub q2_limit: f64,
    /// MuJoCo `solref` of the limit: (timeconst, dampratio).
    pub solref: [f64; 2],
    /// MuJoCo `solimp` of the limit: (dmin, dmax, width, midpoint, power).
    pub solimp: [f64; 5],
    /// Integrator step, s.
    pub timestep: f64,
    /// Integrator steps per environment step.
    pub frame_skip: usize,
}

impl Default for ArmParams {
    fn default() -> Self {
        Self::reacher_v5()
    }
}

impl ArmParams {
    /// Gymnasium's Reacher-v5 arm under MuJoCo 3.17.0 and 4.0.1.
    pub fn reacher_v5() -> Self {
        Self {
            l1: 0.1,
            l2: 0.11,
            // Full precision as MuJoCo computes them from the capsule geometry and density;
            // link 2 is the capsule plus the welded fingertip sphere (mass 0.0041887902).
            m1: 0.03560471674068432,
            lc1: 0.05,
            i1: 3.9175660390264734e-5,
            m2: 0.039793506945470715,
            lc2: 0.05631578947368421,
            i2: 5.283552571071551e-5,
            damping: [1.0, 1.0],
            armature: [1.0, 1.0],
            gear: 200.0,
            joint_gear: [1.0, 1.0],
            ctrl_limit: 1.0,
            q2_limit: 3.0,
            solref: [0.02, 1.0],
            solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
            timestep: 0.01,
            frame_skip: 2,
        }
    }

    /// Joint j's gear, `gear * joint_gear[j]` (torque per unit control).
    pub fn joint_gears(&self) -> [f64; 2] {
        [self.gear * self.joint_gear[0], self.gear * self.joint_gear[1]]
    }

    /// Duration of one environment step, s.
    pub fn env_dt(&self) -> f64 {
        self.timestep * self.frame_skip as f64
    }

    /// Rejects parameters that would make the model meaningless (non-positive inertia etc.).
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("l1", self.l1),
            ("l2", self.l2),
            ("m1", self.m1),
            ("m2", self.m2),
            ("i1", self.i1),
            ("i2", self.i2),
            ("gear", self.gear),
            ("joint_gear[0]", self.joint_gear[0]),
            ("joint_gear[1]", self.joint_gear[1]),
            ("ctrl_limit", self.ctrl_limit),
            ("q2_limit", self.q2_limit),
            ("timestep", self.timestep),
            ("solref.timeconst", self.solref[0]),
            ("solref.dampratio", self.solref[1]),
            ("solimp.width", self.solimp[2]),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamError::NotPositive { name, value: v });
            }
        }
        for (name, v) in [
            ("lc1", self.lc1),
            ("lc2", self.lc2),
            ("damping[0]", self.damping[0]),
            ("damping[1]", self.damping[1]),
            ("armature[0]", self.armature[0]),
            ("armature[1]", self.armature[1]),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParamError::Negative { name, value: v });
            }
        }
        if self.frame_skip == 0 {
            return Err(ParamError::FrameSkip);
        }
        Ok(())
    }
}

/// A parameter the simulator (or the task on it) refuses, named.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    /// Must be finite and > 0.
    NotPositive {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Must be finite and >= 0.
    Negative {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Must be finite.
    NotFinite {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// `frame_skip` = 0.
    FrameSkip,
    /// The task's δ not finite or negative, or an episode of no steps.
    Task,
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotPositive { name, value } => write!(f, "{name} must be finite and > 0, got {value}"),
            Self::Negative { name, value } => write!(f, "{name} must be finite and >= 0, got {value}"),
            Self::NotFinite { name, value } => write!(f, "{name} must be finite, got {value}"),
            Self::FrameSkip => write!(f, "frame_skip must be >= 1"),
            Self::Task => write!(f, "delta must be finite and >= 0, episode_len >= 1"),
        }
    }
}

impl std::error::Error for ParamError {}
