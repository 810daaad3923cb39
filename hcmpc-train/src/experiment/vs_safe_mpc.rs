//! Experiment `vs-safe-mpc`: HCMPC's final controller in the deployed mode
//! (`hcmpc`, and its policy mean alone, unfiltered: `hcmpc-mean`) against safe MPC on the same
//! run's stage-1 model at K = 1000 ([`REFERENCE_K`]) and at HCMPC's K (`stage3.candidates`),
//! over trials, on the fixed scenario and on the randomised one (goal and obstacle drawn per
//! episode), held-out episodes only ([`crate::evaluate`], no learning, physical fallback).
//!
//! Layout under `<out>/vs-safe-mpc/`:
//!
//! | path | what |
//! |---|---|
//! | `trials/trial_II.csv` | one row per scenario and controller ([`COLUMNS`]) |
//! | `summary/vs-safe-mpc.csv` | per scenario and controller over the trials ([`SUMMARY_COLUMNS`]), with the paired per-trial differences against safe MPC at K = 1000 |
//! | `plots/vs-safe-mpc.png` | return, success and µs per step per trial |
//! | `report.md` | the tables and the acceptance figures beside the measured ones |
//!
//! Trial `i` trains (or resumes) two runs of seed `seed + i`: `<out>/base/seed_<s>` on the
//! fixed scenario (shared with the other experiments) and `<out>/base_random/seed_<s>` on
//! the random one, each stages 1-3, and evaluates each on its own scenario; a trial whose CSV
//! exists is not rerun.

use super::Experiment;
use crate::config::{Config, Scenario};
use crate::evaluate::{self, Options, Summary, Which};
use crate::pipeline::{self, Stages};
use crate::report::plot::{self, BLUE, GREEN, GREY, ORANGE, Series};
use crate::run::{Ctx, RunDir, write_atomic};
use anyhow::{Context, anyhow, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The experiment's name ([`Experiment::VsSafeMpc`]).
pub const NAME: &str = Experiment::VsSafeMpc.name();

/// Safe MPC's reference K (the thesis' K, and the default `stage1.mpc.candidates`).
pub const REFERENCE_K: usize = 1000;

/// The scenarios, in order.
pub const SCENARIOS: [Scenario; 2] = [Scenario::Fixed, Scenario::Random];

/// Success (final fingertip distance below this and no contact), m: `evaluate`'s.
pub const SUCCESS_DISTANCE_M: f64 = 0.02;

/// Columns of a trial CSV: `candidates` is the controller's K (0: the policy mean alone);
/// `episodes_with_contact` counts episodes with an actual violation, `episodes_far` those that
/// ended ≥ 2 cm from the goal, `episodes_with_fallback` those with a backup or brake step.
pub const COLUMNS: [&str; 17] = [
    "scenario",
    "controller",
    "candidates",
    "episodes",
    "return_mean",
    "return_std",
    "success_rate",
    "final_distance_mm_mean",
    "actual_violations",
    "episodes_with_contact",
    "episodes_far",
    "episodes_with_fallback",
    "boundary_violations",
    "backup_steps",
    "brake_steps",
    "min_clearance_mm",
    "us_per_step",
];

/// Columns of the summary CSV. `return_std` is the std over trials of the trials' means;
/// `return_diff_*` the paired per-trial differences `controller − safe-mpc-k1000` (mean, its
/// standard error: sample std / √n), `us_ratio_*` the per-trial `µs(controller) /
/// µs(safe-mpc-k1000)`; `contact_share_max` the worst trial's share of episodes with a
/// contact.
pub const SUMMARY_COLUMNS: [&str; 20] = [
    "scenario",
    "controller",
    "candidates",
    "trials",
    "episodes",
    "return_mean",
    "return_std",
    "success_rate_mean",
    "success_rate_min",
    "final_distance_mm_mean",
    "actual_violations",
    "episodes_with_contact",
    "contact_share_max",
    "episodes_far",
    "episodes_with_fallback",
    "us_per_step_mean",
    "return_diff_mean",
    "return_diff_se",
    "us_ratio_mean",
    "us_ratio_max",
];

/// The reference controller of the paired figures.
pub fn reference() -> String {
    safe_mpc_name(REFERENCE_K)
}

fn safe_mpc_name(k: usize) -> String {
    format!("safe-mpc-k{k}")
}

/// The safe-MPC K's evaluated: [`REFERENCE_K`] and HCMPC's (once if equal).
pub fn safe_mpc_ks(cfg: &Config) -> Vec<usize> {
    let mut v = vec![REFERENCE_K];
    if cfg.stage3.candidates != REFERENCE_K {
        v.push(cfg.stage3.candidates);
    }
    v
}

/// The controllers' names in table order.
pub fn controllers(cfg: &Config) -> Vec<String> {
    let mut v = vec!["hcmpc".to_string(), "hcmpc-mean".to_string()];
    v.extend(safe_mpc_ks(cfg).into_iter().map(safe_mpc_name));
    v
}

fn scenario_name(s: Scenario) -> &'static str {
    match s {
        Scenario::Fixed => "fixed",
        Scenario::Random => "random",
    }
}

/// The run directory of trial seed `seed` on `scenario`.
pub fn base_dir(out: &Path, scenario: Scenario, seed: u64) -> PathBuf {
    let base = match scenario {
        Scenario::Fixed => "base",
        Scenario::Random => "base_random",
    };
    out.join(base).join(format!("seed_{seed}"))
}

fn trial_csv(out: &Path, i: usize) -> PathBuf {
    out.join(NAME).join("trials").join(format!("trial_{i:02}.csv"))
}

/// Per-episode counts read back from `evaluate`'s episode CSV.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Counts {
    contact: usize,
    far: usize,
    fallback: usize,
}

fn episode_counts(dir: &RunDir, label: &str) -> anyhow::Result<Counts> {
    let p = dir.path(&format!("evaluation/{label}.csv"));
    let text = std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |c: &str| {
        header.iter().position(|h| *h == c).ok_or_else(|| anyhow!("{}: no column {c}", p.display()))
    };
    let (v, d, b, k) =
        (col("actual_violations")?, col("final_distance_m")?, col("backup_steps")?, col("brake_steps")?);
    let mut n = Counts::default();
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let f = l
            .split(',')
            .map(|x| x.parse::<f64>().map_err(|_| anyhow!("{}: bad number {x:?}", p.display())))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        if f.len() != header.len() {
            bail!("{}: a row of {} fields", p.display(), f.len());
        }
        n.contact += (f[v] > 0.0) as usize;
        n.far += (f[d] >= SUCCESS_DISTANCE_M) as usize;
        n.fallback += (f[b] + f[k] > 0.0) as usize;
    }
    Ok(n)
}

fn row(scenario: Scenario, candidates: usize, s: &Summary, n: Counts) -> String {
    format!(
        "{},{},{candidates},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        scenario_name(scenario),
        s.controller,
        s.episodes,
        s.return_mean,
        s.return_std,
        s.success_rate,
        s.final_distance_mm_mean,
        s.actual_violations,
        n.contact,
        n.far,
        n.fallback,
        s.boundary_violations,
        s.backup_steps,
        s.brake_steps,
        s.min_clearance_mm,
        s.us_per_step
    )
}

/// Trains (or resumes) the run of `cfg` on `scenario` for trial seed `cfg.seed`, stages 1-3.
fn train(out: &Path, cfg: &Config, scenario: Scenario, i: usize) -> anyhow::Result<(RunDir, Config)> {
    let mut c = cfg.clone();
    c.task.scenario = scenario;
    let dir = RunDir::new(base_dir(out, scenario, c.seed));
    if dir.config().exists() {
        c.threads = crate::run::existing(&dir)?.threads;
    }
    crate::run::open(&dir, &c)?;
    let mut ctx = Ctx::new(&c, &dir);
    ctx.verbose = false;
    pipeline::run(&mut ctx, Stages::All)
        .with_context(|| format!("trial {i}: stages 1-3 on the {} scenario", scenario_name(scenario)))?;
    // Evaluation runs with this process' threads (the stored value only keeps the
    // configuration equal to the run's).
    c.threads = cfg.threads;
    Ok((dir, c))
}

/// Runs trial `i`: for each scenario, the run of seed `cfg.seed + i` on it (stages 1-3;
/// resumed if present), then `episodes` held-out episodes of every controller. `by_scenario`
/// holds the configuration of each of [`SCENARIOS`] (the user's keys over that scenario's
/// defaults, `Config::parse_for`).
pub fn run_trial(
    out: &Path,
    by_scenario: &[Config; 2],
    i: usize,
    threads: usize,
    episodes: usize,
) -> anyhow::Result<()> {
    let p = trial_csv(out, i);
    if p.exists() {
        return Ok(());
    }
    let mut text = COLUMNS.join(",");
    text.push('\n');
    for (scenario, cfg) in SCENARIOS.into_iter().zip(by_scenario) {
        let mut tcfg = super::trial_config(cfg, i);
        tcfg.threads = threads;
        let (dir, rcfg) = train(out, &tcfg, scenario, i)?;
        let what = |c: &str| format!("trial {i}: {c} on the {} scenario", scenario_name(scenario));
        let opts = Options {
            controllers: vec![Which::Hcmpc],
            episodes,
            scenario: Some(scenario),
            label: Some(NAME.into()),
            ..Options::default()
        };
        for s in evaluate::run(&dir, &rcfg, &opts).with_context(|| what("hcmpc"))? {
            let k = if s.controller == "hcmpc" { rcfg.stage3.candidates } else { 0 };
            let n = episode_counts(&dir, &s.label)?;
            text.push_str(&row(scenario, k, &s, n));
            text.push('\n');
        }
        for k in safe_mpc_ks(&rcfg) {
            let name = safe_mpc_name(k);
            let opts = Options {
                controllers: vec![Which::SafeMpc],
                episodes,
                scenario: Some(scenario),
                candidates: Some(k),
                label: Some(format!("{NAME}_{name}")),
                ..Options::default()
            };
            for mut s in evaluate::run(&dir, &rcfg, &opts).with_context(|| what(&name))? {
                let n = episode_counts(&dir, &s.label)?;
                s.controller = name.clone();
                text.push_str(&row(scenario, k, &s, n));
                text.push('\n');
            }
        }
    }
    std::fs::create_dir_all(p.parent().expect("has a parent"))?;
    write_atomic(&p, text.as_bytes())
}

/// One trial row, parsed: scenario, controller and the numbers of `COLUMNS[2..]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// The trial (seed offset).
    pub trial: usize,
    /// `fixed` or `random`.
    pub scenario: String,
    /// The controller's name in the trial CSV.
    pub controller: String,
    /// `COLUMNS[2..]`, in order.
    pub v: Vec<f64>,
}

impl Cell {
    /// The value of column `name` of [`COLUMNS`].
    pub fn get(&self, name: &str) -> f64 {
        let i = COLUMNS.iter().position(|c| *c == name).expect("a known column");
        self.v[i - 2]
    }
}

/// Reads a trial CSV (trial number `trial`).
pub fn read_trial(p: &Path, trial: usize) -> anyhow::Result<Vec<Cell>> {
    let rows = crate::report::table::read_keyed(p, &COLUMNS, 2, &format!("{NAME} trial"))?;
    Ok(rows
        .into_iter()
        .map(|(k, v)| {
            let [scenario, controller]: [String; 2] = k.try_into().unwrap_or_default();
            Cell { trial, scenario, controller, v }
        })
        .collect())
}

/// One trial's figures of a controller, for the plot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrialPoint {
    /// The trial (seed offset).
    pub trial: usize,
    /// Mean return of the trial's episodes.
    pub return_mean: f64,
    /// Success rate of the trial's episodes.
    pub success_rate: f64,
    /// Mean wall time of a decision, µs.
    pub us_per_step: f64,
}

/// Per scenario and controller over the trials ([`SUMMARY_COLUMNS`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Agg {
    /// `fixed` or `random`.
    pub scenario: String,
    /// The controller's name.
    pub controller: String,
    /// Its K (0: the policy mean alone).
    pub candidates: f64,
    /// Trials with a row for it.
    pub trials: usize,
    /// Episodes over all trials.
    pub episodes: f64,
    /// Mean over the trials of the trials' mean returns.
    pub return_mean: f64,
    /// Std over the trials of the trials' mean returns.
    pub return_std: f64,
    /// Success rate over all episodes (episode-weighted).
    pub success_rate_mean: f64,
    /// The worst trial's success rate.
    pub success_rate_min: f64,
    /// Mean final fingertip distance (episode-weighted), mm.
    pub final_distance_mm_mean: f64,
    /// Steps that penetrated an obstacle, over all trials.
    pub actual_violations: f64,
    /// Episodes with an actual violation, over all trials.
    pub episodes_with_contact: f64,
    /// The worst trial's share of episodes with a contact.
    pub contact_share_max: f64,
    /// Episodes that ended ≥ 2 cm from the goal, over all trials.
    pub episodes_far: f64,
    /// Episodes with a backup or brake step, over all trials.
    pub episodes_with_fallback: f64,
    /// Mean over the trials of the mean decision time, µs.
    pub us_per_step_mean: f64,
    /// Mean of the paired per-trial return differences to safe MPC at K = 1000.
    pub return_diff_mean: f64,
    /// Standard error of that mean (sample std / √n).
    pub return_diff_se: f64,
    /// Mean of the per-trial ratios µs(controller) / µs(safe MPC at K = 1000).
    pub us_ratio_mean: f64,
    /// Largest of those ratios.
    pub us_ratio_max: f64,
    /// Per trial, for the plot.
    pub per_trial: Vec<TrialPoint>,
}

impl Agg {
    fn values(&self) -> Vec<String> {
        let f = [
            self.candidates,
            self.trials as f64,
            self.episodes,
            self.return_mean,
            self.return_std,
            self.success_rate_mean,
            self.success_rate_min,
            self.final_distance_mm_mean,
            self.actual_violations,
            self.episodes_with_contact,
            self.contact_share_max,
            self.episodes_far,
            self.episodes_with_fallback,
            self.us_per_step_mean,
            self.return_diff_mean,
            self.return_diff_se,
            self.us_ratio_mean,
            self.us_ratio_max,
        ];
        let mut v = vec![self.scenario.clone(), self.controller.clone()];
        v.extend(f.iter().map(|x| x.to_string()));
        v
    }
}

fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() { f64::NAN } else { xs.iter().sum::<f64>() / xs.len() as f64 }
}

/// Population std (over trials, as the other experiments' summaries).
fn std(xs: &[f64]) -> f64 {
    let m = mean(xs);
    mean(&xs.iter().map(|x| (x - m).powi(2)).collect::<Vec<_>>()).sqrt()
}

/// Standard error of the mean: sample std (n − 1) / √n; NaN below two values.
pub fn standard_error(xs: &[f64]) -> f64 {
    let n = xs.len();
    if n < 2 {
        return f64::NAN;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() / (n as f64).sqrt()
}

/// Aggregates trial rows: one [`Agg`] per scenario and controller seen, in first-seen order.
pub fn aggregate(cells: &[Cell]) -> Vec<Agg> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for c in cells {
        let k = (c.scenario.clone(), c.controller.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let reference = reference();
    keys.into_iter()
        .map(|(sc, ctl)| {
            let mine: Vec<&Cell> = cells.iter().filter(|c| c.scenario == sc && c.controller == ctl).collect();
            let col = |name: &str| mine.iter().map(|c| c.get(name)).collect::<Vec<f64>>();
            let sum = |name: &str| col(name).iter().sum::<f64>();
            let (mut diffs, mut ratios) = (Vec::new(), Vec::new());
            for c in &mine {
                if let Some(r) =
                    cells.iter().find(|r| r.trial == c.trial && r.scenario == sc && r.controller == reference)
                {
                    diffs.push(c.get("return_mean") - r.get("return_mean"));
                    ratios.push(c.get("us_per_step") / r.get("us_per_step"));
                }
            }
            let shares: Vec<f64> =
                mine.iter().map(|c| c.get("episodes_with_contact") / c.get("episodes").max(1.0)).collect();
            let episodes = sum("episodes");
            // Episode-weighted where the trials' episode counts differ.
            let weighted = |name: &str| {
                mine.iter().map(|c| c.get(name) * c.get("episodes")).sum::<f64>() / episodes.max(1.0)
            };
            Agg {
                scenario: sc.clone(),
                controller: ctl.clone(),
                candidates: mine[0].get("candidates"),
                trials: mine.len(),
                episodes,
                return_mean: mean(&col("return_mean")),
                return_std: std(&col("return_mean")),
                success_rate_mean: weighted("success_rate"),
                success_rate_min: col("success_rate").into_iter().fold(f64::INFINITY, f64::min),
                final_distance_mm_mean: weighted("final_distance_mm_mean"),
                actual_violations: sum("actual_violations"),
                episodes_with_contact: sum("episodes_with_contact"),
                contact_share_max: shares.into_iter().fold(0.0, f64::max),
                episodes_far: sum("episodes_far"),
                episodes_with_fallback: sum("episodes_with_fallback"),
                us_per_step_mean: mean(&col("us_per_step")),
                return_diff_mean: mean(&diffs),
                return_diff_se: standard_error(&diffs),
                us_ratio_mean: mean(&ratios),
                us_ratio_max: ratios.iter().copied().fold(f64::NAN, f64::max),
                per_trial: mine
                    .iter()
                    .map(|c| TrialPoint {
                        trial: c.trial,
                        return_mean: c.get("return_mean"),
                        success_rate: c.get("success_rate"),
                        us_per_step: c.get("us_per_step"),
                    })
                    .collect(),
            }
        })
        .collect()
}

/// The trial CSVs on disk, sorted, with their trial numbers.
fn trial_files(d: &Path) -> Vec<(usize, PathBuf)> {
    let mut files: Vec<(usize, PathBuf)> = match std::fs::read_dir(d.join("trials")) {
        Ok(rd) => rd
            .flatten()
            .map(|e| e.path())
            .filter_map(|p| {
                let stem = p.file_stem()?.to_str()?.strip_prefix("trial_")?.parse().ok()?;
                (p.extension()? == "csv").then_some((stem, p))
            })
            .collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    files
}

/// Aggregates the trials on disk: summary CSV, plot, report.
pub fn merge(out: &Path, cfg: &Config, wall: Option<f64>) -> anyhow::Result<PathBuf> {
    let d = out.join(NAME);
    let files = trial_files(&d);
    if files.is_empty() {
        bail!("{}: no trial results yet; run `hcmpc-train experiment {NAME}` first", d.display());
    }
    let mut cells = Vec::new();
    for (i, p) in &files {
        cells.extend(read_trial(p, *i)?);
    }
    let aggs = aggregate(&cells);
    std::fs::create_dir_all(d.join("summary"))?;
    std::fs::create_dir_all(d.join("plots"))?;
    let mut csv = SUMMARY_COLUMNS.join(",");
    csv.push('\n');
    for a in &aggs {
        csv.push_str(&a.values().join(","));
        csv.push('\n');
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
    plot_trials(&d.join("plots").join(format!("{NAME}.png")), &aggs)?;
    let md = markdown(cfg, &aggs, files.len(), wall);
    let p = d.join("report.md");
    write_atomic(&p, md.as_bytes())?;
    Ok(p)
}

fn plot_trials(path: &Path, aggs: &[Agg]) -> anyhow::Result<()> {
    let color = |c: &str| match c {
        "hcmpc" => BLUE,
        "hcmpc-mean" => ORANGE,
        c if c == reference() => GREEN,
        _ => GREY,
    };
    let series = |sc: &str, f: &dyn Fn(&TrialPoint) -> f64| -> Vec<Series> {
        aggs.iter()
            .filter(|a| a.scenario == sc)
            .map(|a| {
                let pts = a.per_trial.iter().map(|t| (t.trial as f64, f(t))).collect();
                let s = Series::line(&a.controller, color(&a.controller), pts).markers();
                if a.controller.starts_with("safe-mpc") && a.controller != reference() {
                    s.dashed()
                } else {
                    s
                }
            })
            .collect()
    };
    let mut panels = Vec::new();
    for sc in ["fixed", "random"] {
        if !aggs.iter().any(|a| a.scenario == sc) {
            continue;
        }
        panels.push((format!("{sc}: return per episode"), "trial", "return", series(sc, &|t| t.return_mean)));
        panels.push((
            format!("{sc}: success rate"),
            "trial",
            "success rate",
            series(sc, &|t| t.success_rate),
        ));
        panels.push((
            format!("{sc}: decision time (log10 µs per step)"),
            "trial",
            "log10 µs",
            series(sc, &|t| t.us_per_step.max(1e-3).log10()),
        ));
    }
    plot::lines(path, (1500, 450 * panels.len().div_ceil(3) as u32), 3, &panels)
}

fn find<'a>(aggs: &'a [Agg], sc: &str, ctl: &str) -> Option<&'a Agg> {
    aggs.iter().find(|a| a.scenario == sc && a.controller == ctl)
}

fn holds(ok: bool) -> &'static str {
    if ok { "yes" } else { "**no**" }
}

fn markdown(cfg: &Config, aggs: &[Agg], trials: usize, wall: Option<f64>) -> String {
    let mut m = format!("# Experiment `{NAME}`\n\n");
    let _ = writeln!(
        m,
        "Profile {}, base seed {}, {trials} trial(s). Each trial trains the pipeline twice (stages 1-3): on the \
         fixed scenario (`base/seed_<s>`) and on the random one (`base_random/seed_<s>`, goal and obstacle drawn \
         per episode), and evaluates, on held-out episodes of the run's own scenario (seeds disjoint from \
         training), stage 3's final controller in the deployed mode (`hcmpc`, K = {}), its policy mean alone, \
         unfiltered (`hcmpc-mean`), and safe MPC on the same run's stage-1 model (`safe-mpc-kK`, H = {}) at \
         K = {REFERENCE_K} and at HCMPC's K. No learning, the fallback physical; violations are the simulator's \
         ground truth (the continuous in-step sweep). Success: final fingertip distance < 2 cm and no contact. \
         Paired differences are per trial (same run, same episodes), their standard error the sample std / √n.\n",
        cfg.profile.name(),
        cfg.seed,
        cfg.stage3.candidates,
        cfg.stage1.mpc.horizon,
    );
    if let Some(w) = wall {
        let _ = writeln!(m, "Wall time of the last complete `experiment {NAME}` invocation: {w:.0} s.\n");
    }
    m.push_str(
        "| scenario | controller | K | trials | episodes | return (mean ± std over trials) | success, mean / worst trial | final distance [mm] | actual violations | episodes with a contact | ended ≥ 2 cm away | with a fallback step | µs per step | return − safe-mpc-k1000 (± SE) | µs / safe-mpc-k1000 (mean, max) |\n\
         |---|---|---:|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---|---|\n",
    );
    for a in aggs {
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {} | {:.3} ± {:.3} | {:.3} / {:.2} | {:.1} | {} | {} | {} | {} | {:.0} | {:+.3} ± {:.3} | {:.3}, {:.3} |",
            a.scenario,
            a.controller,
            a.candidates,
            a.trials,
            a.episodes,
            a.return_mean,
            a.return_std,
            a.success_rate_mean,
            a.success_rate_min,
            a.final_distance_mm_mean,
            a.actual_violations,
            a.episodes_with_contact,
            a.episodes_far,
            a.episodes_with_fallback,
            a.us_per_step_mean,
            a.return_diff_mean,
            a.return_diff_se,
            a.us_ratio_mean,
            a.us_ratio_max,
        );
    }
    let _ = writeln!(m, "\n![{NAME}](plots/{NAME}.png)\n\n## Acceptance\n");
    m.push_str("| scenario | criterion | required | measured | holds? |\n|---|---|---|---|---|\n");
    let r = reference();
    if let Some(h) = find(aggs, "fixed", "hcmpc") {
        let _ = writeln!(
            m,
            "| fixed | hcmpc: success | ≥ 0.98 | {:.3} (worst trial {:.2}) | {} |",
            h.success_rate_mean,
            h.success_rate_min,
            holds(h.success_rate_mean >= 0.98)
        );
        if find(aggs, "fixed", &r).is_some() {
            let _ = writeln!(
                m,
                "| fixed | hcmpc: return ≥ {r}'s − 1 SE of the paired differences | difference ≥ −{:.3} | {:+.3} (SE {:.3}, {} trials) | {} |",
                h.return_diff_se,
                h.return_diff_mean,
                h.return_diff_se,
                h.trials,
                holds(h.return_diff_mean >= -h.return_diff_se)
            );
            let _ = writeln!(
                m,
                "| fixed | hcmpc: µs per step ≤ 1/10 of {r}'s | ratio ≤ 0.100 | {:.3} (mean of per-trial ratios; worst trial {:.3}) | {} |",
                h.us_ratio_mean,
                h.us_ratio_max,
                holds(h.us_ratio_mean <= 0.1)
            );
        }
        let _ = writeln!(
            m,
            "| fixed | hcmpc: actual violations | 0 | {} | {} |",
            h.actual_violations,
            holds(h.actual_violations == 0.0)
        );
    }
    if let Some(u) = find(aggs, "fixed", "hcmpc-mean") {
        let _ = writeln!(
            m,
            "| fixed | hcmpc-mean (unfiltered): episodes with a contact | ≤ 5 % in every trial | worst trial {:.1} %, all trials {} of {} | {} |",
            100.0 * u.contact_share_max,
            u.episodes_with_contact,
            u.episodes,
            holds(u.contact_share_max <= 0.05)
        );
    }
    if let Some(h) = find(aggs, "random", "hcmpc") {
        let _ = writeln!(
            m,
            "| random | hcmpc: success on held-out scenarios | ≥ 0.90 | {:.3} (worst trial {:.2}) | {} |",
            h.success_rate_mean,
            h.success_rate_min,
            holds(h.success_rate_mean >= 0.9)
        );
        let _ = writeln!(
            m,
            "| random | hcmpc: actual violations | 0 | {} | {} |",
            h.actual_violations,
            holds(h.actual_violations == 0.0)
        );
        if let Some(s) = find(aggs, "random", &r) {
            let _ = writeln!(
                m,
                "| random | (beside it) {r}: success, actual violations | — | {:.3}, {} | — |",
                s.success_rate_mean, s.actual_violations
            );
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(trial: usize, sc: &str, ctl: &str, ret: f64, success: f64, us: f64) -> Cell {
        let mut v = vec![0.0; COLUMNS.len() - 2];
        let mut c = Cell { trial, scenario: sc.into(), controller: ctl.into(), v: Vec::new() };
        let set = |v: &mut Vec<f64>, name: &str, x: f64| {
            v[COLUMNS.iter().position(|c| *c == name).unwrap() - 2] = x;
        };
        set(&mut v, "episodes", 10.0);
        set(&mut v, "return_mean", ret);
        set(&mut v, "success_rate", success);
        set(&mut v, "us_per_step", us);
        set(&mut v, "episodes_with_contact", trial as f64);
        c.v = v;
        c
    }

    #[test]
    fn paired_differences_and_ratios_are_per_trial() {
        let cells = vec![
            cell(0, "fixed", "hcmpc", -2.0, 1.0, 100.0),
            cell(0, "fixed", "safe-mpc-k1000", -2.5, 0.9, 1000.0),
            cell(1, "fixed", "hcmpc", -3.0, 0.8, 300.0),
            cell(1, "fixed", "safe-mpc-k1000", -2.5, 1.0, 2000.0),
            cell(2, "fixed", "hcmpc", -1.0, 0.9, 100.0),
            cell(2, "fixed", "safe-mpc-k1000", -1.0, 1.0, 500.0),
        ];
        let a = aggregate(&cells);
        assert_eq!(a.len(), 2);
        let h = &a[0];
        assert_eq!((h.scenario.as_str(), h.controller.as_str(), h.trials), ("fixed", "hcmpc", 3));
        assert!((h.return_mean + 2.0).abs() < 1e-12);
        // Differences 0.5, -0.5, 0: mean 0, sample std 0.5, SE 0.5 / √3.
        assert!(h.return_diff_mean.abs() < 1e-12);
        assert!((h.return_diff_se - 0.5 / 3f64.sqrt()).abs() < 1e-12);
        assert!((h.us_ratio_mean - (0.1 + 0.15 + 0.2) / 3.0).abs() < 1e-12);
        assert!((h.us_ratio_max - 0.2).abs() < 1e-12);
        assert!((h.success_rate_mean - 0.9).abs() < 1e-12 && (h.success_rate_min - 0.8).abs() < 1e-12);
        assert!((h.contact_share_max - 0.2).abs() < 1e-12 && h.episodes_with_contact == 3.0);
        assert_eq!((a[1].return_diff_mean, a[1].us_ratio_mean), (0.0, 1.0));
        assert!(standard_error(&[1.0]).is_nan());
    }

    #[test]
    fn the_reference_k_is_evaluated_once_when_hcmpc_uses_it() {
        let mut cfg = Config::profile(crate::config::Profile::Embedded);
        assert_eq!(controllers(&cfg), ["hcmpc", "hcmpc-mean", "safe-mpc-k1000", "safe-mpc-k128"]);
        cfg.stage3.candidates = 1000;
        assert_eq!(safe_mpc_ks(&cfg), [1000]);
    }
}
