//! The configuration's schema: every section and key with its meaning, the named profiles
//! and scenarios, and the `[plant]` factors (parsed the same from a file and from `--plant`).
//! The values are the profiles' ([`Config::profile`]); the checks are [`Config::validate`].

use anyhow::{anyhow, bail};
use serde::{Deserialize, Serialize};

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
    /// The profile's name in a configuration file (`profile = "embedded"`).
    pub fn name(self) -> &'static str {
        match self {
            Profile::Embedded => "embedded",
            Profile::Thesis => "thesis",
        }
    }
}

/// Where goals and obstacles come from (`task.scenario`, `--scenario`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    /// Fig. 3.1's goal and obstacle; only the start varies.
    Fixed,
    /// A goal and an obstacle on the way to it, drawn per episode.
    Random,
}

/// A network activation as the configuration names it (`"relu"`, `"tanh"`, `"identity"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Act {
    /// No activation (a linear output).
    Identity,
    /// max(0, x).
    Relu,
    /// tanh, the core's (`hcmpc_core::mlp::tanh`).
    Tanh,
}

impl Act {
    /// The core's activation of the same name.
    pub fn core(self) -> hcmpc_core::mlp::Activation {
        match self {
            Act::Identity => hcmpc_core::mlp::Activation::Identity,
            Act::Relu => hcmpc_core::mlp::Activation::Relu,
            Act::Tanh => hcmpc_core::mlp::Activation::Tanh,
        }
    }
}

/// How stage 3's sampler evaluates its candidates (`stage3.evaluation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EvaluationMode {
    /// All K candidates per round, then a uniform choice among the safe ones (`Evaluation::Full`;
    /// the thesis profile).
    Full,
    /// `LAZY_CHUNK` candidates at a time, stopping at the first chunk with a safe one
    /// (`Evaluation::Lazy`).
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
    /// `[task]`: the scenario and the episode length.
    pub task: TaskSection,
    /// `[dynamics]`: f_θ's shape.
    pub dynamics: DynamicsSection,
    /// `[policy]`: μ_φ's shape and Σ.
    pub policy: PolicySection,
    /// `[stage1]`: model-based RL (Alg. 1).
    pub stage1: Stage1,
    /// `[stage2]`: imitation (eq. 2.8, DAgger).
    pub stage2: Stage2,
    /// `[stage3]`: HCMPC with TRPO (Alg. 2).
    pub stage3: Stage3,
    /// The simulated arm's physical parameters as factors of Reacher-v5's, and the real
    /// obstacles' offsets from their stated positions: a run (or an evaluation) on a
    /// mismatched arm. The controller's stated knowledge (model, geometry, plant bounds, the
    /// obstacles' positions) stays that of the nominal arm and the stated scenario.
    pub plant: PlantScale,
    /// `[safety]`: what the safety machinery is told of the arm, and `evaluate`'s monitor.
    pub safety: SafetySection,
}

/// What the safety machinery is told of the arm: the core's plant bounds of the nominal
/// Reacher-v5 arm ([`Config::plant_bounds`]) with this stated uncertainty.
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
    /// The monitor's tolerance on the joint speeds, rad/s (see `monitor_q`).
    pub monitor_qd: f64,
    /// What applies on a degraded step (see `monitor_q`).
    pub monitor_response: MonitorResponse,
    /// How much wider the layer of a degraded step's checks is with `monitor_response = "widen"`,
    /// m.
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
    /// Check the degraded step with a wider layer (`safety.monitor_widen`).
    Widen,
    /// Trust no new plan: keep the certified backup.
    KeepBackup,
    /// Brake.
    Stop,
}

/// Factors on the simulated arm's physical parameters (1.0: Reacher-v5), and offsets of the
/// real obstacles from where the controller is told they are (0: none). The same keys are
/// the `[plant]` section of a configuration and the `--plant` list of the command line
/// (`mass=1.2,damping=0.8,gear=0.8,armature=1.2,l2=1.05`, `gear1=0.8,obstacle_dx=-0.002`), both
/// through [`PlantScale::set`]. A per-joint factor multiplies joint j's value on top of the
/// both-joint key. The keys after `l2` are written to a run's `config.toml` only when they
/// differ from their default (so a nominal run's file is what it always was).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantScale {
    /// Both links' masses and their inertias about their centres of mass.
    pub mass: f64,
    /// Both joints' viscous damping.
    pub damping: f64,
    /// The motor gear (torque per unit action), both joints.
    pub gear: f64,
    /// Both joints' rotor armature (Reacher's dominant inertia, ~1 kg m²).
    pub armature: f64,
    /// Link 2 stretched uniformly: elbow-fingertip length and centre of mass by the factor,
    /// its inertia by the factor squared (the constraint's geometry follows the real arm).
    pub l2: f64,
    /// Joint 1's gear, on top of `gear`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub gear1: f64,
    /// Joint 2's gear, on top of `gear`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub gear2: f64,
    /// Joint 1's damping, on top of `damping`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub damping1: f64,
    /// Joint 2's damping, on top of `damping`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub damping2: f64,
    /// Joint 1's armature, on top of `armature`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub armature1: f64,
    /// Joint 2's armature, on top of `armature`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub armature2: f64,
    /// Link 1 stretched uniformly, as `l2` does link 2: shoulder-elbow length and centre of
    /// mass by the factor, its inertia by the factor squared (the ground truth's link bodies
    /// follow the real arm; link 2 rides on the longer link).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub l1: f64,
    /// The link capsules' radius in the ground truth's clearance (Reacher-v5: 1 cm); the
    /// controller, its geometry and the scenarios keep the stated radius.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub radius: f64,
    /// The real obstacles' displacement along x from where the scenario puts them, m (an
    /// offset, not a factor: 0 is none, |value| ≤ [`PlantScale::MAX_OFFSET`]). The ground truth
    /// counts violations against the displaced obstacle, and the pictures draw it; the
    /// controller and its observation keep the stated position.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub obstacle_dx: f64,
    /// The same along y, m.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub obstacle_dy: f64,
}

fn one() -> f64 {
    1.0
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl PlantScale {
    /// Reacher-v5 itself.
    pub const NOMINAL: Self = Self {
        mass: 1.0,
        damping: 1.0,
        gear: 1.0,
        armature: 1.0,
        l2: 1.0,
        gear1: 1.0,
        gear2: 1.0,
        damping1: 1.0,
        damping2: 1.0,
        armature1: 1.0,
        armature2: 1.0,
        l1: 1.0,
        radius: 1.0,
        obstacle_dx: 0.0,
        obstacle_dy: 0.0,
    };
    /// The keys, in the order of [`label`](Self::label) and [`list`](Self::list).
    pub const KEYS: [&'static str; 15] = [
        "mass",
        "damping",
        "gear",
        "armature",
        "l2",
        "gear1",
        "gear2",
        "damping1",
        "damping2",
        "armature1",
        "armature2",
        "l1",
        "radius",
        "obstacle_dx",
        "obstacle_dy",
    ];
    /// The keys that are offsets in metres (the others are factors).
    pub const OFFSETS: [&'static str; 2] = ["obstacle_dx", "obstacle_dy"];
    /// The largest obstacle offset [`set`](Self::set) accepts, m.
    pub const MAX_OFFSET: f64 = 0.05;
    /// Keys whose label is the key and the value side by side, as they always were
    /// (`l21.05`); a later key ending in a digit puts an `x` between (`gear1x0.8`).
    const LEGACY_LABELS: usize = 5;

    fn slot(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "mass" => &mut self.mass,
            "damping" => &mut self.damping,
            "gear" => &mut self.gear,
            "armature" => &mut self.armature,
            "l2" => &mut self.l2,
            "gear1" => &mut self.gear1,
            "gear2" => &mut self.gear2,
            "damping1" => &mut self.damping1,
            "damping2" => &mut self.damping2,
            "armature1" => &mut self.armature1,
            "armature2" => &mut self.armature2,
            "l1" => &mut self.l1,
            "radius" => &mut self.radius,
            "obstacle_dx" => &mut self.obstacle_dx,
            "obstacle_dy" => &mut self.obstacle_dy,
            _ => return None,
        })
    }

    fn get(&self, key: &str) -> f64 {
        let mut c = *self;
        c.slot(key).map_or(f64::NAN, |v| *v)
    }

    /// Whether `key` is an offset (m) rather than a factor.
    pub fn is_offset(key: &str) -> bool {
        Self::OFFSETS.contains(&key)
    }

    /// The value of `key` on Reacher-v5 itself: 1 for a factor, 0 for an offset.
    pub fn default_of(key: &str) -> f64 {
        if Self::is_offset(key) { 0.0 } else { 1.0 }
    }

    /// What `key` must be, for the errors.
    fn requirement(key: &str) -> String {
        if Self::is_offset(key) {
            format!("a finite offset in metres with |value| <= {} (0: none)", Self::MAX_OFFSET)
        } else {
            "a finite factor > 0".into()
        }
    }

    /// Sets one value: the key must be known, a factor finite and > 0, an offset finite and
    /// within ±[`MAX_OFFSET`](Self::MAX_OFFSET) m. `what` names the source in errors
    /// (`--plant`, or the configuration's `plant`).
    pub fn set(&mut self, key: &str, value: f64, what: &str) -> anyhow::Result<()> {
        let Some(slot) = self.slot(key) else {
            bail!("{what}: unknown key `{key}` (known: {})", Self::KEYS.join(", "));
        };
        if !Self::valid_for(key, value) {
            bail!("{what}: `{key}` must be {}, got {value}", Self::requirement(key));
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

    /// An offset [`set`](Self::set) accepts.
    pub fn valid_offset(v: f64) -> bool {
        v.is_finite() && v.abs() <= Self::MAX_OFFSET
    }

    fn valid_for(key: &str, v: f64) -> bool {
        if Self::is_offset(key) { Self::valid_offset(v) } else { Self::valid(v) }
    }

    /// Checks every value as [`set`](Self::set) does (a configuration's `[plant]`; the
    /// error names the key, e.g. `plant.mass`).
    pub fn check(&self) -> anyhow::Result<()> {
        for k in Self::KEYS {
            let v = self.get(k);
            if !Self::valid_for(k, v) {
                bail!("key `plant.{k}` must be {}, got {v}", Self::requirement(k));
            }
        }
        Ok(())
    }

    /// Whether this is Reacher-v5 itself.
    pub fn is_nominal(&self) -> bool {
        *self == Self::NOMINAL
    }

    /// The keys that differ from Reacher-v5, in [`KEYS`](Self::KEYS) order, with their index.
    fn changed(&self) -> impl Iterator<Item = (usize, &'static str, f64)> + '_ {
        Self::KEYS
            .iter()
            .enumerate()
            .map(|(i, k)| (i, *k, self.get(k)))
            .filter(|(_, k, v)| *v != Self::default_of(k))
    }

    /// A file-safe name: `nominal`, or the values that differ, e.g. `mass1.2_gear0.8`,
    /// `gear1x0.8` (an `x` after a new key ending in a digit, so that it cannot read as
    /// another key's value), `obstacle_dx-0.002`.
    pub fn label(&self) -> String {
        let parts: Vec<String> = self
            .changed()
            .map(|(i, k, v)| {
                let sep = if i >= Self::LEGACY_LABELS && k.ends_with(|c: char| c.is_ascii_digit()) {
                    "x"
                } else {
                    ""
                };
                format!("{k}{sep}{v}")
            })
            .collect();
        if parts.is_empty() { "nominal".into() } else { parts.join("_") }
    }

    /// The list form `--plant` takes (`nominal` for none), e.g. `mass=1.2,gear=0.8`.
    pub fn list(&self) -> String {
        let parts: Vec<String> = self.changed().map(|(_, k, v)| format!("{k}={v}")).collect();
        if parts.is_empty() { "nominal".into() } else { parts.join(",") }
    }

    /// `nominal` with these factors applied (the offsets and `radius` are the task's:
    /// [`real_world`](Self::real_world)). Every factor at 1 leaves every number as it was,
    /// bit for bit.
    pub fn apply(&self, nominal: &crate::sim::ArmParams) -> crate::sim::ArmParams {
        let mut p = nominal.clone();
        p.m1 *= self.mass;
        p.m2 *= self.mass;
        p.i1 *= self.mass * self.l1 * self.l1;
        p.i2 *= self.mass * self.l2 * self.l2;
        p.damping = p.damping.map(|d| d * self.damping);
        p.damping[0] *= self.damping1;
        p.damping[1] *= self.damping2;
        p.gear *= self.gear;
        p.joint_gear[0] *= self.gear1;
        p.joint_gear[1] *= self.gear2;
        p.armature = p.armature.map(|a| a * self.armature);
        p.armature[0] *= self.armature1;
        p.armature[1] *= self.armature2;
        p.l1 *= self.l1;
        p.lc1 *= self.l1;
        p.l2 *= self.l2;
        p.lc2 *= self.l2;
        p
    }

    /// What only the ground truth sees: the real capsules' radius factor and the real
    /// obstacles' offset.
    pub fn real_world(&self) -> crate::task::RealWorld {
        crate::task::RealWorld {
            radius_factor: self.radius,
            obstacle_offset: [self.obstacle_dx, self.obstacle_dy],
        }
    }
}

/// `[task]`: the reaching task every episode of the run plays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    /// "fixed" (fig. 3.1) or "random" goals and obstacles.
    pub scenario: Scenario,
    /// T: steps per episode.
    pub episode_len: usize,
}

/// `[dynamics]`: the learned dynamics model f_θ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSection {
    /// f_θ hidden sizes (one of [`crate::shapes::DYNAMICS_SHAPES`]).
    pub hidden: [usize; 2],
    /// f_θ's hidden activation.
    pub activation: Act,
}

/// `[policy]`: the policy π = N(μ_φ, Σ).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySection {
    /// μ_φ hidden sizes (one of [`crate::shapes::POLICY_SHAPES`]).
    pub hidden: [usize; 2],
    /// μ_φ's hidden activation.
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

/// `[stage1]`: model-based deep RL with MPC data aggregation (Alg. 1).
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
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Minibatch size.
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
    /// The MPC of the aggregation episodes (and stage 2's expert).
    pub mpc: Mpc,
    /// The open-loop measurement of the model's quality.
    pub eval: ModelEval,
}

/// `[stage1.mpc]`: the MPC controller of Alg. 1 (eq. 2.6).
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

/// The planners' cost of the reaching task ([`crate::deploy::cost`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MpcCost {
    /// The thesis' fingertip-goal distance.
    #[default]
    Distance,
    /// The fingertip's collision-free cost-to-go over a joint-space grid.
    CostToGo,
}

/// `[stage1.eval]`: how the model's open-loop error is measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEval {
    /// Open-loop horizon of the model-quality measurement.
    pub horizon: usize,
    /// Open-loop segments measured (from held-out trajectories).
    pub segments: usize,
}

/// `[stage2]`: imitation of the stage-1 MPC (eq. 2.8), with optional DAgger.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage2 {
    /// N*: expert (MPC) trajectories in D*.
    pub expert_trajectories: usize,
    /// Fraction of D*'s pairs held out for validation.
    pub val_fraction: f64,
    /// ε of the observation normalizer.
    pub epsilon: f64,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Epochs of the first fit.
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
    /// Safe MPC on the final stage-1 model in the deployed mode.
    SafeMpc,
    /// The thesis' unconstrained random shooting.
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
    /// Gain of the brake (the fallback when no plan is certified).
    pub brake_gain: f64,
    /// With `on_failure = "physical"`: when no candidate is certified over the whole
    /// horizon, one may be certified on its first m predicted states with the brake from the
    /// m-th (its stop box clear of the layer); false is the thesis' whole-horizon filter.
    pub brake_tail: bool,
    /// How the sampler evaluates its candidates.
    pub evaluation: EvaluationMode,
    /// Stage-3 iterations (Alg. 2's outer loop).
    pub iterations: usize,
    /// Episodes collected per iteration.
    pub episodes_per_iter: usize,
    /// TRPO's step size (KL bound).
    pub max_kl: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE's λ.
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
    /// f32, as trained.
    #[default]
    F32,
    /// int16 fixed point (`hcmpc_core::qdynamics`).
    I16,
}

/// Which stage-3 policy is the final controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Select {
    /// The best deployed iterate on the selection's held-out episodes.
    Best,
    /// The last iterate (the thesis).
    Last,
}

/// What stage 3 does when no trajectory is safe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnFailure {
    /// The failure cost, then the arm brought to rest physically, every step counted.
    Physical,
    /// The thesis: the episode ends where the arm is.
    Reset,
}

/// Where stage 3's δ comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeltaCalibration {
    /// `stage3.delta` as given.
    Off,
    /// Stage 1's 95th percentile of the H-step fingertip error.
    P95,
    /// Stage 1's 99th percentile of the H-step fingertip error.
    P99,
}
