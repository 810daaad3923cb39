//! `hcmpc-train evaluate --run DIR`: closed-loop episodes of a trained run's controllers,
//! no learning, on seeds disjoint from every episode the run trained on, on the nominal arm
//! or a mismatched one (`--plant`), the controller keeping its trained model.
//!
//! Controllers:
//! * `hcmpc`: stage 3's final controller (f_θ* and the policy `stage3.select` chose, the one
//!   `export/hcmpc.blob` holds) in the deployed mode the firmware
//!   ships (`Supervisor::step`: mean first, lazy, a candidate budget, the certified backup
//!   plan, the monitor of `[safety]`, by default the core's `MonitorConfig::REACHER`), K, H
//!   and δ as stage 3 was configured, the deployment Σ `policy.deploy_std` or `--std`;
//!   Beside it `hcmpc-mean`: the same policy's mean acting alone, unfiltered (whether the
//!   policy has learned the constraint or the filter does the avoiding);
//! * `imitation`: stage 2's policy μ_φ* twice, acting alone (`imitation`) and in the same
//!   deployed mode (`imitation-filtered`);
//! * `safe-mpc`: stage 1's model f_θ* with safe MPC in the deployed mode
//!   (`Supervisor::step_shooting`: the cheapest certified of K uniform random sequences, K
//!   from `--candidates`, stage 1's H).
//!
//! The safety machinery is told the **nominal** arm (its geometry, the plant bounds of
//! `[safety]`), whatever arm runs. **The fallback is physical**: whatever the controller
//! returns (a new plan, the backup, the brake) drives the simulated arm; nothing is frozen or
//! reset within an episode, and every step is counted by the simulator's ground truth (the
//! continuous in-step sweep of the real arm against δ and against 0).
//!
//! This module loads the controllers and writes the outputs; each episode is played and
//! scored by [`crate::deploy::play`], which stage 3's selection of its final controller uses
//! too.
//!
//! Output under `<run>/evaluation/`: `<label>.csv` (one row per episode, [`COLUMNS`]),
//! `<label>.json` (the summary, as `--json` prints it), `<label>_epNNN.png` with `--render`.
//! Everything is written after every episode ran, whole or not at all.

use crate::bridge::{controller_geometry, core_world};
use crate::config::{Config, MAX_CANDIDATES, PlantScale, Scenario};
use crate::deploy::cost::Navigator;
use crate::deploy::episodes::{Workspace, derive, par_map};
use crate::deploy::export;
use crate::deploy::play::{
    Played, decision, deployed_episode, evaluation_seeds, mean_episode, play, scenario_name,
};
use crate::deploy::{self, Settings};
use crate::learn::nn::boxed_zeroed;
use crate::pipeline::{stage1, stage2, stage3};
use crate::report::render::{self, Picture};
use crate::run::{Ctx, RunDir, write_atomic};
use crate::shapes::OBS;
use crate::task::{ReachEnv, Safety, TaskConfig, sweep};
use anyhow::{Context, anyhow, bail};
use hcmpc_core::arm::ArmState;
use hcmpc_core::planner::LAZY_CHUNK;
use hcmpc_core::policy::{ActionBounds, MeanPolicy, Task};
use hcmpc_core::preset::Precision;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::SweepConfig;
use std::fmt::Write as _;
use std::path::PathBuf;

pub use crate::deploy::play::{COLUMNS, Row, Summary};

/// What `--controller` names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Which {
    /// Stage 3's final controller in the deployed mode.
    Hcmpc,
    /// The same with f_θ* in int16 fixed point (`export/hcmpc_i16.blob`; the policy f32).
    HcmpcI16,
    /// Stage 2's policy, unfiltered and filtered.
    Imitation,
    /// Safe MPC on stage 1's model.
    SafeMpc,
}

/// The settings of one evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// The controllers to evaluate (`--controller`).
    pub controllers: Vec<Which>,
    /// The evaluation arm (`None`: the arm the run trained on).
    pub plant: Option<PlantScale>,
    /// Episodes per controller (`--episodes`).
    pub episodes: usize,
    /// `None`: the run's scenario.
    pub scenario: Option<Scenario>,
    /// Safe MPC's K (`None`: `stage1.mpc.candidates`).
    pub candidates: Option<usize>,
    /// Candidates per step at most (`None`: K rounded up to the lazy chunk).
    pub budget: Option<u32>,
    /// The deployment Σ (`None`: the preset's).
    pub std: Option<[f64; 2]>,
    /// The deployed preset (`None`: the shipped one, `hcmpc_core::preset::SHIPPED`).
    pub deploy: Option<String>,
    /// Overrides of the preset's adaptation, rescue Σ (`Some(None)`: off), sweep and
    /// step-wide check budget.
    pub adapt: Option<bool>,
    /// Override of the preset's plant-set shield (`DeployConfig::shield`).
    pub shield: Option<bool>,
    /// The end-effector measurement's error bound, m (`SensingError::tip`): the episodes
    /// give the supervisor the real fingertip every step.
    pub marker: Option<f64>,
    /// Override of the preset's rescue Σ (`Some(None)`: no rescue).
    pub rescue: Option<Option<[f64; 2]>>,
    /// Override of the filter's sweep.
    pub sweep: Option<SweepConfig>,
    /// Override of the step-wide check budget.
    pub check_budget: Option<u32>,
    /// Draw the first N episodes (and every one with a violation or a fallback step).
    pub render: usize,
    /// File stem of the outputs (`None`: `<controller>_<plant>_<scenario>`).
    pub label: Option<String>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            controllers: vec![Which::Hcmpc],
            plant: None,
            episodes: 100,
            scenario: None,
            candidates: None,
            budget: None,
            std: None,
            deploy: None,
            adapt: None,
            shield: None,
            marker: None,
            rescue: None,
            sweep: None,
            check_budget: None,
            render: 0,
            label: None,
        }
    }
}

/// The table `evaluate` prints.
pub fn table(summaries: &[Summary]) -> String {
    let mut t = String::from(
        "| controller | plant | episodes | return | success | final dist [mm] | actual viol. | boundary viol. | backup steps | brake steps | min clearance [mm] | µs/step |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for s in summaries {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {:.3} ± {:.3} | {:.2} | {:.1} | {} | {} | {} | {} | {:.2} | {:.0} |",
            s.controller,
            s.plant,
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
        );
    }
    t
}

/// Runs the evaluation on the run in `dir` (configuration `cfg`): checks that every
/// controller asked for exists before anything runs, then writes the outputs whole.
pub fn run(dir: &RunDir, cfg: &Config, opts: &Options) -> anyhow::Result<Vec<Summary>> {
    if opts.episodes == 0 {
        bail!("--episodes must be >= 1");
    }
    if opts.controllers.is_empty() {
        bail!("--controller: name at least one of hcmpc, imitation, safe-mpc");
    }
    if let Some(k) = opts.candidates
        && !(1..=MAX_CANDIDATES).contains(&k)
    {
        bail!("--candidates must be in 1..={MAX_CANDIDATES}, got {k}");
    }
    if let Some(b) = opts.budget
        && (b == 0 || !b.is_multiple_of(LAZY_CHUNK as u32))
    {
        bail!("--budget must be a positive multiple of {LAZY_CHUNK}, got {b}");
    }
    if let Some(s) = opts.std
        && !s.iter().all(|v| v.is_finite() && *v > 0.0)
    {
        bail!("--std must be finite and > 0, got {s:?}");
    }
    if let Some(l) = &opts.label
        && (l.is_empty() || !l.chars().all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)))
    {
        bail!("--label {l:?}: letters, digits, '.', '_' and '-' only");
    }
    struct Job<'a>(&'a RunDir, &'a Config, &'a Options);
    impl crate::shapes::AtShapes for Job<'_> {
        type Output = Vec<Summary>;
        fn at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
            self,
        ) -> anyhow::Result<Vec<Summary>> {
            sized::<H1, H2, P1, P2>(self.0, self.1, self.2)
        }
    }
    crate::shapes::dispatch(cfg.dynamics.hidden, cfg.policy.hidden, Job(dir, cfg, opts))
}

/// The preset `--deploy` names (the shipped one, `hcmpc_core::preset::SHIPPED`, by default).
pub fn preset_of(opts: &Options) -> anyhow::Result<&'static hcmpc_core::preset::Preset> {
    match &opts.deploy {
        None => Ok(&hcmpc_core::preset::SHIPPED),
        Some(n) => hcmpc_core::preset::by_name(n).with_context(|| {
            let names: Vec<&str> = hcmpc_core::preset::PRESETS.iter().map(|p| p.name).collect();
            format!("--deploy {n:?}: no such preset (the presets: {})", names.join(", "))
        }),
    }
}

/// What `evaluate` deploys a policy with: the preset of `--deploy` with the run's layer
/// `layer`, `[safety]`'s monitor tolerances, the overrides of `[safety]` (`adapt`,
/// `rescue_std`: set only in runs made before the presets) and those of the command line.
/// With the pipeline's configuration and no overrides, the preset's own configuration.
pub fn deployed_settings(cfg: &Config, opts: &Options, layer: Vec<f64>) -> Settings {
    let preset = preset_of(opts).unwrap_or(&hcmpc_core::preset::SHIPPED);
    let mut s = Settings::preset(preset);
    s.layer = layer;
    s.monitor = deploy::evaluation_monitor(cfg, s.monitor);
    let had_rescue = s.rescue.is_some();
    if let Some(a) = cfg.safety.adapt {
        s.adapt = a;
    }
    if let Some(r) = cfg.safety.rescue_std {
        s.rescue = (r > 0.0).then_some([r; 2]);
    }
    s.adapt = opts.adapt.unwrap_or(s.adapt);
    s.shield = opts.shield.unwrap_or(s.shield);
    s.tip = opts.marker.or(s.tip);
    s.rescue = opts.rescue.unwrap_or(s.rescue);
    s.std = opts.std.unwrap_or(s.std);
    s.sweep = opts.sweep.unwrap_or(s.sweep);
    s.check_budget = opts.check_budget.unwrap_or(s.check_budget);
    // The rescue shares the step's budget with the new plan (half each): unless `--budget`
    // sets the total, a rescue the preset does not have doubles it, so that the new plan
    // keeps the preset's candidates.
    s.budget = match opts.budget {
        Some(b) => b,
        None if s.rescue.is_some() && !had_rescue => 2 * s.budget,
        None => s.budget,
    };
    s
}

/// A controller to evaluate, ready to build one deployed copy per episode.
enum Agent<'a, const H1: usize, const H2: usize, const P1: usize, const P2: usize> {
    Alone(&'a hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>),
    /// Deployed; its rollouts through another model of the dynamics and around another
    /// policy mean when given (int16).
    Deployed {
        c: &'a hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
        model: Option<&'a (dyn hcmpc_core::dynamics::Model + Sync)>,
        policy: Option<&'a (dyn MeanPolicy + Sync)>,
        set: Settings,
    },
    SafeMpc(&'a hcmpc_core::dynamics::LearnedDynamics<H1, H2>, Settings, f32),
}

/// f_θ* in int16 for the final controller `c`: `export/hcmpc_i16.blob`, loaded against `c`'s
/// own blob (refused if it belongs to another controller). A run exported before the int16
/// blob existed: the export's own quantization of D_RAND, in memory (said on stderr; nothing
/// is written outside `evaluation/`).
fn quantized_for<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
) -> anyhow::Result<Box<hcmpc_core::qdynamics::QuantizedDynamics<H1, H2>>> {
    use hcmpc_core::blob::{BlobView, quantized::QuantizedView};
    let path = ctx.dir.path(stage3::run::I16_BLOB);
    let base = export::blob(c)?;
    let bytes = if path.exists() {
        ctx.dir.read(&path)?
    } else {
        let q = export::quantized(&c.dynamics, &stage1::d_rand(ctx)?)?;
        eprintln!(
            "note: {} is missing (the run was exported before it existed): f_θ* quantized from D_RAND, not saved",
            path.display()
        );
        export::quantized_blob(&q, &base)?
    };
    let base = BlobView::new_checked(&base).map_err(|e| anyhow!("final controller's blob: {e}"))?;
    let mut q = hcmpc_core::zeroable::boxed::<hcmpc_core::qdynamics::QuantizedDynamics<H1, H2>>();
    QuantizedView::new_checked(&bytes)
        .and_then(|v| v.load_into(&base, &mut q))
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(q)
}

/// The layer `layer` widened, where the run calibrates it, by what int16 adds to the
/// model's error (as stage 3 with `precision = "i16"` trains and selects with).
fn int16_layer<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    cfg: &Config,
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
    q: &hcmpc_core::qdynamics::QuantizedDynamics<H1, H2>,
    layer: Vec<f64>,
) -> anyhow::Result<Vec<f64>> {
    if cfg.stage3.delta_calibration == crate::config::DeltaCalibration::Off {
        return Ok(layer);
    }
    let d_rand = crate::pipeline::stage1::d_rand(ctx)?;
    let errors = stage3::train::quantization_errors(cfg, &c.dynamics, q, &d_rand);
    let margin = stage3::train::quantization_margin(cfg, &errors);
    Ok(stage3::train::widen(&layer, &margin))
}

/// Calibration observations of the int16 policy: at most this many of D_RAND's states.
pub const POLICY_CALIBRATION: usize = 4096;

/// μ_φ of `c` in int16 (`hcmpc_core::qpolicy`), quantized on the observations of D_RAND's
/// training states, each in the scenario of an episode of `task` (the goals and obstacles
/// the policy acts among), every sixteenth state up to [`POLICY_CALIBRATION`].
fn quantized_policy_for<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
    task: &TaskConfig,
) -> anyhow::Result<Box<hcmpc_core::qpolicy::QuantizedPolicy<OBS, P1, P2>>> {
    let d_rand = stage1::d_rand(ctx)?;
    let mut env = ReachEnv::new(task.clone()).map_err(|e| anyhow!("calibration task: {e}"))?;
    let mut obs = Vec::with_capacity(POLICY_CALIBRATION);
    for (i, t) in d_rand.iter().filter(|t| !t.val).enumerate() {
        env.reset(derive(ctx.cfg.seed, "i16-policy-calibration", i as u64, 0));
        let (goal, obstacles) = core_world(&env).map_err(|e| anyhow!("scenario: {e}"))?;
        let world = Task { goal, obstacles: &obstacles };
        for s in t.states.iter().step_by(16) {
            obs.push(c.policy.observation(&c.geometry, &ArmState::from_array(*s), &world));
        }
        if obs.len() >= POLICY_CALIBRATION {
            break;
        }
    }
    obs.truncate(POLICY_CALIBRATION);
    let q = hcmpc_core::qpolicy::QuantizedPolicy::quantize(&c.policy, &obs)
        .map_err(|e| anyhow!("μ_φ in int16 (calibrated on {} observations of D_RAND): {e:?}", obs.len()))?;
    Ok(Box::new(q))
}

fn sized<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    dir: &RunDir,
    cfg: &Config,
    opts: &Options,
) -> anyhow::Result<Vec<Summary>> {
    let root = dir.root.display().to_string();
    let mut ctx = Ctx::new(cfg, dir);
    ctx.verbose = false;
    let wants = |w: Which| opts.controllers.contains(&w);
    // What each controller needs, checked before anything runs.
    let s1 = match stage1::load_latest(&ctx)? {
        Some(s) if s.iter == cfg.stage1.maxiter => s,
        Some(s) => bail!(
            "{root}: stage 1 is incomplete ({} of {} iterations); run `hcmpc-train model --run {root}` first",
            s.iter,
            cfg.stage1.maxiter
        ),
        None => bail!("{root}: stage 1 has not run; run `hcmpc-train pipeline` first"),
    };
    let final_wanted = wants(Which::Hcmpc) || wants(Which::HcmpcI16);
    let s2 = if wants(Which::Imitation) || final_wanted {
        match stage2::load_latest(&ctx)? {
            Some(s) if s.round == cfg.stage2.dagger_iterations && s.model_id == stage2::model_id(&s1) => {
                Some(s)
            }
            _ => bail!(
                "{root}: stage 2 is incomplete; `--controller {}` needs it: run `hcmpc-train imitate --run {root}` first",
                if final_wanted { "hcmpc" } else { "imitation" }
            ),
        }
    } else {
        None
    };
    let s3 = if final_wanted {
        match stage3::run::load_latest(dir)? {
            Some(s) if s.iter == cfg.stage3.iterations => Some(s),
            Some(s) => bail!(
                "{root}: stage 3 is incomplete ({} of {} iterations); `--controller hcmpc` needs its final controller: run `hcmpc-train hcmpc --run {root}` first",
                s.iter,
                cfg.stage3.iterations
            ),
            None => bail!(
                "{root}: stage 3 has not run; `--controller hcmpc` needs its final controller: run `hcmpc-train hcmpc --run {root}` first"
            ),
        }
    } else {
        None
    };

    // The evaluation arm and world; the controller side is told the nominal arm.
    let mut ecfg = cfg.clone();
    if let Some(p) = opts.plant {
        ecfg.plant = p;
    }
    if let Some(s) = opts.scenario {
        ecfg.task.scenario = s;
    }
    let task = crate::deploy::episodes::task_config(&ecfg);
    let geometry = controller_geometry(&task);
    let model = s1.model::<H1, H2>()?;
    let imitation = match &s2 {
        Some(s2) => Some(export::controller::<OBS, H1, H2, P1, P2>(cfg, &model, &*s2.policy::<P1, P2>()?)?),
        None => None,
    };
    let final_ctl = match (&s3, &imitation) {
        (Some(s3), Some(c)) => {
            Some(stage3::run::controller_at(dir, c, stage3::run::selected_iter(dir, cfg, s3)?)?)
        }
        _ => None,
    };
    let preset = preset_of(opts)?;
    let tune = |layer: Vec<f64>| deployed_settings(cfg, opts, layer);
    let int16 = preset.precision == Precision::I16;
    // f_θ* in int16: the exported blob, loaded against the final controller's f32 blob.
    let quantized = match (&final_ctl, wants(Which::HcmpcI16) || (int16 && wants(Which::Hcmpc))) {
        (Some(c), true) => Some(quantized_for(&ctx, c)?),
        _ => None,
    };
    // μ_φ in int16 for an int16 preset, calibrated on D_RAND's states in the task's scenarios.
    let quantized_policy = match (&final_ctl, int16 && wants(Which::Hcmpc)) {
        (Some(c), true) => Some(quantized_policy_for(&ctx, c, &task)?),
        _ => None,
    };
    let mut agents: Vec<(&str, Agent<'_, H1, H2, P1, P2>)> = Vec::new();
    for w in [Which::Hcmpc, Which::HcmpcI16, Which::Imitation, Which::SafeMpc] {
        if !wants(w) {
            continue;
        }
        match w {
            Which::Hcmpc => {
                let c = final_ctl.as_deref().context("stage 3's controller")?;
                let mut layer = stage3::train::effective_layer(cfg, Some(&s1));
                let (model, policy) = match (&quantized, &quantized_policy) {
                    (Some(q), Some(p)) if int16 => {
                        layer = int16_layer(&ctx, cfg, c, q, layer)?;
                        (
                            Some(&**q as &(dyn hcmpc_core::dynamics::Model + Sync)),
                            Some(&**p as &(dyn MeanPolicy + Sync)),
                        )
                    }
                    _ => (None, None),
                };
                agents.push(("hcmpc", Agent::Deployed { c, model, policy, set: tune(layer) }));
                // Its policy mean alone: has it learned the constraint, or does the filter do
                // all the avoiding?
                agents.push(("hcmpc-mean", Agent::Alone(c)));
            }
            Which::HcmpcI16 => {
                let c = final_ctl.as_deref().context("stage 3's controller")?;
                let q = quantized.as_deref().context("the int16 dynamics")?;
                // A calibrated layer widened by what int16 adds to the model's error (as
                // stage 3 with `precision = "i16"` trains and selects with).
                let layer = int16_layer(&ctx, cfg, c, q, stage3::train::effective_layer(cfg, Some(&s1)))?;
                let model = Some(q as &(dyn hcmpc_core::dynamics::Model + Sync));
                agents.push(("hcmpc-i16", Agent::Deployed { c, model, policy: None, set: tune(layer) }));
            }
            Which::Imitation => {
                let c = imitation.as_deref().context("stage 2's controller")?;
                agents.push(("imitation", Agent::Alone(c)));
                let set = tune(vec![cfg.stage3.delta]);
                agents.push(("imitation-filtered", Agent::Deployed { c, model: None, policy: None, set }));
            }
            Which::SafeMpc => {
                let k = opts.candidates.unwrap_or(cfg.stage1.mpc.candidates);
                let mut s = Settings::safe_mpc_as(cfg, k, &tune(vec![cfg.stage3.delta]));
                // Safe MPC pays for its K whatever the preset's budget, unless told otherwise.
                s.budget = opts.budget.unwrap_or(s.budget);
                if (s.budget as usize) < k {
                    bail!("--budget {} is below safe MPC's K = {k}", s.budget);
                }
                agents.push(("safe-mpc", Agent::SafeMpc(&model, s, cfg.stage1.mpc.control_weight as f32)));
            }
        }
    }
    let plant_bounds = cfg.plant_bounds()?;
    // Every deployed controller must be accepted by the core before anything runs.
    for (name, a) in &agents {
        if let Agent::Deployed { set: s, .. } | Agent::SafeMpc(_, s, _) = a {
            deploy::supervisor(plant_bounds, s, geometry).with_context(|| format!("--controller {name}"))?;
        }
    }

    let seeds = evaluation_seeds(cfg, opts.episodes);
    let scenario = ecfg.task.scenario;
    let plant = ecfg.plant;
    let mut out = Vec::new();
    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let mut pictures: Vec<(PathBuf, Played, f64)> = Vec::new();
    for (name, agent) in &agents {
        let label = match &opts.label {
            Some(l) if agents.len() == 1 => l.clone(),
            Some(l) => format!("{l}_{name}"),
            None => format!("{name}_{}_{}", plant.label(), scenario_name(scenario)),
        };
        let delta = match agent {
            Agent::Alone(_) => cfg.stage3.delta,
            Agent::Deployed { set: s, .. } | Agent::SafeMpc(_, s, _) => {
                s.layer.first().copied().unwrap_or(cfg.stage3.delta)
            }
        };
        let etask = TaskConfig { delta, ..task.clone() };
        let played = par_map(seeds.len(), cfg.threads, |e| -> anyhow::Result<Played> {
            let env_seed = seeds[e];
            // A stream per controller and episode: the same whatever else is evaluated.
            let mut rng =
                ControlRng::seed_from_u64(derive(cfg.seed, &format!("evaluate-{name}"), e as u64, 0));
            match agent {
                Agent::Alone(c) => mean_episode(*c, &etask, env_seed, e),
                Agent::Deployed { c, model, policy, set } => deployed_episode(
                    *c,
                    *model,
                    *policy,
                    set,
                    plant_bounds,
                    geometry,
                    &etask,
                    env_seed,
                    e,
                    &mut rng,
                )
                .with_context(|| format!("--controller {name}")),
                Agent::SafeMpc(m, set, w) => {
                    let mut sup = deploy::supervisor(plant_bounds, set, geometry)?;
                    let mut ws = boxed_zeroed::<Workspace>();
                    let mut nav = Navigator::of(cfg.stage1.mpc.cost, *w);
                    play(&etask, env_seed, e, |s, t, _| {
                        let cost = nav.cost(&geometry, t)?;
                        let d = sup
                            .step_shooting(*m, geometry, ActionBounds::UNIT, &cost, s, t, &mut rng, &mut *ws)
                            .map_err(|e| anyhow!("{name}: {e:?}"))?;
                        Ok(decision(&d))
                    })
                }
            }
        });
        let played = played.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
        let rows: Vec<Row> = played.iter().map(|p| p.row.clone()).collect();
        let summary = Summary::of(name, &plant, scenario, &label, &rows);
        files.push((
            dir.path(&format!("evaluation/{label}.csv")),
            crate::report::table::csv(&COLUMNS, rows.iter().map(Row::values)).into_bytes(),
        ));
        files.push((
            dir.path(&format!("evaluation/{label}.json")),
            format!("{}\n", summary.json()).into_bytes(),
        ));
        for (i, p) in played.into_iter().enumerate() {
            let flagged = p.row.violations > 0 || p.row.backup > 0 || p.row.brake > 0;
            if opts.render > 0 && (i < opts.render || flagged) {
                pictures.push((dir.path(&format!("evaluation/{label}_ep{i:03}.png")), p, delta));
            }
        }
        out.push(summary);
    }
    // Outputs: all of them or none.
    std::fs::create_dir_all(dir.path("evaluation"))
        .with_context(|| format!("cannot create {root}/evaluation"))?;
    for (p, bytes) in &files {
        write_atomic(p, bytes)?;
    }
    let arm = crate::sim::Arm::try_new(task.arm.clone()).map_err(|e| anyhow!("evaluation arm: {e}"))?;
    // The real arm among the real obstacles, as the ground truth counted them.
    let geo = task.truth_geometry();
    for (path, p, delta) in &pictures {
        let steps: Vec<(Safety, [f64; 2])> = p
            .states
            .iter()
            .zip(&p.actions)
            .map(|(s, a)| {
                let (c, q) = sweep::step_clearance(&arm, &geo, &p.world.obstacles, *s, *a, task.sweep_tol);
                (Safety::new(c, *delta), q)
            })
            .collect();
        let pic = Picture {
            geo,
            scenario: &p.world,
            delta: *delta,
            prox_radius: task.reward.prox_radius,
            states: &p.states,
            steps: &steps,
            marks: &p.marks,
        };
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("picture.png");
        let tmp = path.with_file_name(format!(".{name}.{}.tmp.png", std::process::id()));
        render::png(&pic, &tmp).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(out)
}
