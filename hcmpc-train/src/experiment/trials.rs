//! One trial of an experiment: stages 1-2 of its seed (the run directory `base/seed_<s>/`, shared
//! by every experiment with the same configuration), then stage 3 of every variant whose CSV
//! is missing.

use super::Experiment;
use super::variants::{Lengths, Variant, variant_config, variants};
use crate::config::Config;
use crate::deploy::export;
use crate::pipeline::stage3::train;
use crate::pipeline::{self, Stages};
use crate::pipeline::{stage1, stage2};
use crate::report::table::csv;
use crate::run::{self, Ctx, RunDir, write_atomic};
use crate::shapes::{self, AtShapes, OBS};
use anyhow::{Context, anyhow};
use std::path::{Path, PathBuf};

/// The configuration of trial `i`.
pub fn trial_config(cfg: &Config, i: usize) -> Config {
    let mut c = cfg.clone();
    c.seed = cfg.seed.wrapping_add(i as u64);
    c
}

/// Where an experiment lives.
pub fn dir(out: &Path, exp: Experiment) -> PathBuf {
    out.join(exp.name())
}

fn trial_csv(out: &Path, exp: Experiment, v: &Variant, i: usize) -> PathBuf {
    dir(out, exp).join("trials").join(&v.name).join(format!("trial_{i:02}.csv"))
}

/// Columns of a per-trial CSV.
pub fn trial_columns() -> Vec<&'static str> {
    let mut c = train::COLUMNS.to_vec();
    c.push("wall_s");
    c
}

/// Runs trial `i` of experiment `exp`: stages 1-2 (or loads them), then every variant whose
/// CSV is missing (`plant-mismatch`, `vs-safe-mpc`: their own trial). `threads` workers for
/// episodes.
pub fn run_trial(
    out: &Path,
    exp: Experiment,
    cfg: &Config,
    by_scenario: &[Config; 2],
    len: Lengths,
    i: usize,
    threads: usize,
) -> anyhow::Result<()> {
    match exp {
        Experiment::PlantMismatch => return super::mismatch::run_trial(out, cfg, i, threads, len.episodes),
        Experiment::VsSafeMpc => {
            return super::vs_safe_mpc::run_trial(out, by_scenario, i, threads, len.episodes);
        }
        _ => {}
    }
    let mut tcfg = trial_config(cfg, i);
    tcfg.threads = threads;
    let vs = variants(exp, &tcfg, len);
    if vs.iter().all(|v| trial_csv(out, exp, v, i).exists()) {
        return Ok(());
    }
    // Stages 1-2 on the trial's run directory (their results do not depend on `threads`, which
    // is recorded in config.toml: keep the stored value so reruns with another -j match).
    let base = RunDir::new(out.join("base").join(format!("seed_{}", tcfg.seed)));
    let mut bcfg = tcfg.clone();
    if base.config().exists() {
        bcfg.threads = run::existing(&base)?.threads;
    }
    run::open(&base, &bcfg)?;
    let mut ctx = Ctx::new(&bcfg, &base);
    ctx.verbose = false;
    let t0 = std::time::Instant::now();
    pipeline::run(&mut ctx, Stages::Base).with_context(|| format!("trial {i}: stages 1-2"))?;
    ctx.time("base", t0.elapsed().as_secs_f64())?;
    for v in &vs {
        let p = trial_csv(out, exp, v, i);
        if p.exists() {
            continue;
        }
        // The same variant of another experiment (e.g. `failure` and `std`): the same numbers.
        if let Some(q) = Experiment::ALL.iter().map(|e| trial_csv(out, *e, v, i)).find(|q| q.exists()) {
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
