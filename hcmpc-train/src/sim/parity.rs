//! Parity with MuJoCo: regenerate the starts and actions of `scripts/parity/mujoco_reference.py`
//! and compare this simulator's trajectories with the states MuJoCo's `mj_step` produced.

use super::{Arm, ArmState};
use std::f64::consts::PI;

/// The script's seed of run `i` is `SEED_BASE + i`.
pub const SEED_BASE: u64 = 0x5EED_0000;

pub use crate::rng::SplitMix64;

/// Start state and action sequence of parity run `run`, as the script draws them.
pub fn case(run: u64, steps: usize) -> (ArmState, Vec<[f64; 2]>) {
    let mut rng = SplitMix64::new(SEED_BASE + run);
    let q1 = rng.uniform(-PI, PI);
    let q2 = rng.uniform(-3.0, 3.0);
    let qd1 = rng.uniform(-10.0, 10.0);
    let qd2 = rng.uniform(-10.0, 10.0);
    let actions = (0..steps).map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)]).collect();
    (ArmState::new(q1, q2, qd1, qd2), actions)
}

/// One row of the reference: MuJoCo's state of `run` after `step` env steps.
#[derive(Clone, Copy, Debug)]
pub struct RefRow {
    /// Which reference run.
    pub run: u64,
    /// Env steps taken.
    pub step: usize,
    /// MuJoCo's state after them.
    pub state: ArmState,
}

/// Parses the script's CSV (`run,step,q1,q2,qd1,qd2`).
pub fn parse_reference(text: &str) -> Result<Vec<RefRow>, String> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == "run,step,q1,q2,qd1,qd2" => {}
        _ => return Err("line 1: expected header run,step,q1,q2,qd1,qd2".into()),
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 6 {
            return Err(format!("line {}: expected 6 fields, got {}", i + 1, f.len()));
        }
        let bad = |what: &str| format!("line {}: bad {what}", i + 1);
        let run = f[0].trim().parse().map_err(|_| bad("run"))?;
        let step = f[1].trim().parse().map_err(|_| bad("step"))?;
        let mut v = [0.0; 4];
        for (k, x) in v.iter_mut().enumerate() {
            *x = f[2 + k].trim().parse().map_err(|_| bad("number"))?;
        }
        rows.push(RefRow { run, step, state: ArmState::new(v[0], v[1], v[2], v[3]) });
    }
    Ok(rows)
}

/// Largest deviations from the reference over all its rows.
#[derive(Clone, Copy, Debug, Default)]
pub struct ParityReport {
    /// Reference runs compared.
    pub runs: usize,
    /// Reference rows compared.
    pub rows: usize,
    /// max |Δq| over all rows, rad.
    pub max_dq: f64,
    /// max |Δq'| over all rows, rad/s.
    pub max_dqd: f64,
    /// Rows in which the reference is past the joint limit (|q2| > 3).
    pub rows_at_limit: usize,
    /// Runs whose reference hits the limit at least once (among the rows present).
    pub runs_hitting_limit: usize,
}

/// Replays every run of the reference through `arm` and measures the deviations. Step 0 rows
/// check that the starts agree bit for bit (i.e. that both sides draw the same numbers).
pub fn compare(arm: &Arm, reference: &[RefRow]) -> Result<ParityReport, String> {
    let mut rep = ParityReport::default();
    let mut i = 0;
    while i < reference.len() {
        let run = reference[i].run;
        let end = reference[i..].iter().position(|r| r.run != run).map_or(reference.len(), |p| i + p);
        let rows = &reference[i..end];
        let steps = rows.iter().map(|r| r.step).max().unwrap_or(0);
        let (mut s, actions) = case(run, steps);
        let mut k = 0;
        let mut hit = false;
        for r in rows {
            if r.step < k {
                return Err(format!("run {run}: steps out of order"));
            }
            while k < r.step {
                arm.step(&mut s, actions[k]);
                k += 1;
            }
            if r.step == 0 && r.state != s {
                return Err(format!("run {run}: start differs from the generator's; seeds out of sync"));
            }
            for j in 0..2 {
                rep.max_dq = rep.max_dq.max((s.q[j] - r.state.q[j]).abs());
                rep.max_dqd = rep.max_dqd.max((s.qd[j] - r.state.qd[j]).abs());
            }
            if r.state.q[1].abs() > 3.0 {
                rep.rows_at_limit += 1;
                hit = true;
            }
            rep.rows += 1;
        }
        rep.runs += 1;
        rep.runs_hitting_limit += hit as usize;
        i = end;
    }
    Ok(rep)
}
