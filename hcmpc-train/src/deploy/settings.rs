//! The core's deployed mode (`hcmpc_core::supervisor`, the mode the firmware ships) as the
//! trainer sets it up: a [`Supervisor`] for a controller's policy or for safe MPC, told the
//! plant bounds of the nominal arm ([`Config::plant_bounds`]: what the controller is told,
//! whatever arm it runs on), and what each step's mode means for the accounting. The
//! decisions are the core's; this module only chooses their settings.

use crate::config::{Config, MAX_HORIZON};
use crate::report::render::Mark;
use anyhow::anyhow;
use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::planner::{Evaluation, LAZY_CHUNK, SafeSamplerConfig};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::PolicyStd;
use hcmpc_core::preset::{self, Precision, Preset};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, MonitorConfig, OutOfBounds, SensingError, Supervisor};

/// The deployed controller with room for every configurable horizon.
pub type Deployed = Supervisor<MAX_HORIZON>;

/// The smallest candidate budget that pays for `k` candidates: `k` rounded up to a multiple
/// of the core's lazy chunk.
pub fn budget_for(k: usize) -> u32 {
    (k.max(1).div_ceil(LAZY_CHUNK) * LAZY_CHUNK) as u32
}

/// Settings of one deployed controller: a core [`DeployConfig`] in the trainer's terms (f64
/// values from the configuration), built from a core preset ([`Settings::preset`]) or, for
/// the controllers training runs through the filter, from the run's configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The preset it was built from (`None`: a training setting).
    pub preset: Option<&'static str>,
    /// The arithmetic of both networks (f32, or int16 for an int16 preset).
    pub precision: Precision,
    /// K: candidates of a round (policy samples, or safe MPC's random sequences).
    pub candidates: usize,
    /// H.
    pub horizon: usize,
    /// δ (one value, or one per horizon step), m.
    pub layer: Vec<f64>,
    /// The deployment Σ (the policy's samples around its mean; unused by safe MPC).
    pub std: [f64; 2],
    /// Candidates per step at most (a multiple of the lazy chunk, ≥ K for safe MPC).
    pub budget: u32,
    /// Gain of the brake.
    pub brake_gain: f64,
    /// Plans cut short with the brake after them may be certified (the sampler's
    /// `brake_tail`; safe MPC keeps whole-horizon plans).
    pub brake_tail: bool,
    /// The runtime monitor: when the measured state is off the prediction, what applies, and
    /// when the arm is out of the plant bounds (the stop).
    pub monitor: MonitorConfig,
    /// Online gain adaptation (`DeployConfig::adapt`).
    pub adapt: bool,
    /// The plant-set shield (`DeployConfig::shield`).
    pub shield: bool,
    /// The end-effector measurement's error bound, m (`SensingError::tip`; `None`: none).
    pub tip: Option<f64>,
    /// The rescue's deployment Σ (`DeployConfig::rescue`; `None`: off).
    pub rescue: Option<[f64; 2]>,
    /// The filter's sweep (`SweepConfig::DEPLOYED`, or the bound of second order).
    pub sweep: SweepConfig,
    /// Extra filter checks a step's candidates share (`u32::MAX`: per candidate only).
    pub check_budget: u32,
    /// The plant bounds the controller is told (`None`: the run's, [`Config::plant_bounds`]).
    pub plant: Option<PlantBounds>,
}

impl Settings {
    /// A core preset as it is, every field.
    pub fn preset(p: &Preset) -> Self {
        let c = &p.config;
        let f = |v: [f32; 2]| v.map(f64::from);
        Self {
            preset: Some(p.name),
            precision: p.precision,
            candidates: c.sampler.candidates,
            horizon: c.sampler.horizon,
            layer: c.sampler.layer.schedule().iter().map(|d| f64::from(*d)).collect(),
            std: f(c.sampler.std.get()),
            budget: c.budget,
            brake_gain: f64::from(c.sampler.brake_gain),
            brake_tail: c.sampler.brake_tail,
            monitor: c.monitor,
            adapt: c.adapt,
            shield: c.shield,
            tip: c.sensing.tip.map(f64::from),
            rescue: c.rescue.map(|r| f(r.get())),
            sweep: c.sampler.sweep,
            check_budget: c.check_budget,
            plant: c.sampler.plant,
        }
    }

    /// What stage 3's selection judges its iterates by: the shipped preset
    /// ([`preset::SHIPPED`], the firmware's), with the run's trained layer `layer` (the
    /// preset's δ on the pipeline's profiles, a calibrated layer where the run calibrates
    /// one) and the tolerances of `[safety]`'s monitor keys (the preset's by default).
    pub fn selection(cfg: &Config, layer: Vec<f64>) -> Self {
        let mut s = Self::preset(&preset::SHIPPED);
        s.layer = layer;
        s.monitor = evaluation_monitor(cfg, s.monitor);
        s
    }

    /// The deployed mode the imitation policy runs in through the filter during training
    /// (stage 2's DAgger learner): stage 3's K and H, δ `layer`, Σ of `policy.std`, a budget
    /// of one round of K, the run's plant bounds, no stop out of the bounds (a model still
    /// being learned leaves its predictions often; the filter and the brake keep it safe).
    pub fn policy(cfg: &Config, layer: Vec<f64>) -> Self {
        let s3 = &cfg.stage3;
        Self {
            preset: None,
            precision: Precision::F32,
            candidates: s3.candidates,
            horizon: s3.horizon,
            layer,
            std: cfg.policy.std,
            budget: budget_for(s3.candidates),
            brake_gain: s3.brake_gain,
            // Whole plans only: with cut plans the deployed mode let a weaker arm than the
            // model's (gear x0.8) into the obstacle (tests/tests/real_arm.rs); stage 3's
            // exploration uses the tail (`stage3.brake_tail`).
            brake_tail: false,
            monitor: TRAINING_MONITOR,
            adapt: false,
            shield: false,
            tip: None,
            rescue: None,
            sweep: SweepConfig::DEPLOYED,
            check_budget: u32::MAX,
            plant: None,
        }
    }

    /// Safe MPC on stage 1's model with `k` candidates over stage 1's horizon, δ of
    /// `stage3.delta`, as training runs it (stage 1's MPC, stage 2's expert).
    pub fn safe_mpc(cfg: &Config, k: usize) -> Self {
        Self {
            candidates: k,
            horizon: cfg.stage1.mpc.horizon,
            layer: vec![cfg.stage3.delta],
            budget: budget_for(k),
            brake_gain: cfg.stage1.mpc.brake_gain,
            ..Self::policy(cfg, vec![cfg.stage3.delta])
        }
    }

    /// Safe MPC with `k` candidates in the deployed mode of preset `p` (its monitor, stop,
    /// sweep, budgets, plant bounds, adaptation and rescue): the alternative a deployment
    /// of `p` is measured beside. Its own K, stage 1's horizon, δ and brake gain.
    pub fn safe_mpc_as(cfg: &Config, k: usize, p: &Settings) -> Self {
        Self {
            preset: p.preset,
            precision: Precision::F32,
            candidates: k,
            horizon: cfg.stage1.mpc.horizon,
            layer: vec![cfg.stage3.delta],
            budget: p.budget.max(budget_for(k)),
            brake_gain: cfg.stage1.mpc.brake_gain,
            brake_tail: false,
            ..p.clone()
        }
    }

    /// The core configuration, told `plant` unless the settings name their own.
    pub fn config(&self, plant: PlantBounds) -> anyhow::Result<DeployConfig> {
        let layer = BoundaryLayer::per_step(&self.layer.iter().map(|d| *d as f32).collect::<Vec<_>>())
            .map_err(|e| anyhow!("boundary layer {:?}: {e:?}", self.layer))?;
        let std =
            PolicyStd::new(self.std.map(|v| v as f32)).map_err(|e| anyhow!("Σ = {:?}: {e:?}", self.std))?;
        let rescue = match self.rescue {
            Some(r) => {
                Some(PolicyStd::new(r.map(|v| v as f32)).map_err(|e| anyhow!("rescue Σ = {r:?}: {e:?}"))?)
            }
            None => None,
        };
        Ok(DeployConfig {
            sampler: SafeSamplerConfig {
                candidates: self.candidates,
                horizon: self.horizon,
                resample_rounds: 0,
                layer,
                sweep: self.sweep,
                std,
                rho: 0.0,
                brake_gain: self.brake_gain as f32,
                evaluation: Evaluation::Lazy,
                plant: Some(self.plant.unwrap_or(plant)),
                brake_tail: self.brake_tail,
            },
            budget: self.budget,
            monitor: self.monitor,
            sensing: SensingError { tip: self.tip.map(|e| e as f32), ..SensingError::NONE },
            adapt: self.adapt,
            shield: self.shield,
            rescue,
            check_budget: self.check_budget,
        })
    }
}

/// The monitor of the controllers training runs through the filter: Reacher's tolerances,
/// no stop out of the bounds.
pub const TRAINING_MONITOR: MonitorConfig =
    MonitorConfig { out_of_bounds: OutOfBounds::OFF, ..MonitorConfig::REACHER };

/// `base` with the tolerances and response of `[safety]`'s monitor keys (`monitor_q`,
/// `monitor_qd`, `monitor_response`, `monitor_widen`; Reacher's by default), its
/// out-of-bounds rule kept.
pub fn evaluation_monitor(cfg: &Config, base: MonitorConfig) -> MonitorConfig {
    use crate::config::MonitorResponse as R;
    use hcmpc_core::supervisor::Response;
    let s = &cfg.safety;
    MonitorConfig {
        max_error_q: s.monitor_q as f32,
        max_error_qd: s.monitor_qd as f32,
        response: match s.monitor_response {
            R::KeepBackup => Response::KeepBackup,
            R::Widen => Response::WidenLayer(s.monitor_widen as f32),
            R::Stop => Response::Stop,
        },
        ..base
    }
}

/// A deployed controller told `plant` ([`Config::plant_bounds`]; a preset's settings keep their
/// own) and `geometry` (reset: no plan yet).
pub fn supervisor(plant: PlantBounds, s: &Settings, geometry: ArmGeometry) -> anyhow::Result<Deployed> {
    let config = s.config(plant)?;
    Supervisor::with_geometry(config, geometry).map_err(|e| {
        // The rescue shares the budget with the new plan: it needs two lazy chunks.
        let rescue = match s.rescue {
            Some(_) => format!(", with the rescue: a budget of at least {}", 2 * LAZY_CHUNK),
            None => String::new(),
        };
        anyhow!(
            "deployed mode{} refused (K {}, H {}, budget {}, brake gain {}{rescue}): {e:?}",
            s.preset.map(|p| format!(" {p}")).unwrap_or_default(),
            s.candidates,
            s.horizon,
            s.budget,
            s.brake_gain
        )
    })
}

/// What a step's mode was, for the accounting and the pictures.
pub fn mark(mode: &Mode) -> Mark {
    match mode {
        Mode::NewPlan(_) => Mark::Plan,
        Mode::Backup { .. } => Mark::Backup,
        Mode::Brake | Mode::Stop { .. } => Mark::Brake,
    }
}
