//! The description as an MJCF model that MuJoCo compiles to the same physics: explicit
//! `<inertial>` per link (so MuJoCo's masses and inertias are the description's, not derived
//! from the capsules), hinge joints about z with damping, armature and soft limits, motors
//! with gear and control range, RK4 at the description's timestep, no gravity, no contacts.
//! The env step's `frame_skip` rides along as the custom numeric `frame_skip`.
//!
//! Numbers are written in Rust's shortest round-trip form, so MuJoCo parses back the same f64.

use super::description::{ArmDescription, MAX_LINKS};
use std::fmt::Write;

/// The MJCF of `desc` (which should be valid: [`ArmDescription::validate`]).
pub fn to_mjcf(desc: &ArmDescription) -> String {
    let n = desc.links.len().min(MAX_LINKS);
    let mut x = String::new();
    let name = xml_escape(&desc.name);
    // Writing into a String cannot fail.
    let _ = writeln!(x, "<!-- Generated from an hcmpc arm description (docs/arm-description.md). -->");
    let _ = writeln!(x, "<mujoco model=\"{name}\">");
    let _ = writeln!(x, "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"false\"/>");
    let _ = writeln!(x, "  <option timestep=\"{}\" integrator=\"RK4\" gravity=\"0 0 0\">", desc.timestep);
    let _ = writeln!(x, "    <flag contact=\"disable\"/>");
    let _ = writeln!(x, "  </option>");
    let _ = writeln!(x, "  <custom>");
    let _ = writeln!(x, "    <numeric name=\"frame_skip\" data=\"{}\"/>", desc.frame_skip);
    let _ = writeln!(x, "  </custom>");
    let _ = writeln!(x, "  <worldbody>");
    let mut indent = String::from("    ");
    for i in 0..n {
        let (l, j) = (&desc.links[i], &desc.joints[i]);
        let pos = if i == 0 { 0.0 } else { desc.links[i - 1].length };
        let _ = writeln!(x, "{indent}<body name=\"link{i}\" pos=\"{pos} 0 0\">");
        indent.push_str("  ");
        let mut joint = format!(
            "{indent}<joint name=\"joint{i}\" type=\"hinge\" axis=\"0 0 1\" pos=\"0 0 0\" damping=\"{}\" armature=\"{}\"",
            j.damping, j.armature
        );
        match j.limit.soft(desc.timestep) {
            None => joint.push_str(" limited=\"false\""),
            Some(s) => {
                let [d0, d1, w, m, p] = s.solimp;
                let _ = write!(
                    joint,
                    " limited=\"true\" range=\"{} {}\" solreflimit=\"{} {}\" solimplimit=\"{d0} {d1} {w} {m} {p}\"",
                    s.range[0], s.range[1], s.solref[0], s.solref[1]
                );
            }
        }
        let _ = writeln!(x, "{joint}/>");
        let _ = writeln!(
            x,
            "{indent}<geom name=\"link{i}\" type=\"capsule\" fromto=\"0 0 0 {} 0 0\" size=\"{}\" contype=\"0\" conaffinity=\"0\"/>",
            l.length, l.radius
        );
        // Only the moment about z acts in the plane; x and y are set equal to it, which keeps
        // MuJoCo's triangle inequality on principal moments.
        let _ = writeln!(
            x,
            "{indent}<inertial pos=\"{} 0 0\" mass=\"{}\" diaginertia=\"{i3} {i3} {i3}\"/>",
            l.com,
            l.mass,
            i3 = l.inertia
        );
        if i + 1 == n {
            let _ = writeln!(x, "{indent}<site name=\"fingertip\" pos=\"{} 0 0\"/>", l.length);
        }
    }
    for _ in 0..n {
        indent.truncate(indent.len() - 2);
        let _ = writeln!(x, "{indent}</body>");
    }
    let _ = writeln!(x, "  </worldbody>");
    let _ = writeln!(x, "  <actuator>");
    for (i, j) in desc.joints.iter().take(n).enumerate() {
        let _ = writeln!(
            x,
            "    <motor name=\"motor{i}\" joint=\"joint{i}\" gear=\"{}\" ctrllimited=\"true\" ctrlrange=\"{} {}\"/>",
            j.gear, j.ctrl_range[0], j.ctrl_range[1]
        );
    }
    let _ = writeln!(x, "  </actuator>");
    let _ = writeln!(x, "</mujoco>");
    x
}

fn xml_escape(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '&' => "&amp;".into(),
            '<' => "&lt;".into(),
            '>' => "&gt;".into(),
            '"' => "&quot;".into(),
            '\'' => "&apos;".into(),
            c => c.to_string(),
        })
        .collect()
}
