//! The deployed controller: the mode the firmware ships.
//!
//! A [`Supervisor`] wraps the [`SafeSampler`] with what a robot needs beyond training's
//! exploration step: a certified backup plan, a deadline, a runtime monitor, and the checks
//! that the controller is the one the firmware was built for. Three calls:
//!
//! ```text
//! let mut sup = Supervisor::<H>::new(config, &controller, seed)?;   // once
//! let d = sup.step(&controller, &state, &task, &mut workspace)?;    // every period
//! sup.reset();                                                       // new episode
//! ```
//!
//! [`Supervisor::new`] takes the arm's geometry and control period from the controller and
//! the plant bounds from the configuration, and owns the generator the candidates are drawn
//! from. The trainer and the experiments reach every other capability through
//! [`Supervisor::with_geometry`] and the `step_*` methods, which take a generator (and a
//! model, a policy mean, or safe MPC's cost) of their own: the same step.
//!
//! # The deployed mode
//! * Candidate 0 of every step is the **policy mean's** closed-loop rollout; candidates 1 …
//!   are samples with the deployment Σ (`config.sampler.std`, which may differ from
//!   training's). The lowest-index certified candidate is chosen: the mean when it is safe,
//!   otherwise the first safe sample (of i.i.d. samples, the first safe one is a uniformly
//!   random safe one).
//! * Candidates are evaluated lazily, a chunk of [`LAZY_CHUNK`] at a time. The mean is
//!   first rolled out alone, through the single-state kernels: when it is certified (most
//!   steps of a trained policy) the step costs one rollout instead of a chunk. This changes
//!   no decision (the mean is lane 0 of the first chunk, the kernels agree bit for bit, and
//!   the round's seed is drawn either way) and is not charged to the budget when refused
//!   (nor checked again as lane 0: the chunk takes the probe's verdict); the telemetry then
//!   counts 1 candidate.
//! * **Deadline**: at most `config.budget` candidates per step (a multiple of the chunk, so a
//!   host and a Cortex-M7 make the same decisions whatever their SIMD width). When it runs
//!   out, or no candidate is certified, the backup applies and sampling resumes next step.
//!   `config.check_budget` bounds the filter's work the same way: the candidates of a step
//!   (the probe, the chunks, the rescue's and its brake tails) share that many extra checks,
//!   so the step's checks are at most it plus the held plan's re-check and one stop box
//!   (each at most the sweep's `max_checks`), however close the candidates run to the layer.
//!   A candidate the budget cannot pay for is refused: fewer plans, never a weaker
//!   certificate. (The stop box of the backup below is checked on the step's own count, so
//!   what the candidates spent leaves it fewer splits: conservative, and kept so for now.)
//!   [`step_shooting`](Supervisor::step_shooting)'s candidates share it the same way.
//! * **Certification of the real arm**: the filter runs with the plant bounds (curved
//!   motion between samples, a stop box under the brake at the end of every plan).
//! * **Adaptation** (`config.adapt`, [`crate::adapt`]): every prediction of the step is the
//!   model's corrected by the per-joint gain the measured motion shows (exactly the model's
//!   while the arm follows it, so the theorem below is unchanged).
//! * **Rescue** (`config.rescue`): when no whole plan is certified and the held plan is in
//!   its brake phase, or fails its re-check with a stop box that is not clear, a second round
//!   with the rescue's Σ may certify a plan cut short with the brake after it (the sampler's
//!   brake tail, certified by the same `check`); it is taken as a new plan. It shares the
//!   step's budget: the new plan gets the lower half, the rescue what is left.
//!
//! # The backup plan
//! The step keeps the last certified plan: its actions, and the stop box around its last
//! predicted state. When no new plan is certified, the plan's next action is corrected by an
//! **ancillary feedback** (as in tube MPC) against the errors e_q, e_q̇ between the measured
//! state and the state the last step predicted, through the plant bounds' nominal
//! acceleration per unit action T: `Δa = −(e_q/dt + e_q̇)/(T·dt)`, clipped to the actuator
//! range. On the nominal arm it cancels the velocity error within the period and turns the
//! angle error into a velocity back toward the prediction (one input per joint cannot
//! cancel both in one period); on an arm within the bounds it is off by their factor. The corrected action, followed by the rest of the remainder, is
//! rolled out again from the measured state and re-checked, and the corrected action is
//! applied ([`Mode::Backup`], `certified` says whether the re-check passed). When the
//! re-check fails but the measured state's own stop box is clear, the brake phase starts
//! instead (certified: the brake's box is the plant bounds', not the model's); only when
//! neither holds is the uncertified remainder applied, as the best guess left. Without the
//! feedback an arm whose gear or armature is 20 % off drifts from the plan for as long as
//! no new plan is certified (the remainder is open loop): that is where the deployed
//! controller's violations on mismatched arms came from. When the arm follows the
//! prediction exactly, the correction is not applied at all, so the theorem below is about
//! the plan's own actions, bit for bit. When the remainder is
//! used up, the brake `a = clip(−gain·q̇)` applies; it is certified while the stop box of the
//! measured state lies inside the certified one (or is itself clear of the layer).
//! [`Mode::Brake`] (uncertified) is used only when no plan has been certified since the
//! last [`reset`](Supervisor::reset), or by the monitor's `Stop` response.
//!
//! # Recursive feasibility
//! **Theorem.** Let the plant be the model (the measured state at t + 1 is the model's
//! prediction from s_t and the applied action), let the model's motion keep within the
//! plant bounds (as the real arm's must: the brake phase's stop boxes are the bounds', not
//! the model's), let the layer be constant (or non-decreasing along the horizon), and let
//! the obstacles at t + 1 be those at t. If the step at t returns `NewPlan` or a certified
//! `Backup`, the step at t + 1 returns `NewPlan` or a certified `Backup`.
//!
//! *Proof.* Let the plan certified at t (or re-certified) be a_0 … a_{n−1} with predicted
//! states ŝ_1 … ŝ_n and stop box B around ŝ_n. At t + 1 the state is ŝ_1. If a new plan is
//! certified, done. Otherwise the remainder a_1 … a_{n−1} (uncorrected: the measured state is
//! the prediction), rolled out from ŝ_1 through the
//! same model with the same arithmetic, gives ŝ_2 … ŝ_n bit for bit (single and block
//! kernels agree), and the filter's tests on it are those it passed at t, with requirements
//! no stronger (the first motion out of ŝ_1 is held to δ_1, which ŝ_1 keeps) and at least
//! the same check budget: certified. If n = 1, the remainder is empty: the brake phase, whose
//! stop box from ŝ_1 is B's own (same state, same bound), so it is contained: certified. In
//! the brake phase, the stop box of the next state lies inside the current one (the bound
//! on the path from the next state is the bound from the current state minus the path
//! already travelled, which needs the model's brake to obey the bounds), so containment
//! holds at every later step. Re-checks ask a little less than the check before them
//! ([`RECHECK_MARGIN`]) and containment allows [`CONTAIN_TOL`], so rounding (a measured
//! state whose last bits differ from the prediction's) does not break the chain. ∎
//!
//! A learned model need not brake within the bounds; the monitor then sees the arm leave
//! the prediction, and a brake phase whose box is not contained is reported uncertified.
//!
//! # The plant-set theorem (`DeployConfig::shield`)
//! The theorem above is about an arm that is the model. With the shield on, every action
//! labelled certified is also admitted by [`SafetyFilter::admits_brake_tube`]: one period of
//! it, then the brake `clip(−gain·q̇)` until rest, keeps the arm clear of the layer for every
//! arm within the plant bounds (no model involved). The planners' candidates are held to it
//! too, so the first certified candidate is one it admits.
//!
//! **Theorem.** Let the real arm move within the plant bounds ([`crate::plant`]: per joint,
//! torque-to-inertia ratio and damping anywhere in `(1 ± u)` times nominal, the Coriolis and
//! coupling bounds, speeds up to `v_max`, actions in `[−1, 1]` held over each period), let
//! the measured state be the arm's, let the obstacles at t + 1 be those at t, and let the
//! shield be on. If the step at t returns a certified action (`NewPlan`, or `Backup` with
//! `certified`), then the arm keeps clearance ≥ δ_1 during period t and the step at t + 1
//! returns a certified action. Nothing is assumed of the model: its one-step error decides
//! how often a plan is certified, not whether the arm is safe.
//!
//! *Proof.* The step at t returned a certified action a_t only after `admits_brake_tube`
//! admitted it from s_t, or it was the brake, applied while the last certified step's
//! check covered it (the chain below), or admitted itself. Either way a check has shown
//! that, from some certified step t₀ ≤ t, "a_{t₀}, then the brake every period" keeps every
//! arm within the bounds clear of δ_1 along its whole path, and every action since t₀ was
//! the brake. At t + 1, if a new plan or the remainder is admitted, done; otherwise the
//! step applies the brake: the arm, which is one of the arms that check covered, continues
//! the same "then the brake" path, so the brake is certified by the same check (the chain
//! holds while the obstacles are bit for bit those it was made against). ∎
//!
//! The reach is followed period by period as boxes of joint angles and speeds
//! ([`crate::plant::PlantBounds::period`]), each period's box certified clear, so the
//! certificate is a strip along the brake's path rather than one box as wide as the stop
//! length in every direction. Each box is certified with a check budget of its own (the
//! sweep's `max_checks`, as one stop box): the budget decides only how much is refused,
//! never what is certified (an admitted box is clear by the same bound whatever the count),
//! so the proof above does not depend on it. What it costs is measured (`docs/results`,
//! the plant-set and shield-tube pages): safe MPC's uniform candidates keep their success
//! with the shield on, while a trained policy whose route passes the obstacle inside the
//! layer, at the speed the model's certificate allows, is stopped short of the fixed
//! scenario's goal. It is off in the shipped presets.
//!
//! **A certificate is its scene's.** The held plan is re-checked every step against the
//! obstacles the step is given, and the brake phase's containment shortcut is taken only
//! when they are, bit for bit, those its box was certified against; otherwise the box is
//! certified afresh or the step says `certified: false`. So after an obstacle moves (onto
//! the arm, onto its path, onto the arm at rest) no step is labelled certified whose
//! measured state is inside an obstacle, and an arm the change left inside the layer is
//! certified only by a plan or re-check that leaves it.
//!
//! For the arm itself the certificate holds as long as the arm moves within the plant
//! bounds ([`crate::plant`]) and the model predicts the sampled states within what the
//! layer δ was sized for. The **monitor** checks the second assumption every step.
//!
//! # The runtime monitor
//! The step compares the measured state with the state its last action was predicted to
//! lead to. An error beyond `config.monitor` marks the step **degraded** (counted), and the
//! configured [`Response`] applies: keep the backup (no new plan is trusted), widen the layer
//! for this step, or stop (brake). A speed above the plant bounds' `v_max`, or joint 2 more
//! than [`Q2_PRESS`] past its soft limit, is out of the bounds altogether: degraded, and the
//! brake applies. (A non-finite state, or a joint angle beyond [`crate::arm::MAX_ANGLE`], is
//! refused with a [`StepError`] before anything is decided.)
//!
//! # Out of the bounds: the stop
//! No certificate covers an arm outside the plant bounds (a motor at half its gear, an arm
//! twice as heavy), and there the backup's remainders run open loop into the obstacle. The
//! rule [`OutOfBounds`] (`config.monitor.out_of_bounds`) sees such an arm by either of two
//! kinds of evidence: N of the last W steps degraded, or the arm's median response to its
//! actions ([`ResponseEstimator`], unclamped) outside `1 ± u` by more than a margin. From
//! then on every step is [`Mode::Stop`]: the brake with its gain divided per joint by that
//! response (so that a weak arm is not braked too softly nor a light one overshot), until
//! [`reset`](Supervisor::reset). On the toy arm (`tests/scene_and_stop.rs`: motor ×0.5, ×1.5,
//! ×2) the arm is at rest (every |q̇| < [`REST_SPEED`]) within 50 steps of the switch, clear
//! of the obstacle, and stays there; on Reacher's simulated arms at gear ×0.5 and ×1.5,
//! armature ×0.5 and ×2 every episode of the pipeline's controllers is stopped at about its
//! third step, none touching the obstacle, and on arms inside the bounds the rule never
//! fires (`docs/results/2026-12-24-out-of-bounds.md` in the repository).
//!
//! # Timing and sensing
//! The certificate assumes the action computed from s_t is applied at t. On a robot it is
//! applied about one period later; plan from [`actuation_state`] (the model's prediction of
//! the state at actuation time, from the measured state and the action still being applied)
//! to close that gap. A stated sensing error ([`SensingError`]: on the joint angles, and on
//! obstacle positions) widens the layer by what it can hide.
//!
//! # Geometry
//! The clearance is computed with the told geometry. The plant bounds'
//! [`GeometryTolerance`](crate::plant::GeometryTolerance) states how far the real one may be
//! (link lengths, capsule radius, obstacles); the real clearance is then at least the
//! computed one less its bound g, and the layer is widened by what g exceeds δ_1 by, so both
//! theorems above hold with "clearance ≥ δ" read as "≥ 0" on every arm within the tolerance
//! (and as written when the geometry is exact). A geometry beyond the tolerance (a link 10 %
//! longer) is invisible in joint space; an end-effector measurement
//! ([`SensingError::tip`], [`Supervisor::observe_tip`]) sees it and stops the arm.

use crate::adapt::{Adapted, GainEstimator, ResponseEstimator};
use crate::arm::Action;
use crate::arm::{ActionBounds, Task};
use crate::arm::{ArmGeometry, ArmState, Obstacle};
use crate::controller::Controller;
use crate::dynamics::Model;
use crate::error::{ConfigError, DeployError, StepError};
use crate::planner::{
    Chosen, LAZY_CHUNK, Rollouts, Run, SafeSampler, SafeSamplerConfig, SafeShooting, SafeShootingConfig,
    Status, Telemetry, TrajectoryCost, brake,
};
use crate::plant::{Law, PlantBounds};
use crate::policy::{MeanPolicy, PolicyStd};
use crate::rng::{ControlRng, Rng, SeedableRng};
use crate::safety::{BoundaryLayer, SafetyFilter, StopBox, angle_diff, stop_box};

mod step;

/// What the monitor does on a degraded step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Response {
    /// Trust no new plan this step: the backup plan (or the brake) applies.
    KeepBackup,
    /// Widen the layer by this many metres for this step's checks.
    WidenLayer(f32),
    /// Brake ([`Mode::Brake`]) and drop the plan.
    Stop,
}

/// When the arm is outside the plant bounds altogether, so that no certificate covers it:
/// then the supervisor stops it ([`Mode::Stop`]) and keeps it at rest until
/// [`reset`](Supervisor::reset).
///
/// Two kinds of evidence, either suffices: `degraded` of the last `window` steps were
/// degraded (the arm keeps leaving its predictions), or the arm's measured response to its
/// actions ([`ResponseEstimator`]: per joint, the median ratio of measured to predicted
/// velocity change over the last periods that move it) lies outside the bounds' `1 ± u`
/// by more than `response_margin`, after [`RESPONSE_MIN_EVIDENCE`] such periods. The
/// second sees what the first cannot: an arm 1.5 times as strong as the model, moving
/// gently, stays within the monitor's tolerances.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OutOfBounds {
    /// W: the steps the degraded count looks back over, 1 … 32.
    pub window: u8,
    /// N: degraded steps among the last W that mean "out of the bounds"; 0: never.
    pub degraded: u8,
    /// How far outside `1 ± u` a joint's median response may lie before it means "out of
    /// the bounds"; ∞: never. The margin covers the learned model's own error.
    pub response_margin: f32,
}

impl OutOfBounds {
    /// Reacher's rule, from the response the pipeline's learned models measure on arms at
    /// and beyond the bounds (`docs/results/2026-12-24-out-of-bounds.md`): 10 of the last
    /// 20 steps degraded, or a median response outside `1 ± (u + 0.2)`, 0.55 … 1.45 with
    /// Reacher's u = 0.25 (the models' per-period ratios on arms at ±25 % stay within
    /// 0.63 … 1.43; at gear ×0.5 and ×1.5 they are 0.49 … 0.54 and 1.42 … 1.57).
    pub const REACHER: Self = Self { window: 20, degraded: 10, response_margin: 0.2 };
    /// Never: the supervisor does not stop on its own (the thesis' deployed mode).
    pub const OFF: Self = Self { window: 1, degraded: 0, response_margin: f32::INFINITY };
}

/// The response the stop's brake divides its gain by is limited to
/// `1/STOP_RESPONSE_MAX … STOP_RESPONSE_MAX` in magnitude (a motor 16 times weaker than the
/// model is braked at full action anyway; one closer to dead is not driven).
pub const STOP_RESPONSE_MAX: f32 = 16.0;

/// Periods of evidence a joint's median response needs before [`OutOfBounds`] reads it.
pub const RESPONSE_MIN_EVIDENCE: usize = 3;

/// How far past joint 2's soft limit (the plant bounds' `q2_limit`) a measured angle may be
/// before the state is out of the bounds ([`Mode::Brake`], degraded): 0.5 rad, twice what
/// an impact at 36 rad/s presses Reacher's limit by. On Reacher the bound is 3.5 rad, past
/// ±π: the pose is read exactly at any angle (the clearance, the stop box); what it refuses
/// is an angle the arm cannot reach.
pub const Q2_PRESS: f32 = 0.5;

/// Speed (rad/s, every joint) below which the stop of [`Mode::Stop`] reports the arm at rest.
pub const REST_SPEED: f32 = 0.05;

/// When the prediction is off by more than the margins were sized for.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MonitorConfig {
    /// Largest tolerated angle error, rad (per joint).
    pub max_error_q: f32,
    /// Largest tolerated velocity error, rad/s (per joint).
    pub max_error_qd: f32,
    /// What applies beyond them.
    pub response: Response,
    /// When the arm is out of the plant bounds altogether: the stop.
    pub out_of_bounds: OutOfBounds,
}

impl MonitorConfig {
    /// Tolerances of a 3 mm layer on Reacher (≈ 3 mm of fingertip motion, 3 rad/s), keep the
    /// backup; out of the bounds, the stop ([`OutOfBounds::REACHER`]).
    pub const REACHER: Self = Self {
        max_error_q: 0.012,
        max_error_qd: 3.0,
        response: Response::KeepBackup,
        out_of_bounds: OutOfBounds::REACHER,
    };
}

/// Stated sensing error: it widens the layer by what it can hide.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SensingError {
    /// Bound on each joint angle's error, rad.
    pub q: [f32; 2],
    /// Bound on each obstacle's position (and radius) error, m.
    pub obstacle: f32,
    /// The end-effector measurement (a marker, a camera; [`Supervisor::observe_tip`]): the
    /// bound on its error, m, or `None` without one. A measured fingertip farther than this
    /// plus the plant bounds' geometry tolerance ([`crate::plant::GeometryTolerance::tip_bound`])
    /// from where the joint angles and the told geometry put it means the geometry is not
    /// what the certificate assumes: the step is degraded and the arm is stopped
    /// ([`Mode::Stop`], until [`reset`](Supervisor::reset)). The measurement must be of the
    /// instant the joint angles were read (a later one: add how far the fingertip can move
    /// in between).
    pub tip: Option<f32>,
}

impl SensingError {
    /// Exact sensing.
    pub const NONE: Self = Self { q: [0.0; 2], obstacle: 0.0, tip: None };
}

/// Settings of the deployed mode.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DeployConfig {
    /// The sampler: K, H, the layer, the deployment Σ, the brake gain; `plant` must be set.
    /// ρ, `resample_rounds` and `evaluation` are set by the deployed mode (ρ = 0, as many
    /// rounds as the budget pays for, lazy).
    pub sampler: SafeSamplerConfig,
    /// Candidates per step at most: a positive multiple of [`LAZY_CHUNK`]. With the rescue,
    /// at least two chunks: the new plan may use half of it, the rescue what is left.
    pub budget: u32,
    /// The runtime monitor.
    pub monitor: MonitorConfig,
    /// Sensing error.
    pub sensing: SensingError,
    /// Online gain adaptation ([`crate::adapt`]): every prediction of the step (candidates,
    /// re-checks, the monitor's) is the model's with its velocity change scaled per joint
    /// by the gain estimated from the measured motion, within the plant bounds' `1 ± u`.
    /// Off, or on an arm that follows the model, the model is used as it is.
    pub adapt: bool,
    /// The rescue: when no whole plan is certified and the held plan is in its brake phase
    /// or no longer holds, a second round of candidates with this deployment Σ, whose plans
    /// may be cut short with the brake after them (the sampler's brake tail), before the
    /// brake or the uncertified remainder applies; it shares the step's `budget` (the plan
    /// the lower half, the rescue the rest). `None`: off.
    pub rescue: Option<PolicyStd>,
    /// Extra filter checks (bisection midpoints and stop-box cells beyond the predicted
    /// states) the step's candidates may spend together, the new plan's and the rescue's:
    /// a candidate's check may use at most the sweep's `max_checks` and what is left of
    /// this, so a candidate the rest cannot pay for is refused. With it the step's filter
    /// work has a bound independent of how close the candidates run to the layer
    /// (`check_budget` + the held plan's re-check and the stop boxes, each at most
    /// `max_checks`), which is what makes a round of many candidates fit a period.
    /// `u32::MAX`: only the per-candidate bound.
    pub check_budget: u32,
    /// The plant-set shield: an action is labelled certified only when the model-free
    /// shield also admits it ([`SafetyFilter::admitted`]: one period of it under the plant
    /// bounds, then the brake, clear of the layer, for every arm within the bounds), and
    /// the box it admits is what the brake after it is certified by. With it the theorem
    /// of this module holds for every arm within the plant bounds, not only for the model
    /// (see "The plant-set theorem"). Off: the certificate is the model's alone.
    pub shield: bool,
}

impl DeployConfig {
    /// The shipped configuration ([`crate::preset::SHIPPED`]) for another arm's `plant`
    /// bounds, boundary layer δ and deployment Σ; everything else is the shipped preset's:
    /// K = 128 candidates over H = 10 steps, 64 of them per step at most, the sweep
    /// [`SweepConfig::DEPLOYED`](crate::safety::SweepConfig::DEPLOYED), the brake gain 0.25,
    /// [`MonitorConfig::REACHER`] (its tolerances and the stop out of the bounds), exact
    /// sensing, gain adaptation on, no rescue, no shared check budget. Change a field to
    /// depart from it (the monitor's tolerances and the out-of-bounds rule were sized for
    /// Reacher's links and models: set `monitor` for another arm); [`Supervisor::new`] checks
    /// the result.
    pub const fn new(plant: PlantBounds, layer: BoundaryLayer, std: PolicyStd) -> Self {
        let base = crate::preset::SHIPPED.config;
        Self { sampler: SafeSamplerConfig { plant: Some(plant), layer, std, ..base.sampler }, ..base }
    }
}

/// Which action the step returns, and why.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// A new plan was certified; its first action applies.
    NewPlan(Chosen),
    /// The last certified plan continues: the next action of its remainder (`remaining`
    /// actions after this one), or its brake phase (`remaining == 0` and `braking`).
    /// `certified`: the remainder re-checked from the measured state passed (brake phase:
    /// the measured state's stop box is inside the certified one, or clear itself).
    Backup {
        /// Plan actions left after this one.
        remaining: u8,
        /// The brake phase of the plan.
        braking: bool,
        /// Re-checked from the measured state.
        certified: bool,
    },
    /// No certified plan exists and the brake's own stop box is not clear of the layer (or
    /// the monitor's `Stop`, or a state outside the plant bounds: a speed above `v_max`,
    /// joint 2 more than [`Q2_PRESS`] past its limit): the uncertified brake.
    Brake,
    /// The arm is out of the plant bounds ([`OutOfBounds`]): it is brought to rest by the
    /// brake with its gain divided per joint by the arm's measured response, and kept there
    /// until [`reset`](Supervisor::reset). Uncertified (no certificate covers such an arm);
    /// `at_rest`: every joint slower than [`REST_SPEED`].
    Stop {
        /// The measured state is at rest.
        at_rest: bool,
    },
}

/// An action, why, and what the monitor saw.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Supervised {
    /// Apply this; always finite and inside the actuator range.
    pub action: Action,
    /// New plan, backup, or brake.
    pub mode: Mode,
    /// The monitor found the prediction off by more than its tolerance (or the state
    /// outside the plant bounds).
    pub degraded: bool,
    /// Largest angle error (rad) between the measured state and the last prediction.
    pub error_q: f32,
    /// Largest velocity error (rad/s).
    pub error_qd: f32,
    /// The sampler's counters of this step.
    pub telemetry: Telemetry,
    /// The per-joint gain of the model this step's predictions were made with, the
    /// certificate's model: `[1, 1]` is the learned model as it is (the theorem's), another
    /// value the model corrected by online adaptation ([`crate::adapt`]).
    pub gain: [f32; 2],
}

/// Steps counted since construction (not cleared by `reset`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Counts {
    /// Steps.
    pub steps: u32,
    /// New plans.
    pub new_plan: u32,
    /// Backup steps whose re-check passed.
    pub backup: u32,
    /// Backup steps whose re-check failed (applied all the same: nothing better is known).
    pub backup_uncertified: u32,
    /// Uncertified brake steps.
    pub brake: u32,
    /// Steps of the stop ([`Mode::Stop`]).
    pub stop: u32,
    /// Degraded steps.
    pub degraded: u32,
    /// Steps whose candidate budget ran out.
    pub deadline: u32,
    /// New plans found by the rescue (`DeployConfig::rescue`).
    pub rescued: u32,
    /// Certified plans or remainders whose next action the plant-set shield refused
    /// (`DeployConfig::shield`): the backup or the brake applied instead.
    pub shielded: u32,
    /// Steps whose end-effector measurement was off beyond its bound ([`SensingError::tip`]).
    pub tip: u32,
}

/// The deployed controller's state between steps: an explicit, fixed-size value.
#[derive(Clone, Debug)]
pub struct Supervisor<const H: usize> {
    sampler: SafeSampler,
    /// The sampler with the brake tail: the rescue when the held plan no longer holds.
    rescue: Option<SafeSampler>,
    config: DeployConfig,
    geometry: ArmGeometry,
    /// The control period of the controller [`Supervisor::new`] was given (`None` from
    /// [`Supervisor::with_geometry`]): a controller of another period is refused at every step.
    period: Option<f32>,
    /// Layer widened by the sensing error.
    layer: BoundaryLayer,
    plan: [Action; H],
    plan_len: u8,
    next: u8,
    /// The certified stop box of the plan.
    stop: StopBox,
    expected: Option<ArmState>,
    /// The gain estimate (`DeployConfig::adapt`).
    estimator: GainEstimator,
    /// The arm's response without the clamp ([`OutOfBounds`], the stop's brake).
    response: ResponseEstimator,
    /// Degraded flags of the last steps, the newest in bit 0.
    history: u32,
    /// Out of the bounds: the stop holds until `reset`.
    stopping: bool,
    /// The obstacles the held plan and its stop box were certified against.
    scene: Scene,
    /// With the shield: the last step's action was certified for every arm within the
    /// bounds, with the brake after it, against `scene`.
    chain: bool,
    /// The fingertip measured for the next step ([`Supervisor::observe_tip`]).
    tip: Option<[f32; 2]>,
    /// The last measured state and the action returned for it (the estimator's evidence).
    last: Option<(ArmState, Action)>,
    counts: Counts,
    /// The generator of [`step`](Supervisor::step)'s candidates.
    rng: ControlRng,
}

/// Obstacles the supervisor remembers a certificate's scene by, bit for bit: with more, the
/// brake phase's containment shortcut is never taken (each stop box is checked afresh
/// against the current obstacles, as after any change of the scene).
pub const SCENE_CAPACITY: usize = 8;

/// The obstacles a certificate was given, bit for bit: a certificate holds for them only.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Scene {
    obstacles: [[u32; 3]; SCENE_CAPACITY],
    /// `u8::MAX`: none, or too many to hold.
    len: u8,
}

impl Scene {
    const NONE: Self = Self { obstacles: [[0; 3]; SCENE_CAPACITY], len: u8::MAX };

    fn bits(o: &Obstacle) -> [u32; 3] {
        let c = o.centre();
        [c[0].to_bits(), c[1].to_bits(), o.radius().to_bits()]
    }

    fn of(obstacles: &[Obstacle]) -> Self {
        let mut s = Self::NONE;
        if obstacles.len() <= SCENE_CAPACITY {
            for (d, o) in s.obstacles.iter_mut().zip(obstacles) {
                *d = Self::bits(o);
            }
            s.len = obstacles.len() as u8;
        }
        s
    }

    fn matches(&self, obstacles: &[Obstacle]) -> bool {
        self.len != u8::MAX
            && self.len as usize == obstacles.len()
            && self.obstacles.iter().zip(obstacles).all(|(b, o)| *b == Self::bits(o))
    }
}

impl<const H: usize> Supervisor<H> {
    /// The deployed controller of `controller`'s arm under `config` (a
    /// [`preset`](crate::preset) or [`DeployConfig::new`]), drawing its candidates from a
    /// generator seeded with `seed` (xoshiro256++'s `seed_from_u64`).
    ///
    /// Checked: everything [`with_geometry`](Self::with_geometry) checks, and also the
    /// controller's own consistency ([`Controller::check`]: finite weights, an observation
    /// layout of the policy's size; `EmbeddedController::ZERO` storage, whose layout is
    /// Reacher10 for a policy of 13 inputs, is refused until a blob is loaded), a valid
    /// geometry, the plant bounds' period equal to the controller's `dt` bit for bit
    /// ([`DeployError::Period`]; both are the f32 of timestep × frame skip), the sampler's ρ,
    /// rounds and evaluation left to the deployed mode (0, 0, lazy:
    /// [`DeployError::SamplerSettings`]) and a boundary layer that does not shrink along the
    /// horizon ([`DeployError::LayerSchedule`], a hypothesis of the theorem above). The
    /// controller's geometry and period are those the supervisor serves: a controller of
    /// another arm or period is refused at every step ([`ConfigError::GeometryMismatch`],
    /// [`DeployError::Period`]). Which arm that is, is the blob's: firmware built for one arm
    /// loads with [`BlobView::load_into_for`](crate::blob::BlobView::load_into_for), which
    /// refuses a blob of another.
    pub fn new<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
        config: DeployConfig,
        controller: &Controller<O, H1, H2, P1, P2>,
        seed: u64,
    ) -> Result<Self, ConfigError> {
        let s = &config.sampler;
        if s.rho != 0.0 || s.resample_rounds != 0 || s.evaluation != crate::planner::Evaluation::Lazy {
            return Err(DeployError::SamplerSettings.into());
        }
        if s.layer.schedule().windows(2).any(|w| matches!(w, [a, b] if !(b >= a))) {
            return Err(DeployError::LayerSchedule.into());
        }
        controller.check()?;
        let Some(plant) = s.plant else {
            return Err(DeployError::NoPlantBounds.into());
        };
        let g = controller.geometry;
        let geometry = ArmGeometry::new(g.l1(), g.l2(), g.radius())?;
        // Exact: one model step spans one period of the plant bounds, or nothing they bound holds.
        if plant.dt() != controller.dt {
            return Err(DeployError::Period.into());
        }
        let mut sup = Self::with_geometry(config, geometry)?;
        sup.rng = ControlRng::seed_from_u64(seed);
        sup.period = Some(controller.dt);
        Ok(sup)
    }

    /// Starts [`step`](Self::step)'s generator afresh from `seed` (e.g. a per-episode seed).
    /// [`reset`](Self::reset) leaves the generator as it is, and a `clone` of a supervisor
    /// repeats its candidates' stream.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ControlRng::seed_from_u64(seed);
    }

    /// The constructor below [`new`](Self::new), for the trainer and the experiments: any
    /// `geometry`, no period check, and ρ, `resample_rounds` and `evaluation` set by the
    /// deployed mode whatever `config` says (0, as many rounds as the budget pays for, lazy).
    /// Its generator is seeded with 0.
    ///
    /// Checked: the sampler's own checks, plant bounds given, H ≤ 255 and the sampler's
    /// horizon ≤ H, a budget that is a positive multiple of [`LAZY_CHUNK`], finite
    /// non-negative monitor and sensing bounds. `geometry` is the arm the firmware was built
    /// for: a controller with another geometry is refused at every step.
    pub fn with_geometry(config: DeployConfig, geometry: ArmGeometry) -> Result<Self, ConfigError> {
        let cfg = &config;
        let sampler_cfg = SafeSamplerConfig {
            rho: 0.0,
            evaluation: crate::planner::Evaluation::Lazy,
            resample_rounds: plan_budget(&config)
                .div_ceil(u32::try_from(config.sampler.candidates).unwrap_or(u32::MAX).max(1))
                .saturating_sub(1),
            ..config.sampler
        };
        let sampler = SafeSampler::new(sampler_cfg)?;
        let rescue = match config.rescue {
            Some(sigma) => {
                Some(SafeSampler::new(SafeSamplerConfig { brake_tail: true, std: sigma, ..sampler_cfg })?)
            }
            None => None,
        };
        let finite_nonneg = |v: f32| v.is_finite() && v >= 0.0;
        // A widened layer must itself be a layer (δ + w finite), or a degraded step could
        // not run.
        let widen = match cfg.monitor.response {
            Response::WidenLayer(w) => finite_nonneg(w) && widened(&cfg.sampler.layer, w).is_ok(),
            _ => true,
        };
        let oob = &cfg.monitor.out_of_bounds;
        let sensing = |v: f32| finite_nonneg(v) && v < 1.0;
        let tol = cfg.sampler.plant.map_or(crate::plant::GeometryTolerance::EXACT, |p| p.geometry());
        let refused = if cfg.sampler.plant.is_none() {
            Some(DeployError::NoPlantBounds)
        } else if !(H <= u8::MAX as usize && cfg.sampler.horizon <= H) {
            Some(DeployError::Horizon)
        } else if !(cfg.budget >= LAZY_CHUNK as u32
            && cfg.budget.is_multiple_of(LAZY_CHUNK as u32)
            && (cfg.rescue.is_none() || cfg.budget >= 2 * LAZY_CHUNK as u32))
        {
            Some(DeployError::Budget)
        } else if !(finite_nonneg(cfg.monitor.max_error_q)
            && finite_nonneg(cfg.monitor.max_error_qd)
            && widen)
        {
            Some(DeployError::Monitor)
        } else if !((1..=32).contains(&oob.window)
            && oob.degraded <= oob.window
            && !oob.response_margin.is_nan()
            && oob.response_margin >= 0.0)
        {
            Some(DeployError::OutOfBoundsRule)
        } else if !(sensing(cfg.sensing.q[0])
            && sensing(cfg.sensing.q[1])
            && sensing(cfg.sensing.obstacle)
            && cfg.sensing.tip.is_none_or(sensing))
        {
            Some(DeployError::Sensing)
        } else {
            None
        };
        if let Some(e) = refused {
            return Err(e.into());
        }
        // What sensing can hide widens the layer, so that the certified δ holds for the real
        // state. The geometry tolerance may eat into the layer itself (the real clearance is
        // at least the computed one less its bound g): widened by what g exceeds δ_1 by, the
        // real arm keeps clearance ≥ 0 for every geometry within the tolerance (and ≥ δ when
        // the geometry is exact).
        let g_excess = tol.clearance_bound() - cfg.sampler.layer.at(0);
        let extra = geometry.sweep_bound(cfg.sensing.q)
            + cfg.sensing.obstacle
            + if g_excess > 0.0 { g_excess } else { 0.0 };
        let layer = widened(&cfg.sampler.layer, extra)?;
        Ok(Self {
            sampler,
            rescue,
            config,
            geometry,
            period: None,
            layer,
            plan: [[0.0; 2]; H],
            plan_len: 0,
            next: 0,
            stop: StopBox { centre: [0.0; 2], half: [0.0; 2] },
            expected: None,
            estimator: match cfg.sampler.plant {
                Some(p) => GainEstimator::new(p.uncertainty(), p.q2_limit()),
                None => GainEstimator::new(0.0, f32::INFINITY),
            },
            response: match cfg.sampler.plant {
                Some(p) => ResponseEstimator::new(p.q2_limit(), p.torque_accel(), p.damping(), p.dt()),
                None => ResponseEstimator::new(f32::INFINITY, [f32::INFINITY; 2], [0.0; 2], 0.0),
            },
            history: 0,
            stopping: false,
            scene: Scene::NONE,
            chain: false,
            tip: None,
            last: None,
            counts: Counts::default(),
            rng: ControlRng::seed_from_u64(0),
        })
    }

    /// The settings.
    pub fn config(&self) -> &DeployConfig {
        &self.config
    }

    /// Counters since construction.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// True while a certified plan (or its brake phase) is held.
    pub fn has_plan(&self) -> bool {
        self.plan_len > 0
    }

    /// True once the arm was found out of the plant bounds ([`Mode::Stop`]), until
    /// [`reset`](Self::reset).
    pub fn is_stopping(&self) -> bool {
        self.stopping
    }

    /// Forgets the plan, the last prediction, what the arm has shown of its response and
    /// the stop (a new episode, or the arm was moved or repaired by hand); the counters stay.
    pub fn reset(&mut self) {
        self.drop_plan();
        self.estimator.reset();
        self.response.reset();
        self.history = 0;
        self.stopping = false;
        self.last = None;
    }

    /// Forgets the plan and the last prediction, keeping what the arm has shown of its gain
    /// (the monitor's `Stop`, a speed out of the bounds: the same arm, braking).
    fn drop_plan(&mut self) {
        self.chain = false;
        self.plan_len = 0;
        self.next = 0;
        self.expected = None;
    }

    /// The fingertip as an end-effector measurement sees it (a marker, a camera), in the
    /// arm's frame, for the next [`step`](Self::step): with `config.sensing.tip` set, the
    /// monitor compares it with where the measured joint angles put it (see
    /// [`SensingError::tip`]). Each measurement is used by one step; a step without one
    /// compares nothing. A non-finite measurement counts as one beyond the bound.
    pub fn observe_tip(&mut self, tip: [f32; 2]) {
        self.tip = Some(tip);
    }

    /// The per-joint gain the predictions are scaled by (1 without adaptation).
    pub fn gain(&self) -> [f32; 2] {
        self.estimator.gain()
    }

    /// `model` as this step predicts with it: the last period's evidence taken into the
    /// gain estimate, and the model corrected by it.
    fn adapted<'m, M: Model + ?Sized>(&mut self, model: &'m M, state: &ArmState) -> Adapted<'m, M> {
        let dt = self.sampler.config().plant.map_or(0.0, |p| p.dt());
        if let Some((s, a)) = self.last {
            let predicted = model.predict(&s, &a);
            if self.config.adapt {
                self.estimator.update(&s, &predicted, state);
            }
            self.response.update(&s, &a, &predicted, state);
        }
        Adapted::new(model, self.estimator.gain(), dt)
    }

    /// True when the last steps or the arm's response show it outside the plant bounds
    /// ([`OutOfBounds`]), `degraded` being this step's flag.
    fn out_of_bounds(&mut self, degraded: bool, u: f32) -> bool {
        let rule = self.config.monitor.out_of_bounds;
        let window = u32::from(rule.window.clamp(1, 32));
        let mask = if window >= 32 { u32::MAX } else { (1u32 << window) - 1 };
        self.history = ((self.history << 1) | u32::from(degraded)) & mask;
        let by_count = rule.degraded > 0 && self.history.count_ones() >= u32::from(rule.degraded);
        let (lo, hi) = (1.0 - u - rule.response_margin, 1.0 + u + rule.response_margin);
        let by_response = (0..2).any(|j| {
            self.response.evidence(j) >= RESPONSE_MIN_EVIDENCE
                && self.response.median(j).is_some_and(|m| !(lo <= m && m <= hi))
        });
        by_count || by_response
    }

    /// The stop's brake: `clip(−gain·q̇_j / r_j)` with `r_j` the arm's median response of
    /// joint j (1 without evidence, [`STOP_RESPONSE_MAX`] at most in magnitude): on an arm
    /// that responds `r_j` times the model, the brake's velocity change is what the brake
    /// gives the nominal arm (about −q̇ in one period at Reacher's 0.25), so it neither creeps (a weak motor) nor overshoots (a light arm); a
    /// reversed motor (a negative response, period after period) is braked with the sign
    /// its response shows. A joint whose response is within `1/STOP_RESPONSE_MAX` of 0 (a
    /// dead motor) gets no action: driving it could not slow it; its damping brings it to
    /// rest.
    fn stop_brake<M: Model + ?Sized>(
        &mut self,
        model: &M,
        bounds: &ActionBounds,
        state: &ArmState,
        gain: f32,
    ) -> Action {
        self.counts.stop = self.counts.stop.saturating_add(1);
        let mut a = [0.0f32; 2];
        for (j, dst) in a.iter_mut().enumerate() {
            let v = state.qd.get(j).copied().unwrap_or(0.0);
            *dst = match self.response.median(j) {
                None => -gain * v,
                Some(r) if libm::fabsf(r) >= 1.0 / STOP_RESPONSE_MAX => {
                    let m = libm::fabsf(r).min(STOP_RESPONSE_MAX);
                    -gain / if r > 0.0 { m } else { -m } * v
                }
                Some(_) => 0.0,
            };
        }
        let action = if state.is_finite() { bounds.clip(a) } else { [0.0; 2] };
        self.expected = Some(model.predict(state, &action));
        action
    }

    /// Keeps what the step returned as the next step's evidence.
    fn record(
        &mut self,
        state: &ArmState,
        r: Result<Supervised, StepError>,
    ) -> Result<Supervised, StepError> {
        self.last = r.as_ref().ok().map(|d| (*state, d.action));
        // With the shield a certified step's check covers the brake after it, or it is
        // itself a brake so covered: the next step's brake inherits the certificate.
        self.chain = self.config.shield
            && matches!(
                r,
                Ok(Supervised { mode: Mode::NewPlan(_) | Mode::Backup { certified: true, .. }, .. })
            );
        r
    }

    /// One control period: the action to apply for the measured `state` and the scene of
    /// `task`, through the controller's own f_θ* and μ_φ, the candidates drawn from the
    /// supervisor's generator. `ws` is the fixed workspace of K candidates over H steps
    /// (K at least the config's candidate count).
    pub fn step<
        const K: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
    >(
        &mut self,
        controller: &Controller<O, H1, H2, P1, P2>,
        state: &ArmState,
        task: &Task<'_>,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Supervised, StepError> {
        let mut rng = self.rng.clone();
        let r = self.step_model(&controller.dynamics, controller, state, task, &mut rng, ws);
        self.rng = rng;
        r
    }

    /// [`step`](Self::step) with the candidates drawn from `rng` instead of the
    /// supervisor's generator (which is left as it is).
    pub fn step_rng<
        const K: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        R,
    >(
        &mut self,
        controller: &Controller<O, H1, H2, P1, P2>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Supervised, StepError>
    where
        R: Rng + ?Sized,
    {
        self.step_model(&controller.dynamics, controller, state, task, rng, ws)
    }

    /// [`step`](Self::step) through another model (e.g. a perfect one in tests).
    #[allow(clippy::too_many_arguments)]
    pub fn step_model<
        const K: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        R: Rng + ?Sized,
    >(
        &mut self,
        model: &M,
        controller: &Controller<O, H1, H2, P1, P2>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Supervised, StepError> {
        self.step_with(model, &controller.policy, controller, state, task, rng, ws)
    }

    /// [`step_model`](Self::step_model) with the candidates drawn around `policy`'s mean
    /// instead of the controller's μ_φ (e.g. μ_φ in int16, [`crate::qpolicy`]): the rest of
    /// the deployed mode (the mean first, the budget, the backup, the brake, the monitor,
    /// the filter) is the same code.
    #[allow(clippy::too_many_arguments)]
    pub fn step_with<
        const K: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        P: MeanPolicy + ?Sized,
        R: Rng + ?Sized,
    >(
        &mut self,
        model: &M,
        policy: &P,
        controller: &Controller<O, H1, H2, P1, P2>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Supervised, StepError> {
        if self.period.is_some_and(|dt| dt != controller.dt) {
            return Err(StepError::Config(DeployError::Period.into()));
        }
        let model = &self.adapted(model, state);
        let (sampler, rescue) = (self.sampler, self.rescue);
        let budget = plan_budget(&self.config);
        // The new plan's and the rescue's candidates share the step's check budget.
        let mut checks_left = self.config.check_budget;
        let mut propose =
            |filter: &SafetyFilter<'_>, s: &ArmState, ws: &mut Rollouts<K, H>, tail: Option<u32>| {
                let (sampler, budget) = match (tail, rescue) {
                    (None, _) => (sampler, budget),
                    (Some(b), Some(r)) => (r, b),
                    (Some(_), None) => return (Telemetry::default(), None),
                };
                let run = Run { mean_first: true, budget, probe: true, checks: checks_left };
                let members: &[&crate::dynamics::LearnedDynamics<H1, H2>] = &[];
                let (d, slot) =
                    sampler.run(model, policy, controller, members, None, s, task, rng, ws, filter, &run);
                checks_left = checks_left.saturating_sub(d.telemetry.sweep_checks);
                let found = match (d.status, slot) {
                    (Status::Safe(chosen), Some(j)) => Some((d.action, chosen, j)),
                    _ => None,
                };
                (d.telemetry, found)
            };
        let r = self.step_inner(model, controller.geometry, controller.bounds, state, task, ws, &mut propose);
        self.record(state, r)
    }

    /// The deployed mode with safe MPC proposing the plans: [`SafeShooting`]'s best-cost
    /// certified sequence among K uniform random ones (K must fit the budget), with the same
    /// backup plan, monitor and checks as [`step`](Self::step). In the returned
    /// [`Chosen`], `index` is the candidate, `min_clearance` its clearance, `raw` its first
    /// action. With K above the budget (the shipped preset's K = 128 against its budget of
    /// 64) every step is refused with [`DeployError::ShootingCandidates`]: give safe MPC a
    /// budget that pays for its K.
    #[allow(clippy::too_many_arguments)]
    pub fn step_shooting<const K: usize, M: Model + ?Sized, C: TrajectoryCost, R: Rng + ?Sized>(
        &mut self,
        model: &M,
        geometry: ArmGeometry,
        bounds: ActionBounds,
        cost: &C,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Supervised, StepError> {
        let cfg = *self.sampler.config();
        if cfg.candidates as u32 > self.config.budget {
            return Err(StepError::Config(DeployError::ShootingCandidates.into()));
        }
        let model = &self.adapted(model, state);
        let shooting = SafeShooting::new(SafeShootingConfig {
            candidates: cfg.candidates,
            horizon: cfg.horizon,
            brake_gain: cfg.brake_gain,
        })?;
        let check_budget = self.config.check_budget;
        let mut propose =
            |filter: &SafetyFilter<'_>, s: &ArmState, ws: &mut Rollouts<K, H>, tail: Option<u32>| {
                if tail.is_some() {
                    return (Telemetry::default(), None);
                }
                let d = shooting.run(model, &bounds, cost, s, filter, rng, ws, check_budget);
                let tel = Telemetry {
                    candidates: cfg.candidates as u32,
                    rejected: d.rejected,
                    rounds: 1,
                    best_min_clearance: d.min_clearance,
                    sweep_checks: d.sweep_checks,
                    budget_spent: false,
                };
                let found = d.best.map(|j| {
                    let chosen = Chosen {
                        index: j,
                        round: 0,
                        safe_candidates: 1,
                        from_primary: false,
                        raw: d.action,
                        mean: [0.0; 2],
                        min_clearance: d.min_clearance,
                        plan_len: cfg.horizon as u32,
                    };
                    (d.action, chosen, j as usize)
                });
                (tel, found)
            };
        let r = self.step_inner(model, geometry, bounds, state, task, ws, &mut propose);
        self.record(state, r)
    }
}

/// The step (m) by which each re-check of a plan asks less than the check before it (a new
/// plan is certified (H + 1) steps deeper than the layer, its remainder k periods later
/// H + 1 − k steps deeper): a re-check from a state whose bits differ from the prediction by
/// rounding then passes (recursive feasibility under plant = model, robust to f32
/// rounding). 2 µm: far below any δ (at H = 10 a new plan keeps δ + 22 µm), far above the
/// rounding of a clearance (~1e-7 m).
pub const RECHECK_MARGIN: f32 = 2e-6;

/// Rounding allowance (rad) of the brake phase's containment test: the measured state and
/// the prediction it is compared with may differ in their last bits (an angle reduced
/// here and not there). It moves the arm by ≤ `CONTAIN_TOL·(l1 + 2·l2)`, 3.2e-6 m on
/// Reacher, which the margin a new plan's stop box was certified with covers
/// ((H + 1)·[`RECHECK_MARGIN`] ≥ 4e-6 m); the box is not replaced on containment, so the
/// allowance does not add up over the brake phase.
pub const CONTAIN_TOL: f32 = 1e-5;

/// A proposer of new plans (the policy's sampler or safe MPC): the filter, the measured
/// state, the workspace and, for the rescue, its budget (`None`: the new plan's own round);
/// returns the telemetry and the certified candidate (action, choice, slot) if any.
type Propose<'a, const K: usize, const H: usize> = dyn FnMut(
        &SafetyFilter<'_>,
        &ArmState,
        &mut Rollouts<K, H>,
        Option<u32>,
    ) -> (Telemetry, Option<(Action, Chosen, usize)>)
    + 'a;

/// The candidates a step's new plan may use: the whole budget, or with the rescue the lower
/// half (whole lazy chunks, at least one), the rest kept for the rescue, so that the two
/// together stay within the deadline.
fn plan_budget(config: &DeployConfig) -> u32 {
    let chunk = LAZY_CHUNK as u32;
    match config.rescue {
        None => config.budget,
        Some(_) => (config.budget / 2 / chunk * chunk).max(chunk),
    }
}

/// The state at actuation time: the model's prediction from the measured state and the
/// action still being applied (on a robot, the action computed now is applied about one
/// period later; plan from this state to close the gap).
pub fn actuation_state<M: Model + ?Sized>(model: &M, measured: &ArmState, applied: &Action) -> ArmState {
    model.predict(&measured.wrapped(), applied).wrapped()
}

/// `layer` with `extra` metres added to every δ.
fn widened(layer: &BoundaryLayer, extra: f32) -> Result<BoundaryLayer, ConfigError> {
    if extra == 0.0 {
        return Ok(*layer);
    }
    let mut d = [0.0f32; crate::safety::MAX_LAYER_STEPS];
    let sched = layer.schedule();
    for (dst, v) in d.iter_mut().zip(sched) {
        *dst = v + extra;
    }
    BoundaryLayer::per_step(d.get(..sched.len()).unwrap_or(&[]))
}

#[inline]
fn max_f(a: f32, b: f32) -> f32 {
    if a > b || b.is_nan() { a } else { b }
}

#[cfg(test)]
mod tests;
