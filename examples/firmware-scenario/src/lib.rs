//! The closed loop the firmware runs and the host reference replays: one crate that both
//! depend on (the firmware, `examples/firmware`; the host, `tests/examples/firmware_reference.rs`),
//! so the host's expected checksum comes from the very same loop.
//!
//! The arm is simulated on the target by the learned model itself (`LearnedDynamics::predict`,
//! the single-input kernel): the plant is what the planner predicts, so a safe decision keeps
//! the simulated arm out of the boundary layer, and the loop exercises both kernels.
//!
//! Two kinds of loop: the training mode's `SafeSampler::step` ([`run`], full-K and lazy), and
//! the deployed mode's `Supervisor::step` ([`run_deployed`]: mean first, lazy chunks, a
//! budget of [`DEPLOY_BUDGET`] candidates per step, the certified backup plan and its brake
//! phase, plant bounds, the runtime monitor) on two scenarios, [`EASY`] and [`ADVERSARIAL`].

#![no_std]

pub mod fixed;

use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::error::ConfigError;
use hcmpc_core::planner::{
    Chosen, Decision, Evaluation, LAZY_CHUNK, Rollouts, SafeSampler, SafeSamplerConfig, Status, Telemetry,
};
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::preset;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, Supervised, Supervisor};

/// K: candidates per round (the embedded profile).
pub const K: usize = 128;
/// H: prediction horizon (the embedded profile).
pub const H: usize = 10;
/// Control steps per mode.
pub const STEPS: usize = 40;
/// Control steps of the short loop that shows the flash static and the blob's RAM copy
/// decide the same.
pub const SHORT_STEPS: usize = 8;
/// Seed of the planner's generator (the weights have their own, see the reference tool).
pub const PLANNER_SEED: u64 = 0x4843_4D50_4331;
/// Seed the reference tool draws the random weights from.
pub const WEIGHT_SEED: u64 = 6;
/// δ, m.
pub const DELTA: f32 = 0.003;
/// N_r: resampling rounds after the first (hcmpc-train's embedded profile). A full-K step
/// that finds nothing safe in a round pays for another round of K candidates, so its worst
/// case is (N_r + 1) rounds; the budget is per round.
pub const RESAMPLE_ROUNDS: u32 = 2;
/// Σ's standard deviations (hcmpc-train's embedded profile).
pub const POLICY_STD: [f32; 2] = [1.0, 1.0];
/// Start of the loop: the outstretched arm of the thesis' fig. 3.1.
pub const START: [f32; 4] = [0.0, 0.0, 0.0, 0.0];
/// Goal of the fingertip (hcmpc-train's fixed scenario).
pub const GOAL: [f32; 2] = [0.02, 0.18];

/// The fixed scenario's obstacle: halfway between the outstretched fingertip and the goal.
pub fn obstacles() -> Result<[Obstacle; 1], ConfigError> {
    Ok([Obstacle::new([0.115, 0.09], 0.025)?])
}

/// The SafeSampler of the embedded profile.
pub fn config(evaluation: Evaluation, k: usize, h: usize) -> Result<SafeSamplerConfig, ConfigError> {
    Ok(SafeSamplerConfig {
        candidates: k,
        horizon: h,
        resample_rounds: RESAMPLE_ROUNDS,
        layer: BoundaryLayer::new(DELTA)?,
        sweep: SweepConfig::DEFAULT,
        std: PolicyStd::new(POLICY_STD)?,
        rho: 0.0,
        brake_gain: 0.25,
        evaluation,
        plant: None,
        brake_tail: false,
    })
}

/// FNV-1a, 64 bit, over 32-bit words.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Checksum(pub u64);

impl Checksum {
    /// Empty.
    pub const NEW: Self = Self(0xcbf2_9ce4_8422_2325);
    /// Folds one word in.
    pub fn word(&mut self, w: u32) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// Folds a decision in: action, status, choice and counters, every float as its bits.
    pub fn decision(&mut self, d: &Decision) {
        self.word(d.action[0].to_bits());
        self.word(d.action[1].to_bits());
        match d.status {
            Status::Safe(c) => {
                self.word(1);
                self.chosen(&c);
            }
            Status::NoSafeTrajectory => self.word(2),
        }
        self.telemetry(&d.telemetry);
    }
    /// Folds a deployed step in: action, mode (with the choice or the backup's state), the
    /// monitor's verdict and errors, and the counters, every float as its bits.
    pub fn supervised(&mut self, d: &Supervised) {
        self.word(d.action[0].to_bits());
        self.word(d.action[1].to_bits());
        match d.mode {
            Mode::NewPlan(c) => {
                self.word(1);
                self.chosen(&c);
                self.word(c.mean[0].to_bits());
                self.word(c.mean[1].to_bits());
            }
            Mode::Backup { remaining, braking, certified } => {
                self.word(2);
                self.word(u32::from(remaining));
                self.word(u32::from(braking));
                self.word(u32::from(certified));
            }
            Mode::Brake => self.word(3),
            Mode::Stop { at_rest } => {
                self.word(4);
                self.word(u32::from(at_rest));
            }
        }
        self.word(u32::from(d.degraded));
        self.word(d.error_q.to_bits());
        self.word(d.error_qd.to_bits());
        self.telemetry(&d.telemetry);
        self.word(u32::from(d.telemetry.budget_spent));
    }
    fn chosen(&mut self, c: &Chosen) {
        self.word(c.index);
        self.word(c.round);
        self.word(c.safe_candidates);
        self.word(c.raw[0].to_bits());
        self.word(c.raw[1].to_bits());
        self.word(c.min_clearance.to_bits());
    }
    fn telemetry(&mut self, t: &Telemetry) {
        for w in [t.candidates, t.rejected, t.rounds, t.sweep_checks, t.best_min_clearance.to_bits()] {
            self.word(w);
        }
    }
}

/// What a loop did.
#[derive(Clone, Copy, Debug, Default)]
pub struct Summary {
    /// FNV-1a of every decision and every plant state.
    pub checksum: u64,
    /// Steps that found a safe trajectory.
    pub safe: u32,
    /// Steps that fell back to the brake.
    pub fallback: u32,
    /// Steps the planner refused (must be 0).
    pub errors: u32,
    /// Decisions that broke the contract: an action out of range or not finite, or a chosen
    /// trajectory closer than δ (must be 0).
    pub violations: u32,
    /// Candidates rolled out over the loop.
    pub candidates: u32,
    /// Bisection checks of the motion filter over the loop.
    pub sweep_checks: u32,
    /// Most rounds one step used (1 = no resampling).
    pub max_rounds: u32,
}

/// The fields `ci.sh` compares between the firmware and the host, in one format for both.
impl core::fmt::Display for Summary {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "checksum={:#018x} safe={} fallback={} errors={} violations={} candidates={} sweep_checks={} max_rounds={}",
            self.checksum,
            self.safe,
            self.fallback,
            self.errors,
            self.violations,
            self.candidates,
            self.sweep_checks,
            self.max_rounds
        )
    }
}

/// Wraps every control step: the firmware times it and measures its stack, the host does
/// nothing.
pub trait Probe {
    /// Runs `f` (one control step), the `step`-th of the loop.
    fn around<R, F: FnOnce() -> R>(&mut self, step: usize, f: F) -> R;
    /// What the `step`-th deployed step did (after [`around`](Self::around)).
    fn record(&mut self, _step: usize, _record: &StepRecord) {}
}

/// What to run: the embedded profile is `Setup::profile(evaluation)`; smaller `k`, `h`
/// (within the workspace's K, H) show what fits a budget.
#[derive(Clone, Copy, Debug)]
pub struct Setup {
    /// Full or lazy.
    pub evaluation: Evaluation,
    /// Candidates per round, at most [`K`].
    pub k: usize,
    /// Horizon, at most [`H`].
    pub h: usize,
    /// Control steps, at most [`STEPS`].
    pub steps: usize,
}

impl Setup {
    /// K = 128, H = 10, [`STEPS`] steps.
    pub const fn profile(evaluation: Evaluation) -> Self {
        Self { evaluation, k: K, h: H, steps: STEPS }
    }
}

/// Runs `setup.steps` control steps in closed loop with the plant.
pub fn run<P: Probe>(
    ctl: &EmbeddedController,
    ws: &mut Rollouts<K, H>,
    setup: Setup,
    probe: &mut P,
) -> Summary {
    let evaluation = setup.evaluation;
    let mut sum = Summary::default();
    let mut hash = Checksum::NEW;
    let (sampler, obstacles) =
        match (config(evaluation, setup.k, setup.h).and_then(SafeSampler::new), obstacles()) {
            (Ok(s), Ok(o)) => (s, o),
            _ => {
                sum.errors = 1;
                return sum;
            }
        };
    let task = Task { goal: GOAL, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(PLANNER_SEED);
    let mut state = ArmState::from_array(START);
    let bounds = ctl.bounds;
    for step in 0..setup.steps.min(STEPS) {
        let d = probe.around(step, || sampler.step(ctl, None, &state, &task, &mut rng, ws));
        let d = match d {
            Ok(d) => d,
            Err(_) => {
                sum.errors += 1;
                break;
            }
        };
        hash.decision(&d);
        let in_range = d
            .action
            .iter()
            .zip(bounds.low().iter().zip(&bounds.high()))
            .all(|(a, (lo, hi))| a.is_finite() && *lo <= *a && *a <= *hi);
        match d.status {
            Status::Safe(c) => {
                sum.safe += 1;
                // Negated so that a NaN clearance counts as a violation.
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                if !(c.min_clearance >= DELTA) {
                    sum.violations += 1;
                }
            }
            Status::NoSafeTrajectory => sum.fallback += 1,
        }
        if !in_range {
            sum.violations += 1;
        }
        sum.candidates = sum.candidates.saturating_add(d.telemetry.candidates);
        sum.sweep_checks = sum.sweep_checks.saturating_add(d.telemetry.sweep_checks);
        sum.max_rounds = sum.max_rounds.max(d.telemetry.rounds);
        state = ctl.dynamics.predict(&state, &d.action);
        for v in state.to_array() {
            hash.word(v.to_bits());
        }
    }
    sum.checksum = hash.0;
    sum
}

/// The line both sides print for a mode; CI compares them.
pub fn mode_name(evaluation: Evaluation) -> &'static str {
    match evaluation {
        Evaluation::Full => "full",
        Evaluation::Lazy => "lazy",
    }
}

// ---------------------------------------------------------------------------------------------
// The deployed mode.

/// Deployed mode: candidates per step at most (the deadline), two lazy chunks of
/// [`LAZY_CHUNK`]. With K = 128 that is half a round: the budget, not N_r, ends a step.
pub const DEPLOY_BUDGET: u32 = 64;
/// Most control steps of any loop (what a probe stores).
pub const MAX_STEPS: usize = 80;
/// Slots of the candidates-per-step histogram: 0, 1 … DEPLOY_BUDGET / LAZY_CHUNK chunks.
pub const CHUNK_SLOTS: usize = DEPLOY_BUDGET as usize / LAZY_CHUNK + 1;

/// The deployed mode the firmware ships: the core's [`preset::SHIPPED`] (K = [`K`], H =
/// [`H`], δ = [`DELTA`], the deployment Σ of the pipeline, [`DEPLOY_BUDGET`] candidates per
/// step, Reacher's plant bounds and monitor), the same `const` stage 3's selection and
/// `hcmpc-train evaluate` deploy with.
pub const fn deploy_config() -> DeployConfig {
    preset::SHIPPED.config
}

/// The step-wide check budget of one whole int16 round (the core's
/// [`preset::ROUND_CHECK_BUDGET`]).
pub const ROUND_CHECK_BUDGET: u32 = preset::ROUND_CHECK_BUDGET;

/// One whole round of [`K`] candidates per step, as the Cortex-M7 can run it in int16 within
/// a 50 Hz period: the core's [`preset::REACHER_I16_ROUND`].
pub const fn round_config() -> DeployConfig {
    preset::REACHER_I16_ROUND.config
}

/// A deployed closed loop: where it starts and for how long.
#[derive(Clone, Copy, Debug)]
pub struct Deployed {
    /// The line's name (`fw NAME …`, `ref NAME …`).
    pub name: &'static str,
    /// Initial state [q1, q2, q̇1, q̇2].
    pub start: [f32; 4],
    /// Control steps, at most [`MAX_STEPS`].
    pub steps: usize,
}

/// The easy loop: the training loops' start (the outstretched arm, at rest) towards the goal.
pub const EASY: Deployed = Deployed { name: "deployed-easy", start: START, steps: STEPS };

/// The adversarial loop, built to make the planner fail: the nearly outstretched arm swings
/// at the obstacle at 4 rad/s from [`ADVERSARIAL_START`]. It spends the whole budget in the
/// steps where the mean's plan is refused and runs a plan's remainder as the backup (with
/// the committed controller a new plan always comes within H steps, so no brake phase).
pub const ADVERSARIAL: Deployed =
    Deployed { name: "deployed-adversarial", start: ADVERSARIAL_START, steps: 60 };

/// [`ADVERSARIAL`]'s start: q = (0.27, −0.1) rad, q̇ = (4, 0) rad/s, clearance 24.3 mm.
/// Still recoverable: the brake's stop box from here is certified, so the first step is
/// certified. Which starts make a good adversarial loop depends on the trained weights:
/// `cargo run --release -p hcmpc-tests --example adversarial_search` lists those of a grid
/// near the obstacle that, with the committed controller, run new plans and backups and
/// spend the whole budget, every step certified (`examples/firmware/ci.sh` checks that this
/// one still does); this one is inside a block of such starts (q1 0.25-0.29 rad, q2 −0.2 to
/// −0.1 rad, 3-4 rad/s).
pub const ADVERSARIAL_START: [f32; 4] = [0.27, -0.1, 4.0, 0.0];

/// Both deployed loops, in the order the firmware and the host run them.
pub const DEPLOYED: [Deployed; 2] = [EASY, ADVERSARIAL];

/// What a deployed step did, for counting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeKind {
    /// A new certified plan.
    NewPlan,
    /// The last plan's remainder, re-checked and certified.
    Backup,
    /// The last plan's brake phase, certified.
    BrakePhase,
    /// The last plan's remainder or brake phase, not certified by the re-check.
    BackupUncertified,
    /// The uncertified brake (no plan held), or the stop out of the plant bounds.
    Brake,
}

impl ModeKind {
    /// Of a step's mode.
    pub fn of(mode: &Mode) -> Self {
        match mode {
            Mode::NewPlan(_) => Self::NewPlan,
            Mode::Backup { certified: false, .. } => Self::BackupUncertified,
            Mode::Backup { braking: true, .. } => Self::BrakePhase,
            Mode::Backup { .. } => Self::Backup,
            Mode::Brake | Mode::Stop { .. } => Self::Brake,
        }
    }
    /// Certified: a new plan or a certified backup.
    pub fn certified(self) -> bool {
        matches!(self, Self::NewPlan | Self::Backup | Self::BrakePhase)
    }
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Self::NewPlan => "new_plan",
            Self::Backup => "backup",
            Self::BrakePhase => "brake_phase",
            Self::BackupUncertified => "backup_uncertified",
            Self::Brake => "brake",
        }
    }
}

/// One deployed step, as a probe sees it.
#[derive(Clone, Copy, Debug)]
pub struct StepRecord {
    /// Candidates rolled out (`telemetry.candidates`).
    pub candidates: u32,
    /// Its mode.
    pub mode: ModeKind,
    /// The monitor's verdict.
    pub degraded: bool,
}

/// What a deployed loop did.
#[derive(Clone, Copy, Debug)]
pub struct DeploySummary {
    /// FNV-1a of every step's output and every plant state.
    pub checksum: u64,
    /// Steps run.
    pub steps: u32,
    /// Steps per [`ModeKind`], in its order.
    pub modes: [u32; 5],
    /// Steps the monitor marked degraded.
    pub degraded: u32,
    /// Steps whose candidate budget ran out.
    pub deadline: u32,
    /// Steps refused (must be 0).
    pub errors: u32,
    /// The first certified step (`None`: never).
    pub first_certified: Option<u32>,
    /// Steps after the first certified one that were not certified (the supervisor's theorem
    /// under plant = model: must be 0).
    pub uncertified_after: u32,
    /// Reached states closer than δ from the first certified step on (must be 0).
    pub delta_violations: u32,
    /// Reached states inside an obstacle (clearance < 0), any step (must be 0).
    pub collisions: u32,
    /// Actions out of range or not finite (must be 0).
    pub bad_actions: u32,
    /// Candidates rolled out over the loop.
    pub candidates: u32,
    /// Steps by candidates rolled out: slot i ≥ 1 counts the steps that rolled out i chunks,
    /// slot 0 those that rolled out the policy mean alone (certified: the deployed mode's
    /// probe) or nothing.
    pub by_chunks: [u32; CHUNK_SLOTS],
    /// Steps whose candidate count is neither 0, 1 nor a multiple of the chunk within the
    /// budget (must be 0).
    pub odd_candidates: u32,
    /// Filter checks beyond the predicted states (bisections, stop boxes, re-checks).
    pub sweep_checks: u32,
    /// Clearance of the start, m.
    pub start_clearance: f32,
    /// Smallest clearance of a reached state, m.
    pub min_clearance: f32,
    /// Fingertip-goal distance at the end, m.
    pub goal_distance: f32,
}

impl DeploySummary {
    /// Most candidates one step rolled out.
    pub fn max_candidates(&self) -> u32 {
        let top = self.by_chunks.iter().rposition(|n| *n > 0).unwrap_or(0);
        slot_candidates(top)
    }
    /// Median candidates per step (the upper one of an even count, as the firmware's
    /// instruction statistics).
    pub fn median_candidates(&self) -> u32 {
        let mid = self.steps / 2;
        let mut seen = 0;
        for (i, n) in self.by_chunks.iter().enumerate() {
            seen += n;
            if seen > mid {
                return slot_candidates(i);
            }
        }
        0
    }
}

/// Candidates of a `by_chunks` slot: the mean alone for slot 0, else whole chunks.
fn slot_candidates(slot: usize) -> u32 {
    if slot == 0 { 1 } else { (slot * LAZY_CHUNK) as u32 }
}

/// The fields `ci.sh` compares between the firmware and the host, in one format for both.
impl core::fmt::Display for DeploySummary {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let [new_plan, backup, brake_phase, uncertified, brake] = self.modes;
        write!(
            f,
            "checksum={:#018x} steps={} new_plan={} backup={} brake_phase={} backup_uncertified={} brake={} degraded={} deadline={} errors={}",
            self.checksum,
            self.steps,
            new_plan,
            backup,
            brake_phase,
            uncertified,
            brake,
            self.degraded,
            self.deadline,
            self.errors
        )?;
        match self.first_certified {
            Some(t) => write!(f, " first_certified={t}")?,
            None => write!(f, " first_certified=none")?,
        }
        write!(
            f,
            " uncertified_after={} delta_violations={} collisions={} bad_actions={} candidates={} candidates_median={} candidates_max={} steps_by_candidates=",
            self.uncertified_after,
            self.delta_violations,
            self.collisions,
            self.bad_actions,
            self.candidates,
            self.median_candidates(),
            self.max_candidates()
        )?;
        for (i, n) in self.by_chunks.iter().enumerate() {
            write!(f, "{}{}:{}", if i == 0 { "" } else { "," }, slot_candidates(i), n)?;
        }
        write!(
            f,
            " odd_candidates={} sweep_checks={} start_clearance_mm={:.3} min_clearance_mm={:.3} goal_distance_mm={:.1}",
            self.odd_candidates,
            self.sweep_checks,
            self.start_clearance * 1e3,
            self.min_clearance * 1e3,
            self.goal_distance * 1e3
        )
    }
}

/// Runs a deployed loop: `Supervisor::<H>::step` in closed loop with the plant (the learned
/// model), from `scenario.start`.
pub fn run_deployed<P: Probe>(
    ctl: &EmbeddedController,
    ws: &mut Rollouts<K, H>,
    scenario: &Deployed,
    probe: &mut P,
) -> DeploySummary {
    let mut sum = DeploySummary {
        checksum: 0,
        steps: 0,
        modes: [0; 5],
        degraded: 0,
        deadline: 0,
        errors: 0,
        first_certified: None,
        uncertified_after: 0,
        delta_violations: 0,
        collisions: 0,
        bad_actions: 0,
        candidates: 0,
        by_chunks: [0; CHUNK_SLOTS],
        odd_candidates: 0,
        sweep_checks: 0,
        start_clearance: f32::NAN,
        min_clearance: f32::INFINITY,
        goal_distance: f32::NAN,
    };
    let mut hash = Checksum::NEW;
    let setup = Supervisor::<H>::new(deploy_config(), ctl, PLANNER_SEED);
    let (mut sup, obstacles) = match (setup, obstacles()) {
        (Ok(s), Ok(o)) => (s, o),
        _ => {
            sum.errors = 1;
            return sum;
        }
    };
    let task = Task { goal: GOAL, obstacles: &obstacles };
    let mut state = ArmState::from_array(scenario.start);
    let (g, bounds) = (ctl.geometry, ctl.bounds);
    sum.start_clearance = g.clearance(state.q, &obstacles);
    for step in 0..scenario.steps.min(MAX_STEPS) {
        let d = probe.around(step, || sup.step(ctl, &state, &task, ws));
        let d = match d {
            Ok(d) => d,
            Err(_) => {
                sum.errors += 1;
                break;
            }
        };
        sum.steps += 1;
        hash.supervised(&d);
        let kind = ModeKind::of(&d.mode);
        if let Some(n) = sum.modes.get_mut(kind as usize) {
            *n += 1;
        }
        if kind.certified() {
            sum.first_certified.get_or_insert(step as u32);
        } else if sum.first_certified.is_some() {
            sum.uncertified_after += 1;
        }
        sum.degraded += u32::from(d.degraded);
        let in_range = d
            .action
            .iter()
            .zip(bounds.low().iter().zip(&bounds.high()))
            .all(|(a, (lo, hi))| a.is_finite() && *lo <= *a && *a <= *hi);
        sum.bad_actions += u32::from(!in_range);
        let n = d.telemetry.candidates;
        sum.candidates = sum.candidates.saturating_add(n);
        sum.sweep_checks = sum.sweep_checks.saturating_add(d.telemetry.sweep_checks);
        // Slot 0: the mean alone (the deployed mode's probe, one rollout) or nothing.
        let chunks = match n as usize {
            0 | 1 => Some(0),
            n if n.is_multiple_of(LAZY_CHUNK) => Some(n / LAZY_CHUNK),
            _ => None,
        };
        match chunks.and_then(|c| sum.by_chunks.get_mut(c)) {
            Some(slot) => *slot += 1,
            None => sum.odd_candidates += 1,
        }
        probe.record(step, &StepRecord { candidates: n, mode: kind, degraded: d.degraded });
        state = ctl.dynamics.predict(&state, &d.action);
        for v in state.to_array() {
            hash.word(v.to_bits());
        }
        let c = g.clearance(state.q, &obstacles);
        // Negated so that a NaN clearance counts.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        {
            sum.collisions += u32::from(!(c >= 0.0));
            sum.delta_violations += u32::from(sum.first_certified.is_some() && !(c >= DELTA));
        }
        // A NaN clearance is kept (and was counted above).
        if c < sum.min_clearance || c.is_nan() {
            sum.min_clearance = c;
        }
    }
    sum.deadline = sup.counts().deadline;
    let tip = g.fingertip(state.q);
    let (dx, dy) = (tip[0] - GOAL[0], tip[1] - GOAL[1]);
    sum.goal_distance = sqrt(dx * dx + dy * dy);
    sum.checksum = hash.0;
    sum
}

/// √v by Newton's method (the firmware has no libm of its own; only printed).
fn sqrt(v: f32) -> f32 {
    if !(v > 0.0 && v.is_finite()) {
        return v;
    }
    let mut x = if v > 1.0 { v } else { 1.0 };
    for _ in 0..40 {
        x = 0.5 * (x + v / x);
    }
    x
}
