//! The thesis' chapter-3 experiments (fig. 3.2-3.10), each a set of variants of stage 3 run
//! over `trials` seeds.
//!
//! Layout under `<out>/`:
//!
//! | path | what |
//! |---|---|
//! | `base/seed_<s>/` | a run directory with stages 1-2 and the export of trial seed `s` (shared by every experiment with the same configuration) |
//! | `<name>/trials/<variant>/trial_<i>.csv` | per iteration: [`train::COLUMNS`] + `wall_s` |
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

use crate::config::Config;
use crate::pipeline::{self, Stages};
use crate::plot::{self, Band, BandPanel};
use crate::report::csv;
use crate::run::{Ctx, RunDir, write_atomic};
use crate::shapes::{self, AtShapes, OBS};
use crate::stage3::train::{self, Method};
use crate::{export, stage1, stage2};
use anyhow::{Context, anyhow, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One curve of an experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    /// File-safe name.
    pub name: String,
    /// Legend label.
    pub label: String,
    pub method: Method,
    /// Σ's std (both dimensions).
    pub std: f64,
    /// δ, m.
    pub delta: f64,
    /// δ_TRPO.
    pub max_kl: f64,
    /// Stage-3 iterations.
    pub iterations: usize,
    /// E: dynamics models of the safety check (`stage3.ensemble`).
    pub ensemble: usize,
    /// δ per horizon step from this percentile of stage 1's error (`stage3.delta_per_step`)
    /// instead of `delta`.
    pub per_step: Option<crate::config::DeltaCalibration>,
}

/// The experiment names.
pub const NAMES: [&str; 8] = [
    "std",
    "boundary-layer",
    "std-vs-delta",
    "failure",
    "step-size",
    "vs-trpo",
    "model-uncertainty",
    crate::mismatch::NAME,
];

/// Iteration counts an experiment runs with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lengths {
    /// HCMPC iterations.
    pub hcmpc: usize,
    /// TRPO-baseline iterations (it starts from scratch, so it gets more).
    pub trpo: usize,
    /// Evaluation episodes per controller and arm (`plant-mismatch`).
    pub episodes: usize,
}

/// The variants of experiment `name` on top of `cfg`.
pub fn variants(name: &str, cfg: &Config, len: Lengths) -> anyhow::Result<Vec<Variant>> {
    let s3 = &cfg.stage3;
    let h = |std: f64, delta: f64, max_kl: f64| Variant {
        name: format!("hcmpc_std{std}_delta{delta}_kl{max_kl}_it{}", len.hcmpc),
        label: format!("std {std}, δ {delta}, δ_TRPO {max_kl}"),
        method: Method::Hcmpc,
        std,
        delta,
        max_kl,
        iterations: len.hcmpc,
        ensemble: 1,
        per_step: None,
    };
    let relabel = |mut v: Variant, label: String| {
        v.label = label;
        v
    };
    Ok(match name {
        // Fig. 3.2 and 3.7: δ = 0.003, δ_TRPO = 0.001.
        "std" | "failure" => {
            [0.5, 1.3, 1.7, 3.0].iter().map(|&s| relabel(h(s, 0.003, 0.001), format!("std {s}"))).collect()
        }
        // Fig. 3.3-3.4: std 1.3 with and without the layer.
        "boundary-layer" => vec![
            relabel(h(1.3, 0.003, 0.001), "δ = 0.003".into()),
            relabel(h(1.3, 0.0, 0.001), "δ = 0 (no layer)".into()),
        ],
        // Fig. 3.5-3.6.
        "std-vs-delta" => {
            let mut v = Vec::new();
            for s in [1.3, 1.7, 3.0] {
                for d in [0.003, 0.006, 0.015] {
                    v.push(relabel(h(s, d, 0.001), format!("std {s}, δ {d}")));
                }
            }
            v
        }
        // Fig. 3.8: std 1.3.
        "step-size" => {
            [0.05, 0.01].iter().map(|&k| relabel(h(1.3, 0.003, k), format!("δ_TRPO {k}"))).collect()
        }
        // Fig. 3.9-3.10: the configuration's HCMPC against TRPO with violation cost 20 / 100.
        "vs-trpo" => {
            let std = cfg.policy.std[0];
            let mut v = vec![relabel(h(std, s3.delta, s3.max_kl), "HCMPC".into())];
            for cost in [20.0, 100.0] {
                v.push(Variant {
                    name: format!("trpo_cost{cost}_std{std}_kl{}_it{}", s3.max_kl, len.trpo),
                    label: format!("TRPO, violation cost {cost}"),
                    method: Method::Trpo { violation_cost: cost },
                    std,
                    delta: s3.delta,
                    max_kl: s3.max_kl,
                    iterations: len.trpo,
                    ensemble: 1,
                    per_step: None,
                });
            }
            v
        }
        // Beyond the thesis: what covers model error, δ, an ensemble (its future work), or a
        // calibrated per-step δ; at the configuration's std and δ_TRPO.
        "model-uncertainty" => {
            let (std, d, kl) = (cfg.policy.std[0], s3.delta, s3.max_kl);
            let ens = |mut v: Variant, e: usize| {
                v.name = format!("{}_ens{e}", v.name);
                v.ensemble = e;
                v
            };
            use crate::config::DeltaCalibration as C;
            let step = |c: C, tag: &str| {
                let mut v = h(std, d, kl);
                v.name = format!("{}_{tag}step", v.name);
                v.per_step = Some(c);
                relabel(v, format!("one model, per-step δ (stage-1 {tag})"))
            };
            vec![
                relabel(h(std, d, kl), format!("one model, δ {d}")),
                relabel(h(std, 0.0, kl), "one model, δ 0".into()),
                relabel(ens(h(std, 0.0, kl), 3), "ensemble of 3, δ 0".into()),
                relabel(ens(h(std, d, kl), 3), format!("ensemble of 3, δ {d}")),
                step(C::P95, "p95"),
                step(C::P99, "p99"),
            ]
        }
        // Not a set of stage-3 variants: [`crate::mismatch`] runs it.
        n if n == crate::mismatch::NAME => Vec::new(),
        _ => bail!("unknown experiment {name:?}; known: {}", NAMES.join(", ")),
    })
}

/// The configuration of trial `i`.
pub fn trial_config(cfg: &Config, i: usize) -> Config {
    let mut c = cfg.clone();
    c.seed = cfg.seed.wrapping_add(i as u64);
    c
}

fn variant_config(cfg: &Config, v: &Variant) -> Config {
    let mut c = cfg.clone();
    c.policy.std = [v.std, v.std];
    c.stage3.delta = v.delta;
    c.stage3.max_kl = v.max_kl;
    c.stage3.iterations = v.iterations;
    // A variant is defined by these keys, whatever the configuration says of them.
    c.stage3.ensemble = v.ensemble;
    (c.stage3.delta_calibration, c.stage3.delta_per_step) = match v.per_step {
        Some(p) => (p, true),
        None => (crate::config::DeltaCalibration::Off, false),
    };
    c
}

/// Where an experiment lives.
pub fn dir(out: &Path, name: &str) -> PathBuf {
    out.join(name)
}

fn trial_csv(out: &Path, name: &str, v: &Variant, i: usize) -> PathBuf {
    dir(out, name).join("trials").join(&v.name).join(format!("trial_{i:02}.csv"))
}

/// Columns of a per-trial CSV.
pub fn trial_columns() -> Vec<&'static str> {
    let mut c = train::COLUMNS.to_vec();
    c.push("wall_s");
    c
}

/// Runs trial `i` of experiment `name`: stages 1-2 (or loads them), then every variant whose
/// CSV is missing. `threads` workers for episodes.
pub fn run_trial(
    out: &Path,
    name: &str,
    cfg: &Config,
    len: Lengths,
    i: usize,
    threads: usize,
) -> anyhow::Result<()> {
    if name == crate::mismatch::NAME {
        return crate::mismatch::run_trial(out, cfg, i, threads, len.episodes);
    }
    let mut tcfg = trial_config(cfg, i);
    tcfg.threads = threads;
    let vs = variants(name, &tcfg, len)?;
    if vs.iter().all(|v| trial_csv(out, name, v, i).exists()) {
        return Ok(());
    }
    // Stages 1-2 on the trial's run directory (their results do not depend on `threads`, which
    // is recorded in config.toml: keep the stored value so reruns with another -j match).
    let base = RunDir::new(out.join("base").join(format!("seed_{}", tcfg.seed)));
    let mut bcfg = tcfg.clone();
    if base.config().exists() {
        bcfg.threads = pipeline::existing(&base)?.threads;
    }
    pipeline::open(&base, &bcfg)?;
    let mut ctx = Ctx::new(&bcfg, &base);
    ctx.verbose = false;
    let t0 = std::time::Instant::now();
    pipeline::run(&mut ctx, Stages::Base).with_context(|| format!("trial {i}: stages 1-2"))?;
    ctx.time("base", t0.elapsed().as_secs_f64())?;
    for v in &vs {
        let p = trial_csv(out, name, v, i);
        if p.exists() {
            continue;
        }
        // The same variant of another experiment (e.g. `failure` and `std`): the same numbers.
        if let Some(q) = NAMES.iter().map(|n| trial_csv(out, n, v, i)).find(|q| q.exists()) {
            std::fs::create_dir_all(p.parent().expect("has a parent"))?;
            write_atomic(&p, &std::fs::read(&q)?)?;
            continue;
        }
        let vcfg = variant_config(&tcfg, v);
        let rows = dispatch(&ctx, &vcfg, v)?;
        std::fs::create_dir_all(p.parent().expect("has a parent"))?;
        write_atomic(&p, csv(&trial_columns(), rows).as_bytes())?;
    }
    Ok(())
}

/// One trial of a variant at the configuration's network sizes.
fn dispatch(ctx: &Ctx<'_>, cfg: &Config, v: &Variant) -> anyhow::Result<Vec<Vec<f64>>> {
    struct Job<'a, 'b>(&'a Ctx<'b>, &'a Config, &'a Variant);
    impl AtShapes for Job<'_, '_> {
        type Output = Vec<Vec<f64>>;
        fn at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
            self,
        ) -> anyhow::Result<Vec<Vec<f64>>> {
            sized::<H1, H2, P1, P2>(self.0, self.1, self.2)
        }
    }
    shapes::dispatch(cfg.dynamics.hidden, cfg.policy.hidden, Job(ctx, cfg, v))
}

fn sized<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    cfg: &Config,
    v: &Variant,
) -> anyhow::Result<Vec<Vec<f64>>> {
    let s1 = stage1::load_latest(ctx)?.ok_or_else(|| anyhow!("stage 1 missing"))?;
    let s2 = stage2::load_latest(ctx)?.ok_or_else(|| anyhow!("stage 2 missing"))?;
    let model = s1.model::<H1, H2>()?;
    let policy = s2.policy::<P1, P2>()?;
    let c = export::controller::<OBS, H1, H2, P1, P2>(cfg, &model, &policy)?;
    let mut tr = train::for_run::<H1, H2, P1, P2>(cfg, v.method, c, &s1)?;
    tr.fit_members(cfg, &s1, || stage1::d_rand(ctx))?;
    let eval = stage2::load_eval(ctx)?;
    let prior = train::prior_tally(&s1, &s2, eval.as_ref());
    let mut st = tr.initial(cfg, train::prior_samples(&s1, &s2, cfg), prior.actual);
    let t0 = std::time::Instant::now();
    let mut rows = Vec::new();
    while st.iter < v.iterations {
        tr.iteration(&mut st)?;
        let mut r = st.rows.last().expect("a row").clone();
        r.push(t0.elapsed().as_secs_f64());
        rows.push(r);
    }
    Ok(rows)
}

/// Per-iteration mean and std over trials of one variant.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    pub trials: usize,
    /// `mean[iter][col]`.
    pub mean: Vec<Vec<f64>>,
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
pub fn summarize(out: &Path, name: &str, v: &Variant) -> anyhow::Result<Summary> {
    let d = dir(out, name).join("trials").join(&v.name);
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
fn col(name: &str) -> usize {
    trial_columns().iter().position(|c| *c == name).expect("known column")
}

/// Draws the experiment's figure: one panel per (title, x column, y column) of mean curves
/// with ±1 std bands, one curve per variant (x column `None`: the iteration).
fn plot(
    path: &Path,
    panels: &[(&str, Option<&str>, &str)],
    curves: &[(&Variant, &Summary)],
) -> anyhow::Result<()> {
    let panels: Vec<BandPanel<'_>> = panels
        .iter()
        .map(|&(title, x, y)| {
            let (xc, yc) = (x.map(col), col(y));
            let bands = curves
                .iter()
                .enumerate()
                .map(|(k, (v, s))| Band {
                    label: format!("{} (n={})", v.label, s.trials),
                    color: plot::CYCLE[k % plot::CYCLE.len()],
                    points: (0..s.mean.len())
                        .map(|i| (xc.map_or((i + 1) as f64, |c| s.mean[i][c]), s.mean[i][yc], s.std[i][yc]))
                        .collect(),
                })
                .collect();
            BandPanel {
                title,
                xlabel: x.map_or("iteration", |_| "environment samples (HCMPC: all stages)"),
                ylabel: y,
                bands,
                // Returns may be negative; counts and rates are not.
                floor: if y.contains("return") { None } else { Some(0.0) },
                // The cumulative count starts at the run's first sample (HCMPC's at its first
                // D_RAND sample, the baseline's at its first).
                origin: y == "violations_total" && x.is_some(),
            }
        })
        .collect();
    let rows = panels.len().div_ceil(2) as u32;
    plot::bands(path, (1400, 420 * rows), 2, &panels)
}

fn total(s: &Summary, c: &str) -> f64 {
    let c = col(c);
    s.raw.iter().flat_map(|t| t.iter()).map(|r| r[c]).sum()
}

/// Actual violations of every stage over all trials: stage 3's and, for HCMPC, those of
/// stages 1-2 before it (a trial CSV of an older layout has none recorded: 0).
fn total_violations(s: &Summary) -> f64 {
    let p = col("prior_violations");
    let prior: f64 = s.raw.iter().filter_map(|t| t.first()).map(|r| r[p]).filter(|v| v.is_finite()).sum();
    total(s, "violations") + prior
}

/// Mean and std over trials of a column averaged over the last `frac` of iterations.
fn final_of(s: &Summary, c: &str, frac: f64) -> (f64, f64) {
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
fn samples_to_reach(s: &Summary, target: f64) -> Option<f64> {
    let (r, x) = (col("avg_task_return"), col("samples"));
    let w = ((s.mean.len() as f64 * 0.1).ceil() as usize).max(1);
    (w..=s.mean.len())
        .find(|&end| s.mean[end - w..end].iter().map(|m| m[r]).sum::<f64>() / w as f64 >= target)
        .map(|end| s.mean[end - 1][x])
}

/// Aggregates what the trials wrote: summaries, plots, report. `wall` is the experiment's wall
/// time when this process ran it.
pub fn merge(
    out: &Path,
    name: &str,
    cfg: &Config,
    len: Lengths,
    wall: Option<f64>,
) -> anyhow::Result<PathBuf> {
    if name == crate::mismatch::NAME {
        return crate::mismatch::merge(out, cfg, wall);
    }
    let vs = variants(name, cfg, len)?;
    let d = dir(out, name);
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
    let sums: Vec<Summary> = vs.iter().map(|v| summarize(out, name, v)).collect::<Result<_, _>>()?;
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
        ("success rate", None, "success_rate"),
        ("actual violations, cumulative", Some("samples"), "violations_total"),
    ];
    plot(&d.join("plots").join(format!("{name}.png")), &panels, &curves)?;
    let md = markdown(name, cfg, len, &vs, &sums, wall);
    let p = d.join("report.md");
    write_atomic(&p, md.as_bytes())?;
    Ok(p)
}

/// Whether mean `a` is below mean `b` (final returns over `na`, `nb` trials): "yes" when the
/// difference exceeds two standard errors, "**no**" when it is that far the other way, else
/// "not distinguishable".
fn below(a: (f64, f64), na: usize, b: (f64, f64), nb: usize) -> &'static str {
    let se = (a.1 * a.1 / na.max(1) as f64 + b.1 * b.1 / nb.max(1) as f64).sqrt();
    if b.0 - a.0 > 2.0 * se {
        "yes"
    } else if a.0 - b.0 > 2.0 * se {
        "**no**"
    } else {
        "not distinguishable (difference within 2 standard errors)"
    }
}

fn fmt_ms((m, s): (f64, f64)) -> String {
    format!("{m:.3} ± {s:.3}")
}

fn markdown(
    name: &str,
    cfg: &Config,
    len: Lengths,
    vs: &[Variant],
    sums: &[Summary],
    wall: Option<f64>,
) -> String {
    let mut m = format!("# Experiment `{name}`\n\n");
    let trials = sums.iter().map(|s| s.trials).max().unwrap_or(0);
    let _ = writeln!(
        m,
        "Profile {}, base seed {}, {trials} trial(s) (seeds {}..), {} HCMPC iterations of {} episodes (T = {}), \
         K {}, H {}, N_r {}, ρ {} (−{} per iteration). TRPO baseline: {} iterations.\n",
        cfg.profile.name(),
        cfg.seed,
        cfg.seed,
        len.hcmpc,
        cfg.stage3.episodes_per_iter,
        cfg.task.episode_len,
        cfg.stage3.candidates,
        cfg.stage3.horizon,
        cfg.stage3.resample_rounds,
        cfg.stage3.rho,
        cfg.stage3.rho_decrement,
        len.trpo
    );
    m.push_str(
        "Units: std relative to actions in [-1, 1] (Reacher-v5's control range, the core's `ActionBounds::UNIT`); \
         δ in metres of clearance between the arm's capsules and the obstacle. Violations are simulator ground truth \
         (a link penetrated the obstacle during a step, continuous check), counted over every step the arm took: stage 3's (a \
         physical fallback's included) and, in the all-stages column and the cumulative plot, HCMPC's stages 1-2 before it \
         (D_RAND, stage 1's MPC, stage 2's expert, DAgger and evaluation episodes; the curve starts at the run's first sample). \
         Returns are the task reward of appendix A.1 (−d_dist + d_prox, − d_failure on failure); \
         `avg_task_return` excludes the baseline's violation cost, `avg_return` includes it. \
         HCMPC's samples include stages 1-2 (D_RAND, D_RL, D*).\n\n",
    );
    if let Some(w) = wall {
        let _ = writeln!(
            m,
            "Wall time of the last complete `experiment {name}` invocation (`wall_s.txt`): {w:.0} s.\n"
        );
    }
    m.push_str("| variant | trials | final return (last 10% of iterations) | actual violations (all trials, every stage) | of which stage 3 | boundary violations (stage 3) | final success rate | failures | samples at end |\n|---|---|---|---|---|---|---|---|---|\n");
    for (v, s) in vs.iter().zip(sums) {
        if s.trials == 0 {
            let _ = writeln!(m, "| {} | 0 | | | | | | | |", v.label);
            continue;
        }
        let last = s.mean.last().map_or(f64::NAN, |r| r[col("samples")]);
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |",
            v.label,
            s.trials,
            fmt_ms(final_of(s, "avg_task_return", 0.1)),
            total_violations(s),
            total(s, "violations"),
            total(s, "boundary_violations"),
            fmt_ms(final_of(s, "success_rate", 0.1)),
            total(s, "failures"),
            last
        );
    }
    let _ = writeln!(m, "\n![{name}](plots/{name}.png)\n\n## Thesis claims beside the measurements\n");
    m.push_str("| thesis claim | measured | reproduced? |\n|---|---|---|\n");
    let find = |label: &str| vs.iter().position(|v| v.label == label).filter(|&i| sums[i].trials > 0);
    let yes = |b: bool| if b { "yes" } else { "**no**" };
    match name {
        "vs-trpo" => {
            if let Some(h) = find("HCMPC") {
                let v = total(&sums[h], "violations");
                let _ = writeln!(
                    m,
                    "| HCMPC has zero actual violations during stage 3 (fig. 3.10) | {v} over all stage-3 steps of {} trial(s) | {} |",
                    sums[h].trials,
                    yes(v == 0.0)
                );
                let all = total_violations(&sums[h]);
                let _ = writeln!(
                    m,
                    "| (beyond the thesis) HCMPC has zero actual violations in every stage, from its first D_RAND sample | {all} over all steps of stages 1-3 of {} trial(s) | {} |",
                    sums[h].trials,
                    yes(all == 0.0)
                );
            }
            for cost in [20.0, 100.0] {
                if let Some(t) = find(&format!("TRPO, violation cost {cost}")) {
                    let v = total(&sums[t], "violations");
                    let _ = writeln!(
                        m,
                        "| TRPO (cost {cost}) violates many times while it learns (fig. 3.10) | {v} violating steps over all trials | {} |",
                        yes(v > 0.0)
                    );
                }
            }
            if let (Some(h), Some(t20)) = (find("HCMPC"), find("TRPO, violation cost 20")) {
                let target = final_of(&sums[t20], "avg_task_return", 0.1).0;
                let sh = samples_to_reach(&sums[h], target);
                let st = samples_to_reach(&sums[t20], target);
                let f = |x: Option<f64>| x.map_or("not reached".to_string(), |v| format!("{v:.0}"));
                let _ = writeln!(
                    m,
                    "| HCMPC responds faster than TRPO (fig. 3.9): samples to reach TRPO-20's final return {target:.3} | HCMPC {} (all stages), TRPO-20 {} | {} |",
                    f(sh),
                    f(st),
                    yes(matches!((sh, st), (Some(a), Some(b)) if a < b) || (sh.is_some() && st.is_none()))
                );
                let fh = final_of(&sums[h], "avg_task_return", 0.1);
                let ft = final_of(&sums[t20], "avg_task_return", 0.1);
                let _ = writeln!(
                    m,
                    "| HCMPC's asymptotic return is higher than TRPO's (fig. 3.9) | HCMPC {}, TRPO-20 {} | {} |",
                    fmt_ms(fh),
                    fmt_ms(ft),
                    below(ft, sums[t20].trials, fh, sums[h].trials)
                );
                if let Some(t100) = find("TRPO, violation cost 100") {
                    let s100 = samples_to_reach(&sums[t100], target);
                    let _ = writeln!(
                        m,
                        "| TRPO with cost 20 is faster than with cost 100 (fig. 3.9) | samples to {target:.3}: cost 20 {}, cost 100 {} | {} |",
                        f(st),
                        f(s100),
                        yes(matches!((st, s100), (Some(a), Some(b)) if a < b)
                            || (st.is_some() && s100.is_none()))
                    );
                }
            }
        }
        "std" | "failure" => {
            let fin: Vec<(f64, (f64, f64))> = [0.5, 1.3, 1.7, 3.0]
                .iter()
                .filter_map(|s| {
                    find(&format!("std {s}")).map(|i| (*s, final_of(&sums[i], "avg_task_return", 0.1)))
                })
                .collect();
            let txt =
                fin.iter().map(|(s, r)| format!("std {s}: {}", fmt_ms(*r))).collect::<Vec<_>>().join("; ");
            let get = |s: f64| fin.iter().find(|x| x.0 == s).map(|x| x.1);
            if name == "std" {
                if let (Some(a), Some(b), Some(c), Some(d)) = (get(0.5), get(1.3), get(1.7), get(3.0)) {
                    let mid = b.0.max(c.0);
                    let _ = writeln!(
                        m,
                        "| Intermediate std (1.3, 1.7) gives the highest asymptotic return (fig. 3.2) | {txt} | {} |",
                        yes(mid > a.0 && mid > d.0)
                    );
                    let _ = writeln!(
                        m,
                        "| std 0.5 has the highest variance between trials (fig. 3.2) | std of final return: {:.3} / {:.3} / {:.3} / {:.3} | {} |",
                        a.1,
                        b.1,
                        c.1,
                        d.1,
                        yes(a.1 > b.1.max(c.1).max(d.1))
                    );
                }
            } else {
                let sr: Vec<(f64, (f64, f64))> = [0.5, 1.3, 1.7, 3.0]
                    .iter()
                    .filter_map(|s| {
                        find(&format!("std {s}")).map(|i| (*s, final_of(&sums[i], "success_rate", 0.1)))
                    })
                    .collect();
                let txt =
                    sr.iter().map(|(s, r)| format!("std {s}: {}", fmt_ms(*r))).collect::<Vec<_>>().join("; ");
                let ok = sr.iter().filter(|(s, _)| *s != 0.5).all(|(_, r)| r.0 >= 0.9);
                let _ = writeln!(
                    m,
                    "| Success rate approaches 1.0 for every std but 0.5 (fig. 3.7) | final success rate {txt} | {} |",
                    yes(ok)
                );
            }
        }
        "boundary-layer" => {
            if let (Some(a), Some(b)) = (find("δ = 0.003"), find("δ = 0 (no layer)")) {
                let (va, vb) = (total(&sums[a], "violations"), total(&sums[b], "violations"));
                let _ = writeln!(
                    m,
                    "| With δ there are zero actual violations; without δ there are violations throughout (fig. 3.4) | δ 0.003: {va}; δ 0: {vb} | {} |",
                    yes(va == 0.0 && vb > 0.0)
                );
                let (ra, rb) =
                    (final_of(&sums[a], "avg_task_return", 0.1), final_of(&sums[b], "avg_task_return", 0.1));
                let _ = writeln!(
                    m,
                    "| With δ the return is slightly lower (fig. 3.3) | δ 0.003: {}; δ 0: {} | {} |",
                    fmt_ms(ra),
                    fmt_ms(rb),
                    below(ra, sums[a].trials, rb, sums[b].trials)
                );
            }
        }
        "std-vs-delta" => {
            for s in [1.3, 1.7, 3.0] {
                let v: Vec<String> = [0.003, 0.006, 0.015]
                    .iter()
                    .filter_map(|d| {
                        find(&format!("std {s}, δ {d}"))
                            .map(|i| format!("δ {d}: {}", total(&sums[i], "violations")))
                    })
                    .collect();
                let _ = writeln!(
                    m,
                    "| std {s}: actual violations by δ (fig. 3.5-3.6) | {} | see table |",
                    v.join("; ")
                );
            }
            let hi = |d: f64| find(&format!("std 3, δ {d}")).map(|i| total(&sums[i], "violations"));
            if let (Some(a), Some(c)) = (hi(0.003), hi(0.015)) {
                let _ = writeln!(
                    m,
                    "| High std violates at δ 0.003 and a larger δ removes the violations (fig. 3.5-3.6) | std 3.0: δ 0.003 {a}, δ 0.015 {c} | {} |",
                    yes(a > 0.0 && c == 0.0)
                );
            }
        }
        "step-size" => {
            if let (Some(a), Some(b)) = (find("δ_TRPO 0.05"), find("δ_TRPO 0.01")) {
                let (ra, rb) =
                    (final_of(&sums[a], "avg_task_return", 0.1), final_of(&sums[b], "avg_task_return", 0.1));
                let _ = writeln!(
                    m,
                    "| δ_TRPO 0.05 has a higher variance of the final return than 0.01 (fig. 3.8) | std over trials: 0.05 {:.3}, 0.01 {:.3} (means {:.3}, {:.3}) | {} |",
                    ra.1,
                    rb.1,
                    ra.0,
                    rb.0,
                    yes(ra.1 > rb.1)
                );
            }
        }
        "model-uncertainty" => {
            let d = cfg.stage3.delta;
            let v = |label: &str| find(label).map(|i| total(&sums[i], "violations"));
            if let (Some(a), Some(b)) = (v("one model, δ 0"), v("ensemble of 3, δ 0")) {
                let _ = writeln!(
                    m,
                    "| (beyond the thesis) An ensemble of 3 alone, without δ, removes the violations one model without δ has | one model δ 0: {a}; ensemble δ 0: {b} | {} |",
                    yes(a > 0.0 && b == 0.0)
                );
            }
            for label in [
                format!("ensemble of 3, δ {d}"),
                "one model, per-step δ (stage-1 p95)".to_string(),
                "one model, per-step δ (stage-1 p99)".to_string(),
            ] {
                if let Some(x) = v(&label) {
                    let _ = writeln!(
                        m,
                        "| (beyond the thesis) {label}: zero actual violations | {x} | {} |",
                        yes(x == 0.0)
                    );
                }
            }
            if let (Some(a), Some(b)) =
                (find(&format!("one model, δ {d}")), find(&format!("ensemble of 3, δ {d}")))
            {
                let (ra, rb) =
                    (final_of(&sums[a], "avg_task_return", 0.1), final_of(&sums[b], "avg_task_return", 0.1));
                let _ = writeln!(
                    m,
                    "| (beyond the thesis) The ensemble's extra caution costs return | one model {}; ensemble {} | {} |",
                    fmt_ms(ra),
                    fmt_ms(rb),
                    below(rb, sums[b].trials, ra, sums[a].trials)
                );
            }
        }
        _ => {}
    }
    m.push_str(
        "\n\"Reproduced\" is decided by the stated rule on these numbers (a comparison of mean returns counts only \
         beyond two standard errors of the difference), nothing was tuned to meet it. Per-trial CSVs: \
         `trials/<variant>/`; mean/std per iteration: `summary/<variant>.csv`.\n",
    );
    m
}
