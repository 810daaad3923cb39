//! A planar serial chain from a URDF file (through the `urdf-rs` parser).
//!
//! What makes a URDF a planar chain here: one root link (the fixed base); from it a serial
//! chain of `revolute` (limited) or `continuous` (unlimited) joints, every axis `+z`; each
//! joint's origin along its parent link's x axis (`y = 0`, `rpy = 0`; the first joint's
//! origin may be anywhere, positions are then relative to it, and `z` offsets never matter
//! in the plane); the last link with exactly one `fixed` joint to a tip frame, whose x offset is
//! the last link's length and whose mass, if any, is welded onto the last link. A link's centre
//! of mass must lie on its x axis; its moment about z is taken from the inertia tensor as the
//! inertial frame's `rpy` turns it. Joint `<dynamics damping>` is the damping; `friction`
//! must be 0 (dry friction is not modelled); `<limit effort>` is the motor's gear (torque at
//! control 1, controls in `[-1, 1]`); a revolute joint's `lower`/`upper` becomes a soft
//! limit with MuJoCo's default `solref`/`solimp` (as MuJoCo's own URDF import does). URDF has
//! no armature: it is 0, set it afterwards if the motor has one. Anything else is refused,
//! naming the joint or link.

use super::description::{
    ArmDescription, DEFAULT_SOLIMP, DEFAULT_SOLREF, DescriptionError, Joint, Limit, Link, MAX_LINKS,
};
use std::path::Path;

/// Why a URDF is not a planar chain.
#[derive(Clone, Debug, PartialEq)]
pub enum UrdfError {
    /// Not readable, or not URDF.
    Parse(String),
    /// A joint that cannot be part of a planar chain, and why.
    Joint {
        /// The joint's name.
        joint: String,
        /// Why.
        message: String,
    },
    /// A link that cannot be part of a planar chain, and why.
    Link {
        /// The link's name.
        link: String,
        /// Why.
        message: String,
    },
    /// The tree is not one serial chain.
    Structure(String),
    /// The resulting description is invalid.
    Description(DescriptionError),
}

impl std::fmt::Display for UrdfError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Parse(m) => write!(f, "URDF: {m}"),
            Self::Joint { joint, message } => write!(f, "URDF joint '{joint}': {message}"),
            Self::Link { link, message } => write!(f, "URDF link '{link}': {message}"),
            Self::Structure(m) => write!(f, "URDF: {m}"),
            Self::Description(e) => write!(f, "URDF: {e}"),
        }
    }
}

impl std::error::Error for UrdfError {}

const TOL: f64 = 1e-9;

fn joint_err(j: &urdf_rs::Joint, message: String) -> UrdfError {
    UrdfError::Joint { joint: j.name.clone(), message }
}

/// The joint's origin as a link length: on the parent's x axis, not turned.
fn offset_along_x(j: &urdf_rs::Joint) -> Result<f64, UrdfError> {
    let [x, y, _] = j.origin.xyz.0;
    let rpy = j.origin.rpy.0;
    if y.abs() > TOL || rpy.iter().any(|a| a.abs() > TOL) {
        return Err(joint_err(
            j,
            format!(
                "origin must lie on the parent link's x axis with rpy 0 (got xyz [{x}, {y}, _], rpy {rpy:?})"
            ),
        ));
    }
    Ok(x)
}

/// Mass, centre along x and moment about z of a link's inertial.
fn inertial(link: &urdf_rs::Link) -> Result<(f64, f64, f64), UrdfError> {
    let i = &link.inertial;
    let [x, y, _] = i.origin.xyz.0;
    if y.abs() > TOL {
        return Err(UrdfError::Link {
            link: link.name.clone(),
            message: format!("centre of mass must lie on the link's x axis (got y = {y})"),
        });
    }
    // (R I R^T)_zz with R the inertial frame's rotation: only its third row enters.
    let [r, p, _] = i.origin.rpy.0;
    let row = [-p.sin(), p.cos() * r.sin(), p.cos() * r.cos()];
    let t = &i.inertia;
    let m = [[t.ixx, t.ixy, t.ixz], [t.ixy, t.iyy, t.iyz], [t.ixz, t.iyz, t.izz]];
    let mut izz = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            izz += row[a] * m[a][b] * row[b];
        }
    }
    Ok((i.mass.value, x, izz))
}

/// Reads a planar chain from URDF text; `timestep` and `frame_skip` are the defaults of an
/// arm file (0.01 s, 2), the name the robot's.
pub fn from_urdf_str(text: &str) -> Result<ArmDescription, UrdfError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
    let link = |name: &str| {
        robot
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| UrdfError::Structure(format!("no link '{name}'")))
    };
    let roots: Vec<&urdf_rs::Link> =
        robot.links.iter().filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name)).collect();
    let [root] = roots[..] else {
        return Err(UrdfError::Structure(format!("expected one root link, found {}", roots.len())));
    };
    let mut links = Vec::new();
    let mut joints = Vec::new();
    let mut current = root;
    let t = loop {
        let children: Vec<&urdf_rs::Joint> =
            robot.joints.iter().filter(|j| j.parent.link == current.name).collect();
        let (fixed, moving): (Vec<_>, Vec<_>) =
            children.into_iter().partition(|j| j.joint_type == urdf_rs::JointType::Fixed);
        match (moving.as_slice(), fixed.as_slice()) {
            ([], []) if links.is_empty() => {
                return Err(UrdfError::Structure("the root link has no joint".into()));
            }
            ([], []) => {
                return Err(UrdfError::Link {
                    link: current.name.clone(),
                    message: "the last link needs one fixed joint to a tip frame (its x offset is the link's length)"
                        .into(),
                });
            }
            ([], [t]) if !links.is_empty() => break *t,
            ([j], []) => {
                if links.len() == MAX_LINKS {
                    return Err(joint_err(j, format!("more than {MAX_LINKS} joints")));
                }
                let limit = match j.joint_type {
                    urdf_rs::JointType::Continuous => Limit::Unlimited,
                    urdf_rs::JointType::Revolute => {
                        let range = [j.limit.lower, j.limit.upper];
                        if !(range[0].is_finite() && range[1].is_finite() && range[0] < range[1]) {
                            return Err(joint_err(
                                j,
                                format!(
                                    "a revolute joint needs finite limits lower < upper (got {range:?}); a free one is continuous"
                                ),
                            ));
                        }
                        Limit::Soft { range, solref: DEFAULT_SOLREF, solimp: DEFAULT_SOLIMP }
                    }
                    ref other => {
                        return Err(joint_err(
                            j,
                            format!(
                                "is {other:?}; a planar chain has only revolute and continuous joints about z"
                            ),
                        ));
                    }
                };
                let a = j.axis.xyz.0;
                let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                if !(norm > 0.0 && (a[0] / norm).abs() < TOL && (a[1] / norm).abs() < TOL && a[2] > 0.0) {
                    return Err(joint_err(j, format!("axis must be +z, parallel to the others (got {a:?})")));
                }
                if !(j.limit.effort.is_finite() && j.limit.effort > 0.0) {
                    return Err(joint_err(
                        j,
                        format!(
                            "limit effort (the motor's torque at control 1) must be finite and > 0 (got {})",
                            j.limit.effort
                        ),
                    ));
                }
                if j.mimic.is_some() {
                    return Err(joint_err(j, "mimic joints are not modelled".into()));
                }
                let (damping, friction) = j.dynamics.as_ref().map_or((0.0, 0.0), |d| (d.damping, d.friction));
                if friction != 0.0 {
                    return Err(joint_err(j, format!("dynamics friction must be 0 (got {friction})")));
                }
                if let Some(prev) = links.last_mut() {
                    let l: &mut Link = prev;
                    l.length = offset_along_x(j)?;
                } else if j.origin.rpy.0.iter().any(|a| a.abs() > TOL) {
                    return Err(joint_err(j, format!("origin rpy must be 0 (got {:?})", j.origin.rpy.0)));
                }
                let child = link(&j.child.link)?;
                let (mass, com, inertia) = inertial(child)?;
                if !(mass.is_finite() && mass > 0.0) {
                    return Err(UrdfError::Link {
                        link: child.name.clone(),
                        message: format!("a moving link needs an inertial with mass > 0 (got {mass})"),
                    });
                }
                links.push(Link { length: 0.0, radius: 0.01, mass, com, inertia });
                joints.push(Joint {
                    damping,
                    armature: 0.0,
                    gear: j.limit.effort,
                    ctrl_range: [-1.0, 1.0],
                    limit,
                });
                current = child;
            }
            _ => {
                let names: Vec<&str> = moving.iter().chain(&fixed).map(|j| j.name.as_str()).collect();
                return Err(UrdfError::Link {
                    link: current.name.clone(),
                    message: format!(
                        "a serial chain has one joint out of each link, and a fixed joint only to the last link's tip (got {})",
                        names.join(", ")
                    ),
                });
            }
        }
    };
    let tip_link = link(&t.child.link)?;
    if let Some(j) = robot.joints.iter().find(|j| j.parent.link == tip_link.name) {
        return Err(joint_err(j, "the tip frame must end the chain".into()));
    }
    let length = offset_along_x(t)?;
    let (mt, ct, it) = inertial(tip_link)?;
    if let Some(last) = links.last_mut() {
        last.length = length;
        if mt > 0.0 {
            // Weld the tip's mass on: combined mass, centre and moment (parallel axes).
            let (m0, c0, i0) = (last.mass, last.com, last.inertia);
            let (m, c_tip) = (m0 + mt, length + ct);
            let c = (m0 * c0 + mt * c_tip) / m;
            last.inertia = i0 + m0 * (c0 - c).powi(2) + it + mt * (c_tip - c).powi(2);
            last.mass = m;
            last.com = c;
        }
    }
    let desc = ArmDescription {
        name: if robot.name.is_empty() { "arm".into() } else { robot.name.clone() },
        links,
        joints,
        timestep: 0.01,
        frame_skip: 2,
    };
    desc.validate().map_err(UrdfError::Description)?;
    Ok(desc)
}

/// Reads a planar chain from a URDF file ([`from_urdf_str`]).
pub fn load_urdf(path: impl AsRef<Path>) -> Result<ArmDescription, UrdfError> {
    let path = path.as_ref();
    let text =
        std::fs::read_to_string(path).map_err(|e| UrdfError::Parse(format!("{}: {e}", path.display())))?;
    from_urdf_str(&text)
}
