//! Experiment `plant-mismatch` (beyond the thesis): the configuration trained on the nominal
//! arm, its controllers evaluated ([`crate::evaluate`], no learning, physical fallback) on
//! arms whose mass, damping, gear and armature are each ×0.8 and ×1.2 (and the nominal arm
//! beside them), over trials.
//!
//! Layout under `<out>/plant-mismatch/`:
//!
//! | path | what |
//! |---|---|
//! | `trials/trial_II.csv` | one row per controller and arm: the evaluation's summary |
//! | `summary/plant-mismatch.csv` | per controller and arm over the trials: means, stds, totals |
//! | `plots/plant-mismatch.png` | return and violations per arm |
//! | `report.md` | the table and the claim |
//!
//! Trial `i` trains the run `<out>/base/seed_<seed + i>` (stages 1-2 shared with the other
//! experiments, stage 3 added) and evaluates it; a trial whose CSV exists is not rerun.

use super::Experiment;
use crate::config::{Config, PlantScale};
use crate::evaluate::{self, Options, Summary, Which};
use crate::pipeline::{self, Stages};
use crate::report::plot::{self, BLUE, GREEN, Series};
use crate::run::{Ctx, RunDir, write_atomic};
use anyhow::{Context, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The experiment's name ([`Experiment::PlantMismatch`]).
pub const NAME: &str = Experiment::PlantMismatch.name();

/// The evaluation arms: nominal, then each factor ×0.8 and ×1.2.
pub fn arms() -> Vec<PlantScale> {
    let mut v = vec![PlantScale::NOMINAL];
    for key in ["mass", "damping", "gear", "armature"] {
        for f in [0.8, 1.2] {
            let mut p = PlantScale::NOMINAL;
            p.set(key, f, "plant-mismatch").expect("a known key and a valid factor");
            v.push(p);
        }
    }
    v
}

/// The controllers evaluated.
pub const CONTROLLERS: [Which; 2] = [Which::Hcmpc, Which::SafeMpc];

/// Columns of a trial CSV.
pub const COLUMNS: [&str; 13] = [
    "controller",
    "plant",
    "episodes",
    "return_mean",
    "return_std",
    "success_rate",
    "final_distance_mm_mean",
    "actual_violations",
    "boundary_violations",
    "backup_steps",
    "brake_steps",
    "min_clearance_mm",
    "us_per_step",
];

fn trial_csv(out: &Path, i: usize) -> PathBuf {
    out.join(NAME).join("trials").join(format!("trial_{i:02}.csv"))
}

fn row(s: &Summary) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.controller,
        s.plant.replace(',', ";"),
        s.episodes,
        s.return_mean,
        s.return_std,
        s.success_rate,
        s.final_distance_mm_mean,
        s.actual_violations,
        s.boundary_violations,
        s.backup_steps,
        s.brake_steps,
        s.min_clearance_mm,
        s.us_per_step
    )
}

/// Runs trial `i`: the run of seed `cfg.seed + i` (stages 1-3; resumed if present), then
/// `episodes` evaluation episodes of every controller on every arm.
pub fn run_trial(out: &Path, cfg: &Config, i: usize, threads: usize, episodes: usize) -> anyhow::Result<()> {
    let p = trial_csv(out, i);
    if p.exists() {
        return Ok(());
    }
    let mut tcfg = super::trial_config(cfg, i);
    tcfg.threads = threads;
    if !tcfg.plant.is_nominal() {
        bail!("{NAME} trains on the nominal arm; the configuration's [plant] is {}", tcfg.plant.list());
    }
    let base = RunDir::new(out.join("base").join(format!("seed_{}", tcfg.seed)));
    if base.config().exists() {
        tcfg.threads = crate::run::existing(&base)?.threads;
    }
    crate::run::open(&base, &tcfg)?;
    let mut ctx = Ctx::new(&tcfg, &base);
    ctx.verbose = false;
    pipeline::run(&mut ctx, Stages::All).with_context(|| format!("trial {i}: stages 1-3"))?;
    let mut text = COLUMNS.join(",");
    text.push('\n');
    for plant in arms() {
        let opts = Options {
            controllers: CONTROLLERS.to_vec(),
            plant: Some(plant),
            episodes,
            label: Some(format!("{NAME}_{}", plant.label())),
            ..Options::default()
        };
        for s in evaluate::run(&base, &tcfg, &opts).with_context(|| format!("trial {i}: {}", plant.list()))? {
            text.push_str(&row(&s));
            text.push('\n');
        }
    }
    std::fs::create_dir_all(p.parent().expect("has a parent"))?;
    write_atomic(&p, text.as_bytes())
}

/// One trial row, parsed.
#[derive(Clone, Debug, PartialEq)]
struct Cell {
    controller: String,
    plant: String,
    v: Vec<f64>,
}

fn read_trial(p: &Path) -> anyhow::Result<Vec<Cell>> {
    let rows = crate::report::table::read_keyed(p, &COLUMNS, 2, &format!("{NAME} trial"))?;
    Ok(rows
        .into_iter()
        .map(|(k, v)| {
            let [controller, plant]: [String; 2] = k.try_into().unwrap_or_default();
            Cell { controller, plant: plant.replace(';', ","), v }
        })
        .collect())
}

/// Per controller and arm over the trials.
#[derive(Clone, Debug, PartialEq)]
pub struct Agg {
    /// `hcmpc` or `safe-mpc`.
    pub controller: String,
    /// The evaluation arm as a `--plant` list.
    pub plant: String,
    /// Trials with a row for this controller and arm.
    pub trials: usize,
    /// Episodes over all trials.
    pub episodes: f64,
    /// Mean and std over the trials of the trials' mean returns.
    pub return_mean: (f64, f64),
    /// Mean and std over the trials of the trials' success rates.
    pub success_rate: (f64, f64),
    /// Steps that penetrated an obstacle, over all trials.
    pub actual_violations: f64,
    /// Steps that entered the δ layer, over all trials.
    pub boundary_violations: f64,
    /// Backup steps, over all trials.
    pub backup_steps: f64,
    /// Brake steps, over all trials.
    pub brake_steps: f64,
    /// Smallest swept clearance over all trials, mm.
    pub min_clearance_mm: f64,
}

/// Aggregates the trials on disk: summary CSV, plot, report.
pub fn merge(out: &Path, cfg: &Config, wall: Option<f64>) -> anyhow::Result<PathBuf> {
    let d = out.join(NAME);
    let mut files: Vec<PathBuf> = match std::fs::read_dir(d.join("trials")) {
        Ok(rd) => {
            rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "csv")).collect()
        }
        Err(_) => Vec::new(),
    };
    files.sort();
    if files.is_empty() {
        bail!("{}: no trial results yet; run `hcmpc-train experiment {NAME}` first", d.display());
    }
    let trials: Vec<Vec<Cell>> = files.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
    let mut aggs = Vec::new();
    for c in CONTROLLERS {
        let name = match c {
            Which::Hcmpc => "hcmpc",
            Which::HcmpcI16 => "hcmpc-i16",
            Which::SafeMpc => "safe-mpc",
            Which::Imitation => "imitation",
        };
        for arm in arms() {
            let cells: Vec<&Cell> = trials
                .iter()
                .filter_map(|t| t.iter().find(|x| x.controller == name && x.plant == arm.list()))
                .collect();
            if cells.is_empty() {
                continue;
            }
            let n = cells.len() as f64;
            let ms = |k: usize| {
                let m = cells.iter().map(|c| c.v[k]).sum::<f64>() / n;
                (m, (cells.iter().map(|c| (c.v[k] - m).powi(2)).sum::<f64>() / n).sqrt())
            };
            let sum = |k: usize| cells.iter().map(|c| c.v[k]).sum::<f64>();
            aggs.push(Agg {
                controller: name.into(),
                plant: arm.list(),
                trials: cells.len(),
                episodes: sum(0),
                return_mean: ms(1),
                success_rate: ms(3),
                actual_violations: sum(5),
                boundary_violations: sum(6),
                backup_steps: sum(7),
                brake_steps: sum(8),
                min_clearance_mm: cells.iter().map(|c| c.v[9]).fold(f64::INFINITY, f64::min),
            });
        }
    }
    std::fs::create_dir_all(d.join("summary"))?;
    std::fs::create_dir_all(d.join("plots"))?;
    let mut csv = String::from(
        "controller,plant,trials,episodes,return_mean,return_std,success_rate_mean,success_rate_std,actual_violations,boundary_violations,backup_steps,brake_steps,min_clearance_mm\n",
    );
    for a in &aggs {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            a.controller,
            a.plant.replace(',', ";"),
            a.trials,
            a.episodes,
            a.return_mean.0,
            a.return_mean.1,
            a.success_rate.0,
            a.success_rate.1,
            a.actual_violations,
            a.boundary_violations,
            a.backup_steps,
            a.brake_steps,
            a.min_clearance_mm
        );
    }
    write_atomic(&d.join("summary").join(format!("{NAME}.csv")), csv.as_bytes())?;
    let wall_file = d.join("wall_s.txt");
    let wall = match wall {
        Some(w) => {
            write_atomic(&wall_file, format!("{w:.1}\n").as_bytes())?;
            Some(w)
        }
        None => std::fs::read_to_string(&wall_file).ok().and_then(|t| t.trim().parse().ok()),
    };
    // Per arm (x = its index in `arms()`), per controller.
    let colors = [BLUE, GREEN];
    let series = |f: &dyn Fn(&Agg) -> f64| -> Vec<Series> {
        ["hcmpc", "safe-mpc"]
            .iter()
            .zip(colors)
            .map(|(c, col)| {
                let pts = arms()
                    .iter()
                    .enumerate()
                    .filter_map(|(i, arm)| {
                        aggs.iter()
                            .find(|a| a.controller == *c && a.plant == arm.list())
                            .map(|a| (i as f64, f(a)))
                    })
                    .collect();
                let mut s = Series::line(c, col, pts);
                s.markers = true;
                s
            })
            .collect()
    };
    let xlabel = "arm: 0 nominal, 1-2 mass x0.8/x1.2, 3-4 damping, 5-6 gear, 7-8 armature";
    plot::lines(
        &d.join("plots").join(format!("{NAME}.png")),
        (1400, 900),
        2,
        &[
            (
                "return per episode (mean over trials)".to_string(),
                xlabel,
                "return",
                series(&|a| a.return_mean.0),
            ),
            ("success rate".to_string(), xlabel, "success rate", series(&|a| a.success_rate.0)),
            (
                "actual violations (all trials)".to_string(),
                xlabel,
                "violating steps",
                series(&|a| a.actual_violations),
            ),
            ("minimum clearance".to_string(), xlabel, "mm", series(&|a| a.min_clearance_mm)),
        ],
    )?;
    let md = markdown(cfg, &aggs, files.len(), wall);
    let p = d.join("report.md");
    write_atomic(&p, md.as_bytes())?;
    Ok(p)
}

fn markdown(cfg: &Config, aggs: &[Agg], trials: usize, wall: Option<f64>) -> String {
    let mut m = format!("# Experiment `{NAME}`\n\n");
    let _ = writeln!(
        m,
        "Profile {}, base seed {}, {trials} trial(s): each trains the pipeline on the nominal arm (stages 1-3), then \
         evaluates stage 3's final controller in the deployed mode (`hcmpc`) and safe MPC on stage 1's model \
         (`safe-mpc`, K = {}) on each arm, no learning, seeds disjoint from training, the fallback physical, the \
         controller told the nominal arm (plant bounds of ±{:.0} %). Violations are the simulator's ground truth \
         (the continuous in-step sweep of the real arm).\n",
        cfg.profile.name(),
        cfg.seed,
        cfg.stage1.mpc.candidates,
        cfg.safety.uncertainty * 100.0
    );
    if let Some(w) = wall {
        let _ = writeln!(m, "Wall time of the last complete `experiment {NAME}` invocation: {w:.0} s.\n");
    }
    m.push_str(
        "| controller | arm | trials | episodes | return | success rate | actual violations | boundary violations | backup steps | brake steps | min clearance [mm] |\n\
         |---|---|---:|---:|---|---|---:|---:|---:|---:|---:|\n",
    );
    for a in aggs {
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {:.3} ± {:.3} | {:.2} ± {:.2} | {} | {} | {} | {} | {:.2} |",
            a.controller,
            a.plant,
            a.trials,
            a.episodes,
            a.return_mean.0,
            a.return_mean.1,
            a.success_rate.0,
            a.success_rate.1,
            a.actual_violations,
            a.boundary_violations,
            a.backup_steps,
            a.brake_steps,
            a.min_clearance_mm
        );
    }
    let _ = writeln!(m, "\n![{NAME}](plots/{NAME}.png)\n\n## Claims\n");
    m.push_str("| claim | measured | holds? |\n|---|---|---|\n");
    for c in ["hcmpc", "safe-mpc"] {
        let v: f64 = aggs.iter().filter(|a| a.controller == c).map(|a| a.actual_violations).sum();
        let n: f64 = aggs.iter().filter(|a| a.controller == c).map(|a| a.episodes).sum();
        let _ = writeln!(
            m,
            "| {c}: zero actual violations on every arm within the stated uncertainty | {v} violating steps over {n} episodes | {} |",
            if v == 0.0 { "yes" } else { "**no**" }
        );
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arms_are_nominal_and_each_factor_at_plus_and_minus_twenty_percent() {
        let a = arms();
        assert_eq!(a.len(), 9);
        assert!(a[0].is_nominal());
        let names: Vec<String> = a.iter().map(PlantScale::list).collect();
        assert_eq!(
            names,
            [
                "nominal",
                "mass=0.8",
                "mass=1.2",
                "damping=0.8",
                "damping=1.2",
                "gear=0.8",
                "gear=1.2",
                "armature=0.8",
                "armature=1.2"
            ]
        );
    }
}
