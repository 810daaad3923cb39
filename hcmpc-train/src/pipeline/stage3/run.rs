//! Stage 3 on a run directory: checkpoints `checkpoints/stage3_iterNNN.ckpt` after every
//! iteration (atomic; a killed run resumes from the last one, bit for bit), the metrics
//! `metrics/stage3.csv` ([`train::COLUMNS`]; wall times go to `timing.csv` only, the run's
//! one non-reproducible file), `plots/stage3.png`, the final π_TRPO exported as
//! `export/hcmpc.blob` and `export/hcmpc.rs` (what the firmware embeds) and a section of
//! `report.md`.

use super::train::{self, Method, State, Trainer};
use crate::config::{Config, Select};
use crate::pipeline::{stage1, stage2};
use crate::report::plot::{self, BLUE, GREEN, ORANGE, RED, Series};
use crate::report::table;
use crate::run::{Ctx, RunDir, write_atomic};
use crate::shapes::{OBS, OBSERVATION};
use anyhow::{anyhow, bail};
use hcmpc_core::controller::Controller;

/// The latest stage-3 checkpoint, if any.
pub fn load_latest(dir: &RunDir) -> anyhow::Result<Option<State>> {
    load_latest_of(dir, "stage3", Method::Hcmpc)
}

/// The latest checkpoint `checkpoints/{stem}_iterNNN.ckpt` of `method`, if any.
fn load_latest_of(dir: &RunDir, stem: &str, method: Method) -> anyhow::Result<Option<State>> {
    match dir.latest(&format!("{stem}_iter"))? {
        None => Ok(None),
        Some((_, p)) => {
            let bytes = dir.read(&p)?;
            Ok(Some(State::decode(&bytes, method).map_err(|e| anyhow!("{}: {e}", p.display()))?))
        }
    }
}

/// Iterates `tr` from `st` to `iterations`, committing `checkpoints/{stem}_iterNNN.ckpt`
/// after each iteration (the commit point), then `after` (progress line, metrics, plot).
#[allow(clippy::too_many_arguments)]
fn iterate<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &mut Ctx<'_>,
    tr: &mut Trainer<H1, H2, P1, P2>,
    st: &mut State,
    method: Method,
    stem: &str,
    label: &str,
    iterations: usize,
    mut after: impl FnMut(&Ctx<'_>, &State, &[f64]) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let bar = ctx.bar(iterations, label);
    bar.set_position(st.iter as u64);
    while st.iter < iterations {
        let t0 = std::time::Instant::now();
        tr.iteration(st)?;
        let secs = t0.elapsed().as_secs_f64();
        ctx.commit(
            &format!("{stem}_iter{:03}", st.iter),
            &st.encode(method),
            &format!("{stem}_iter{}", st.iter),
            secs,
        )?;
        bar.inc(1);
        let st: &State = st;
        after(ctx, st, st.rows.last().expect("a row per iteration"))?;
    }
    bar.finish_and_clear();
    Ok(())
}

/// `template` with `st`'s μ_φ, checked, as the core's blob.
pub fn export_policy<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    template: &Controller<OBS, H1, H2, P1, P2>,
    st: &State,
) -> anyhow::Result<(Box<Controller<OBS, H1, H2, P1, P2>>, Vec<u8>)> {
    let mut out = crate::learn::nn::boxed_zeroed::<Controller<OBS, H1, H2, P1, P2>>();
    (*out).clone_from(template);
    st.net.write_mlp(&mut out.policy.mean).map_err(|e| anyhow!("the learned policy: {e}"))?;
    out.check().map_err(|e| anyhow!("the learned controller is not valid: {e:?}"))?;
    let blob = crate::deploy::export::blob(&*out)?;
    Ok((out, blob))
}

/// Runs (or resumes) stage 3 from the exported controller `c` (f_θ*, π_φ*, Σ); `eval` is
/// stage 2's evaluation (its violations count among the run's before stage 3).
pub fn run<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &mut Ctx<'_>,
    s1: &stage1::State,
    s2: &stage2::State,
    eval: Option<&stage2::Eval>,
    c: &Controller<OBS, H1, H2, P1, P2>,
) -> anyhow::Result<State> {
    let cfg = ctx.cfg;
    let mut ctl = crate::learn::nn::boxed_zeroed::<Controller<OBS, H1, H2, P1, P2>>();
    (*ctl).clone_from(c);
    let mut tr = train::for_run::<H1, H2, P1, P2>(cfg, Method::Hcmpc, ctl, s1)?;
    let mut st = match load_latest(ctx.dir)? {
        Some(s) if s.iter > cfg.stage3.iterations => {
            bail!("stage-3 checkpoint of iteration {} exceeds stage3.iterations", s.iter)
        }
        Some(s) => s,
        None => tr.initial(cfg, train::prior_samples(s1, s2, cfg), train::prior_tally(s1, s2, eval).actual),
    };
    if st.iter < cfg.stage3.iterations {
        tr.fit_members(cfg, s1, || stage1::d_rand(ctx))?;
        // After `fit_members`: in int16 a calibrated layer is widened there.
        let layer = tr.layer().schedule().to_vec();
        ctx.say(&format!(
            "stage 3 (HCMPC): δ = {layer:.4?} m, K {}, H {}, N_r {}, ensemble of {}, std {:?}, δ_TRPO {}",
            cfg.stage3.candidates,
            cfg.stage3.horizon,
            cfg.stage3.resample_rounds,
            cfg.stage3.ensemble,
            cfg.policy.std,
            cfg.stage3.max_kl
        ));
    }
    iterate(
        ctx,
        &mut tr,
        &mut st,
        Method::Hcmpc,
        "stage3",
        "stage 3",
        cfg.stage3.iterations,
        |ctx, st, r| {
            ctx.say(&format!(
                "stage 3 iter {:>3}: return {:>8.3}, violations {}, boundary {}, no failure {:.2}, samples {}",
                st.iter, r[3], r[5], r[6], r[7], st.samples
            ));
            write_outputs(ctx.dir, cfg, st)
        },
    )?;
    write_outputs(ctx.dir, cfg, &st)?;
    // The final controller (the selected policy with f_θ*): the core's blob and Rust source.
    // f_θ* in int16, once: the selection deploys it with `stage3.precision = "i16"`, and it is
    // exported beside the f32 blob either way.
    let d_rand = stage1::d_rand(ctx)?;
    // The network the int16 rollouts ran through, when they did (the export then writes that
    // very object); otherwise the same quantization of the same data.
    let q = match tr.take_quantized() {
        Some(q) => q,
        None => crate::deploy::export::quantized(&c.dynamics, &d_rand)?,
    };
    // Its error beside f32's, measured once: `metrics/model_error_i16.csv`, and in int16 the
    // widening of a calibrated layer, as the trainer's (`Trainer::fit_members`).
    let errors = train::quantization_errors(cfg, &c.dynamics, &q, &d_rand);
    let (model, layer) = match cfg.stage3.precision {
        crate::config::Precision::F32 => (None, train::effective_layer(cfg, Some(s1))),
        crate::config::Precision::I16 => (
            Some(&*q as &(dyn hcmpc_core::dynamics::Model + Sync)),
            train::widen(&train::effective_layer(cfg, Some(s1)), &train::quantization_margin(cfg, &errors)),
        ),
    };
    let chosen = select::<H1, H2, P1, P2>(ctx, c, model, &layer, &st)?;
    // Again, with the selection's deployed evaluation of every iterate joined in.
    write_outputs(ctx.dir, cfg, &st)?;
    let out = controller_at(ctx.dir, c, chosen)?;
    let blob = crate::deploy::export::blob(&*out)?;
    write_atomic(&ctx.dir.path("export/hcmpc.blob"), &blob)?;
    // Beside it, f_θ* in int16 (what `evaluate --controller hcmpc-i16` deploys).
    write_atomic(&ctx.dir.path(I16_BLOB), &crate::deploy::export::quantized_blob(&q, &blob)?)?;
    write_quantization_error(ctx.dir, &errors)?;
    let source = crate::deploy::export::rust_source(&*out, &hcmpc_provenance(cfg));
    write_atomic(&ctx.dir.path("export/hcmpc.rs"), source.as_bytes())?;
    Ok(st)
}

/// Columns of `metrics/model_error_i16.csv`: per open-loop step k, the fingertip error of
/// f_θ* in f32 and in int16 on the same held-out segments, m.
pub const I16_ERROR_COLUMNS: [&str; 7] = [
    "k",
    "f32_tip_mean_m",
    "f32_tip_p95_m",
    "f32_tip_p99_m",
    "i16_tip_mean_m",
    "i16_tip_p95_m",
    "i16_tip_p99_m",
];

/// The quantization error ([`train::quantization_errors`]: open loop over
/// `stage1.eval.horizon` steps from `stage1.eval.segments` starts on D_RAND's held-out
/// trajectories), f32 and int16 side by side: `metrics/model_error_i16.csv`.
fn write_quantization_error(
    dir: &RunDir,
    (f, q): &(train::ErrorRows, train::ErrorRows),
) -> anyhow::Result<()> {
    let rows =
        f.iter().zip(q).map(|(f, q)| vec![f[0], f[1], f[2], f[3], q[1], q[2], q[3]]).collect::<Vec<_>>();
    write_atomic(&dir.path("metrics/model_error_i16.csv"), table::csv(&I16_ERROR_COLUMNS, rows).as_bytes())
}

/// The report's lines on f_θ* in int16, from `metrics/model_error_i16.csv`: the last
/// step's fingertip error of both precisions.
fn quantization_markdown(csv: &str) -> Option<String> {
    let last = csv.lines().skip(1).filter(|l| !l.is_empty()).last()?;
    let v: Vec<f64> = last.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
    let [k, fm, f95, _, qm, q95, _] = v[..] else { return None };
    Some(format!(
        "\n### f_θ* in int16\n\n`export/hcmpc_i16.blob` (int16 weights and activations, int32 accumulation; \
         the loader's overflow proof passed). Open-loop fingertip error after {k} steps on D_RAND's held-out \
         trajectories: f32 mean {:.2} mm, p95 {:.2} mm; int16 mean {:.2} mm, p95 {:.2} mm (p95 ratio {:.4}; \
         per step: `metrics/model_error_i16.csv`).\n",
        1e3 * fm,
        1e3 * f95,
        1e3 * qm,
        1e3 * q95,
        q95 / f95
    ))
}

/// Where the final controller's f_θ* in int16 lives (`hcmpc_core::blob::quantized`).
pub const I16_BLOB: &str = "export/hcmpc_i16.blob";

/// The provenance line of `export/hcmpc.rs`.
pub fn hcmpc_provenance(cfg: &Config) -> String {
    let which = match cfg.stage3.select {
        Select::Best => "the best deployed iterate (stage3.select = best; metrics/stage3_deployed.csv)",
        Select::Last => "the last iterate",
    };
    format!("profile {}, seed {}, stage 3's final policy: {which}", cfg.profile.name(), cfg.seed)
}

/// Columns of `metrics/stage3_deployed.csv`: the selection's candidates in the deployed mode
/// on the held-out selection episodes (iteration 0 is π_φ*).
pub const SELECTION_COLUMNS: [&str; 11] = [
    "iter",
    "return_mean",
    "return_std",
    "goal_success_rate",
    "final_distance_mm_mean",
    "actual_violations",
    "boundary_violations",
    "backup_steps",
    "brake_steps",
    "mean_alone_contact_episodes",
    "selected",
];

/// `template` (f_θ*, π_φ*) with the policy of stage-3 iteration `iter` (0: π_φ* itself).
pub fn controller_at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    dir: &RunDir,
    template: &Controller<OBS, H1, H2, P1, P2>,
    iter: usize,
) -> anyhow::Result<Box<Controller<OBS, H1, H2, P1, P2>>> {
    if iter == 0 {
        let mut out = crate::learn::nn::boxed_zeroed::<Controller<OBS, H1, H2, P1, P2>>();
        (*out).clone_from(template);
        return Ok(out);
    }
    let p = dir.checkpoint(&format!("stage3_iter{iter:03}"));
    let st = State::decode(&dir.read(&p)?, Method::Hcmpc).map_err(|e| anyhow!("{}: {e}", p.display()))?;
    Ok(export_policy(template, &st)?.0)
}

/// The iteration whose policy is the final controller, as stage 3 chose it
/// (`checkpoints/stage3_selected.ckpt`; `stage3.select = "last"`: the last iteration).
pub fn selected_iter(dir: &RunDir, cfg: &Config, last: &State) -> anyhow::Result<usize> {
    if cfg.stage3.select == Select::Last {
        return Ok(last.iter);
    }
    let p = dir.checkpoint("stage3_selected");
    let text = String::from_utf8(dir.read(&p)?).map_err(|_| anyhow!("{}: not UTF-8", p.display()))?;
    let iter: usize =
        text.trim().parse().map_err(|_| anyhow!("{}: not an iteration number: {text:?}", p.display()))?;
    if iter > last.iter {
        bail!("{}: iteration {iter} is beyond the last ({})", p.display(), last.iter);
    }
    Ok(iter)
}

/// Chooses the final controller (`stage3.select`): π_φ* (iteration 0), every
/// `select_every`-th iterate and the last, each in the deployed mode (the firmware's:
/// `Supervisor::step`, mean first, the deployment Σ) on `select_episodes` held-out episodes;
/// the best mean return among those without an actual violation there (none without: the
/// fewest violations). `model`: the candidates through it (f_θ* in int16) instead of f_θ*.
/// Writes `metrics/stage3_deployed.csv` and the choice.
fn select<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    template: &Controller<OBS, H1, H2, P1, P2>,
    model: Option<&(dyn hcmpc_core::dynamics::Model + Sync)>,
    layer: &[f64],
    last: &State,
) -> anyhow::Result<usize> {
    let cfg = ctx.cfg;
    let s3 = &cfg.stage3;
    if s3.select == Select::Last {
        return Ok(last.iter);
    }
    let mut iters: Vec<usize> = (0..=last.iter).filter(|i| i % s3.select_every == 0).collect();
    if iters.last() != Some(&last.iter) {
        iters.push(last.iter);
    }
    let seeds = crate::deploy::play::selection_seeds(cfg, s3.select_episodes);
    let set = crate::deploy::Settings::selection(cfg, layer.to_vec());
    let mut rows = Vec::with_capacity(iters.len());
    for &i in &iters {
        let c = controller_at(ctx.dir, template, i)?;
        let r = crate::deploy::play::deployed_rows(cfg, &*c, model, None, &set, &seeds, "select")?;
        let sum = crate::deploy::play::Summary::of("hcmpc", &cfg.plant, cfg.task.scenario, "select", &r);
        // Whether the policy has learned the constraint or leaves the avoiding to the filter.
        let alone = crate::deploy::play::mean_rows(cfg, &*c, &seeds)?;
        let contacts = alone.iter().filter(|r| r.violations > 0).count();
        rows.push((i, sum, contacts));
    }
    // Fewest deployed violations first, then the fewest episodes in which the mean alone
    // touches the obstacle (a policy that needs the filter less is the safer one to ship: the
    // filter's certificate rests on the model), then the best return; ties: the earlier.
    let best = rows
        .iter()
        .min_by(|a, b| {
            (a.1.actual_violations, a.2, -a.1.return_mean)
                .partial_cmp(&(b.1.actual_violations, b.2, -b.1.return_mean))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|r| r.0)
        .unwrap_or(last.iter);
    let table: Vec<Vec<f64>> = rows
        .iter()
        .map(|(i, m, contacts)| {
            vec![
                *i as f64,
                m.return_mean,
                m.return_std,
                m.success_rate,
                m.final_distance_mm_mean,
                m.actual_violations as f64,
                m.boundary_violations as f64,
                m.backup_steps as f64,
                m.brake_steps as f64,
                *contacts as f64,
                (*i == best) as u8 as f64,
            ]
        })
        .collect();
    write_atomic(
        &ctx.dir.path("metrics/stage3_deployed.csv"),
        table::csv(&SELECTION_COLUMNS, table).as_bytes(),
    )?;
    write_atomic(&ctx.dir.checkpoint("stage3_selected"), format!("{best}\n").as_bytes())?;
    if let Some((_, m, _)) = rows.iter().find(|r| r.0 == best) {
        ctx.say(&format!(
            "stage 3: final controller = iteration {best} (deployed, {} held-out episodes: return {:.3}, goal {:.2}, violations {})",
            s3.select_episodes, m.return_mean, m.success_rate, m.actual_violations
        ));
    }
    Ok(best)
}

/// Every TRPO baseline of the run (`checkpoints/baseline_cC_iterNNN.ckpt`), its name and its
/// latest state, in name order.
pub fn baselines(dir: &RunDir) -> anyhow::Result<Vec<(String, State)>> {
    let d = dir.path("checkpoints");
    let mut names: Vec<String> = match std::fs::read_dir(&d) {
        Ok(rd) => rd
            .flatten()
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                let stem = n.strip_suffix(".ckpt")?;
                let (name, it) = stem.rsplit_once("_iter")?;
                (name.starts_with("baseline_c") && it.parse::<usize>().is_ok()).then(|| name.to_string())
            })
            .collect(),
        Err(_) => Vec::new(),
    };
    names.sort();
    names.dedup();
    let mut out = Vec::new();
    for name in names {
        let cost: f64 = name.trim_start_matches("baseline_c").parse().unwrap_or(f64::NAN);
        if let Some(st) = load_latest_of(dir, &name, Method::Trpo { violation_cost: cost })? {
            out.push((name, st));
        }
    }
    Ok(out)
}

/// File stem of the baseline with violation cost `cost`: `baseline_c20`, `baseline_c100`.
pub fn baseline_name(cost: f64) -> String {
    format!("baseline_c{cost}")
}

/// The TRPO + violation-cost baseline (fig. 3.9-3.10) on a run directory: TRPO from a random
/// initialisation, the policy acting alone on the run's task and seed, `cost` per violating
/// step, `iterations` iterations of `stage3.episodes_per_iter` episodes. Needs no stage 1 or 2. Checkpoints `checkpoints/baseline_cC_iterNNN.ckpt` after
/// every iteration (resumable bit for bit), `metrics/baseline_cC.csv` ([`train::COLUMNS`]),
/// `plots/baseline_cC.png`, and the learned policy as `export/baseline_cC.blob`.
pub fn baseline<const P1: usize, const P2: usize>(
    ctx: &mut Ctx<'_>,
    cost: f64,
    iterations: usize,
) -> anyhow::Result<State> {
    let cfg = ctx.cfg;
    if !(cost.is_finite() && cost >= 0.0) {
        bail!("--violation-cost must be finite and >= 0, got {cost}");
    }
    let method = Method::Trpo { violation_cost: cost };
    let name = baseline_name(cost);
    let c = baseline_controller::<P1, P2>(cfg);
    let mut tr = train::Trainer::<16, 16, P1, P2>::new(cfg, method, c, &[cfg.stage3.delta])?;
    let mut st = match load_latest_of(ctx.dir, &name, method)? {
        Some(s) => s,
        None => tr.initial(cfg, 0, 0),
    };
    if iterations == 0 {
        bail!("--iterations must be >= 1");
    }
    if st.iter > iterations {
        bail!("{name} has {} iterations already, more than --iterations {iterations}", st.iter);
    }
    if st.iter < iterations {
        ctx.say(&format!(
            "baseline: TRPO + violation cost {cost}, std {:?}, δ_TRPO {}, {} iterations of {} episodes",
            cfg.policy.std, cfg.stage3.max_kl, iterations, cfg.stage3.episodes_per_iter
        ));
    }
    iterate(ctx, &mut tr, &mut st, method, &name, &name, iterations, |ctx, st, r| {
        ctx.say(&format!(
            "{name} iter {:>3}: return {:>8.3} (task {:>8.3}), violations {}, samples {}",
            st.iter, r[3], r[4], r[5], st.samples
        ));
        write_baseline_outputs(ctx.dir, &name, st)
    })?;
    write_baseline_outputs(ctx.dir, &name, &st)?;
    let (_, blob) = export_policy(&*baseline_controller::<P1, P2>(cfg), &st)?;
    write_atomic(&ctx.dir.path(&format!("export/{name}.blob")), &blob)?;
    Ok(st)
}

/// The baseline's dynamics slot is never used: the smallest compiled size holds it.
type BaselineController<const P1: usize, const P2: usize> = Controller<OBS, 16, 16, P1, P2>;

/// The baseline's controller: the policy layout of the configuration (weights come from
/// TRPO), the task's arm, no model.
fn baseline_controller<const P1: usize, const P2: usize>(cfg: &Config) -> Box<BaselineController<P1, P2>> {
    let task = crate::deploy::episodes::task_config(cfg);
    let mut c = crate::learn::nn::boxed_zeroed::<BaselineController<P1, P2>>();
    *c = BaselineController::ZERO;
    c.policy.obs = OBSERVATION;
    c.policy.mean.hidden = cfg.policy.activation.core();
    c.policy.mean.output = cfg.policy.output_activation.core();
    c.policy_std = cfg.policy.std.map(|s| s as f32);
    c.geometry = crate::bridge::controller_geometry(&task);
    c.dt = task.arm.env_dt() as f32;
    c
}

fn write_baseline_outputs(dir: &RunDir, name: &str, st: &State) -> anyhow::Result<()> {
    write_atomic(
        &dir.path(&format!("metrics/{name}.csv")),
        table::csv(&train::COLUMNS, st.rows.clone()).as_bytes(),
    )?;
    let col = |y: usize| st.rows.iter().map(|r| (r[1], r[y])).collect::<Vec<_>>();
    plot::lines(
        &dir.path(&format!("plots/{name}.png")),
        (1200, 400),
        2,
        &[
            (
                format!("{name}: average return"),
                "environment samples",
                "return",
                vec![Series::line("with cost", BLUE, col(3)), Series::line("task only", GREEN, col(4))],
            ),
            (
                format!("{name}: actual violations"),
                "environment samples",
                "violating steps / iteration",
                vec![Series::line("actual", RED, col(5))],
            ),
        ],
    )
}

/// Metrics CSV and plot from the state.
/// Columns `metrics/stage3.csv` adds to [`train::COLUMNS`]: each iterate in the deployed mode
/// on the held-out selection episodes (`metrics/stage3_deployed.csv`, written by the
/// selection after the last iteration; NaN where it has not run, or for iterates it skips).
pub const DEPLOYED_COLUMNS: [&str; 4] =
    ["deployed_return", "deployed_goal_rate", "deployed_violations", "deployed_mean_alone_contacts"];

/// The selection's deployed evaluation by iteration ([`DEPLOYED_COLUMNS`]), if written.
fn deployed_by_iter(dir: &RunDir) -> anyhow::Result<std::collections::HashMap<usize, [f64; 4]>> {
    let p = dir.path("metrics/stage3_deployed.csv");
    let mut out = std::collections::HashMap::new();
    if !p.exists() {
        return Ok(out);
    }
    let text = String::from_utf8_lossy(&dir.read(&p)?).into_owned();
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect();
        if let [it, ret, _, goal, _, viol, _, _, _, alone, _] = f[..] {
            out.insert(it as usize, [ret, goal, viol, alone]);
        }
    }
    Ok(out)
}

/// Writes `metrics/stage3.csv` (the training rows with the selection's deployed figures beside
/// them) and `plots/stage3.png` from the state `st`.
pub fn write_outputs(dir: &RunDir, cfg: &Config, st: &State) -> anyhow::Result<()> {
    let deployed = deployed_by_iter(dir)?;
    let columns: Vec<&str> = train::COLUMNS.iter().chain(&DEPLOYED_COLUMNS).copied().collect();
    let rows = st.rows.iter().map(|r| {
        let d = deployed.get(&(r[0] as usize)).copied().unwrap_or([f64::NAN; 4]);
        r.iter().copied().chain(d).collect::<Vec<f64>>()
    });
    write_atomic(&dir.path("metrics/stage3.csv"), table::csv(&columns, rows).as_bytes())?;
    let col = |y: usize| st.rows.iter().map(|r| (r[1], r[y])).collect::<Vec<_>>();
    let deployed_returns: Vec<(f64, f64)> =
        st.rows.iter().filter_map(|r| deployed.get(&(r[0] as usize)).map(|d| (r[1], d[0]))).collect();
    let _ = cfg;
    plot::lines(
        &dir.path("plots/stage3.png"),
        (1200, 800),
        2,
        &[
            (
                "Stage 3: average return".to_string(),
                "environment samples (all stages)",
                "return",
                vec![
                    Series::line("exploration (Σ, filtered)", BLUE, col(3)),
                    Series::line("deployed, held-out episodes", GREEN, deployed_returns),
                ],
            ),
            (
                "Stage 3: actual violations".to_string(),
                "environment samples (all stages)",
                "violating steps / iteration",
                vec![Series::line("actual", RED, col(5))],
            ),
            (
                "Stage 3: boundary violations (δ layer)".to_string(),
                "environment samples (all stages)",
                "steps / iteration",
                vec![Series::line("boundary", ORANGE, col(6))],
            ),
            (
                "Stage 3: episodes without a failure (the thesis' success rate)".to_string(),
                "environment samples (all stages)",
                "episodes without failure",
                vec![Series::line("no failure", GREEN, col(7))],
            ),
        ],
    )
}

/// The stage-3 section of `report.md` (appended by the pipeline).
pub fn markdown(cfg: &Config, st: &State) -> String {
    let s3 = &cfg.stage3;
    let mut m = String::from("\n## Stage 3: HCMPC (Alg. 2)\n\n");
    let total_v: f64 = st.rows.iter().map(|r| r[5]).sum();
    let total_b: f64 = st.rows.iter().map(|r| r[6]).sum();
    let fails: f64 = st.rows.iter().map(|r| r[8]).sum();
    let last = st.rows.last();
    m.push_str(&format!(
        "{} iterations of {} episodes, K {}, H {}, N_r {}, δ {} m (calibration {:?}), std {:?} (actions in [-1, 1]), \
         δ_TRPO {}, ρ {} (−{} per iteration).\n\n",
        st.iter,
        s3.episodes_per_iter,
        s3.candidates,
        s3.horizon,
        s3.resample_rounds,
        s3.delta,
        s3.delta_calibration,
        cfg.policy.std,
        s3.max_kl,
        s3.rho,
        s3.rho_decrement
    ));
    m.push_str("| figure | value |\n|---|---|\n");
    m.push_str(&format!("| actual violations (all stage-3 steps, ground truth) | {total_v} |\n"));
    m.push_str(&format!("| boundary violations | {total_b} |\n"));
    m.push_str(&format!("| failed episodes | {fails} |\n"));
    if let (Some(first), Some(last)) = (st.rows.first(), last) {
        m.push_str(&format!(
            "| average return, first / last iteration | {:.3} / {:.3} |\n",
            first[3], last[3]
        ));
        m.push_str(&format!("| environment samples, all stages | {} |\n", last[1]));
    }
    m.push_str("\n![stage 3](plots/stage3.png)\n\nPer iteration: `metrics/stage3.csv`; the learned controller: `export/hcmpc.blob`, `export/hcmpc.rs`.\n");
    m
}

/// The selection's table (`metrics/stage3_deployed.csv`) as markdown.
fn selection_markdown(cfg: &Config, csv: &str) -> String {
    let mut m = format!(
        "\n### The final controller\n\nThe deployed mode (the firmware's `Supervisor::step`, deployment Σ {:?}) of π_φ* \
         (iteration 0), every {}th iterate and the last, on {} held-out episodes; the best mean return among those \
         without a violation is exported, fewer episodes in which the mean alone touches the obstacle first (`stage3.select = \"best\"`). Goal: final fingertip distance < 2 cm, no contact. \
         Shown: π_φ*, every 5th iteration, the last and the exported one (all: `metrics/stage3_deployed.csv`, and per iteration in `metrics/stage3.csv`).\n\n\
         | iteration | return | goal reached | final distance [mm] | actual viol. | boundary viol. | backup steps | episodes the mean alone touches the obstacle | |\n\
         |---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
        cfg.policy.deploy_std, cfg.stage3.select_every, cfg.stage3.select_episodes
    );
    for line in csv.lines().skip(1) {
        let f: Vec<f64> = line.split(',').filter_map(|v| v.parse().ok()).collect();
        if let [it, ret, sd, goal, dist, viol, bnd, backup, _brake, alone, sel] = f[..] {
            if !(sel > 0.5 || (it as usize).is_multiple_of(5) || it as usize == cfg.stage3.iterations) {
                continue;
            }
            m.push_str(&format!(
                "| {it} | {ret:.3} ± {sd:.3} | {goal:.2} | {dist:.1} | {viol} | {bnd} | {backup} | {alone} | {} |\n",
                if sel > 0.5 { "**exported**" } else { "" }
            ));
        }
    }
    m
}

/// Appends the stage-3 section to `report.md`.
pub fn append_report(dir: &RunDir, cfg: &Config, st: &State) -> anyhow::Result<()> {
    let p = dir.path("report.md");
    let mut text = String::from_utf8(dir.read(&p)?).map_err(|_| anyhow!("report.md is not UTF-8"))?;
    text.push_str(&markdown(cfg, st));
    let sel = dir.path("metrics/stage3_deployed.csv");
    if cfg.stage3.select == Select::Best && sel.exists() {
        text.push_str(&selection_markdown(cfg, &String::from_utf8_lossy(&dir.read(&sel)?)));
    }
    let qe = dir.path("metrics/model_error_i16.csv");
    if qe.exists() {
        text.extend(quantization_markdown(&String::from_utf8_lossy(&dir.read(&qe)?)));
    }
    write_atomic(&p, text.as_bytes())
}
