//! What the trials of a variant add up to: the per-iteration mean and std over trials
//! ([`Summary`]), and the figures the report quotes of it (totals, final values, the samples
//! to reach a return).

use super::Experiment;
use super::trials::{dir, trial_columns};
use super::variants::Variant;
use anyhow::{Context, anyhow};
use std::path::{Path, PathBuf};

/// Per-iteration mean and std over trials of one variant.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    /// Trials found on disk.
    pub trials: usize,
    /// `mean[iter][col]`.
    pub mean: Vec<Vec<f64>>,
    /// `std[iter][col]`, over the trials.
    pub std: Vec<Vec<f64>>,
    /// Per trial, the raw rows.
    pub raw: Vec<Vec<Vec<f64>>>,
}

/// A CSV's rows rearranged into [`trial_columns`] order by header name (a column the file
/// lacks is NaN), so files of an older column layout still merge.
fn read_csv(p: &Path) -> anyhow::Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let map: Vec<Option<usize>> =
        trial_columns().iter().map(|c| header.iter().position(|h| h == c)).collect();
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let vals = l
                .split(',')
                .map(|x| x.trim().parse::<f64>().map_err(|_| anyhow!("{}: bad number {x:?}", p.display())))
                .collect::<anyhow::Result<Vec<f64>>>()?;
            Ok(map.iter().map(|m| m.and_then(|i| vals.get(i).copied()).unwrap_or(f64::NAN)).collect())
        })
        .collect()
}

/// Aggregates the trial CSVs of a variant (over the iterations every trial reached).
pub fn summarize(out: &Path, exp: Experiment, v: &Variant) -> anyhow::Result<Summary> {
    let d = dir(out, exp).join("trials").join(&v.name);
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&d) {
        Ok(rd) => {
            rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "csv")).collect()
        }
        Err(_) => Vec::new(),
    };
    files.sort();
    let raw: Vec<Vec<Vec<f64>>> = files.iter().map(|p| read_csv(p)).collect::<Result<_, _>>()?;
    let n_it = raw.iter().map(|r| r.len()).min().unwrap_or(0);
    let cols = trial_columns().len();
    let (mut mean, mut std) = (Vec::new(), Vec::new());
    for it in 0..n_it {
        let (mut m, mut s) = (vec![0.0; cols], vec![0.0; cols]);
        for c in 0..cols {
            let xs: Vec<f64> = raw.iter().filter_map(|t| t[it].get(c).copied()).collect();
            let n = xs.len().max(1) as f64;
            let mu = xs.iter().sum::<f64>() / n;
            m[c] = mu;
            s[c] = (xs.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / n).sqrt();
        }
        mean.push(m);
        std.push(s);
    }
    Ok(Summary { trials: raw.len(), mean, std, raw })
}

/// Column index by name.
pub(super) fn col(name: &str) -> usize {
    trial_columns().iter().position(|c| *c == name).expect("known column")
}

pub(super) fn total(s: &Summary, c: &str) -> f64 {
    let c = col(c);
    s.raw.iter().flat_map(|t| t.iter()).map(|r| r[c]).sum()
}

/// Actual violations of every stage over all trials: stage 3's and, for HCMPC, those of
/// stages 1-2 before it (a trial CSV of an older layout has none recorded: 0).
pub(super) fn total_violations(s: &Summary) -> f64 {
    let p = col("prior_violations");
    let prior: f64 = s.raw.iter().filter_map(|t| t.first()).map(|r| r[p]).filter(|v| v.is_finite()).sum();
    total(s, "violations") + prior
}

/// Mean and std over trials of a column averaged over the last `frac` of iterations.
pub(super) fn final_of(s: &Summary, c: &str, frac: f64) -> (f64, f64) {
    let c = col(c);
    let per: Vec<f64> = s
        .raw
        .iter()
        .filter(|t| !t.is_empty())
        .map(|t| {
            let k = ((t.len() as f64 * frac).ceil() as usize).clamp(1, t.len());
            t[t.len() - k..].iter().map(|r| r[c]).sum::<f64>() / k as f64
        })
        .collect();
    let n = per.len().max(1) as f64;
    let m = per.iter().sum::<f64>() / n;
    (m, (per.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt())
}

/// The sample count (mean over trials) of the first iteration at which the mean task return,
/// averaged over a trailing window of 10% of the iterations (the window [`final_of`] uses),
/// reaches `target`; a single noisy iteration does not count as reaching it.
pub(super) fn samples_to_reach(s: &Summary, target: f64) -> Option<f64> {
    let (r, x) = (col("avg_task_return"), col("samples"));
    let w = ((s.mean.len() as f64 * 0.1).ceil() as usize).max(1);
    (w..=s.mean.len())
        .find(|&end| s.mean[end - w..end].iter().map(|m| m[r]).sum::<f64>() / w as f64 >= target)
        .map(|end| s.mean[end - 1][x])
}
