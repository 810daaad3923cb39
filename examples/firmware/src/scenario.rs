//! The closed loop the firmware runs and the host reference replays: one source file, compiled
//! into both (`hcmpc-core/examples/firmware_reference.rs` includes it with `#[path]`), so the
//! host's expected checksum comes from the very same loop.
//!
//! The arm is simulated on the target by the learned model itself (`LearnedDynamics::predict`,
//! the single-input kernel): the plant is what the planner predicts, so a safe decision keeps
//! the simulated arm out of the boundary layer, and the loop exercises both kernels.

use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::error::ConfigError;
use hcmpc_core::planner::{Decision, Evaluation, Rollouts, SafeSampler, SafeSamplerConfig, Status};
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};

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
/// δ [m].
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
                self.word(c.index);
                self.word(c.round);
                self.word(c.safe_candidates);
                self.word(c.raw[0].to_bits());
                self.word(c.raw[1].to_bits());
                self.word(c.min_clearance.to_bits());
            }
            Status::NoSafeTrajectory => self.word(2),
        }
        let t = &d.telemetry;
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
