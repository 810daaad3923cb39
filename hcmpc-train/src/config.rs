//! The training configuration: every hyperparameter of Alg. 1 (stage 1), eq. 2.8 (stage 2) and
//! Alg. 2 (stage 3) is a TOML key. A file only states what it changes: it is laid over a named
//! profile's defaults ("embedded", the default, or "thesis"), unknown keys are refused, and
//! [`Config::validate`] refuses impossible values naming the key.
//!
//! ```toml
//! profile = "embedded"     # base the rest is laid over (the CLI's --profile wins)
//! seed = 7
//! [stage1]
//! maxiter = 6
//! [stage1.mpc]
//! candidates = 2000
//! ```

use crate::shapes::{DYNAMICS_SHAPES, POLICY_SHAPES};
use anyhow::{Context, anyhow, bail};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Largest stage-1 MPC candidate count K (the planner's workspace capacity).
pub const MAX_CANDIDATES: usize = 4096;
/// Largest MPC / open-loop horizon H.
pub const MAX_HORIZON: usize = 50;

/// A named set of defaults.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// The embedded profile: dynamics 2x64 ReLU, policy 2x32 tanh, stage-3 K 128, H 10. On a
    /// 480 MHz Cortex-M7 a full-K step takes 15.0 M instructions in f32 (32 Hz), 9.5 M with
    /// both networks in int16 (50 Hz; examples/firmware).
    Embedded,
    /// The thesis' sizes: dynamics 2x500, policy 2x64, K 1000.
    Thesis,
}

impl Profile {
    pub fn name(self) -> &'static str {
        match self {
            Profile::Embedded => "embedded",
            Profile::Thesis => "thesis",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    Fixed,
    Random,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Act {
    Identity,
    Relu,
    Tanh,
}

impl Act {
    pub fn core(self) -> hcmpc_core::mlp::Activation {
        match self {
            Act::Identity => hcmpc_core::mlp::Activation::Identity,
            Act::Relu => hcmpc_core::mlp::Activation::Relu,
            Act::Tanh => hcmpc_core::mlp::Activation::Tanh,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EvaluationMode {
    Full,
    Lazy,
}

/// Everything a run depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Which defaults the file was laid over.
    pub profile: Profile,
    /// Master seed: every random stream of the run derives from it.
    pub seed: u64,
    /// Worker threads for episodes (results do not depend on it).
    pub threads: usize,
    pub task: TaskSection,
    pub dynamics: DynamicsSection,
    pub policy: PolicySection,
    pub stage1: Stage1,
    pub stage2: Stage2,
    pub stage3: Stage3,
    /// The simulated arm's physical parameters as factors of Reacher-v5's: a run (or an
    /// evaluation) on a mismatched arm. The controller's stated knowledge (geometry, plant
    /// bounds) stays that of the nominal arm.
    pub plant: PlantScale,
    pub safety: SafetySection,
}

/// What the safety machinery is told of the arm: the core's plant bounds of the nominal
/// Reacher-v5 arm ([`crate::deploy::plant_bounds`]) with this stated uncertainty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// u: the real arm's torque-to-inertia ratio, damping and Coriolis coefficient are
    /// within a factor 1 ± u of the nominal ones (0.25 covers gear or armature 20 % off).
    pub uncertainty: f64,
    /// Speed up to which the plant bounds hold, rad/s; a faster arm is outside them.
    pub v_max: f64,
    /// `hcmpc-train evaluate`'s runtime monitor (the core's `MonitorConfig`; the defaults are
    /// `MonitorConfig::REACHER`): a step whose measured state is off the last prediction by
    /// more than `monitor_q` rad (per joint) or `monitor_qd` rad/s is degraded, and
    /// `monitor_response` applies: "keep-backup" (no new plan trusted), "widen" (this
    /// step's checks with the layer `monitor_widen` m wider) or "stop" (the brake). The
    /// pipeline's own deployed episodes run on the arm their model was fitted to and keep
    /// `MonitorConfig::REACHER`.
    pub monitor_q: f64,
    pub monitor_qd: f64,
    pub monitor_response: MonitorResponse,
    pub monitor_widen: f64,
    /// `hcmpc-train evaluate`'s online gain adaptation (the core's `DeployConfig::adapt`),
    /// over the deployed preset's: the model's velocity change scaled per joint by the gain
    /// the measured motion shows, within `1 ± uncertainty`. Unset: the preset's (runs made
    /// before the presets recorded `true`, and are evaluated so).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapt: Option<bool>,
    /// `hcmpc-train evaluate`'s rescue (the core's `DeployConfig::rescue`), over the preset's:
    /// when no whole plan is certified and the held plan is braking or no longer holds, a
    /// round of plans that may be cut short (then the brake), with this deployment Σ; 0 =
    /// off. Unset: the preset's (runs made before the presets recorded 0.6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rescue_std: Option<f64>,
}

/// What the deployed monitor does on a degraded step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MonitorResponse {
    Widen,
    KeepBackup,
    Stop,
}

/// Factors on the simulated arm's physical parameters (1.0: Reacher-v5). The same keys are
/// the `[plant]` section of a configuration and the `--plant` list of the command line
/// (`mass=1.2,damping=0.8,gear=0.8,armature=1.2,l2=1.05`), both through [`PlantScale::set`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantScale {
    /// Both links' masses and their inertias about their centres of mass.
    pub mass: f64,
    /// Both joints' viscous damping.
    pub damping: f64,
    /// The motor gear (torque per unit action).
    pub gear: f64,
    /// Both joints' rotor armature (Reacher's dominant inertia, ~1 kg m²).
    pub armature: f64,
    /// Link 2 stretched uniformly: elbow-fingertip length and centre of mass by the factor,
    /// its inertia by the factor squared (the constraint's geometry follows the real arm).
    pub l2: f64,
}

impl PlantScale {
    /// Reacher-v5 itself.
    pub const NOMINAL: Self = Self { mass: 1.0, damping: 1.0, gear: 1.0, armature: 1.0, l2: 1.0 };
    /// The keys, in the order of [`label`](Self::label).
    pub const KEYS: [&'static str; 5] = ["mass", "damping", "gear", "armature", "l2"];

    fn slot(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "mass" => &mut self.mass,
            "damping" => &mut self.damping,
            "gear" => &mut self.gear,
            "armature" => &mut self.armature,
            "l2" => &mut self.l2,
            _ => return None,
        })
    }

    fn get(&self, key: &str) -> f64 {
        let mut c = *self;
        c.slot(key).map_or(f64::NAN, |v| *v)
    }

    /// Sets one factor: the key must be known and the value finite and > 0. `what` names the
    /// source in errors (`--plant`, or the configuration's `plant`).
    pub fn set(&mut self, key: &str, value: f64, what: &str) -> anyhow::Result<()> {
        let Some(slot) = self.slot(key) else {
            bail!("{what}: unknown key `{key}` (known: {})", Self::KEYS.join(", "));
        };
        if !Self::valid(value) {
            bail!("{what}: `{key}` must be a finite factor > 0, got {value}");
        }
        *slot = value;
        Ok(())
    }

    /// Parses `key=value,key=value` over the nominal arm (each key at most once).
    pub fn parse(list: &str, what: &str) -> anyhow::Result<Self> {
        let mut out = Self::NOMINAL;
        let mut seen = Vec::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let Some((k, v)) = item.split_once('=') else {
                bail!("{what}: expected key=value, got {item:?} (keys: {})", Self::KEYS.join(", "));
            };
            let (k, v) = (k.trim(), v.trim());
            let value: f64 = v.parse().map_err(|_| anyhow!("{what}: `{k}`: not a number: {v:?}"))?;
            out.set(k, value, what)?;
            if seen.contains(&k) {
                bail!("{what}: `{k}` given twice");
            }
            seen.push(k);
        }
        Ok(out)
    }

    /// A factor [`set`](Self::set) accepts.
    pub fn valid(v: f64) -> bool {
        v.is_finite() && v > 0.0
    }

    /// Checks every factor as [`set`](Self::set) does (a configuration's `[plant]`; the
    /// error names the key, e.g. `plant.mass`).
    pub fn check(&self) -> anyhow::Result<()> {
        for k in Self::KEYS {
            let v = self.get(k);
            if !Self::valid(v) {
                bail!("key `plant.{k}` must be a finite factor > 0, got {v}");
            }
        }
        Ok(())
    }

    /// Whether this is Reacher-v5 itself.
    pub fn is_nominal(&self) -> bool {
        *self == Self::NOMINAL
    }

    /// A file-safe name: `nominal`, or the factors that differ, e.g. `mass1.2_gear0.8`.
    pub fn label(&self) -> String {
        let parts: Vec<String> =
            Self::KEYS.iter().filter(|k| self.get(k) != 1.0).map(|k| format!("{k}{}", self.get(k))).collect();
        if parts.is_empty() { "nominal".into() } else { parts.join("_") }
    }

    /// The list form `--plant` takes (`nominal` for none), e.g. `mass=1.2,gear=0.8`.
    pub fn list(&self) -> String {
        let parts: Vec<String> = Self::KEYS
            .iter()
            .filter(|k| self.get(k) != 1.0)
            .map(|k| format!("{k}={}", self.get(k)))
            .collect();
        if parts.is_empty() { "nominal".into() } else { parts.join(",") }
    }

    /// `nominal` with these factors applied.
    pub fn apply(&self, nominal: &crate::sim::ArmParams) -> crate::sim::ArmParams {
        let mut p = nominal.clone();
        p.m1 *= self.mass;
        p.m2 *= self.mass;
        p.i1 *= self.mass;
        p.i2 *= self.mass * self.l2 * self.l2;
        p.damping = p.damping.map(|d| d * self.damping);
        p.gear *= self.gear;
        p.armature = p.armature.map(|a| a * self.armature);
        p.l2 *= self.l2;
        p.lc2 *= self.l2;
        p
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    /// "fixed" (fig. 3.1) or "random" goals and obstacles.
    pub scenario: Scenario,
    /// T: steps per episode.
    pub episode_len: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSection {
    /// f_θ hidden sizes (one of [`DYNAMICS_SHAPES`]).
    pub hidden: [usize; 2],
    pub activation: Act,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySection {
    /// μ_φ hidden sizes (one of [`POLICY_SHAPES`]).
    pub hidden: [usize; 2],
    pub activation: Act,
    /// Output activation; tanh keeps the mean inside the actuator range [-1, 1].
    pub output_activation: Act,
    /// Σ's standard deviations of stage 3's exploration (and of stage 2's filtered learner).
    /// 0.2 in the profiles (the embedded profile had 1.0, then 0.5; the thesis' experiments
    /// use 1.3-1.7 with its filter). Measured on seed 0 (the deployed mode on 20 held-out
    /// episodes, `metrics/stage3_deployed.csv`): with Σ = 0.2 (and the deployment Σ 0.2)
    /// stage 3 improves π_φ*'s deployed return from −1.97 to −1.58 (iteration 25), every
    /// candidate reaching the goal in every episode; with Σ = 0.5 the iterates drift after
    /// iteration 5 to a mean whose plans the deployed mode never certifies at the start
    /// (−12.95, the arm does not move), and deployed with Σ = 1 the best iterate returns −3.58.
    pub std: [f64; 2],
    /// The deployment Σ: what the exported controller carries as its planner default (the
    /// firmware's deployed mode) and what `hcmpc-train evaluate` deploys the policies with
    /// (its `--std` default), 0.2 in the profiles. The deployed mode's candidate 0 is the
    /// policy mean, the rest are samples of this Σ: the first certified one applies when the
    /// mean's plan is refused, so a narrow Σ keeps the applied action near the mean (the
    /// imitation policy of seed 0 deployed with Σ = 0.2 / 0.5 / 1: return −1.94 / −2.35 /
    /// −4.15, success 1.00 / 0.99 / 0.89), provided the policy was trained with it.
    pub deploy_std: [f64; 2],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage1 {
    /// N_rand: random rollouts in D_RAND.
    pub rand_rollouts: usize,
    /// T of a random rollout.
    pub rand_steps: usize,
    /// Fraction of trajectories held out for validation.
    pub val_fraction: f64,
    /// ε of eq. 2.3.
    pub epsilon: f64,
    pub learning_rate: f64,
    pub batch_size: usize,
    /// Epochs of the first training (D_RAND only).
    pub epochs_initial: usize,
    /// Epochs of every retraining on D_RAND ∪ D_RL.
    pub epochs: usize,
    /// Alg. 1's maxiter.
    pub maxiter: usize,
    /// N_ep: MPC episodes per iteration.
    pub episodes_per_iter: usize,
    /// Retrain from the previous weights (true) or from a fresh initialisation.
    pub warm_start: bool,
    /// Safe exploration from the first sample: D_RAND's random actions pass the model-free
    /// shield (the brake otherwise) and the MPC is safe MPC in the deployed mode (the
    /// cheapest certified sequence, the backup plan, the brake). `false`: the thesis'
    /// unconstrained π_RAND and random shooting.
    pub safe: bool,
    pub mpc: Mpc,
    pub eval: ModelEval,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mpc {
    /// N (K): random action sequences per step (eq. 2.6).
    pub candidates: usize,
    /// H.
    pub horizon: usize,
    /// Weight of `|a|²` in the cost (0: the thesis' pure distance cost).
    pub control_weight: f64,
    /// Gain of the brake fallback when no candidate has a finite cost.
    pub brake_gain: f64,
    /// The planners' cost (stage 1's MPC, stage 2's expert, `evaluate`'s safe MPC):
    /// "distance" (the thesis' fingertip-goal distance) or "cost-to-go" (the fingertip's
    /// shortest collision-free path over a joint-space grid, whose cells have no local minimum
    /// behind an obstacle). Absent in a run's config.toml of before the key: "distance".
    #[serde(default)]
    pub cost: MpcCost,
}

/// The planners' cost of the reaching task (`hcmpc_train::cost`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MpcCost {
    #[default]
    Distance,
    CostToGo,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEval {
    /// Open-loop horizon of the model-quality measurement.
    pub horizon: usize,
    /// Open-loop segments measured (from held-out trajectories).
    pub segments: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage2 {
    /// N*: expert (MPC) trajectories in D*.
    pub expert_trajectories: usize,
    pub val_fraction: f64,
    /// ε of the observation normalizer.
    pub epsilon: f64,
    pub learning_rate: f64,
    pub batch_size: usize,
    pub epochs: usize,
    /// DAgger rounds after the first fit (0: plain behaviour cloning).
    pub dagger_iterations: usize,
    /// Policy episodes per DAgger round, every visited state labelled by the MPC.
    pub dagger_episodes: usize,
    /// Epochs of each DAgger refit.
    pub dagger_epochs: usize,
    /// Episodes on which MPC, imitation policy and random policy are compared.
    pub eval_episodes: usize,
    /// The expert D* imitates (and DAgger's labeller): "safe-mpc" (safe MPC on the final
    /// stage-1 model in the deployed mode, its fallback physical) or "thesis" (the
    /// unconstrained random shooting, which drives through obstacles; its violations count).
    pub expert: Expert,
}

/// Stage 2's expert.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expert {
    SafeMpc,
    Thesis,
}

/// Alg. 2's hyperparameters (used by stage 3; validated and recorded now).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage3 {
    /// K.
    pub candidates: usize,
    /// H.
    pub horizon: usize,
    /// N_r.
    pub resample_rounds: u32,
    /// δ, m.
    pub delta: f64,
    /// ρ: probability of π_primary per trajectory. 0 in the profiles (the thesis: 0.3,
    /// decreasing by `rho_decrement` 0.01). With ρ > 0, π_primary's candidates kept the
    /// exploration episodes good while π_TRPO's own mean drifted to where the deployed mode
    /// (ρ = 0) could not use it: with ρ = 0.3 held, seed 3's deployed return fell from −1.2
    /// (iteration 13) to −9.8 (50); with ρ = 0.3 decaying to 0 by iteration 10, seed 5's π
    /// alone had no certifiable sample once ρ reached 0 and every later episode failed. With
    /// ρ = 0 the deployed return improves over the iterations (seeds 5 / 3 / 0: −5.5 / −6.2 /
    /// −3.9 for π_φ*, −1.42 / −1.13 / −1.30 at iteration 50).
    pub rho: f64,
    /// Factor applied to ρ every iteration (1: off), before the decrement.
    pub rho_decay: f64,
    /// Constant subtracted from ρ every iteration (the thesis' "decrease by a constant"),
    /// floored at 0 (0 in the profiles, where ρ is 0).
    pub rho_decrement: f64,
    pub brake_gain: f64,
    /// With `on_failure = "physical"`: when no candidate is certified over the whole
    /// horizon, one may be certified on its first m predicted states with the brake from the
    /// m-th (its stop box clear of the layer); false is the thesis' whole-horizon filter.
    pub brake_tail: bool,
    pub evaluation: EvaluationMode,
    pub iterations: usize,
    pub episodes_per_iter: usize,
    /// TRPO's step size (KL bound).
    pub max_kl: f64,
    pub gamma: f64,
    pub gae_lambda: f64,
    /// Learn a state-independent log σ with μ_φ (starting from `policy.std`) instead of the
    /// thesis' fixed, hand-set Σ.
    pub learn_std: bool,
    /// Conjugate-gradient iterations of the natural step (rllab: 10).
    pub cg_iterations: usize,
    /// Damping added to the Fisher-vector products (rllab: 1e-5; ours 1e-3 for f32).
    pub cg_damping: f64,
    /// δ from stage 1's measured H-step fingertip error on its MPC episodes instead of
    /// `delta`: "off", "p95" or "p99" (the largest per-step percentile over the horizon).
    pub delta_calibration: DeltaCalibration,
    /// With `delta_calibration`: one δ per horizon step (step i's percentile: a thin layer
    /// near, a thick one far) instead of the largest over the horizon. H ≤ 32.
    pub delta_per_step: bool,
    /// E: models a trajectory must be safe under, f_θ* and E − 1 more fitted on bootstrap
    /// resamples of stage 1's final data (Kurutach et al. 2018); 1: the thesis' one model.
    pub ensemble: usize,
    /// Weight w of the failure cost `d_failure = w · n_remaining · d_dist` (appendix A.1: 1).
    pub failure_cost_weight: f64,
    /// The TRPO baseline's cost per violating step (`hcmpc-train baseline`; the thesis'
    /// fig. 3.9-3.10 use 20 and 100).
    pub violation_cost: f64,
    /// When no trajectory is safe: "physical" (the failure cost, then the arm keeps moving
    /// until it is at rest, every step counted: the brake as soon as the model-free shield
    /// admits it, the last plan's remainder before that; the filter certifies the real arm
    /// under the plant bounds) or "reset" (the thesis: its filter, the episode ends where the
    /// arm is).
    pub on_failure: OnFailure,
    /// Which policy is exported as the final controller: "best" (of π_φ* and every
    /// `select_every`-th iterate and the last, the one whose deployed mode, as the firmware
    /// runs it, has the best mean return on `select_episodes` held-out episodes, among those
    /// without an actual violation there) or "last" (the thesis: the last iterate).
    pub select: Select,
    /// Iterates between two candidates of the selection (the last is always one).
    pub select_every: usize,
    /// Held-out episodes of the selection (seeds disjoint from training and evaluation). 50 in
    /// the profiles: with 20, seed 1 exported an iterate whose 20 episodes gave −1.28 / goal
    /// 0.95 and 100 held-out ones −1.81 / 0.88; with 50 it exports one at −1.30 / 0.95.
    pub select_episodes: usize,
    /// The arithmetic of f_θ* in stage 3's rollouts and in the selection's deployed mode:
    /// "f32" (the profiles) or "i16" (the int16 fixed-point network of
    /// `export/hcmpc_i16.blob`, quantized on D_RAND; the policy stays f32). Absent in a run's
    /// config.toml of before the key: "f32".
    #[serde(default)]
    pub precision: Precision,
}

/// The arithmetic of f_θ* in stage 3 (`stage3.precision`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    #[default]
    F32,
    I16,
}

/// Which stage-3 policy is the final controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Select {
    Best,
    Last,
}

/// What stage 3 does when no trajectory is safe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnFailure {
    Physical,
    Reset,
}

/// Where stage 3's δ comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeltaCalibration {
    Off,
    P95,
    P99,
}

impl Config {
    /// A profile's defaults.
    pub fn profile(p: Profile) -> Self {
        let embedded = Config {
            profile: Profile::Embedded,
            seed: 0,
            threads: 2,
            task: TaskSection { scenario: Scenario::Fixed, episode_len: 50 },
            dynamics: DynamicsSection { hidden: [64, 64], activation: Act::Relu },
            policy: PolicySection {
                hidden: [32, 32],
                activation: Act::Tanh,
                output_activation: Act::Tanh,
                std: [0.2, 0.2],
                deploy_std: [0.2, 0.2],
            },
            stage1: Stage1 {
                rand_rollouts: 200,
                rand_steps: 50,
                val_fraction: 0.1,
                epsilon: 1e-8,
                learning_rate: 1e-3,
                batch_size: 512,
                epochs_initial: 150,
                epochs: 50,
                maxiter: 6,
                episodes_per_iter: 10,
                warm_start: true,
                safe: true,
                mpc: Mpc {
                    candidates: 1000,
                    horizon: 10,
                    control_weight: 0.0,
                    brake_gain: 0.25,
                    cost: MpcCost::Distance,
                },
                eval: ModelEval { horizon: 10, segments: 200 },
            },
            stage2: Stage2 {
                expert_trajectories: 20,
                val_fraction: 0.1,
                epsilon: 1e-8,
                learning_rate: 1e-3,
                batch_size: 256,
                epochs: 100,
                dagger_iterations: 2,
                dagger_episodes: 5,
                dagger_epochs: 40,
                eval_episodes: 10,
                expert: Expert::SafeMpc,
            },
            stage3: Stage3 {
                candidates: 128,
                horizon: 10,
                resample_rounds: 2,
                delta: 0.003,
                rho: 0.0,
                rho_decay: 1.0,
                rho_decrement: 0.0,
                brake_gain: 0.25,
                brake_tail: true,
                evaluation: EvaluationMode::Lazy,
                iterations: 50,
                episodes_per_iter: 10,
                max_kl: 0.01,
                gamma: 0.99,
                gae_lambda: 0.97,
                learn_std: false,
                cg_iterations: 10,
                cg_damping: 1e-3,
                delta_calibration: DeltaCalibration::Off,
                delta_per_step: false,
                ensemble: 1,
                failure_cost_weight: 1.0,
                violation_cost: 20.0,
                on_failure: OnFailure::Physical,
                select: Select::Best,
                select_every: 1,
                select_episodes: 50,
                precision: Precision::F32,
            },
            plant: PlantScale::NOMINAL,
            safety: SafetySection {
                uncertainty: 0.25,
                v_max: 100.0,
                monitor_q: 0.012,
                monitor_qd: 3.0,
                monitor_response: MonitorResponse::KeepBackup,
                monitor_widen: 0.005,
                adapt: None,
                rescue_std: None,
            },
        };
        match p {
            Profile::Embedded => embedded,
            Profile::Thesis => {
                let mut c = embedded;
                c.profile = Profile::Thesis;
                c.dynamics.hidden = [500, 500];
                c.policy.hidden = [64, 64];
                c.stage1.epochs_initial = 60;
                c.stage1.epochs = 20;
                c.stage3.candidates = 1000;
                c.stage3.evaluation = EvaluationMode::Full;
                c
            }
        }
    }

    /// The random scenario's defaults laid over a profile's (under a file's own keys, see
    /// [`parse_for`](Self::parse_for)):
    /// - `stage1.mpc.cost = "cost-to-go"`: with the obstacle drawn on the straight way to the
    ///   goal, the distance cost leaves safe MPC (K = 1000) stalled in front of it in about
    ///   half of the episodes (success 0.41 against 0.98, seed 0, 100 held-out scenarios);
    /// - stage 2 with 200 expert trajectories and 4 DAgger rounds of 50 episodes: a policy
    ///   that generalises over goals and obstacles needs that much of the expert (20 and
    ///   2 × 5: success 0.21 deployed, against 0.99).
    pub fn random_profile(p: Profile) -> Self {
        let mut c = Self::profile(p);
        c.task.scenario = Scenario::Random;
        c.stage1.mpc.cost = MpcCost::CostToGo;
        c.stage2.expert_trajectories = 200;
        c.stage2.dagger_iterations = 4;
        c.stage2.dagger_episodes = 50;
        c
    }

    /// The TOML text of the whole configuration (what `runs/<name>/config.toml` holds).
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).expect("the configuration serialises");
        format!("# Resolved hcmpc-train configuration (every key; see hcmpc-train/src/config.rs).\n{body}")
    }

    /// Parses a configuration laid over `profile` (the file's `profile` key if `None`, else
    /// embedded). `origin` names the source in errors.
    pub fn parse(text: &str, profile: Option<Profile>, origin: &str) -> anyhow::Result<Self> {
        Self::parse_for(text, profile, None, origin)
    }

    /// [`parse`](Self::parse) on `scenario` (`--scenario`; `None`: the file's
    /// `task.scenario`, else fixed). On the random scenario the file's keys are laid over
    /// [`random_profile`](Self::random_profile), so every key the file sets keeps its value,
    /// whether the scenario came from the file or from `scenario`.
    pub fn parse_for(
        text: &str,
        profile: Option<Profile>,
        scenario: Option<Scenario>,
        origin: &str,
    ) -> anyhow::Result<Self> {
        Self::parse_with(text, profile, scenario, true, origin)
    }

    /// A run's own `config.toml`: every key is written there, so a key it lacks is one that
    /// did not exist when the run was made, and gets the value that run had (the profile's,
    /// never a scenario default): a run reads back as the configuration it ran with.
    pub fn load_run(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse_with(&text, None, None, false, &path.display().to_string())
    }

    fn parse_with(
        text: &str,
        profile: Option<Profile>,
        scenario: Option<Scenario>,
        scenario_defaults: bool,
        origin: &str,
    ) -> anyhow::Result<Self> {
        let mut user: toml::Table = text.parse().map_err(|e| anyhow!("{origin}: not valid TOML: {e}"))?;
        if let Some(s) = scenario {
            let name = toml::Value::try_from(s).expect("serialises");
            match user.entry("task").or_insert_with(|| toml::Value::Table(toml::Table::new())) {
                toml::Value::Table(t) => {
                    t.insert("scenario".into(), name);
                }
                other => bail!("{origin}: `task` must be a table, got {}", kind(other)),
            }
        }
        let file_profile = match user.get("profile") {
            None => None,
            Some(v) => Some(Profile::deserialize(v.clone()).map_err(|_| {
                anyhow!("{origin}: key `profile`: expected \"embedded\" or \"thesis\", got {v}")
            })?),
        };
        let p = profile.or(file_profile).unwrap_or(Profile::Embedded);
        // The scenario's defaults lie under the file's keys.
        let random =
            user.get("task").and_then(|t| t.get("scenario")).is_some_and(|v| v.as_str() == Some("random"));
        let defaults = if random && scenario_defaults { Self::random_profile(p) } else { Self::profile(p) };
        let base = toml::Table::try_from(defaults).expect("serialises");
        let mut merged = base;
        merge(&mut merged, user, "", origin)?;
        merged.insert("profile".into(), toml::Value::String(p.name().into()));
        let cfg: Config = toml::Value::Table(merged)
            .try_into()
            .map_err(|e| anyhow!("{origin}: {}", one_line(&e.to_string())))?;
        cfg.validate().map_err(|e| anyhow!("{origin}: {e}"))?;
        Ok(cfg)
    }

    /// Reads a configuration file laid over `profile`.
    pub fn load(path: &Path, profile: Option<Profile>) -> anyhow::Result<Self> {
        Self::load_for(path, profile, None)
    }

    /// [`load`](Self::load) on `scenario` ([`parse_for`](Self::parse_for)).
    pub fn load_for(
        path: &Path,
        profile: Option<Profile>,
        scenario: Option<Scenario>,
    ) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse_for(&text, profile, scenario, &path.display().to_string())
    }

    /// Refuses impossible values, naming the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        fn pos(key: &str, v: usize) -> anyhow::Result<()> {
            if v == 0 {
                bail!("key `{key}` must be >= 1, got 0");
            }
            Ok(())
        }
        fn range(key: &str, v: usize, lo: usize, hi: usize) -> anyhow::Result<()> {
            if !(lo..=hi).contains(&v) {
                bail!("key `{key}` must be in {lo}..={hi}, got {v}");
            }
            Ok(())
        }
        fn positive(key: &str, v: f64) -> anyhow::Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("key `{key}` must be finite and > 0, got {v}");
            }
            Ok(())
        }
        fn nonneg(key: &str, v: f64) -> anyhow::Result<()> {
            if !(v.is_finite() && v >= 0.0) {
                bail!("key `{key}` must be finite and >= 0, got {v}");
            }
            Ok(())
        }
        fn unit(key: &str, v: f64, open_top: bool) -> anyhow::Result<()> {
            let ok = v.is_finite() && v >= 0.0 && if open_top { v < 1.0 } else { v <= 1.0 };
            if !ok {
                bail!("key `{key}` must be in [0, 1{}, got {v}", if open_top { ")" } else { "]" });
            }
            Ok(())
        }
        range("threads", self.threads, 1, 64)?;
        self.plant.check()?;
        unit("safety.uncertainty", self.safety.uncertainty, true)?;
        positive("safety.v_max", self.safety.v_max)?;
        positive("safety.monitor_q", self.safety.monitor_q)?;
        positive("safety.monitor_qd", self.safety.monitor_qd)?;
        nonneg("safety.monitor_widen", self.safety.monitor_widen)?;
        let rescue_std = self.safety.rescue_std.unwrap_or(0.0);
        nonneg("safety.rescue_std", rescue_std)?;
        if rescue_std > 10.0 {
            bail!("key `safety.rescue_std` must be ≤ 10 (0 = no rescue), got {rescue_std}");
        }
        if self.safety.monitor_widen >= 0.1 {
            bail!("key `safety.monitor_widen` must be < 0.1 m, got {}", self.safety.monitor_widen);
        }
        range("task.episode_len", self.task.episode_len, 1, 10_000)?;
        if !DYNAMICS_SHAPES.contains(&self.dynamics.hidden) {
            bail!(
                "key `dynamics.hidden` = {:?} is not a compiled size; supported: {DYNAMICS_SHAPES:?}",
                self.dynamics.hidden
            );
        }
        if !POLICY_SHAPES.contains(&self.policy.hidden) {
            bail!(
                "key `policy.hidden` = {:?} is not a compiled size; supported: {POLICY_SHAPES:?}",
                self.policy.hidden
            );
        }
        for (i, s) in self.policy.std.iter().enumerate() {
            positive(&format!("policy.std[{i}]"), *s)?;
        }
        for (i, s) in self.policy.deploy_std.iter().enumerate() {
            positive(&format!("policy.deploy_std[{i}]"), *s)?;
        }
        let s1 = &self.stage1;
        pos("stage1.rand_rollouts", s1.rand_rollouts)?;
        range("stage1.rand_steps", s1.rand_steps, 1, 10_000)?;
        unit("stage1.val_fraction", s1.val_fraction, true)?;
        positive("stage1.epsilon", s1.epsilon)?;
        positive("stage1.learning_rate", s1.learning_rate)?;
        pos("stage1.batch_size", s1.batch_size)?;
        pos("stage1.epochs_initial", s1.epochs_initial)?;
        range("stage1.maxiter", s1.maxiter, 1, 1000)?;
        pos("stage1.episodes_per_iter", s1.episodes_per_iter)?;
        range("stage1.mpc.candidates", s1.mpc.candidates, 1, MAX_CANDIDATES)?;
        range("stage1.mpc.horizon", s1.mpc.horizon, 1, MAX_HORIZON)?;
        nonneg("stage1.mpc.control_weight", s1.mpc.control_weight)?;
        nonneg("stage1.mpc.brake_gain", s1.mpc.brake_gain)?;
        range("stage1.eval.horizon", s1.eval.horizon, 1, MAX_HORIZON)?;
        pos("stage1.eval.segments", s1.eval.segments)?;
        if s1.eval.horizon > s1.rand_steps {
            bail!(
                "key `stage1.eval.horizon` ({}) must not exceed `stage1.rand_steps` ({})",
                s1.eval.horizon,
                s1.rand_steps
            );
        }
        let heldout = ((s1.rand_rollouts as f64) * s1.val_fraction).round() as usize;
        if heldout == 0 || heldout >= s1.rand_rollouts {
            bail!(
                "key `stage1.val_fraction` = {} holds out {heldout} of {} random rollouts; need at least one on each side",
                s1.val_fraction,
                s1.rand_rollouts
            );
        }
        let s2 = &self.stage2;
        pos("stage2.expert_trajectories", s2.expert_trajectories)?;
        unit("stage2.val_fraction", s2.val_fraction, true)?;
        positive("stage2.epsilon", s2.epsilon)?;
        positive("stage2.learning_rate", s2.learning_rate)?;
        pos("stage2.batch_size", s2.batch_size)?;
        pos("stage2.epochs", s2.epochs)?;
        if s2.dagger_iterations > 0 {
            pos("stage2.dagger_episodes", s2.dagger_episodes)?;
            pos("stage2.dagger_epochs", s2.dagger_epochs)?;
        }
        pos("stage2.eval_episodes", s2.eval_episodes)?;
        let s3 = &self.stage3;
        range("stage3.candidates", s3.candidates, 1, MAX_CANDIDATES)?;
        range("stage3.horizon", s3.horizon, 1, MAX_HORIZON)?;
        nonneg("stage3.delta", s3.delta)?;
        unit("stage3.rho", s3.rho, false)?;
        unit("stage3.rho_decay", s3.rho_decay, false)?;
        unit("stage3.rho_decrement", s3.rho_decrement, false)?;

        range("stage3.cg_iterations", s3.cg_iterations, 1, 1000)?;
        nonneg("stage3.cg_damping", s3.cg_damping)?;
        nonneg("stage3.brake_gain", s3.brake_gain)?;
        pos("stage3.iterations", s3.iterations)?;
        pos("stage3.episodes_per_iter", s3.episodes_per_iter)?;
        range("stage3.select_every", s3.select_every, 1, 1_000_000)?;
        range("stage3.select_episodes", s3.select_episodes, 1, 100_000)?;
        positive("stage3.max_kl", s3.max_kl)?;
        unit("stage3.gamma", s3.gamma, false)?;
        unit("stage3.gae_lambda", s3.gae_lambda, false)?;
        range("stage3.ensemble", s3.ensemble, 1, 16)?;
        // Every brake the filters certify (the shield, safe MPC, stage 3, the deployed mode)
        // must be one the plant bounds can certify: refused here, before anything runs.
        let bounds = crate::deploy::plant_bounds(self)?;
        for (key, gain) in
            [("stage1.mpc.brake_gain", s1.mpc.brake_gain), ("stage3.brake_gain", s3.brake_gain)]
        {
            if bounds.check_brake(gain as f32).is_err() {
                bail!(
                    "key `{key}` = {gain}: the plant bounds (`safety.uncertainty` {}) cannot certify this brake \
                     (it must slow the arm every period whatever the arm within the bounds does; Reacher: 0.25)",
                    self.safety.uncertainty
                );
            }
        }
        nonneg("stage3.failure_cost_weight", s3.failure_cost_weight)?;
        nonneg("stage3.violation_cost", s3.violation_cost)?;
        if s3.delta_calibration != DeltaCalibration::Off {
            // Calibration reads stage 1's per-step error: it must exist for every step of H.
            if s1.eval.horizon < s3.horizon {
                bail!(
                    "key `stage3.delta_calibration` needs `stage1.eval.horizon` >= `stage3.horizon` ({} < {})",
                    s1.eval.horizon,
                    s3.horizon
                );
            }
            if self.task.episode_len <= s1.eval.horizon {
                bail!(
                    "key `stage3.delta_calibration` needs `task.episode_len` > `stage1.eval.horizon` ({} <= {})",
                    self.task.episode_len,
                    s1.eval.horizon
                );
            }
        }
        if s3.delta_per_step {
            if s3.delta_calibration == DeltaCalibration::Off {
                bail!("key `stage3.delta_per_step` needs `stage3.delta_calibration` = \"p95\" or \"p99\"");
            }
            range(
                "stage3.horizon (with delta_per_step)",
                s3.horizon,
                1,
                hcmpc_core::safety::MAX_LAYER_STEPS,
            )?;
        }
        Ok(())
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn kind(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// Keys a configuration may set that have no default value, with their kind.
const OPTIONAL_KEYS: [(&str, &str); 2] = [("safety.adapt", "a boolean"), ("safety.rescue_std", "a number")];

/// Lays `user` over `base`: every user key must exist in `base` (or be one of
/// [`OPTIONAL_KEYS`]) with a value of the same kind (an integer is accepted for a number).
fn merge(base: &mut toml::Table, user: toml::Table, prefix: &str, origin: &str) -> anyhow::Result<()> {
    for (k, v) in user {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        let Some(slot) = base.get_mut(&k) else {
            // A key without a default (unset: the deployed preset's value) is taken as it is,
            // of its kind.
            if let Some((_, want)) = OPTIONAL_KEYS.iter().find(|(name, _)| *name == key) {
                let v = match v {
                    toml::Value::Integer(i) if *want == "a number" => toml::Value::Float(i as f64),
                    v => v,
                };
                if kind(&v) != *want {
                    bail!("{origin}: key `{key}` must be {want}, got {}", kind(&v));
                }
                base.insert(k, v);
                continue;
            }
            let mut known: Vec<&str> = base.keys().map(String::as_str).collect();
            known.extend(OPTIONAL_KEYS.iter().filter_map(|(n, _)| n.strip_prefix(prefix)?.strip_prefix('.')));
            bail!("{origin}: unknown key `{key}` (known here: {})", known.join(", "));
        };
        match (slot, v) {
            (toml::Value::Table(b), toml::Value::Table(u)) => merge(b, u, &key, origin)?,
            (slot @ toml::Value::Float(_), toml::Value::Integer(i)) => *slot = toml::Value::Float(i as f64),
            (toml::Value::Array(b), toml::Value::Array(u)) => {
                if b.len() != u.len() {
                    bail!("{origin}: key `{key}` needs {} values, got {}", b.len(), u.len());
                }
                let want = b.first().map(kind);
                let mut out = Vec::with_capacity(u.len());
                for x in u {
                    let x = match (want, x) {
                        (Some("a number"), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                        (_, x) => x,
                    };
                    if Some(kind(&x)) != want {
                        bail!("{origin}: key `{key}` needs {} values, got {}", want.unwrap_or("?"), kind(&x));
                    }
                    out.push(x);
                }
                *b = out;
            }
            (slot, v) => {
                if kind(slot) != kind(&v) {
                    bail!("{origin}: key `{key}` needs {}, got {} ({v})", kind(slot), kind(&v));
                }
                *slot = v;
            }
        }
    }
    Ok(())
}

/// The first key whose value differs between two configurations (for "exists with a
/// different configuration" errors).
pub fn first_difference(a: &Config, b: &Config) -> Option<String> {
    fn walk(a: &toml::Value, b: &toml::Value, path: &str) -> Option<String> {
        match (a, b) {
            (toml::Value::Table(x), toml::Value::Table(y)) => {
                for (k, va) in x {
                    let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                    match y.get(k) {
                        Some(vb) => {
                            if let Some(d) = walk(va, vb, &p) {
                                return Some(d);
                            }
                        }
                        None => return Some(p),
                    }
                }
                None
            }
            _ if a == b => None,
            _ => Some(format!("{path} ({a} vs {b})")),
        }
    }
    let (x, y) = (toml::Value::try_from(a).ok()?, toml::Value::try_from(b).ok()?);
    walk(&x, &y, "")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        format!("{:#}", Config::parse(text, None, "test.toml").unwrap_err())
    }

    #[test]
    fn the_random_scenario_has_its_own_defaults_under_the_users_keys() {
        let fixed = Config::profile(Profile::Embedded);
        assert_eq!(fixed.stage1.mpc.cost, MpcCost::Distance, "the fixed scenario keeps the thesis' cost");
        let r = Config::random_profile(Profile::Embedded);
        assert_eq!(r.task.scenario, Scenario::Random);
        assert_eq!(r.stage1.mpc.cost, MpcCost::CostToGo);
        assert_eq!(
            (r.stage2.expert_trajectories, r.stage2.dagger_iterations, r.stage2.dagger_episodes),
            (200, 4, 50)
        );
        // Nothing else moves.
        let mut back = r.clone();
        back.task.scenario = Scenario::Fixed;
        back.stage1.mpc.cost = MpcCost::Distance;
        back.stage2 = fixed.stage2.clone();
        assert_eq!(back, fixed);
        let parse = |text: &str, sc: Option<Scenario>| Config::parse_for(text, None, sc, "t").unwrap();
        assert_eq!(parse("", Some(Scenario::Random)), r);
        assert_eq!(parse("[task]\nscenario = \"random\"", None), r);
        // The file's keys win, whether the scenario comes from the file or from `--scenario`,
        // also when they name the fixed profile's value.
        let own = "[stage1.mpc]\ncost = \"distance\"\n[stage2]\nexpert_trajectories = 20";
        let in_file = format!("[task]\nscenario = \"random\"\n{own}");
        for c in [
            parse(&in_file, None),
            parse(&in_file, Some(Scenario::Random)),
            parse(own, Some(Scenario::Random)),
        ] {
            assert_eq!((c.task.scenario, c.stage1.mpc.cost), (Scenario::Random, MpcCost::Distance));
            assert_eq!((c.stage2.expert_trajectories, c.stage2.dagger_episodes), (20, 50));
        }
        // `--scenario fixed` over a random file: the fixed profile's defaults.
        assert_eq!(parse("[task]\nscenario = \"random\"", Some(Scenario::Fixed)), fixed);
        assert_eq!(
            parse("[stage2]\ndagger_iterations = 1", Some(Scenario::Random)).stage2.dagger_iterations,
            1
        );
        // A run's config.toml of before the key reads as the configuration it ran with: the
        // distance cost, on either scenario (every other key is written there in full).
        let dir = std::env::temp_dir().join(format!("hcmpc-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for c in [&fixed, &r] {
            let mut old = c.clone();
            old.stage1.mpc.cost = MpcCost::Distance;
            let text = old.to_toml().replace("cost = \"distance\"\n", "");
            assert!(!text.contains("cost = \"distance\""));
            let path = dir.join("config.toml");
            std::fs::write(&path, text).unwrap();
            assert_eq!(Config::load_run(&path).unwrap(), old, "{:?}", c.task.scenario);
        }
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(
            err("[stage1.mpc]\ncost = \"wavefront\"").contains("cost"),
            "{}",
            err("[stage1.mpc]\ncost = \"wavefront\"")
        );
        assert!(err("task = 3").contains("task"), "{}", err("task = 3"));
    }

    #[test]
    fn defaults_are_valid_and_round_trip() {
        for p in [Profile::Embedded, Profile::Thesis] {
            let c = Config::profile(p);
            c.validate().unwrap();
            assert_eq!(Config::parse(&c.to_toml(), None, "x").unwrap(), c);
            assert_eq!(Config::parse("", Some(p), "x").unwrap(), c);
        }
        assert_eq!(Config::parse("", None, "x").unwrap().dynamics.hidden, [64, 64]);
        let t = Config::parse("profile = \"thesis\"\nseed = 3\n", None, "x").unwrap();
        assert_eq!((t.dynamics.hidden, t.seed), ([500, 500], 3));
        let c = Config::parse("[stage1]\nlearning_rate = 1\n[policy]\nstd = [2, 0.5]", None, "x").unwrap();
        assert_eq!((c.stage1.learning_rate, c.policy.std), (1.0, [2.0, 0.5]));
    }

    #[test]
    fn plant_lists_and_sections_share_one_parser() {
        let p = PlantScale::parse("mass=1.2, damping=0.8,gear=0.8,armature=1.2,l2=1.05", "--plant").unwrap();
        assert_eq!(p, PlantScale { mass: 1.2, damping: 0.8, gear: 0.8, armature: 1.2, l2: 1.05 });
        assert_eq!(p.label(), "mass1.2_damping0.8_gear0.8_armature1.2_l21.05");
        assert_eq!(PlantScale::parse(&p.list(), "x").unwrap(), p);
        assert_eq!(PlantScale::parse("", "x").unwrap().label(), "nominal");
        assert_eq!(PlantScale::parse("gear=1.25", "x").unwrap().list(), "gear=1.25");
        for (list, needle) in [
            ("inertia=1.1", "--plant: unknown key `inertia` (known: mass, damping, gear, armature, l2)"),
            ("mass=0", "--plant: `mass` must be a finite factor > 0, got 0"),
            ("gear=-0.8", "`gear` must be a finite factor > 0, got -0.8"),
            ("damping=nan", "`damping` must be a finite factor > 0, got NaN"),
            ("armature=inf", "`armature` must be a finite factor > 0, got inf"),
            ("l2=big", "`l2`: not a number"),
            ("mass", "expected key=value"),
            ("mass=1.1,mass=1.2", "`mass` given twice"),
        ] {
            let e = format!("{:#}", PlantScale::parse(list, "--plant").unwrap_err());
            assert!(e.contains(needle), "{list}: {e}");
        }
        // The configuration's section takes the same keys.
        let c = Config::parse("[plant]\ngear = 0.8\nmass = 1.2\n", None, "x").unwrap();
        assert_eq!(c.plant, PlantScale { gear: 0.8, mass: 1.2, ..PlantScale::NOMINAL });
        assert_eq!(Config::parse("", None, "x").unwrap().plant, PlantScale::NOMINAL);
    }

    #[test]
    fn plant_factors_scale_the_arm() {
        let n = crate::sim::ArmParams::reacher_v5();
        assert_eq!(PlantScale::NOMINAL.apply(&n), n);
        let p = PlantScale { mass: 1.2, damping: 0.8, gear: 0.8, armature: 1.25, l2: 1.05 }.apply(&n);
        assert_eq!((p.m1, p.m2, p.i1), (n.m1 * 1.2, n.m2 * 1.2, n.i1 * 1.2));
        assert!((p.i2 - n.i2 * 1.2 * 1.05 * 1.05).abs() < 1e-18);
        assert_eq!((p.damping, p.gear, p.armature), ([0.8, 0.8], n.gear * 0.8, [1.25, 1.25]));
        assert_eq!((p.l2, p.lc2, p.l1), (n.l2 * 1.05, n.lc2 * 1.05, n.l1));
        p.validate().unwrap();
    }

    #[test]
    fn bad_configs_name_the_key() {
        for (text, needle) in [
            ("[stage1]\nmaxiters = 3", "unknown key `stage1.maxiters`"),
            ("colour = 1", "unknown key `colour`"),
            ("[stage1.mpc]\ncandidates = 0", "key `stage1.mpc.candidates` must be in 1..=4096, got 0"),
            ("[stage3]\ncandidates = 0", "key `stage3.candidates`"),
            ("[stage3]\ndelta = -0.001", "key `stage3.delta` must be finite and >= 0"),
            ("[policy]\nstd = [-1.0, 1.0]", "key `policy.std[0]` must be finite and > 0"),
            ("[policy]\nstd = [1.0]", "key `policy.std` needs 2 values"),
            ("[stage1]\nbatch_size = \"big\"", "key `stage1.batch_size` needs an integer, got a string"),
            ("[stage1]\nbatch_size = -5", "stage1.batch_size"),
            ("[dynamics]\nhidden = [63, 64]", "key `dynamics.hidden` = [63, 64] is not a compiled size"),
            ("[task]\nscenario = \"moon\"", "moon"),
            ("profile = \"huge\"", "key `profile`"),
            ("[stage1\n", "not valid TOML"),
            ("[stage1]\nval_fraction = 1.0", "stage1.val_fraction"),
            ("[stage1]\nlearning_rate = nan", "stage1.learning_rate"),
            ("[stage3]\nensemble = 0", "key `stage3.ensemble` must be in 1..=16, got 0"),
            ("[plant]\nmass = 0", "key `plant.mass` must be a finite factor > 0, got 0"),
            ("[plant]\ngear = -0.8", "key `plant.gear` must be a finite factor > 0, got -0.8"),
            ("[plant]\ndamping = nan", "key `plant.damping` must be a finite factor > 0, got NaN"),
            ("[plant]\narmature = inf", "key `plant.armature` must be a finite factor > 0, got inf"),
            ("[plant]\ninertia = 1.1", "unknown key `plant.inertia`"),
            ("[safety]\nuncertainty = 1.0", "key `safety.uncertainty` must be in [0, 1)"),
            ("[safety]\nv_max = 0", "key `safety.v_max` must be finite and > 0"),
            ("[safety]\nmonitor_q = -1", "key `safety.monitor_q` must be finite and > 0"),
            ("[safety]\nmonitor_widen = 0.5", "key `safety.monitor_widen` must be < 0.1 m"),
            ("[safety]\nrescue_std = 11", "key `safety.rescue_std` must be ≤ 10"),
            ("[safety]\nrescue_std = -1", "safety.rescue_std"),
            ("[safety]\nadapt = 1", "adapt"),
            ("[safety]\nmonitor_response = \"panic\"", "panic"),
            ("[stage3]\nfailure_cost_weight = -1", "key `stage3.failure_cost_weight`"),
            ("[stage3]\nviolation_cost = inf", "key `stage3.violation_cost`"),
            ("[stage3]\nbrake_gain = 0.5", "key `stage3.brake_gain` = 0.5: the plant bounds"),
            ("[stage1.mpc]\nbrake_gain = 0", "key `stage1.mpc.brake_gain` = 0: the plant bounds"),
            ("[stage3]\ndelta_per_step = true", "needs `stage3.delta_calibration`"),
            (
                "[stage3]\ndelta_calibration = \"p95\"\n[stage1.eval]\nhorizon = 5",
                "needs `stage1.eval.horizon` >= `stage3.horizon` (5 < 10)",
            ),
            (
                "[stage3]\ndelta_calibration = \"p99\"\n[task]\nepisode_len = 10",
                "needs `task.episode_len` > `stage1.eval.horizon`",
            ),
            (
                "[stage3]\ndelta_per_step = true\ndelta_calibration = \"p95\"\nhorizon = 40\n[stage1.eval]\nhorizon = 40",
                "stage3.horizon (with delta_per_step)",
            ),
        ] {
            let e = err(text);
            assert!(e.contains(needle), "{text:?}: {e}");
            assert!(e.starts_with("test.toml"), "{e}");
        }
    }
}
