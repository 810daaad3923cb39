//! The thesis' chapter-3 experiments (fig. 3.2-3.10), each a set of variants of stage 3 run
//! over `trials` seeds, and two beyond the thesis that evaluate trained runs instead
//! ([`mismatch`]: `plant-mismatch`, [`vs_safe_mpc`]: `vs-safe-mpc`). [`Experiment`] names
//! them all; [`run_trial`] and [`merge`] dispatch on it.
//!
//! Layout under `<out>/`:
//!
//! | path | what |
//! |---|---|
//! | `base/seed_<s>/` | a run directory with stages 1-2 and the export of trial seed `s` (shared by every experiment with the same configuration) |
//! | `base_random/seed_<s>/` | the same on the random scenario, stages 1-3 ([`vs_safe_mpc`]) |
//! | `<name>/trials/<variant>/trial_<i>.csv` | per iteration: [`crate::pipeline::stage3::train::COLUMNS`] + `wall_s` |
//! | `<name>/summary/<variant>.csv` | per iteration: mean and std over the trials of each column |
//! | `<name>/plots/*.png` | mean curves with ±1 std bands |
//! | `<name>/report.md` | each thesis claim beside the measured figure |
//! | `<name>/wall_s.txt` | wall time of the last complete `experiment <name>` invocation |
//!
//! Trial `i` uses seed `seed + i` for everything (stages 1-2 and stage 3); within a trial, every
//! variant sees the same episode seeds. A trial's variant whose CSV exists is not rerun, so an
//! interrupted experiment continues where it stopped; `--trial I` runs one trial alone and
//! `merge` aggregates whatever trials are on disk.
//!
//! A variant sets Σ's std, δ (or the per-step calibration), δ_TRPO, the iterations and the
//! ensemble size; the configuration's own values of those keys are not used.
//!
//! Units: the policy std is relative to actions in [-1, 1] (the core's `ActionBounds::UNIT`,
//! Reacher-v5's control range); δ is in metres of clearance between the arm's capsules and the
//! obstacle.

mod aggregate;
mod kind;
pub mod mismatch;
mod report;
mod trials;
mod variants;
pub mod vs_safe_mpc;

pub use aggregate::{Summary, summarize};
pub use kind::Experiment;
pub use trials::{dir, run_trial, trial_columns, trial_config};
pub use variants::{Lengths, Variant, variants};

use crate::config::Config;
use crate::report::table::csv;
use crate::run::write_atomic;
use anyhow::bail;
use std::path::{Path, PathBuf};

/// Aggregates what the trials wrote: summaries, plots, report. `wall` is the experiment's wall
/// time when this process ran it.
pub fn merge(
    out: &Path,
    exp: Experiment,
    cfg: &Config,
    len: Lengths,
    wall: Option<f64>,
) -> anyhow::Result<PathBuf> {
    match exp {
        Experiment::PlantMismatch => return mismatch::merge(out, cfg, wall),
        Experiment::VsSafeMpc => return vs_safe_mpc::merge(out, cfg, wall),
        _ => {}
    }
    let name = exp.name();
    let vs = variants(exp, cfg, len);
    let d = dir(out, exp);
    std::fs::create_dir_all(d.join("summary"))?;
    // The wall time of the last complete `experiment` invocation survives later merges.
    let wall_file = d.join("wall_s.txt");
    let wall = match wall {
        Some(w) => {
            write_atomic(&wall_file, format!("{w:.1}\n").as_bytes())?;
            Some(w)
        }
        None => std::fs::read_to_string(&wall_file).ok().and_then(|t| t.trim().parse().ok()),
    };
    std::fs::create_dir_all(d.join("plots"))?;
    let sums: Vec<Summary> = vs.iter().map(|v| summarize(out, exp, v)).collect::<Result<_, _>>()?;
    if sums.iter().all(|s| s.trials == 0) {
        bail!("{}: no trial results yet; run `hcmpc-train experiment {name}` first", d.display());
    }
    let mut header: Vec<String> = Vec::new();
    for c in trial_columns() {
        header.push(format!("{c}_mean"));
        header.push(format!("{c}_std"));
    }
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    for (v, s) in vs.iter().zip(&sums) {
        let rows =
            s.mean.iter().zip(&s.std).map(|(m, sd)| m.iter().zip(sd).flat_map(|(a, b)| [*a, *b]).collect());
        write_atomic(&d.join("summary").join(format!("{}.csv", v.name)), csv(&hdr, rows).as_bytes())?;
    }
    let curves: Vec<(&Variant, &Summary)> = vs.iter().zip(&sums).filter(|(_, s)| s.trials > 0).collect();
    let panels = [
        ("average task return (violation cost excluded)", Some("samples"), "avg_task_return"),
        ("average task return (violation cost excluded)", None, "avg_task_return"),
        ("actual violations per iteration", None, "violations"),
        ("boundary violations per iteration", None, "boundary_violations"),
        ("episodes without a failure (the thesis' success rate)", None, "no_failure_rate"),
        ("actual violations, cumulative", Some("samples"), "violations_total"),
    ];
    report::figure(&d.join("plots").join(format!("{name}.png")), &panels, &curves)?;
    let md = report::markdown(exp, cfg, len, &vs, &sums, wall);
    let p = d.join("report.md");
    write_atomic(&p, md.as_bytes())?;
    Ok(p)
}
