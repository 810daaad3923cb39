//! The description of a planar serial arm: its links, its revolute joints and their motors, the
//! integrator step; read from TOML (`docs/arm-description.md`) and checked field by field.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::sim::ArmParams;

/// Most links (and joints) an arm may have: the dynamics work on fixed arrays of this size.
pub const MAX_LINKS: usize = 8;

/// MuJoCo's default limit `solref`: (timeconst s, dampratio).
pub const DEFAULT_SOLREF: [f64; 2] = [0.02, 1.0];
/// MuJoCo's default limit `solimp`: (dmin, dmax, width m or rad, midpoint, power).
pub const DEFAULT_SOLIMP: [f64; 5] = [0.9, 0.95, 0.001, 0.5, 2.0];
/// `solimp` of a `hard` limit: impedance 0.99 at every depth, so the regulariser
/// `(1 - d) / d` is a fifth of the default's at full depth (0.0101 against 0.0526).
pub const HARD_SOLIMP: [f64; 5] = [0.99, 0.99, 0.001, 0.5, 2.0];
/// MuJoCo's bounds on `solimp`'s dmin, dmax and midpoint (`mjMINIMP`, `mjMAXIMP`).
pub const IMPEDANCE_RANGE: [f64; 2] = [1e-4, 0.9999];

/// One rigid link: from its joint along its local x axis to the next joint (or the fingertip).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// Joint to the next joint (the last link: to the fingertip), m.
    pub length: f64,
    /// Radius of the link's capsule (its shape; no effect on the dynamics), m.
    #[serde(default = "default_radius")]
    pub radius: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Distance from the link's joint to its centre of mass, along the link, m.
    pub com: f64,
    /// Moment of inertia about the centre of mass, about the joint axis (z), kg m^2.
    pub inertia: f64,
}

/// The range of a joint's angle and how it is held there.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Limit {
    /// No limit.
    #[default]
    Unlimited,
    /// MuJoCo's stiffest soft limit at the arm's timestep: `solref` (2 timestep, 1), the
    /// time constant MuJoCo never goes below, and [`HARD_SOLIMP`].
    Hard {
        /// `[lower, upper]`, rad.
        range: [f64; 2],
    },
    /// MuJoCo's soft limit (a constraint force from its soft-constraint model).
    Soft {
        /// `[lower, upper]`, rad.
        range: [f64; 2],
        /// MuJoCo's `solreflimit`: (timeconst s, dampratio).
        #[serde(default = "default_solref")]
        solref: [f64; 2],
        /// MuJoCo's `solimplimit`: (dmin, dmax, width rad, midpoint, power).
        #[serde(default = "default_solimp")]
        solimp: [f64; 5],
    },
}

/// A limit as the simulator and MuJoCo use it: range, `solref`, `solimp`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftLimit {
    /// `[lower, upper]`, rad.
    pub range: [f64; 2],
    /// (timeconst s, dampratio).
    pub solref: [f64; 2],
    /// (dmin, dmax, width, midpoint, power).
    pub solimp: [f64; 5],
}

impl Limit {
    /// The soft constraint this limit is at integrator step `timestep`, if any.
    pub fn soft(&self, timestep: f64) -> Option<SoftLimit> {
        match *self {
            Self::Unlimited => None,
            Self::Hard { range } => {
                Some(SoftLimit { range, solref: [2.0 * timestep, 1.0], solimp: HARD_SOLIMP })
            }
            Self::Soft { range, solref, solimp } => Some(SoftLimit { range, solref, solimp }),
        }
    }
}

/// One revolute joint about z, between the previous link (or the base) and its link, and its motor.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// Viscous damping, N m s / rad.
    #[serde(default)]
    pub damping: f64,
    /// Rotor inertia added to the joint's diagonal of the mass matrix, kg m^2.
    #[serde(default)]
    pub armature: f64,
    /// Torque per unit control, N m.
    #[serde(default = "default_gear")]
    pub gear: f64,
    /// Controls are clamped to `[lower, upper]` (MuJoCo's `ctrlrange`).
    #[serde(default = "default_ctrl_range")]
    pub ctrl_range: [f64; 2],
    /// The joint's range and limit kind.
    #[serde(default)]
    pub limit: Limit,
}

/// A planar serial arm of revolute joints about z, in the horizontal plane (no gravity).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ArmDescription {
    /// The arm's name (the MJCF model's).
    #[serde(default = "default_name")]
    pub name: String,
    /// Links from the base out; link i is moved by joint i.
    #[serde(rename = "link")]
    pub links: Vec<Link>,
    /// Joints from the base out, as many as links.
    #[serde(rename = "joint")]
    pub joints: Vec<Joint>,
    /// Integrator (RK4) step, s.
    #[serde(default = "default_timestep")]
    pub timestep: f64,
    /// Integrator steps per environment step.
    #[serde(default = "default_frame_skip")]
    pub frame_skip: usize,
}

fn default_radius() -> f64 {
    0.01
}
fn default_solref() -> [f64; 2] {
    DEFAULT_SOLREF
}
fn default_solimp() -> [f64; 5] {
    DEFAULT_SOLIMP
}
fn default_gear() -> f64 {
    1.0
}
fn default_ctrl_range() -> [f64; 2] {
    [-1.0, 1.0]
}
fn default_name() -> String {
    "arm".into()
}
fn default_timestep() -> f64 {
    0.01
}
fn default_frame_skip() -> usize {
    2
}

/// A file holding an arm: its `[arm]` table.
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    arm: ArmDescription,
}

/// Why a description is no arm.
#[derive(Clone, Debug, PartialEq)]
pub enum DescriptionError {
    /// The file could not be read.
    Io {
        /// The file.
        path: String,
        /// The system's reason.
        message: String,
    },
    /// Not TOML, or not the schema (the message names the key and line).
    Parse(String),
    /// A field out of its domain.
    Field {
        /// The field, as a TOML path (`arm.link[2].length`, arrays from 0).
        field: String,
        /// What it must be, and what it is.
        message: String,
    },
}

impl std::fmt::Display for DescriptionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io { path, message } => write!(f, "{path}: {message}"),
            Self::Parse(m) => write!(f, "arm description: {m}"),
            Self::Field { field, message } => write!(f, "{field}: {message}"),
        }
    }
}

impl std::error::Error for DescriptionError {}

fn field(field: String, message: String) -> DescriptionError {
    DescriptionError::Field { field, message }
}

fn positive(name: String, v: f64) -> Result<(), DescriptionError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(field(name, format!("must be finite and > 0 (got {v})")))
    }
}

fn non_negative(name: String, v: f64) -> Result<(), DescriptionError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(field(name, format!("must be finite and >= 0 (got {v})")))
    }
}

fn finite(name: String, v: f64) -> Result<(), DescriptionError> {
    if v.is_finite() { Ok(()) } else { Err(field(name, format!("must be finite (got {v})"))) }
}

fn interval(name: String, r: [f64; 2]) -> Result<(), DescriptionError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] < r[1] {
        Ok(())
    } else {
        Err(field(name, format!("must be finite with lower < upper (got [{}, {}])", r[0], r[1])))
    }
}

fn within(name: String, v: f64, lo: f64, hi: f64) -> Result<(), DescriptionError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(field(name, format!("must be within [{lo}, {hi}] (got {v})")))
    }
}

impl ArmDescription {
    /// Gymnasium's Reacher-v5 arm: the numbers of [`ArmParams::reacher_v5`].
    pub fn reacher() -> Self {
        Self::from_arm_params(&ArmParams::reacher_v5())
    }

    /// The two-link arm of `p` as a description (joint 1 unlimited, joint 2 soft-limited to
    /// `±q2_limit`).
    pub fn from_arm_params(p: &ArmParams) -> Self {
        let g = p.joint_gears();
        let joint = |j: usize, limit| Joint {
            damping: p.damping[j],
            armature: p.armature[j],
            gear: g[j],
            ctrl_range: [-p.ctrl_limit, p.ctrl_limit],
            limit,
        };
        Self {
            name: "reacher".into(),
            links: vec![
                Link { length: p.l1, radius: 0.01, mass: p.m1, com: p.lc1, inertia: p.i1 },
                Link { length: p.l2, radius: 0.01, mass: p.m2, com: p.lc2, inertia: p.i2 },
            ],
            joints: vec![
                joint(0, Limit::Unlimited),
                joint(
                    1,
                    Limit::Soft { range: [-p.q2_limit, p.q2_limit], solref: p.solref, solimp: p.solimp },
                ),
            ],
            timestep: p.timestep,
            frame_skip: p.frame_skip,
        }
    }

    /// Parses a file's text (an `[arm]` table) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, DescriptionError> {
        let file: ArmFile = toml::from_str(text).map_err(|e| DescriptionError::Parse(e.to_string()))?;
        file.arm.validate()?;
        Ok(file.arm)
    }

    /// Reads, parses and validates an arm file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, DescriptionError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| DescriptionError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            DescriptionError::Parse(m) => DescriptionError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The description as an arm file (`[arm]` table).
    pub fn to_toml_string(&self) -> Result<String, DescriptionError> {
        #[derive(Serialize)]
        struct Out<'a> {
            arm: &'a ArmDescription,
        }
        toml::to_string(&Out { arm: self }).map_err(|e| DescriptionError::Parse(e.to_string()))
    }

    /// Number of links (= joints).
    pub fn len(&self) -> usize {
        self.links.len()
    }

    /// Whether it has no link (never, once validated).
    pub fn is_empty(&self) -> bool {
        self.links.is_empty()
    }

    /// Duration of one environment step, s.
    pub fn env_dt(&self) -> f64 {
        self.timestep * self.frame_skip as f64
    }

    /// Checks every field; the error names the first one out of its domain.
    pub fn validate(&self) -> Result<(), DescriptionError> {
        let n = self.links.len();
        if n == 0 || n > MAX_LINKS {
            return Err(field("arm.link".into(), format!("must have 1 to {MAX_LINKS} links (got {n})")));
        }
        if self.joints.len() != n {
            return Err(field(
                "arm.joint".into(),
                format!("must have one joint per link, {n} (got {})", self.joints.len()),
            ));
        }
        positive("arm.timestep".into(), self.timestep)?;
        if self.frame_skip == 0 {
            return Err(field("arm.frame_skip".into(), "must be >= 1 (got 0)".into()));
        }
        for (i, l) in self.links.iter().enumerate() {
            let f = |name: &str| format!("arm.link[{i}].{name}");
            positive(f("length"), l.length)?;
            positive(f("radius"), l.radius)?;
            positive(f("mass"), l.mass)?;
            finite(f("com"), l.com)?;
            positive(f("inertia"), l.inertia)?;
        }
        for (i, j) in self.joints.iter().enumerate() {
            let f = |name: &str| format!("arm.joint[{i}].{name}");
            non_negative(f("damping"), j.damping)?;
            non_negative(f("armature"), j.armature)?;
            positive(f("gear"), j.gear)?;
            interval(f("ctrl_range"), j.ctrl_range)?;
            match &j.limit {
                Limit::Unlimited => {}
                Limit::Hard { range } => interval(f("limit.range"), *range)?,
                Limit::Soft { range, solref, solimp } => {
                    interval(f("limit.range"), *range)?;
                    positive(f("limit.solref[0]"), solref[0])?;
                    positive(f("limit.solref[1]"), solref[1])?;
                    let [lo, hi] = IMPEDANCE_RANGE;
                    within(f("limit.solimp[0]"), solimp[0], lo, hi)?;
                    within(f("limit.solimp[1]"), solimp[1], lo, hi)?;
                    positive(f("limit.solimp[2]"), solimp[2])?;
                    within(f("limit.solimp[3]"), solimp[3], lo, hi)?;
                    if !(solimp[4].is_finite() && solimp[4] >= 1.0) {
                        return Err(field(
                            f("limit.solimp[4]"),
                            format!("must be finite and >= 1 (got {})", solimp[4]),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}
