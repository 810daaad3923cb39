//! Full parity check against a reference written by `scripts/parity/mujoco_reference.py`:
//!
//!     python3 scripts/parity/mujoco_reference.py --every 1 --out /tmp/reacher_full.csv
//!     cargo run --release -p hcmpc-train --example parity -- /tmp/reacher_full.csv
//!
//! Prints one JSON line with the max errors over every row of the file.

use hcmpc_train::sim::{Arm, parity};

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).ok_or_else(|| anyhow::anyhow!("usage: parity REFERENCE.csv"))?;
    let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{path}: {e}"))?;
    let reference = parity::parse_reference(&text).map_err(|e| anyhow::anyhow!("{path}: {e}"))?;
    let rep = parity::compare(&Arm::default(), &reference).map_err(|e| anyhow::anyhow!(e))?;
    println!(
        "{{\"runs\":{},\"rows\":{},\"max_abs_dq_rad\":{:e},\"max_abs_dqd_rad_s\":{:e},\"runs_hitting_limit\":{},\"rows_at_limit\":{}}}",
        rep.runs, rep.rows, rep.max_dq, rep.max_dqd, rep.runs_hitting_limit, rep.rows_at_limit
    );
    Ok(())
}
