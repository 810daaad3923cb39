//! Small parsers for command-line values and input files.

use anyhow::{Context, anyhow, bail};
use hcmpc_train::sim::ArmState;
use hcmpc_train::sim::trajectory::{self, ActionFile, Row};
use std::path::Path;

/// `N` comma-separated finite numbers, e.g. `--start 0.1,0,0,0`.
pub fn numbers<const N: usize>(s: &str, what: &str) -> anyhow::Result<[f64; N]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        bail!("{what}: expected {N} comma-separated numbers, got {} in {s:?}", parts.len());
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(&parts) {
        let v: f64 = p.parse().map_err(|_| anyhow!("{what}: not a number: {p:?}"))?;
        if !v.is_finite() {
            bail!("{what}: non-finite number {p:?}");
        }
        *o = v;
    }
    Ok(out)
}

pub fn start(s: &str) -> anyhow::Result<ArmState> {
    let [q1, q2, qd1, qd2] = numbers::<4>(s, "--start (q1,q2,qd1,qd2)")?;
    Ok(ArmState::new(q1, q2, qd1, qd2))
}

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

pub fn action_file(path: &Path) -> anyhow::Result<ActionFile> {
    let text = read(path)?;
    trajectory::parse_actions(&text).map_err(|e| anyhow!("{}: {e}", path.display()))
}

pub fn trajectory_file(path: &Path) -> anyhow::Result<Vec<Row>> {
    let text = read(path)?;
    trajectory::parse_trajectory(&text).map_err(|e| anyhow!("{}: {e}", path.display()))
}
