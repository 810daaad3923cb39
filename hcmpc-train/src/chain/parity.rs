//! Parity with MuJoCo for any arm: regenerate the starts and actions of
//! `scripts/parity/mujoco_chain.py` and compare the chain's trajectories with MuJoCo's states.
//!
//! Draws per run, from splitmix64 seeded `SEED_BASE + run` (as `sim::parity`): every joint's
//! angle in order (`U(lower, upper)` of a limited joint's range, else `U(-pi, pi)`), then every
//! joint's velocity `U(-10, 10)`, then per env step every joint's control
//! `U(ctrl_range)`. For Reacher these are exactly `sim::parity::case`'s draws.

use super::dynamics::{Chain, ChainError, ChainState};
use crate::sim::parity::{SEED_BASE, SplitMix64};
use std::f64::consts::PI;

/// Start state and controls of parity run `run` of `chain`, as the script draws them.
pub fn case(chain: &Chain, run: u64, steps: usize) -> (ChainState, Vec<Vec<f64>>) {
    let desc = chain.description();
    let mut rng = SplitMix64::new(SEED_BASE + run);
    let q = desc
        .joints
        .iter()
        .map(|j| match j.limit.soft(desc.timestep) {
            Some(s) => rng.uniform(s.range[0], s.range[1]),
            None => rng.uniform(-PI, PI),
        })
        .collect();
    let qd = desc.joints.iter().map(|_| rng.uniform(-10.0, 10.0)).collect();
    let actions = (0..steps)
        .map(|_| desc.joints.iter().map(|j| rng.uniform(j.ctrl_range[0], j.ctrl_range[1])).collect())
        .collect();
    (ChainState::new(q, qd), actions)
}

/// One row of a reference: MuJoCo's state of `run` after `step` env steps.
#[derive(Clone, Debug, PartialEq)]
pub struct RefRow {
    /// Which run.
    pub run: u64,
    /// Env steps taken.
    pub step: usize,
    /// MuJoCo's state after them.
    pub state: ChainState,
}

/// The CSV header for `n` joints: `run,step,q1..qn,qd1..qdn`.
pub fn header(n: usize) -> String {
    let mut h = String::from("run,step");
    (1..=n).for_each(|i| h.push_str(&format!(",q{i}")));
    (1..=n).for_each(|i| h.push_str(&format!(",qd{i}")));
    h
}

/// Parses the script's CSV for an arm of `n` joints.
pub fn parse_reference(text: &str, n: usize) -> Result<Vec<RefRow>, String> {
    let mut lines = text.lines().enumerate();
    let want = header(n);
    match lines.next() {
        Some((_, h)) if h.trim() == want => {}
        _ => return Err(format!("line 1: expected header {want}")),
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 2 + 2 * n {
            return Err(format!("line {}: expected {} fields, got {}", i + 1, 2 + 2 * n, f.len()));
        }
        let bad = |what: &str| format!("line {}: bad {what}", i + 1);
        let run = f[0].parse().map_err(|_| bad("run"))?;
        let step = f[1].parse().map_err(|_| bad("step"))?;
        let nums = f[2..]
            .iter()
            .map(|x| x.parse::<f64>().map_err(|_| bad("number")))
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(RefRow { run, step, state: ChainState::new(nums[..n].to_vec(), nums[n..].to_vec()) });
    }
    Ok(rows)
}

/// Largest deviations from a reference.
#[derive(Clone, Copy, Debug, Default)]
pub struct ParityReport {
    /// Runs compared.
    pub runs: usize,
    /// Rows compared.
    pub rows: usize,
    /// max |Δq|, rad.
    pub max_dq: f64,
    /// max |Δq'|, rad/s.
    pub max_dqd: f64,
    /// Rows in which the reference is past some joint's limit.
    pub rows_at_limit: usize,
    /// Rows in which two or more joints are past their limits at once.
    pub rows_multiple_limits: usize,
    /// Runs whose reference is past a limit in at least one row.
    pub runs_hitting_limit: usize,
}

/// Replays every run of `reference` through `chain`; step-0 rows must equal the generated
/// starts bit for bit (both sides drew the same numbers).
pub fn compare(chain: &Chain, reference: &[RefRow]) -> Result<ParityReport, String> {
    let mut rep = ParityReport::default();
    let n = chain.len();
    let ranges: Vec<Option<[f64; 2]>> = chain.limits[..n].iter().map(|l| l.map(|l| l.range())).collect();
    let mut i = 0;
    while i < reference.len() {
        let run = reference[i].run;
        let end = reference[i..].iter().position(|r| r.run != run).map_or(reference.len(), |p| i + p);
        let rows = &reference[i..end];
        let steps = rows.iter().map(|r| r.step).max().unwrap_or(0);
        let (mut s, actions) = case(chain, run, steps);
        let (mut k, mut hit) = (0, false);
        for r in rows {
            if r.step < k {
                return Err(format!("run {run}: steps out of order"));
            }
            while k < r.step {
                chain
                    .step(&mut s, &actions[k])
                    .map_err(|e: ChainError| format!("run {run} step {k}: {e}"))?;
                k += 1;
            }
            if r.step == 0 && r.state != s {
                return Err(format!("run {run}: start differs from the generator's; seeds out of sync"));
            }
            for j in 0..n {
                rep.max_dq = rep.max_dq.max((s.q[j] - r.state.q[j]).abs());
                rep.max_dqd = rep.max_dqd.max((s.qd[j] - r.state.qd[j]).abs());
            }
            let past = (0..n)
                .filter(|&j| ranges[j].is_some_and(|[lo, hi]| r.state.q[j] < lo || r.state.q[j] > hi))
                .count();
            rep.rows_at_limit += (past > 0) as usize;
            rep.rows_multiple_limits += (past > 1) as usize;
            hit |= past > 0;
            rep.rows += 1;
        }
        rep.runs += 1;
        rep.runs_hitting_limit += hit as usize;
        i = end;
    }
    Ok(rep)
}
