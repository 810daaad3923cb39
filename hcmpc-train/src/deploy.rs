//! The core's deployed mode (`hcmpc_core::supervisor`, the mode the firmware ships) as the
//! trainer sets it up: the plant bounds of the nominal arm (what the controller is told,
//! whatever arm it runs on), a [`Supervisor`] for a controller's policy or for safe MPC, and
//! what each step's mode means for the accounting. The decisions are the core's; this module
//! only chooses their settings.

use crate::config::{Config, MAX_HORIZON};
use crate::render::Mark;
use anyhow::anyhow;
use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::planner::{Evaluation, LAZY_CHUNK, SafeSamplerConfig};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::PolicyStd;
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, MonitorConfig, SensingError, Supervisor};

/// The deployed controller with room for every configurable horizon.
pub type Deployed = Supervisor<MAX_HORIZON>;

/// The plant bounds the controller is given: Reacher-v5's nominal arm (never the `[plant]`
/// scaling, which the controller does not know), trusted to within `safety.uncertainty` at
/// speeds up to `safety.v_max`.
pub fn plant_bounds(cfg: &Config) -> anyhow::Result<PlantBounds> {
    let s = &cfg.safety;
    crate::bridge::plant_bounds(&crate::sim::ArmParams::reacher_v5(), s.uncertainty as f32, s.v_max as f32)
        .map_err(|e| anyhow!("plant bounds (keys `safety.uncertainty`, `safety.v_max`): {e:?}"))
}

/// The smallest candidate budget that pays for `k` candidates: `k` rounded up to a multiple
/// of the core's lazy chunk.
pub fn budget_for(k: usize) -> u32 {
    (k.max(1).div_ceil(LAZY_CHUNK) * LAZY_CHUNK) as u32
}

/// Settings of one deployed controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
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
    /// The runtime monitor: when the measured state is off the prediction, and what applies.
    pub monitor: MonitorConfig,
    /// Online gain adaptation (`DeployConfig::adapt`).
    pub adapt: bool,
    /// The rescue's deployment Σ (`DeployConfig::rescue`; `None`: off).
    pub rescue: Option<[f64; 2]>,
}

impl Settings {
    /// Deployed HCMPC (or a filtered policy) as stage 3 was configured: K, H, δ as trained,
    /// Σ of the configuration, a budget of one round of K.
    pub fn policy(cfg: &Config, layer: Vec<f64>) -> Self {
        let s3 = &cfg.stage3;
        Self {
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
            monitor: MonitorConfig::REACHER,
            adapt: false,
            rescue: None,
        }
    }

    /// Safe MPC on stage 1's model with `k` candidates over stage 1's horizon, δ of
    /// `stage3.delta`.
    pub fn safe_mpc(cfg: &Config, k: usize) -> Self {
        Self {
            candidates: k,
            horizon: cfg.stage1.mpc.horizon,
            layer: vec![cfg.stage3.delta],
            std: cfg.policy.std,
            budget: budget_for(k),
            brake_gain: cfg.stage1.mpc.brake_gain,
            brake_tail: false,
            monitor: MonitorConfig::REACHER,
            adapt: false,
            rescue: None,
        }
    }
}

/// The monitor of `[safety]` (what `evaluate` deploys with): beyond `monitor_q` rad or
/// `monitor_qd` rad/s between the measured state and the prediction, `monitor_response`.
pub fn evaluation_monitor(cfg: &Config) -> MonitorConfig {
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
    }
}

/// A deployed controller told `plant` ([`plant_bounds`]) and `geometry` (reset: no plan
/// yet).
pub fn supervisor(plant: PlantBounds, s: &Settings, geometry: ArmGeometry) -> anyhow::Result<Deployed> {
    let layer = BoundaryLayer::per_step(&s.layer.iter().map(|d| *d as f32).collect::<Vec<_>>())
        .map_err(|e| anyhow!("boundary layer {:?}: {e:?}", s.layer))?;
    let std = PolicyStd::new(s.std.map(|v| v as f32)).map_err(|e| anyhow!("Σ = {:?}: {e:?}", s.std))?;
    let config = DeployConfig {
        sampler: SafeSamplerConfig {
            candidates: s.candidates,
            horizon: s.horizon,
            resample_rounds: 0,
            layer,
            sweep: SweepConfig::DEPLOYED,
            std,
            rho: 0.0,
            brake_gain: s.brake_gain as f32,
            evaluation: Evaluation::Lazy,
            plant: Some(plant),
            brake_tail: s.brake_tail,
        },
        budget: s.budget,
        monitor: s.monitor,
        sensing: SensingError::NONE,
        adapt: s.adapt,
        rescue: match s.rescue {
            Some(r) => {
                Some(PolicyStd::new(r.map(|v| v as f32)).map_err(|e| anyhow!("rescue Σ = {r:?}: {e:?}"))?)
            }
            None => None,
        },
        // The host has no period to keep: each candidate has the sweep's own budget.
        check_budget: u32::MAX,
    };
    Supervisor::new(config, geometry).map_err(|e| {
        // The rescue shares the budget with the new plan: it needs two lazy chunks.
        let rescue = match s.rescue {
            Some(_) => {
                format!(", with the rescue (`safety.rescue_std`): a budget of at least {}", 2 * LAZY_CHUNK)
            }
            None => String::new(),
        };
        anyhow!(
            "deployed mode refused (K {}, H {}, budget {}, brake gain {}{rescue}): {e:?}",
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
        Mode::Brake => Mark::Brake,
    }
}
