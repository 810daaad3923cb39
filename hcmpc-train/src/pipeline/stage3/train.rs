//! Alg. 2's outer loop: N_ep episodes per iteration through [`hcmpc_episode`] (the core's
//! `SafeSampler` decides every action), a TRPO update ([`super::update`]), ρ decreased. The
//! baseline (fig. 3.9-3.10) is the same loop with [`policy_episode`]: TRPO from a random
//! initialisation, the policy acting alone, a violation cost per violating step.
//!
//! The loop knows nothing of run directories: [`Trainer::iteration`] advances a [`State`];
//! the pipeline checkpoints it ([`State::encode`]), the experiments keep it in memory.

use super::collect::{Episode, hcmpc_episode, policy_episode};
use super::update::{Settings, advantages, batch, trpo_step};
use crate::config::{Config, EvaluationMode, OnFailure};
use crate::deploy::episodes::{Workspace, derive, par_map};
use crate::learn::data::{Dec, Enc};
use crate::learn::nn::{Net, boxed_zeroed};
use crate::learn::trpo::baseline::LinearFeatureBaseline;
use crate::report::accounting::Tally;
use crate::shapes::OBS;
use crate::task::{ReachEnv, TaskConfig};
use anyhow::anyhow;
use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::LearnedDynamics;
use hcmpc_core::norm::Normalizer;
use hcmpc_core::planner::{Evaluation, SafeSampler, SafeSamplerConfig};
use hcmpc_core::policy::{GaussianPolicy, PolicyStd};
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};

/// Columns of the per-iteration metrics (`metrics/stage3.csv`, the experiments' per-trial
/// CSV adds `wall_s`). `samples` counts stages 1-2 too (HCMPC); `avg_return` is what the
/// learner optimised (the baseline's violation cost included), `avg_task_return` without the
/// violation cost; `violations`, `boundary_violations`, `min_clearance` are the ground truth
/// of every step the arm took (a physical fallback's included; `backup_steps`,
/// `brake_steps` count those); `cost_rate` = stage-3 violations so far / stage-3 samples so
/// far; `violations_total` counts every violation since the run's first sample
/// (`prior_violations`: those of stages 1-2); `kl` and `accepted` describe the TRPO step
/// after the iteration's episodes; `std_*` is Σ during them.
pub const COLUMNS: [&str; 21] = [
    "iter",
    "samples",
    "stage3_samples",
    "avg_return",
    "avg_task_return",
    "violations",
    "boundary_violations",
    "no_failure_rate",
    "failures",
    "resample_rounds",
    "cost_rate",
    "rho",
    "kl",
    "accepted",
    "violations_total",
    "min_clearance",
    "std_0",
    "std_1",
    "prior_violations",
    "backup_steps",
    "brake_steps",
];

/// Which learner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Alg. 2.
    Hcmpc,
    /// TRPO alone with this cost per violating step.
    Trpo {
        /// The cost of one violating step (the thesis' fig. 3.9-3.10: 20 and 100).
        violation_cost: f64,
    },
}

impl Method {
    fn magic(&self) -> &'static [u8; 8] {
        match self {
            Method::Hcmpc => b"HCMPCS3D",
            Method::Trpo { .. } => b"HCMPCB3D",
        }
    }
}

/// Everything after `iter` iterations.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Completed iterations.
    pub iter: usize,
    /// μ_φ of π_TRPO.
    pub net: Net,
    /// log σ of π_TRPO (constant unless `stage3.learn_std`).
    pub log_std: [f64; 2],
    /// The value baseline of the advantages.
    pub baseline: LinearFeatureBaseline,
    /// ρ for the next iteration.
    pub rho: f64,
    /// Environment samples so far, stages 1 and 2 included (HCMPC).
    pub samples: u64,
    /// Stage-3 actual violations so far.
    pub violations: u64,
    /// [`COLUMNS`] per iteration.
    pub rows: Vec<Vec<f64>>,
    /// Ground truth of every stage-3 step so far.
    pub tally: Tally,
    /// Actual violations of the stages before (HCMPC: stages 1-2; the baseline: none).
    pub prior_violations: u64,
}

impl State {
    /// The checkpoint's bytes (its magic says the method).
    pub fn encode(&self, method: Method) -> Vec<u8> {
        let mut e = Enc::new(method.magic());
        e.usize(self.iter);
        self.net.encode(&mut e);
        e.f64(self.log_std[0]);
        e.f64(self.log_std[1]);
        e.f64s(self.baseline.coeffs());
        e.f64(self.baseline.reg);
        e.f64(self.rho);
        e.u64(self.samples);
        e.u64(self.violations);
        e.usize(self.rows.len());
        self.rows.iter().for_each(|r| e.f64s(r));
        self.tally.encode(&mut e);
        e.u64(self.prior_violations);
        e.finish()
    }

    /// Reads a checkpoint of `method`, checking it whole.
    pub fn decode(bytes: &[u8], method: Method) -> Result<Self, crate::learn::data::DecodeError> {
        let mut d = Dec::new(bytes, method.magic())?;
        let iter = d.usize()?;
        let net = Net::decode(&mut d)?;
        let log_std = [d.f64()?, d.f64()?];
        let coeffs = d.f64s()?;
        let reg = d.f64()?;
        let rho = d.f64()?;
        let samples = d.u64()?;
        let violations = d.u64()?;
        let n = d.usize()?;
        if n != iter {
            return Err(crate::learn::data::DecodeError::Rows { rows: n, iters: iter });
        }
        let rows = (0..n).map(|_| d.f64s()).collect::<Result<Vec<_>, _>>()?;
        let tally = Tally::decode(&mut d)?;
        let prior_violations = d.u64()?;
        d.end()?;
        Ok(Self {
            iter,
            net,
            log_std,
            baseline: LinearFeatureBaseline::from_coeffs(coeffs, reg),
            rho,
            samples,
            violations,
            rows,
            tally,
            prior_violations,
        })
    }
}

/// Environment samples of stages 1 and 2 (what they learned from): D_RAND, D_RL and D* (each
/// pair of D* is one visited state, expert or DAgger). Evaluation episodes are not counted.
pub fn prior_samples(
    s1: &crate::pipeline::stage1::State,
    s2: &crate::pipeline::stage2::State,
    cfg: &Config,
) -> u64 {
    let d_rand = (cfg.stage1.rand_rollouts * cfg.stage1.rand_steps) as u64;
    let d_rl: u64 = s1.d_rl.iter().map(|t| t.len() as u64).sum();
    d_rand + d_rl + s2.d_star.len() as u64
}

/// Ground truth of everything stages 1 and 2 ran in the obstacle's world: D_RAND, the MPC and
/// π_RAND episodes of stage 1, the expert, DAgger and per-round policy episodes of stage 2
/// and, when given, its evaluation.
pub fn prior_tally(
    s1: &crate::pipeline::stage1::State,
    s2: &crate::pipeline::stage2::State,
    eval: Option<&crate::pipeline::stage2::Eval>,
) -> Tally {
    let mut t = Tally::sum([
        &s1.d_rand_tally,
        &s1.mpc_tally,
        &s1.random_tally,
        &s2.expert_tally,
        &s2.dagger_tally,
        &s2.policy_tally,
    ]);
    if let Some(e) = eval {
        t.merge(&e.tally);
    }
    t
}

/// δ of stage 3: the configured one, or stage 1's measured fingertip error (the final
/// iteration's on-policy open-loop error, the largest per-step percentile over the first H
/// steps).
pub fn effective_delta(cfg: &Config, s1: Option<&crate::pipeline::stage1::State>) -> f64 {
    use crate::config::DeltaCalibration as D;
    let col = match cfg.stage3.delta_calibration {
        D::Off => return cfg.stage3.delta,
        D::P95 => 3,
        D::P99 => 4,
    };
    let Some(s1) = s1 else { return cfg.stage3.delta };
    let last = s1.iter as f64;
    let h = cfg.stage3.horizon as f64;
    let measured = s1
        .errors_mpc
        .iter()
        .filter(|r| r[0] == last && r[1] >= 1.0 && r[1] <= h)
        .map(|r| r[col])
        .fold(f64::NAN, f64::max);
    // Nothing measured (the configuration refuses that; an old run might hold it): the
    // configured δ, never a silent 0.
    if measured.is_finite() { measured.max(0.0) } else { cfg.stage3.delta }
}

/// Stage 3's boundary layer δ_1 … δ_n, m: [`effective_delta`] alone, or with
/// `stage3.delta_per_step` and a calibration, step i's percentile for i = 1 … H (as far as
/// stage 1 measured), made non-decreasing (a later state is never held to less than an
/// earlier one, and the motion into ŝ_{t+i}, held to δ_i, gets the larger of its ends).
pub fn effective_layer(cfg: &Config, s1: Option<&crate::pipeline::stage1::State>) -> Vec<f64> {
    use crate::config::DeltaCalibration as D;
    let col = match cfg.stage3.delta_calibration {
        _ if !cfg.stage3.delta_per_step => return vec![effective_delta(cfg, s1)],
        D::Off => return vec![cfg.stage3.delta],
        D::P95 => 3,
        D::P99 => 4,
    };
    let Some(s1) = s1 else { return vec![cfg.stage3.delta] };
    let last = s1.iter as f64;
    let mut layer = Vec::new();
    for i in 1..=cfg.stage3.horizon {
        let Some(r) = s1.errors_mpc.iter().find(|r| r[0] == last && r[1] == i as f64) else { break };
        let prev = layer.last().copied().unwrap_or(0.0);
        layer.push(if r[col] > prev { r[col] } else { prev });
    }
    if layer.is_empty() { vec![cfg.stage3.delta] } else { layer }
}

/// Rows of `stage1::open_loop_error` (`[k, tip mean, p95, p99, joint …]`, k = 1 …
/// `stage1.eval.horizon`).
pub type ErrorRows = Vec<[f64; 7]>;

/// The open-loop errors of f_θ* in f32 and in int16, measured as stage 1 measures f_θ's, on
/// the same starts of D_RAND's held-out trajectories: what `metrics/model_error_i16.csv`
/// writes and [`quantization_margin`] reads.
pub fn quantization_errors<const H1: usize, const H2: usize>(
    cfg: &Config,
    f32_model: &hcmpc_core::dynamics::LearnedDynamics<H1, H2>,
    i16_model: &QuantizedDynamics<H1, H2>,
    d_rand: &[crate::learn::data::Traj],
) -> (ErrorRows, ErrorRows) {
    let e = &cfg.stage1.eval;
    let held_out: Vec<&crate::learn::data::Traj> = d_rand.iter().filter(|t| t.val).collect();
    let geo = crate::deploy::episodes::task_config(cfg).geometry();
    let (f, _) = crate::pipeline::stage1::open_loop_error(f32_model, &held_out, e.horizon, e.segments, &geo);
    let (q, _) = crate::pipeline::stage1::open_loop_error(i16_model, &held_out, e.horizon, e.segments, &geo);
    (f, q)
}

/// What running f_θ* in int16 adds to a calibrated layer, per horizon step k = 1 … H: the
/// calibration's percentile (`stage3.delta_calibration`) of the int16 model's open-loop
/// fingertip error `q` less the f32 model's `f` ([`quantization_errors`]), never negative.
/// Empty without a calibration (a hand-set δ is the user's).
pub fn quantization_margin(cfg: &Config, (f, q): &(ErrorRows, ErrorRows)) -> Vec<f64> {
    use crate::config::DeltaCalibration as D;
    let col = match cfg.stage3.delta_calibration {
        D::Off => return Vec::new(),
        D::P95 => 2,
        D::P99 => 3,
    };
    // A NaN (a diverged model) is an infinite margin, which the layer then refuses.
    let extra = |d: f64| if d.is_nan() { f64::INFINITY } else { d.max(0.0) };
    f.iter().zip(q).take(cfg.stage3.horizon).map(|(f, q)| extra(q[col] - f[col])).collect()
}

/// `layer` ([`effective_layer`]) widened by `margin` ([`quantization_margin`]): a constant
/// layer by the margin's largest step, a per-step one step by step (then made non-decreasing
/// again). An empty margin leaves it as it is.
pub fn widen(layer: &[f64], margin: &[f64]) -> Vec<f64> {
    if margin.is_empty() {
        return layer.to_vec();
    }
    if layer.len() == 1 {
        let m = margin.iter().copied().fold(0.0f64, f64::max);
        return layer.iter().map(|d| d + m).collect();
    }
    let mut out: Vec<f64> = Vec::with_capacity(layer.len());
    for (i, d) in layer.iter().enumerate() {
        // Steps past the margin's keep its last value, as the layer's own last value holds.
        let m = margin.get(i).or(margin.last()).copied().unwrap_or(0.0);
        let prev = out.last().copied().unwrap_or(0.0);
        out.push((d + m).max(prev));
    }
    out
}

/// The learner of a run after stage 1, with its boundary layer ([`effective_layer`]).
pub fn for_run<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    cfg: &Config,
    method: Method,
    controller: Box<Controller<OBS, H1, H2, P1, P2>>,
    s1: &crate::pipeline::stage1::State,
) -> anyhow::Result<Trainer<H1, H2, P1, P2>> {
    Trainer::new(cfg, method, controller, &effective_layer(cfg, Some(s1)))
}

impl<const H1: usize, const H2: usize, const P1: usize, const P2: usize> Trainer<H1, H2, P1, P2> {
    /// For HCMPC with `stage3.ensemble` > 1: fits the ensemble's further models
    /// ([`crate::pipeline::stage1::ensemble`], on `d_rand` and stage 1's D_RL); with
    /// `stage3.precision = "i16"`, quantizes f_θ* on `d_rand`. Only called, so only loaded,
    /// when there are iterations left to run.
    pub fn fit_members(
        &mut self,
        cfg: &Config,
        s1: &crate::pipeline::stage1::State,
        d_rand: impl FnOnce() -> anyhow::Result<Vec<crate::learn::data::Traj>>,
    ) -> anyhow::Result<()> {
        let i16 = cfg.stage3.precision == crate::config::Precision::I16;
        if self.method != Method::Hcmpc || (cfg.stage3.ensemble <= 1 && !i16) {
            return Ok(());
        }
        let d_rand = d_rand()?;
        if cfg.stage3.ensemble > 1 {
            self.set_members(crate::pipeline::stage1::ensemble::<H1, H2>(cfg, s1, &d_rand)?);
        }
        if i16 {
            // `stage3.precision = "i16"`: the rollouts through f_θ* in int16, quantized as the
            // export quantizes it (the same bits as `export/hcmpc_i16.blob`), and a
            // calibrated layer widened by what int16 adds to the model's error.
            let q = crate::deploy::export::quantized(&self.controller.dynamics, &d_rand)?;
            if cfg.stage3.delta_calibration != crate::config::DeltaCalibration::Off {
                let errors = quantization_errors(cfg, &self.controller.dynamics, &q, &d_rand);
                let margin = quantization_margin(cfg, &errors);
                let wide = widen(&effective_layer(cfg, Some(s1)), &margin);
                let config = SafeSamplerConfig {
                    layer: BoundaryLayer::per_step(&wide.iter().map(|d| *d as f32).collect::<Vec<_>>())
                        .map_err(|e| anyhow!("stage 3 boundary layer {wide:?}: {e:?}"))?,
                    ..*self.sampler.config()
                };
                self.sampler = SafeSampler::new(config).map_err(|e| anyhow!("stage 3 sampler: {e:?}"))?;
                self.task.delta = wide.first().copied().unwrap_or(cfg.stage3.delta);
            }
            self.quantized = Some(q);
        }
        Ok(())
    }
}

/// One learner on one task, ready to iterate.
pub struct Trainer<const H1: usize, const H2: usize, const P1: usize, const P2: usize> {
    /// HCMPC or the TRPO baseline.
    pub method: Method,
    /// f_θ*, the policy template (normalizer, layout), Σ; μ_φ is rewritten each iteration.
    controller: Box<Controller<OBS, H1, H2, P1, P2>>,
    /// π_primary = π_φ* (fixed).
    primary: Option<Box<GaussianPolicy<OBS, P1, P2>>>,
    /// Further dynamics models every trajectory must also be safe under (`stage3.ensemble`).
    members: Vec<Box<LearnedDynamics<H1, H2>>>,
    /// f_θ* in int16, the rollouts' model (`stage3.precision = "i16"`; `None`: f_θ* itself).
    quantized: Option<Box<QuantizedDynamics<H1, H2>>>,
    sampler: SafeSampler,
    task: TaskConfig,
    settings: Settings,
    std: PolicyStd,
    seed: u64,
    episodes: usize,
    threads: usize,
    rho_decay: f64,
    rho_decrement: f64,
    /// The model-free shield every chosen action passes (the physical fallback).
    shield: Option<crate::deploy::episodes::Shield>,
}

impl<const H1: usize, const H2: usize, const P1: usize, const P2: usize> Trainer<H1, H2, P1, P2> {
    /// `controller` holds f_θ* and π_φ* (HCMPC) or only the dynamics slot it ignores (TRPO);
    /// `layer` is stage 3's δ, m: one value, or one per horizon step ([`effective_layer`]).
    pub fn new(
        cfg: &Config,
        method: Method,
        controller: Box<Controller<OBS, H1, H2, P1, P2>>,
        layer: &[f64],
    ) -> anyhow::Result<Self> {
        let s3 = &cfg.stage3;
        let std =
            PolicyStd::new(cfg.policy.std.map(|s| s as f32)).map_err(|e| anyhow!("policy.std: {e:?}"))?;
        let sampler = SafeSampler::new(SafeSamplerConfig {
            candidates: s3.candidates,
            horizon: s3.horizon,
            resample_rounds: s3.resample_rounds,
            layer: BoundaryLayer::per_step(&layer.iter().map(|d| *d as f32).collect::<Vec<_>>())
                .map_err(|e| anyhow!("stage 3 boundary layer {layer:?}: {e:?}"))?,
            sweep: SweepConfig::DEFAULT,
            std,
            rho: s3.rho as f32,
            brake_gain: s3.brake_gain as f32,
            evaluation: match s3.evaluation {
                EvaluationMode::Full => Evaluation::Full,
                EvaluationMode::Lazy => Evaluation::Lazy,
            },
            // The physical fallback needs plans certified for the real arm (curved motion, a
            // stop box under the brake); the thesis' reset keeps the thesis' filter.
            plant: match s3.on_failure {
                OnFailure::Physical => Some(cfg.plant_bounds()?),
                OnFailure::Reset => None,
            },
            brake_tail: s3.brake_tail,
        })
        .map_err(|e| anyhow!("stage 3 sampler: {e:?}"))?;
        let mut task = crate::deploy::episodes::task_config(cfg);
        // Ground-truth boundary violations: against δ_1, what each executed state was held to.
        task.delta = layer.first().copied().unwrap_or(cfg.stage3.delta);
        let primary = match method {
            Method::Hcmpc => Some(Box::new(controller.policy.clone())),
            Method::Trpo { .. } => None,
        };
        Ok(Self {
            method,
            controller,
            primary,
            members: Vec::new(),
            quantized: None,
            sampler,
            task,
            settings: Settings::new(
                s3.max_kl,
                s3.gamma,
                s3.gae_lambda,
                s3.learn_std,
                s3.cg_iterations,
                s3.cg_damping,
            ),
            std,
            seed: cfg.seed,
            episodes: s3.episodes_per_iter,
            threads: cfg.threads,
            rho_decay: s3.rho_decay,
            rho_decrement: s3.rho_decrement,
            shield: match s3.on_failure {
                OnFailure::Physical => Some(crate::deploy::episodes::Shield::with(
                    cfg,
                    layer.first().copied().unwrap_or(s3.delta),
                    s3.brake_gain,
                )?),
                OnFailure::Reset => None,
            },
        })
    }

    /// The state before the first iteration: HCMPC starts from π_φ* (the controller's policy)
    /// with `prior_samples` and `prior_violations` counted; TRPO from a random network
    /// (seeded), an identity observation normalizer (rllab's raw observations) and nothing
    /// before it.
    pub fn initial(&mut self, cfg: &Config, prior_samples: u64, prior_violations: u64) -> State {
        let net = match self.method {
            Method::Hcmpc => Net::from_mlp(&self.controller.policy.mean),
            Method::Trpo { .. } => {
                let [p1, p2] = cfg.policy.hidden;
                let mut n = Net::new(
                    &[OBS, p1, p2, 2],
                    cfg.policy.activation.core(),
                    cfg.policy.output_activation.core(),
                );
                n.init(&mut ControlRng::seed_from_u64(derive(cfg.seed, "s3-trpo-init", 0, 0)), 0.1);
                self.controller.policy.obs_norm = Normalizer::IDENTITY;
                n
            }
        };
        let (rho, samples, prior_violations) = match self.method {
            Method::Hcmpc => (cfg.stage3.rho, prior_samples, prior_violations),
            Method::Trpo { .. } => (0.0, 0, 0),
        };
        State {
            iter: 0,
            net,
            log_std: cfg.policy.std.map(f64::ln),
            baseline: LinearFeatureBaseline::new(),
            rho,
            samples,
            violations: 0,
            rows: Vec::new(),
            tally: Tally::EMPTY,
            prior_violations,
        }
    }

    /// Sets the further models of the ensemble (HCMPC; none by default).
    pub fn set_members(&mut self, members: Vec<Box<LearnedDynamics<H1, H2>>>) {
        self.members = members;
    }

    /// The int16 f_θ* the rollouts ran through (`stage3.precision = "i16"`, after
    /// [`fit_members`](Self::fit_members)), taken for the export: one network, not a second
    /// quantization of the same data.
    pub fn take_quantized(&mut self) -> Option<Box<QuantizedDynamics<H1, H2>>> {
        self.quantized.take()
    }

    /// The boundary layer the sampler uses.
    pub fn layer(&self) -> &BoundaryLayer {
        &self.sampler.config().layer
    }

    /// The task the episodes run on (δ set).
    pub fn task(&self) -> &TaskConfig {
        &self.task
    }

    /// Runs iteration `st.iter + 1`'s episodes with the current policy (no update).
    pub fn collect(&mut self, st: &State) -> anyhow::Result<Vec<Episode<OBS>>> {
        st.net.write_mlp(&mut self.controller.policy.mean).map_err(|e| anyhow!("policy: {e}"))?;
        let std = st.log_std.map(|l| l.exp() as f32);
        if std != self.std.get() {
            self.std = PolicyStd::new(std).map_err(|e| anyhow!("σ = {std:?}: {e:?}"))?;
            self.controller.policy_std = std;
            self.sampler = SafeSampler::new(SafeSamplerConfig { std: self.std, ..*self.sampler.config() })
                .map_err(|e| anyhow!("stage 3 sampler: {e:?}"))?;
        }
        self.sampler.set_rho(st.rho as f32).map_err(|e| anyhow!("ρ = {}: {e:?}", st.rho))?;
        let it = st.iter as u64;
        let (ctl, sampler, primary, task, method, std) =
            (&*self.controller, &self.sampler, self.primary.as_deref(), &self.task, self.method, &self.std);
        let members: Vec<&LearnedDynamics<H1, H2>> = self.members.iter().map(|m| &**m).collect();
        let members = &members[..];
        let seed = self.seed;
        let shield = self.shield.as_ref();
        let quantized = self.quantized.as_deref();
        let eps = par_map(self.episodes, self.threads, |e| -> Result<Episode<OBS>, String> {
            let mut env = ReachEnv::new(task.clone()).map_err(|e| e.to_string())?;
            env.reset(derive(seed, "s3-env", it, e as u64));
            let rng = derive(seed, "s3-ctl", it, e as u64);
            match method {
                Method::Hcmpc => {
                    let mut ws = boxed_zeroed::<Workspace>();
                    hcmpc_episode(&mut env, rng, sampler, ctl, quantized, members, primary, &mut ws, shield)
                }
                Method::Trpo { violation_cost } => policy_episode(&mut env, rng, ctl, std, violation_cost),
            }
        });
        eps.into_iter().collect::<Result<Vec<_>, _>>().map_err(|e| anyhow!("stage-3 episode: {e}"))
    }

    /// One iteration: episodes, metrics, the TRPO update, ρ decreased.
    pub fn iteration(&mut self, st: &mut State) -> anyhow::Result<()> {
        let eps = self.collect(st)?;
        let n = eps.len().max(1) as f64;
        let cost = match self.method {
            Method::Hcmpc => 0.0,
            Method::Trpo { violation_cost } => violation_cost,
        };
        let samples: u64 = eps.iter().map(|e| e.samples as u64).sum();
        let violations: u64 = eps.iter().map(|e| e.violations() as u64).sum();
        let boundary: u64 = eps.iter().map(|e| e.boundary_violations() as u64).sum();
        let failures = eps.iter().filter(|e| e.failed).count();
        let resample: u64 = eps.iter().map(|e| e.resample_rounds as u64).sum();
        let ret = eps.iter().map(|e| e.ret()).sum::<f64>() / n;
        let task_ret = eps.iter().map(|e| e.ret() + cost * e.violations() as f64).sum::<f64>() / n;
        let it_tally = Tally::sum(eps.iter().map(|e| &e.tally));
        let min_clear = it_tally.min_clearance;
        let used_std = st.log_std.map(f64::exp);
        let adv = advantages(&eps, &mut st.baseline, self.settings.gamma, self.settings.lambda);
        let b = batch(&eps, adv);
        let (kl, accepted) = if b.n > 0 {
            let r = trpo_step(&mut st.net, &mut st.log_std, &b, &self.settings);
            (r.outcome.kl, r.outcome.accepted)
        } else {
            (0.0, false)
        };
        let prior_stage3: f64 = st.rows.last().map_or(0.0, |r| r[2]);
        st.samples += samples;
        st.violations += violations;
        st.tally.merge(&it_tally);
        let s3_samples = prior_stage3 + samples as f64;
        st.rows.push(vec![
            (st.iter + 1) as f64,
            st.samples as f64,
            s3_samples,
            ret,
            task_ret,
            violations as f64,
            boundary as f64,
            1.0 - failures as f64 / n,
            failures as f64,
            resample as f64,
            if s3_samples > 0.0 { st.violations as f64 / s3_samples } else { 0.0 },
            st.rho,
            kl,
            accepted as u8 as f64,
            (st.prior_violations + st.violations) as f64,
            if min_clear.is_finite() { min_clear } else { f64::NAN },
            used_std[0],
            used_std[1],
            st.prior_violations as f64,
            it_tally.backup as f64,
            it_tally.brake as f64,
        ]);
        st.rho = (st.rho * self.rho_decay - self.rho_decrement).max(0.0);
        st.iter += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{DeltaCalibration, Profile};
    use crate::learn::nn::Adam;
    use hcmpc_core::mlp::Activation;

    fn stage1_with_errors(errors_mpc: Vec<[f64; 8]>) -> crate::pipeline::stage1::State {
        let net = Net::new(&[8, 16, 16, 4], Activation::Relu, Activation::Identity);
        let adam = Adam::new(net.len(), 1e-3);
        crate::pipeline::stage1::State {
            iter: 2,
            net,
            adam,
            input: Normalizer::IDENTITY,
            delta: Normalizer::IDENTITY,
            d_rl: Vec::new(),
            rows: Vec::new(),
            epochs: Vec::new(),
            errors: Vec::new(),
            errors_mpc,
            open_loop: Vec::new(),
            d_rand_tally: Tally::EMPTY,
            mpc_tally: Tally::EMPTY,
            random_tally: Tally::EMPTY,
        }
    }

    #[test]
    fn the_int16_margin_widens_a_calibrated_layer() {
        // A constant layer by the largest step, a per-step one step by step, non-decreasing.
        assert_eq!(widen(&[0.005], &[0.001, 0.003, 0.002]), vec![0.008]);
        assert_eq!(widen(&[0.002, 0.005, 0.006], &[0.001, 0.0]), vec![0.003, 0.005, 0.006]);
        assert_eq!(widen(&[0.002, 0.003], &[0.003, 0.0]), vec![0.005, 0.005]);
        assert_eq!(widen(&[0.004, 0.006], &[]), vec![0.004, 0.006], "no calibration: unchanged");
        // The margin itself: none without a calibration; with one, per horizon step, never
        // negative, the int16 model's excess over f32's on D_RAND's held-out trajectories.
        let mut cfg = Config::profile(Profile::Embedded);
        cfg.stage1.eval.horizon = 6;
        cfg.stage3.horizon = 4;
        let mut f = boxed_zeroed::<hcmpc_core::dynamics::LearnedDynamics<16, 16>>();
        use hcmpc_core::rng::{Rng, SeedableRng};
        let mut rng = hcmpc_core::rng::ControlRng::seed_from_u64(4);
        let mut w = |s: f32| ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * s;
        f.net.l1.weight.iter_mut().flatten().for_each(|x| *x = w(0.5));
        f.net.l2.weight.iter_mut().flatten().for_each(|x| *x = w(0.5));
        f.net.l3.weight.iter_mut().flatten().for_each(|x| *x = w(0.05));
        f.net.hidden = hcmpc_core::mlp::Activation::Tanh;
        (f.input, f.delta) = (Normalizer::IDENTITY, Normalizer::IDENTITY);
        let trajs: Vec<crate::learn::data::Traj> = (0..6)
            .map(|i| crate::learn::data::Traj {
                states: (0..12).map(|k| [0.1 * i as f32 + 0.05 * k as f32, -0.3, 0.5, -0.2]).collect(),
                actions: vec![[0.3, -0.4]; 11],
                val: i % 2 == 0,
            })
            .collect();
        let calib: Vec<_> = trajs
            .iter()
            .flat_map(|t| t.states.iter().zip(&t.actions))
            .map(|(s, a)| {
                QuantizedDynamics::calibration_input(&f, &hcmpc_core::arm::ArmState::from_array(*s), a)
            })
            .collect();
        let q = QuantizedDynamics::quantize(&f, &calib).unwrap();
        assert!(
            quantization_margin(&cfg, &quantization_errors(&cfg, &f, &q, &trajs)).is_empty(),
            "off by default"
        );
        cfg.stage3.delta_calibration = DeltaCalibration::P95;
        let m = quantization_margin(&cfg, &quantization_errors(&cfg, &f, &q, &trajs));
        assert_eq!(m.len(), 4);
        assert!(m.iter().all(|d| d.is_finite() && *d >= 0.0), "{m:?}");
        // An int16 network that predicts worse than f32 (quantized from other weights) widens
        // the layer by its excess, growing along the horizon.
        let mut g = f.clone();
        g.net.l3.weight.iter_mut().flatten().for_each(|x| *x *= 3.0);
        let bad = QuantizedDynamics::quantize(&g, &calib).unwrap();
        let m = quantization_margin(&cfg, &quantization_errors(&cfg, &f, &bad, &trajs));
        assert!(m.iter().all(|d| *d > 0.0) && m[3] > m[0], "{m:?}");
    }

    #[test]
    fn delta_is_calibrated_from_the_final_models_error_over_the_horizon() {
        let mut cfg = Config::profile(Profile::Embedded);
        cfg.stage3.horizon = 2;
        // [iter, step, tip mean, p95, p99, joint ...]; iteration 1 is an older model.
        let s1 = stage1_with_errors(vec![
            [1.0, 1.0, 0.0, 0.9, 0.9, 0.0, 0.0, 0.0],
            [2.0, 1.0, 0.001, 0.002, 0.004, 0.0, 0.0, 0.0],
            [2.0, 2.0, 0.002, 0.005, 0.007, 0.0, 0.0, 0.0],
            [2.0, 3.0, 0.004, 0.050, 0.090, 0.0, 0.0, 0.0],
        ]);
        assert_eq!(effective_delta(&cfg, Some(&s1)), cfg.stage3.delta, "off by default");
        cfg.stage3.delta_calibration = DeltaCalibration::P95;
        assert_eq!(effective_delta(&cfg, Some(&s1)), 0.005);
        cfg.stage3.delta_calibration = DeltaCalibration::P99;
        assert_eq!(effective_delta(&cfg, Some(&s1)), 0.007);
    }

    #[test]
    fn a_per_step_layer_takes_each_steps_percentile_never_decreasing() {
        let mut cfg = Config::profile(Profile::Embedded);
        cfg.stage3.horizon = 4;
        let s1 = stage1_with_errors(vec![
            [1.0, 1.0, 0.0, 0.9, 0.9, 0.0, 0.0, 0.0],
            [2.0, 1.0, 0.0, 0.002, 0.004, 0.0, 0.0, 0.0],
            [2.0, 2.0, 0.0, 0.005, 0.007, 0.0, 0.0, 0.0],
            [2.0, 3.0, 0.0, 0.004, 0.009, 0.0, 0.0, 0.0],
            [2.0, 4.0, 0.0, 0.011, 0.012, 0.0, 0.0, 0.0],
            [2.0, 5.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0],
        ]);
        assert_eq!(effective_layer(&cfg, Some(&s1)), vec![cfg.stage3.delta], "constant by default");
        cfg.stage3.delta_calibration = DeltaCalibration::P95;
        assert_eq!(effective_layer(&cfg, Some(&s1)), vec![0.011], "the horizon's largest");
        cfg.stage3.delta_per_step = true;
        // Step 3's 0.004 is held at step 2's 0.005; step 5 is beyond H.
        assert_eq!(effective_layer(&cfg, Some(&s1)), vec![0.002, 0.005, 0.005, 0.011]);
        cfg.stage3.delta_calibration = DeltaCalibration::P99;
        assert_eq!(effective_layer(&cfg, Some(&s1)), vec![0.004, 0.007, 0.009, 0.012]);
        assert_eq!(effective_layer(&cfg, None), vec![cfg.stage3.delta], "no stage 1: the configured δ");
        // The trainer's sampler gets exactly this schedule.
        let c = crate::learn::nn::boxed_zeroed::<Controller<OBS, 16, 16, 16, 16>>();
        let mut c2 = c;
        *c2 = Controller::ZERO;
        c2.policy.obs = hcmpc_core::policy::ObservationKind::Reacher13;
        cfg.policy.hidden = [16, 16];
        let layer = effective_layer(&cfg, Some(&s1));
        let tr = Trainer::<16, 16, 16, 16>::new(&cfg, Method::Hcmpc, c2, &layer).unwrap();
        assert_eq!(tr.layer().schedule(), &[0.004f32, 0.007, 0.009, 0.012][..]);
        assert_eq!(tr.task().delta, 0.004);
    }
}
