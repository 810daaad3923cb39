//! The planners: one call per control step, caller-owned fixed-size workspace.
//!
//! * [`RandomShooting`] (stage 1, eq. 2.6-2.7): K uniform random action sequences over H,
//!   rolled out through f_θ, scored by a [`TrajectoryCost`]; the first action of the argmin.
//! * [`SafeSampler`] (stage 3, eq. 2.10-2.13, Alg. 2 lines 6-23): K trajectories sampled from
//!   the Gaussian policy through f_θ*, filtered by G(τ) with the boundary layer, one safe one
//!   chosen uniformly at random; up to N_r resampling rounds; otherwise
//!   [`Status::NoSafeTrajectory`] and the [`brake`] fallback.
//!
//! # Random streams
//! Each control round draws one `u64` from the caller's generator; candidate `j` then runs
//! its own xoshiro256++ seeded from it and `j`. So what a candidate samples does not depend
//! on how candidates are grouped into SIMD blocks ([`LANES`] differs per target), and the
//! same seed gives the same decisions on the desktop and on the controller.
//!
//! # Exploration with π_primary
//! With probability ρ a candidate's **whole trajectory** is drawn from π_primary instead of
//! π_TRPO (per trajectory, not per action: each imagined trajectory is then a coherent
//! rollout of one policy, so its safety verdict speaks for a plan that policy would follow,
//! and the applied action is a draw from the mixture ρ·π_primary + (1−ρ)·π_TRPO conditioned
//! on safety).
//!
//! # Ensembles
//! [`SafeSampler::step_ensemble`] also checks every trajectory under further models (an
//! ensemble, Kurutach et al. 2018; the thesis' future work): the candidate's action sequence,
//! proposed closed-loop through the controller's own f_θ*, is replayed open-loop through each
//! member, and the candidate is safe only if G(τ) = 0 under f_θ* **and** every member. A
//! member's check is skipped once a candidate is rejected. With no members it is
//! [`SafeSampler::step`], bit for bit.
//!
//! # Lazy evaluation
//! Choosing uniformly among the safe members of K i.i.d. candidates gives the same
//! distribution as taking a uniformly chosen safe member of the first chunk of a lazily
//! generated i.i.d. stream that has one (both are "a candidate conditioned on being safe"),
//! and failing after K·(N_r+1) candidates fails with the same probability
//! (1 − p)^{K(N_r+1)}. [`Evaluation::Lazy`] generates [`LAZY_CHUNK`] candidates at a time and
//! stops at the first chunk with a safe one: far less work in open space, the same hard worst
//! case. The chunk size is a constant (a multiple of every target's `LANES`), so lazy
//! decisions do not depend on the target either.

use crate::arm::Action;
use crate::arm::{ActionBounds, Task};
use crate::arm::{ArmState, Trig, min_nan, trig, trig_block};
use crate::controller::Controller;
use crate::dynamics::{LearnedDynamics, Model};
use crate::error::{ConfigError, StepError};
use crate::mlp::LANES;
use crate::plant::PlantBounds;
use crate::policy::{GaussianPolicy, MeanPolicy, PolicyStd, gaussian_from};
use crate::rng::{ControlRng, Rng, SeedableRng, below, bernoulli, normal_pairs};
use crate::safety::{BoundaryLayer, SafetyFilter, StopBox, SweepConfig, Verdict};
use crate::zeroable::Zeroable;

/// Candidates generated per lazy chunk.
pub const LAZY_CHUNK: usize = 32;

/// The brake tail's checks per step, in trajectories' worth of the sweep's `max_checks`
/// (the deployed mode: 32 × 32 clearance evaluations at most).
pub const TAIL_BUDGET_CHUNKS: u32 = 32;
const _: () = assert!(LAZY_CHUNK.is_multiple_of(LANES));

/// Imagined trajectories of one round: storage for up to `K` candidates over up to `H` steps.
/// About `K·H·24` bytes; place it in a `static` on firmware, on the heap on the desktop.
#[repr(C)]
pub struct Rollouts<const K: usize, const H: usize> {
    /// `states[t][j]`: candidate j's predicted ŝ_{t+1+t}.
    pub states: [[ArmState; K]; H],
    /// `actions[t][j]`: the (clipped) action applied at step t.
    pub actions: [[Action; K]; H],
    /// Unclipped Gaussian draw of each candidate's first action (SafeSampler only).
    pub first_raw: [Action; K],
    /// Policy mean of each candidate's first action (SafeSampler only).
    pub first_mean: [Action; K],
    /// Drawn from π_primary (SafeSampler only).
    pub primary: [bool; K],
    /// Verdict of the filter (SafeSampler) or finite cost (RandomShooting).
    pub accepted: [bool; K],
    /// Minimum predicted clearance (SafeSampler) or trajectory cost (RandomShooting).
    pub score: [f32; K],
    /// Each candidate's certified stop box (SafeSampler and SafeShooting with plant bounds).
    pub stop: [StopBox; K],
    /// Each certified candidate's plan length: H, or with the brake tail the states its
    /// certificate covers (its first `len` actions, then the brake).
    pub len: [u32; K],
    /// `clearance[t][j]`: the round's filter's clearance of `states[t][j]`, computed by the
    /// SafeSampler's rollout from the state's [`Trig`] it already holds; read only by the
    /// checks of the same chunk, with the same filter (anything else recomputes).
    clearance: [[f32; K]; H],
}

// SAFETY: f32 arrays, ArmState (Zeroable) and bool (0 = false).
unsafe impl<const K: usize, const H: usize> Zeroable for Rollouts<K, H> {}

impl<const K: usize, const H: usize> Rollouts<K, H> {
    /// Empty storage (const, so it can initialise a `static`).
    pub const ZERO: Self = Self {
        states: [[ArmState { q: [0.0; 2], qd: [0.0; 2] }; K]; H],
        actions: [[[0.0; 2]; K]; H],
        first_raw: [[0.0; 2]; K],
        first_mean: [[0.0; 2]; K],
        primary: [false; K],
        accepted: [false; K],
        score: [0.0; K],
        stop: [StopBox { centre: [0.0; 2], half: [0.0; 2] }; K],
        len: [0; K],
        clearance: [[0.0; K]; H],
    };

    /// Predicted states ŝ_{t+1} … ŝ_{t+h} of candidate `j`.
    pub fn trajectory(&self, j: usize, h: usize) -> impl Iterator<Item = &ArmState> + '_ {
        self.states.iter().take(h).filter_map(move |row| row.get(j))
    }

    /// The first `h` predicted states of candidate `j` with their clearances (see
    /// `clearance`: only for the chunk the current round's rollout wrote).
    fn scored(&self, j: usize, h: usize) -> impl Iterator<Item = (&ArmState, f32)> + '_ {
        self.states
            .iter()
            .zip(&self.clearance)
            .take(h)
            .filter_map(move |(srow, crow)| Some((srow.get(j)?, *crow.get(j)?)))
    }

    /// Actions a_t … a_{t+h−1} of candidate `j`.
    pub fn action_sequence(&self, j: usize, h: usize) -> impl Iterator<Item = &Action> + '_ {
        self.actions.iter().take(h).filter_map(move |row| row.get(j))
    }
}

/// Seeds candidate `j` of a round: a distinct odd multiple keeps streams apart.
#[inline]
fn candidate_rng(round_seed: u64, j: usize) -> ControlRng {
    ControlRng::seed_from_u64(round_seed ^ (j as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// Rolls out the block of candidates `base .. base + LANES` over `h` steps. `propose` fills
/// the block's actions (clipped, raw, mean) from the block's current states and their
/// [`Trig`]s. Each predicted state's `Trig` is computed once and serves the dynamics, the
/// policy and, with a `filter`, the state's clearance for that filter's checks.
fn rollout_block<const K: usize, const H: usize, M: Model + ?Sized, F>(
    dynamics: &M,
    filter: Option<&SafetyFilter<'_>>,
    start: &ArmState,
    h: usize,
    base: usize,
    ws: &mut Rollouts<K, H>,
    mut propose: F,
) where
    F: FnMut(
        usize,
        &[ArmState; LANES],
        &[Trig; LANES],
        &mut [Action; LANES],
        &mut [Action; LANES],
        &mut [Action; LANES],
    ),
{
    let mut cur = [*start; LANES];
    let mut sc = [trig(start.q); LANES];
    let mut next = [ArmState::default(); LANES];
    let mut act = [[0.0f32; 2]; LANES];
    let mut raw = [[0.0f32; 2]; LANES];
    let mut mean = [[0.0f32; 2]; LANES];
    for t in 0..h {
        propose(t, &cur, &sc, &mut act, &mut raw, &mut mean);
        dynamics.predict_block_trig(&cur, &sc, &act, &mut next);
        // The next states' trig: the next step's inputs, and their clearances now.
        if t + 1 < h || filter.is_some() {
            sc = trig_block(&next);
        }
        if let (Some(srow), Some(arow)) = (ws.states.get_mut(t), ws.actions.get_mut(t)) {
            let dst = srow.iter_mut().zip(arow.iter_mut()).skip(base);
            for ((s, a), (n, x)) in dst.zip(next.iter().zip(&act)) {
                *s = *n;
                *a = *x;
            }
        }
        if let (Some(f), Some(crow)) = (filter, ws.clearance.get_mut(t)) {
            for (c, (n, sc)) in crow.iter_mut().skip(base).zip(next.iter().zip(&sc)) {
                *c = f.clearance_from(n.q, *sc);
            }
        }
        if t == 0 {
            let dst = ws.first_raw.iter_mut().zip(ws.first_mean.iter_mut()).skip(base);
            for ((r, m), (rv, mv)) in dst.zip(raw.iter().zip(&mean)) {
                *r = *rv;
                *m = *mv;
            }
        }
        cur = next;
    }
}

/// The documented fallback when no trajectory is safe: oppose the joint velocities,
/// `a = clip(−gain · q̇)`, to stop the arm as fast as the actuators allow. It is **not**
/// proven safe; it is what a controller does when it cannot prove anything better.
pub fn brake(state: &ArmState, gain: f32, bounds: &ActionBounds) -> Action {
    let a = [-gain * state.qd[0], -gain * state.qd[1]];
    // A NaN velocity clips to the lower bound; callers reject non-finite states before.
    let a = if state.is_finite() { a } else { [0.0, 0.0] };
    bounds.clip(a)
}

/// With the filter's plant-set shield on ([`SafetyFilter::with_shield`]), a certified
/// candidate `j` stays certified only if the shield admits its first action from `state`.
fn shield_first<const K: usize, const H: usize>(
    filter: &SafetyFilter<'_>,
    state: &ArmState,
    ws: &Rollouts<K, H>,
    j: usize,
    v: &mut Verdict,
    checks: &mut u32,
) {
    if !(v.safe && filter.shielded()) {
        return;
    }
    let first = ws.actions.first().and_then(|row| row.get(j)).copied();
    let mut c = 0u32;
    v.safe = first.is_some_and(|a| filter.admits_brake_tube(state, crate::plant::Law::Held(a), &mut c));
    *checks = checks.saturating_add(c);
}

/// How the SafeSampler spends its work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Evaluation {
    /// All K candidates per round, then a uniform choice among the safe ones.
    Full,
    /// [`LAZY_CHUNK`] candidates at a time, stop at the first chunk with a safe one.
    Lazy,
}

/// Settings of the [`SafeSampler`] (Alg. 2's hyperparameters that act per step).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SafeSamplerConfig {
    /// K: candidates per round.
    pub candidates: usize,
    /// H: prediction horizon.
    pub horizon: usize,
    /// N_r: resampling rounds after the first.
    pub resample_rounds: u32,
    /// δ.
    pub layer: BoundaryLayer,
    /// Motion-check resolution and budget.
    pub sweep: SweepConfig,
    /// Σ's standard deviations.
    pub std: PolicyStd,
    /// ρ: probability that a candidate is drawn from π_primary.
    pub rho: f32,
    /// Gain of the [`brake`] fallback.
    pub brake_gain: f32,
    /// Full or lazy evaluation.
    pub evaluation: Evaluation,
    /// Certify the real arm under these bounds, not only the prediction: curved motion
    /// between samples, and a stop box under the brake at the end of every plan (see
    /// [`crate::safety`]). `None` is the thesis' filter (the prediction's samples and the
    /// straight joint-space lines between them).
    pub plant: Option<PlantBounds>,
    /// With plant bounds: when no candidate of a round (a lazy chunk) is certified over the
    /// whole horizon, a candidate is still certified on its first m predicted states if the
    /// stop box of ŝ_{t+m} is clear (m tried from the longest certified prefix down, halving):
    /// its plan is those m actions, then the brake. From rest, say, a policy that would be
    /// too fast to stop at step H may still take its first steps. `false` is the thesis'
    /// filter: the whole horizon or nothing.
    pub brake_tail: bool,
}

/// What the sampler chose.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Chosen {
    /// Candidate index within its round.
    pub index: u32,
    /// Round it came from (0 = first sampling, then resampling rounds).
    pub round: u32,
    /// Safe candidates in the set it was chosen from (the round, or the lazy chunk).
    pub safe_candidates: u32,
    /// Drawn from π_primary.
    pub from_primary: bool,
    /// Unclipped Gaussian draw of the first action.
    pub raw: Action,
    /// Policy mean at s_t.
    pub mean: Action,
    /// Minimum predicted clearance of the chosen trajectory (over f_θ* and, with
    /// [`SafeSampler::step_ensemble`], every member; over its certified states).
    pub min_clearance: f32,
    /// Predicted states its certificate covers: H, or fewer with the brake tail.
    pub plan_len: u32,
}

/// Outcome of a control step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Status {
    /// A trajectory passed G(τ) = 0; its first action is applied.
    Safe(Chosen),
    /// No candidate of any round passed: the action is the [`brake`] fallback. The trainer
    /// ends the episode here ("learning from failure").
    NoSafeTrajectory,
}

/// Counters of one control step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Telemetry {
    /// Candidates rolled out.
    pub candidates: u32,
    /// Candidates the filter rejected.
    pub rejected: u32,
    /// Rounds used (1 = no resampling).
    pub rounds: u32,
    /// Largest minimum predicted clearance over all candidates (how close to feasible).
    pub best_min_clearance: f32,
    /// Clearance evaluations spent by the filter beyond the predicted states.
    pub sweep_checks: u32,
    /// The step's candidate budget ran out (deployed mode's deadline).
    pub budget_spent: bool,
}

/// An action and why.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Decision {
    /// Apply this; always finite and inside the actuator range.
    pub action: Action,
    /// Safe (with the choice) or the fallback.
    pub status: Status,
    /// Counters.
    pub telemetry: Telemetry,
}

/// HCMPC's safe sampling step (Alg. 2, lines 6-23).
#[derive(Clone, Copy, Debug)]
pub struct SafeSampler {
    config: SafeSamplerConfig,
}

fn check_extent<const K: usize, const H: usize>(k: usize, h: usize) -> Result<(), ConfigError> {
    if k == 0 || k > K {
        return Err(ConfigError::Candidates);
    }
    if h == 0 || h > H {
        return Err(ConfigError::Horizon);
    }
    Ok(())
}

/// The checks both planners' constructors share: K, H > 0, brake gain finite ≥ 0.
fn check_common(k: usize, h: usize, brake_gain: f32) -> Result<(), ConfigError> {
    if k == 0 {
        return Err(ConfigError::Candidates);
    }
    if h == 0 {
        return Err(ConfigError::Horizon);
    }
    if !(brake_gain.is_finite() && brake_gain >= 0.0) {
        return Err(ConfigError::BrakeGain);
    }
    Ok(())
}

/// Replays the action sequences of the accepted candidates `0 .. n` through `member` and
/// re-checks them: a candidate stays accepted only if it is safe there too; its score becomes
/// the smaller minimum clearance. Returns the bisection checks spent.
fn check_member<const K: usize, const H: usize, D: Model + ?Sized>(
    member: &D,
    filter: &SafetyFilter<'_>,
    start: &ArmState,
    n: usize,
    h: usize,
    ws: &mut Rollouts<K, H>,
) -> u32 {
    let mut checks = 0u32;
    // path[t][l]: lane l's state after step t under the member; rows 0..h are rewritten for
    // every block, so one buffer serves them all.
    let mut path = [[ArmState::default(); LANES]; H];
    for base in (0..n).step_by(LANES) {
        let live = ws.accepted.iter().skip(base).take(LANES.min(n - base)).any(|a| *a);
        if !live {
            continue;
        }
        let mut cur = [*start; LANES];
        let mut act = [[0.0f32; 2]; LANES];
        for (t, dst) in path.iter_mut().enumerate().take(h) {
            if let Some(row) = ws.actions.get(t) {
                for (a, src) in act.iter_mut().zip(row.iter().skip(base)) {
                    *a = *src;
                }
            }
            member.predict_block(&cur, &act, dst);
            cur = *dst;
        }
        for l in 0..LANES.min(n - base) {
            let j = base + l;
            if !ws.accepted.get(j).copied().unwrap_or(false) {
                continue;
            }
            let v = filter.check(start, path.iter().take(h).filter_map(|row| row.get(l)));
            checks = checks.saturating_add(v.sweep_checks);
            if let (Some(acc), Some(score)) = (ws.accepted.get_mut(j), ws.score.get_mut(j)) {
                *acc = v.safe;
                *score = min_nan(*score, v.min_clearance);
            }
        }
    }
    checks
}

impl SafeSampler {
    /// Checked: ρ in [0, 1], brake gain finite ≥ 0 (and certifiable under the plant bounds,
    /// when given), sweep tolerance > 0, K and H > 0.
    pub fn new(config: SafeSamplerConfig) -> Result<Self, ConfigError> {
        check_common(config.candidates, config.horizon, config.brake_gain)?;
        if !(0.0..=1.0).contains(&config.rho) {
            return Err(ConfigError::ExplorationProbability);
        }
        if !(config.sweep.tolerance.is_finite() && config.sweep.tolerance > 0.0) {
            return Err(ConfigError::SweepTolerance);
        }
        if let Some(p) = config.plant {
            p.check_brake(config.brake_gain)?;
        }
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &SafeSamplerConfig {
        &self.config
    }

    /// Changes ρ (the trainer decays it every iteration).
    pub fn set_rho(&mut self, rho: f32) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&rho) {
            return Err(ConfigError::ExplorationProbability);
        }
        self.config.rho = rho;
        Ok(())
    }

    /// One control step from the measured `state`. `primary` is π_primary (ignored when ρ =
    /// 0 or `None`). `ws` must hold at least K candidates over H steps.
    #[allow(clippy::too_many_arguments)]
    pub fn step<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        R: Rng + ?Sized,
    >(
        &self,
        controller: &Controller<O, H1, H2, P1, P2>,
        primary: Option<&GaussianPolicy<O, P1, P2>>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Decision, StepError> {
        self.step_ensemble(controller, &[], primary, state, task, rng, ws)
    }

    /// [`step`](Self::step) with a trajectory safe only if it is safe under the controller's
    /// f_θ* and under every model of `members` (see the module's "Ensembles"). Costs one
    /// open-loop rollout per member and surviving candidate, and a stack buffer of
    /// `H · LANES` states.
    #[allow(clippy::too_many_arguments)]
    pub fn step_ensemble<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        R: Rng + ?Sized,
    >(
        &self,
        controller: &Controller<O, H1, H2, P1, P2>,
        members: &[&LearnedDynamics<H1, H2>],
        primary: Option<&GaussianPolicy<O, P1, P2>>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Decision, StepError> {
        self.step_model(&controller.dynamics, controller, members, primary, state, task, rng, ws)
    }

    /// [`step_ensemble`](Self::step_ensemble) with the candidates rolled out through `model`
    /// instead of the controller's own f_θ* (the policy, geometry and actuator range stay
    /// the controller's): e.g. the simulator's exact one-step map as a perfect model.
    #[allow(clippy::too_many_arguments)]
    pub fn step_model<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        D: Model,
        R: Rng + ?Sized,
    >(
        &self,
        model: &M,
        controller: &Controller<O, H1, H2, P1, P2>,
        members: &[&D],
        primary: Option<&GaussianPolicy<O, P1, P2>>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Decision, StepError> {
        self.step_with(model, &controller.policy, controller, members, primary, state, task, rng, ws)
    }

    /// [`step_model`](Self::step_model) with the candidates drawn around `policy`'s mean
    /// instead of the controller's μ_φ (e.g. μ_φ in int16, [`crate::qpolicy`]); Σ, the
    /// geometry and the actuator range stay the controller's, π_primary (ρ) stays f32.
    #[allow(clippy::too_many_arguments)]
    pub fn step_with<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        P: MeanPolicy + ?Sized,
        D: Model,
        R: Rng + ?Sized,
    >(
        &self,
        model: &M,
        policy: &P,
        controller: &Controller<O, H1, H2, P1, P2>,
        members: &[&D],
        primary: Option<&GaussianPolicy<O, P1, P2>>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<Decision, StepError> {
        let state = self.admit::<K, H, _>(model, members, state, task)?;
        let filter = self.filter(controller, task, self.config.layer)?;
        let primary = if self.config.rho > 0.0 { primary } else { None };
        let run = Run { mean_first: false, budget: u32::MAX, probe: false, checks: u32::MAX };
        Ok(self.run(model, policy, controller, members, primary, &state, task, rng, ws, &filter, &run).0)
    }

    /// The input checks every step makes; the state comes back with its angles reduced.
    pub(crate) fn admit<const K: usize, const H: usize, D: Model>(
        &self,
        model: &(impl Model + ?Sized),
        members: &[&D],
        state: &ArmState,
        task: &Task<'_>,
    ) -> Result<ArmState, StepError> {
        check_extent::<K, H>(self.config.candidates, self.config.horizon)?;
        if !state.is_finite() {
            return Err(StepError::NonFiniteState);
        }
        crate::arm::check_state(state)?;
        crate::arm::check_goal(task.goal)?;
        // A model's bad weights would only ever reject; refusing them says why.
        if !model.is_valid() || members.iter().any(|m| !m.is_valid()) {
            return Err(StepError::Config(ConfigError::Weights));
        }
        Ok(state.wrapped())
    }

    /// The filter of one step, with this sampler's plant bounds when it has them.
    pub(crate) fn filter<
        't,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
    >(
        &self,
        controller: &Controller<O, H1, H2, P1, P2>,
        task: &Task<'t>,
        layer: BoundaryLayer,
    ) -> Result<SafetyFilter<'t>, ConfigError> {
        let f = SafetyFilter::new(controller.geometry, task.obstacles, layer, self.config.sweep)?;
        match self.config.plant {
            Some(p) => f.with_plant(p, self.config.brake_gain),
            None => Ok(f),
        }
    }

    /// The sampling rounds of one step (Alg. 2, lines 6-23). Returns the decision and the
    /// workspace slot of the chosen candidate (its whole plan is there).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn run<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        P: MeanPolicy + ?Sized,
        D: Model,
        R: Rng + ?Sized,
    >(
        &self,
        model: &M,
        policy: &P,
        controller: &Controller<O, H1, H2, P1, P2>,
        members: &[&D],
        primary: Option<&GaussianPolicy<O, P1, P2>>,
        state: &ArmState,
        task: &Task<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
        filter: &SafetyFilter<'_>,
        opts: &Run,
    ) -> (Decision, Option<usize>) {
        let cfg = &self.config;
        let (k, h) = (cfg.candidates, cfg.horizon);
        let mut tel = Telemetry { best_min_clearance: f32::NEG_INFINITY, ..Telemetry::default() };

        let chunk = match cfg.evaluation {
            Evaluation::Full => k,
            Evaluation::Lazy => LAZY_CHUNK.min(k),
        };
        // Lazy: the round's K candidates are consumed chunk by chunk; a chunk lives in the
        // workspace slots [0, chunk).
        let chunks_per_round = k.div_ceil(chunk.max(1));
        let mut tail_budget = cfg.sweep.max_checks.saturating_mul(TAIL_BUDGET_CHUNKS);
        // The step's check budget, spent candidate by candidate.
        let mut checks_left = opts.checks;
        // The probe's verdict when it refused the mean: lane 0 of the first chunk is the same
        // trajectory, so it is not checked (and paid for) twice.
        let mut probed = None;
        for round in 0..=cfg.resample_rounds {
            tel.rounds = round + 1;
            let round_seed = rng.next_u64();
            // Deployed: the mean alone first. Its candidate is lane 0 of the first chunk, so
            // if it is certified the chunk would choose it too (the same bits: single and
            // block kernels agree, and the round's seed is drawn either way); if not, the
            // chunk runs as it always did, the probe uncharged to the budget.
            let plain = primary.is_none() && members.is_empty();
            if opts.mean_first
                && opts.probe
                && round == 0
                && plain
                && opts.budget > 0
                && let Some(d) = self.probe_mean(
                    model,
                    policy,
                    controller,
                    state,
                    task,
                    ws,
                    filter,
                    &mut tel,
                    &mut checks_left,
                    &mut probed,
                )
            {
                return (d, Some(0));
            }
            for c in 0..chunks_per_round {
                let first = c * chunk;
                let n = chunk.min(k - first);
                // The deadline: never start a chunk the budget cannot pay for in full.
                if tel.candidates.saturating_add(n as u32) > opts.budget {
                    tel.budget_spent = true;
                    return (self.fallback(controller, state, tel), None);
                }
                let mean_lane = if opts.mean_first && round == 0 && first == 0 { Some(0) } else { None };
                self.generate(
                    model, policy, controller, primary, filter, state, task, round_seed, first, n, h,
                    mean_lane, ws,
                );
                for j in 0..n {
                    let reuse = if j == 0 && mean_lane.is_some() { probed.take() } else { None };
                    let v = match reuse {
                        Some(v) => v,
                        None => {
                            let mut v = filter.check_scored_within(state, ws.scored(j, h), checks_left);
                            checks_left = checks_left.saturating_sub(v.sweep_checks);
                            tel.sweep_checks = tel.sweep_checks.saturating_add(v.sweep_checks);
                            shield_first(filter, state, ws, j, &mut v, &mut tel.sweep_checks);
                            v
                        }
                    };
                    if let (Some(acc), Some(score), Some(stop), Some(len)) =
                        (ws.accepted.get_mut(j), ws.score.get_mut(j), ws.stop.get_mut(j), ws.len.get_mut(j))
                    {
                        *acc = v.safe;
                        *score = v.min_clearance;
                        *stop = v.stop;
                        // Safe: the plan's length; not: the certified prefix, for the tail.
                        *len = if v.safe { h as u32 } else { v.passed };
                    }
                    // Deployed: the lowest certified index is chosen, the rest need no check.
                    if opts.mean_first && v.safe {
                        for acc in ws.accepted.iter_mut().take(n).skip(j + 1) {
                            *acc = false;
                        }
                        for score in ws.score.iter_mut().take(n).skip(j + 1) {
                            *score = f32::NEG_INFINITY;
                        }
                        break;
                    }
                }
                for m in members {
                    tel.sweep_checks =
                        tel.sweep_checks.saturating_add(check_member(*m, filter, state, n, h, ws));
                }
                let mut safe = 0u32;
                for (acc, score) in ws.accepted.iter().zip(&ws.score).take(n) {
                    if *score > tel.best_min_clearance {
                        tel.best_min_clearance = *score;
                    }
                    safe += *acc as u32;
                }
                // A cut plan is certified only by the stop box under the plant bounds (without
                // them `check` has no brake after the plan to speak for).
                // The tails' checks come out of the step's check budget too.
                if safe == 0 && cfg.brake_tail && cfg.plant.is_some() && members.is_empty() {
                    let mut tb = tail_budget.min(checks_left);
                    let before = (tb, tel.sweep_checks);
                    safe = brake_tails(
                        filter,
                        state,
                        ws,
                        n,
                        checks_left,
                        opts.mean_first,
                        &mut tb,
                        &mut tel.sweep_checks,
                    );
                    tail_budget = tail_budget.saturating_sub(before.0.saturating_sub(tb));
                    checks_left = checks_left.saturating_sub(tel.sweep_checks.saturating_sub(before.1));
                }
                tel.candidates = tel.candidates.saturating_add(n as u32);
                tel.rejected = tel.rejected.saturating_add(n as u32 - safe);
                if safe == 0 {
                    continue;
                }
                let pick = if opts.mean_first { 0 } else { below(rng, safe) };
                let slot = ws.accepted.iter().take(n).enumerate().filter(|(_, a)| **a).nth(pick as usize);
                let Some((j, _)) = slot else { continue };
                let Some(d) =
                    chosen_decision(ws, j, (first + j) as u32, round, safe, &controller.bounds, tel)
                else {
                    continue;
                };
                return (d, Some(j));
            }
        }
        tel.budget_spent = tel.candidates >= opts.budget;
        (self.fallback(controller, state, tel), None)
    }

    /// Candidate 0 of the deployed mode (the policy mean's closed-loop rollout) alone,
    /// through the single-state kernels, into workspace slot 0, and its check. `Some` with
    /// the decision when it is certified (one candidate spent); `None` leaves `tel`'s
    /// counts as they were (its sweep checks are kept: they were done) and, when the check
    /// refused the mean, its verdict in `refused` (for lane 0 of the first chunk). The check
    /// may spend at most `checks_left`, which it reduces.
    #[allow(clippy::too_many_arguments)]
    fn probe_mean<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        P: MeanPolicy + ?Sized,
    >(
        &self,
        model: &M,
        policy: &P,
        controller: &Controller<O, H1, H2, P1, P2>,
        state: &ArmState,
        task: &Task<'_>,
        ws: &mut Rollouts<K, H>,
        filter: &SafetyFilter<'_>,
        tel: &mut Telemetry,
        checks_left: &mut u32,
        refused: &mut Option<Verdict>,
    ) -> Option<Decision> {
        let h = self.config.horizon;
        let g = controller.geometry;
        let mut cur = *state;
        let mut first_mean = None;
        for t in 0..h {
            let mu = policy.mean_action(&g, &cur, task);
            let a = controller.bounds.clip(mu);
            cur = model.predict(&cur, &a);
            let (Some(srow), Some(arow)) = (ws.states.get_mut(t), ws.actions.get_mut(t)) else { return None };
            let (Some(s), Some(x)) = (srow.first_mut(), arow.first_mut()) else { return None };
            (*s, *x) = (cur, a);
            first_mean = first_mean.or(Some(mu));
        }
        let mu = first_mean?;
        let mut v = filter.check_within(state, ws.trajectory(0, h), *checks_left);
        *checks_left = checks_left.saturating_sub(v.sweep_checks);
        tel.sweep_checks = tel.sweep_checks.saturating_add(v.sweep_checks);
        shield_first(filter, state, ws, 0, &mut v, &mut tel.sweep_checks);
        if !v.safe {
            *refused = Some(v);
            return None;
        }
        let (Some(raw), Some(mean), Some(prim), Some(acc), Some(score), Some(stop)) = (
            ws.first_raw.first_mut(),
            ws.first_mean.first_mut(),
            ws.primary.first_mut(),
            ws.accepted.first_mut(),
            ws.score.first_mut(),
            ws.stop.first_mut(),
        ) else {
            return None;
        };
        (*raw, *mean, *prim, *acc, *score, *stop) = (mu, mu, false, true, v.min_clearance, v.stop);
        if let Some(len) = ws.len.first_mut() {
            *len = h as u32;
        }
        tel.candidates = 1;
        tel.best_min_clearance = v.min_clearance;
        chosen_decision(ws, 0, 0, 0, 1, &controller.bounds, *tel)
    }

    fn fallback<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
        &self,
        controller: &Controller<O, H1, H2, P1, P2>,
        state: &ArmState,
        telemetry: Telemetry,
    ) -> Decision {
        Decision {
            action: brake(state, self.config.brake_gain, &controller.bounds),
            status: Status::NoSafeTrajectory,
            telemetry,
        }
    }

    /// Rolls out candidates `first .. first + n` of a round into workspace slots `0 .. n`.
    /// Candidate `mean_lane` (deployed mode's candidate 0) follows the policy mean.
    #[allow(clippy::too_many_arguments)]
    fn generate<
        const K: usize,
        const H: usize,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
        M: Model + ?Sized,
        P: MeanPolicy + ?Sized,
    >(
        &self,
        model: &M,
        policy: &P,
        controller: &Controller<O, H1, H2, P1, P2>,
        primary: Option<&GaussianPolicy<O, P1, P2>>,
        filter: &SafetyFilter<'_>,
        state: &ArmState,
        task: &Task<'_>,
        round_seed: u64,
        first: usize,
        n: usize,
        h: usize,
        mean_lane: Option<usize>,
        ws: &mut Rollouts<K, H>,
    ) {
        let cfg = &self.config;
        let g = controller.geometry;
        for base in (0..n).step_by(LANES) {
            let mut rngs: [ControlRng; LANES] =
                core::array::from_fn(|l| candidate_rng(round_seed, first + base + l));
            let prim: [bool; LANES] = match primary {
                Some(_) => core::array::from_fn(|l| rngs.get_mut(l).is_some_and(|r| bernoulli(r, cfg.rho))),
                None => [false; LANES],
            };
            for (dst, p) in ws.primary.iter_mut().skip(base).zip(&prim) {
                *dst = *p;
            }
            let (any_p, any_main) = (prim.iter().any(|p| *p), prim.iter().any(|p| !*p));
            let mut m_main = [[0.0f32; 2]; LANES];
            let mut m_prim = [[0.0f32; 2]; LANES];
            rollout_block(model, Some(filter), state, h, base, ws, |_, cur, sc, act, raw, mean| {
                if any_main {
                    policy.mean_block_trig(&g, cur, sc, task, &mut m_main);
                }
                if let (true, Some(p)) = (any_p, primary) {
                    GaussianPolicy::mean_block_trig(p, &g, cur, sc, task, &mut m_prim);
                }
                // Every lane draws its pair from its own stream, but the mean's lane.
                let draw: [bool; LANES] = core::array::from_fn(|l| mean_lane != Some(first + base + l));
                let xi = normal_pairs(&mut rngs, &draw);
                for l in 0..LANES {
                    let (Some(a), Some(rw), Some(mn), Some(xi)) =
                        (act.get_mut(l), raw.get_mut(l), mean.get_mut(l), xi.get(l))
                    else {
                        continue;
                    };
                    let p = prim.get(l).copied().unwrap_or(false);
                    let mu = if p { m_prim.get(l) } else { m_main.get(l) }.copied().unwrap_or([0.0; 2]);
                    if mean_lane == Some(first + base + l) {
                        *a = controller.bounds.clip(mu);
                        *rw = mu;
                    } else {
                        (*a, *rw) = gaussian_from(*xi, mu, &cfg.std, &controller.bounds);
                    }
                    *mn = mu;
                }
            });
        }
    }
}

/// The decision for the certified candidate in workspace slot `j` (candidate `index` of
/// `round`, one of `safe`): its first action, clipped (belt and braces: never a non-finite
/// or out-of-range action), and what the slot recorded of it. One place for both the
/// chunks and the deployed mode's mean probe.
fn chosen_decision<const K: usize, const H: usize>(
    ws: &Rollouts<K, H>,
    j: usize,
    index: u32,
    round: u32,
    safe: u32,
    bounds: &ActionBounds,
    telemetry: Telemetry,
) -> Option<Decision> {
    let (Some(action), Some(raw), Some(mean), Some(from_primary), Some(min_clearance), Some(plan_len)) = (
        ws.actions.first().and_then(|row| row.get(j)).copied(),
        ws.first_raw.get(j).copied(),
        ws.first_mean.get(j).copied(),
        ws.primary.get(j).copied(),
        ws.score.get(j).copied(),
        ws.len.get(j).copied(),
    ) else {
        return None;
    };
    let chosen =
        Chosen { index, round, safe_candidates: safe, from_primary, raw, mean, min_clearance, plan_len };
    Some(Decision { action: bounds.clip(action), status: Status::Safe(chosen), telemetry })
}

/// The brake-tail pass over workspace slots `0 .. n`, none of which is certified over the
/// whole horizon: slot j's `len` holds its certified prefix p; m = p, p/2, … 1 is tried until
/// [`SafetyFilter::check`] over its first m states passes (the same check, from the same
/// state, as any plan of m states: its stop box is that of ŝ_{t+m}, one trajectory's check
/// budget covers the motions and the box, so the supervisor's re-checks of the remainder ask
/// what this one asked). A slot that passes is accepted with `len = m` and that verdict's box
/// and minimum clearance. With `first_only` (the deployed mode: the lowest certified index is
/// chosen) the pass stops at the first. Measured on seeds 3 and 5, that beat taking the
/// longest tail (which would prefer a candidate that goes around the obstacle over the mean
/// cut short in front of it).
///
/// `budget` is what is left of the step's tail work ([`TAIL_BUDGET_CHUNKS`] trajectories'
/// worth of checks, at most what the step's check budget has left; a try costs its checks
/// and its m clearance evaluations): a try it cannot pay for in full is not started, so the
/// deployed step's worst case grows by a bounded amount. Each try may spend at most `limit`
/// checks. Returns the accepted.
#[allow(clippy::too_many_arguments)]
fn brake_tails<const K: usize, const H: usize>(
    filter: &SafetyFilter<'_>,
    state: &ArmState,
    ws: &mut Rollouts<K, H>,
    n: usize,
    limit: u32,
    first_only: bool,
    budget: &mut u32,
    checks: &mut u32,
) -> u32 {
    let per_try = filter.sweep().max_checks.min(limit);
    let mut safe = 0u32;
    for j in 0..n {
        let p = ws.len.get(j).copied().unwrap_or(0) as usize;
        if let Some(len) = ws.len.get_mut(j) {
            *len = 0;
        }
        let mut m = p;
        while m >= 1 && *budget >= per_try.saturating_add(m as u32) {
            let v = filter.check_scored_within(state, ws.scored(j, m), limit);
            *budget = budget.saturating_sub(v.sweep_checks.saturating_add(m as u32));
            *checks = checks.saturating_add(v.sweep_checks);
            if v.safe {
                if let (Some(acc), Some(sc), Some(stop), Some(len)) =
                    (ws.accepted.get_mut(j), ws.score.get_mut(j), ws.stop.get_mut(j), ws.len.get_mut(j))
                {
                    (*acc, *sc, *stop, *len) = (true, v.min_clearance, v.stop, m as u32);
                    safe += 1;
                }
                break;
            }
            m /= 2;
        }
        if first_only && safe > 0 {
            break;
        }
    }
    safe
}

/// How one step's rounds run: the training mode ([`SafeSampler::step`]) or the deployed one
/// ([`crate::supervisor`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Run {
    /// Candidate 0 of the first round follows the policy mean; the lowest certified index is
    /// chosen (not a uniform pick).
    pub mean_first: bool,
    /// Candidates the step may roll out; a chunk that would exceed it is not started.
    pub budget: u32,
    /// With `mean_first`: roll the mean out alone first ([`SafeSampler::probe_mean`]). The
    /// decision is the same with or without; tests turn it off to compare.
    pub probe: bool,
    /// Extra filter checks the step's candidates may spend together (the probe's and the
    /// brake tails' included; not an ensemble's members', which the deployed mode has none
    /// of): each candidate's check may use at most what is left, so a candidate the rest
    /// cannot pay for is refused (`u32::MAX`: each has only the sweep's own budget).
    pub checks: u32,
}

/// C(τ) = Σ_{t'} c(ŝ_{t'+1}, a_{t'}): a cost per predicted step.
pub trait TrajectoryCost {
    /// Cost of reaching `next` with action `a`.
    fn stage(&self, next: &ArmState, a: &Action) -> f32;
}

/// The reaching cost: fingertip-goal distance of every predicted state, plus an optional
/// control cost `w·|a|²` (Reacher's own reward terms, as a cost).
#[derive(Clone, Copy, Debug)]
pub struct ReacherCost {
    geometry: crate::arm::ArmGeometry,
    goal: crate::arm::Point,
    control_weight: f32,
}

impl ReacherCost {
    /// Checked: a goal [`check_goal`](crate::arm::check_goal) accepts (finite, within 1 km), a
    /// finite weight.
    pub fn new(
        geometry: crate::arm::ArmGeometry,
        goal: crate::arm::Point,
        control_weight: f32,
    ) -> Result<Self, StepError> {
        crate::arm::check_goal(goal)?;
        if !control_weight.is_finite() {
            return Err(StepError::Config(ConfigError::Cost));
        }
        Ok(Self { geometry, goal, control_weight })
    }
}

impl TrajectoryCost for ReacherCost {
    #[inline]
    fn stage(&self, next: &ArmState, a: &Action) -> f32 {
        let tip = self.geometry.fingertip(next.q);
        let d = libm::hypotf(tip[0] - self.goal[0], tip[1] - self.goal[1]);
        d + self.control_weight * (a[0] * a[0] + a[1] * a[1])
    }
}

/// Rolls out K uniform random action sequences (π_RAND) through `dynamics` and scores each
/// by C(τ): `accepted[j]` = finite cost and states, `score[j]` = the cost. Returns the
/// cheapest finite one.
#[allow(clippy::too_many_arguments)]
fn shoot<const K: usize, const H: usize, M: Model + ?Sized, C: TrajectoryCost, R: Rng + ?Sized>(
    dynamics: &M,
    bounds: &ActionBounds,
    cost: &C,
    state: &ArmState,
    k: usize,
    h: usize,
    rng: &mut R,
    ws: &mut Rollouts<K, H>,
) -> Option<(usize, f32)> {
    let round_seed = rng.next_u64();
    for base in (0..k).step_by(LANES) {
        let mut rngs: [ControlRng; LANES] = core::array::from_fn(|l| candidate_rng(round_seed, base + l));
        rollout_block(dynamics, None, state, h, base, ws, |_, _, _, act, raw, mean| {
            for ((a, r), (rw, mn)) in
                act.iter_mut().zip(rngs.iter_mut()).zip(raw.iter_mut().zip(mean.iter_mut()))
            {
                *a = bounds.sample_uniform(r);
                *rw = *a;
                *mn = [0.0; 2];
            }
        });
    }
    let mut best: Option<(usize, f32)> = None;
    for j in 0..k {
        let mut c = 0.0f32;
        for (s, a) in ws.trajectory(j, h).zip(ws.action_sequence(j, h)) {
            c += cost.stage(s, a);
        }
        let finite = c.is_finite() && ws.trajectory(j, h).all(|s| s.is_finite());
        if let (Some(acc), Some(score)) = (ws.accepted.get_mut(j), ws.score.get_mut(j)) {
            *acc = finite;
            *score = c;
        }
        if finite && best.is_none_or(|(_, b)| c < b) {
            best = Some((j, c));
        }
    }
    best
}

/// Settings of [`SafeShooting`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SafeShootingConfig {
    /// K: candidate action sequences.
    pub candidates: usize,
    /// H.
    pub horizon: usize,
    /// Gain of the [`brake`] fallback when no candidate is certified.
    pub brake_gain: f32,
}

/// Outcome of a safe-shooting step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SafeShootingDecision {
    /// First action of the cheapest certified sequence (or the brake fallback).
    pub action: Action,
    /// Index of that sequence; `None` when none was certified.
    pub best: Option<u32>,
    /// Its cost C(τ) (∞ without one).
    pub cost: f32,
    /// Its minimum predicted clearance (−∞ without one).
    pub min_clearance: f32,
    /// Sequences the filter checked and refused (cheaper than the chosen one).
    pub rejected: u32,
    /// Clearance evaluations the filter spent beyond the predicted states.
    pub sweep_checks: u32,
}

/// Safe MPC: random shooting (eq. 2.6-2.7) that applies the cheapest **certified**
/// sequence. The K sequences are scored by cost, then checked by the filter cheapest first
/// until one passes, so the filter runs on few candidates when the cheap ones are safe.
#[derive(Clone, Copy, Debug)]
pub struct SafeShooting {
    config: SafeShootingConfig,
}

impl SafeShooting {
    /// Checked: K, H > 0, brake gain finite ≥ 0.
    pub fn new(config: SafeShootingConfig) -> Result<Self, ConfigError> {
        check_common(config.candidates, config.horizon, config.brake_gain)?;
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &SafeShootingConfig {
        &self.config
    }

    /// One safe-MPC step from the measured `state` through `dynamics`, against `filter`
    /// (its obstacles, layer and, when it has them, plant bounds).
    #[allow(clippy::too_many_arguments)]
    pub fn step<const K: usize, const H: usize, M: Model + ?Sized, C: TrajectoryCost, R: Rng + ?Sized>(
        &self,
        dynamics: &M,
        bounds: &ActionBounds,
        cost: &C,
        state: &ArmState,
        filter: &SafetyFilter<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<SafeShootingDecision, StepError> {
        check_extent::<K, H>(self.config.candidates, self.config.horizon)?;
        if !state.is_finite() {
            return Err(StepError::NonFiniteState);
        }
        if !dynamics.is_valid() {
            return Err(StepError::Config(ConfigError::Weights));
        }
        Ok(self.run(dynamics, bounds, cost, &state.wrapped(), filter, rng, ws, u32::MAX))
    }

    /// [`step`](Self::step) after its input checks; the candidates' checks together spend at
    /// most `checks` beyond the predicted states (the deployed mode's step-wide budget).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn run<
        const K: usize,
        const H: usize,
        M: Model + ?Sized,
        C: TrajectoryCost,
        R: Rng + ?Sized,
    >(
        &self,
        dynamics: &M,
        bounds: &ActionBounds,
        cost: &C,
        state: &ArmState,
        filter: &SafetyFilter<'_>,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
        checks: u32,
    ) -> SafeShootingDecision {
        let (k, h) = (self.config.candidates, self.config.horizon);
        let mut checks_left = checks;
        let mut d = SafeShootingDecision {
            action: brake(state, self.config.brake_gain, bounds),
            best: None,
            cost: f32::INFINITY,
            min_clearance: f32::NEG_INFINITY,
            rejected: 0,
            sweep_checks: 0,
        };
        if shoot(dynamics, bounds, cost, state, k, h, rng, ws).is_none() {
            return d;
        }
        // Cheapest unchecked first: `accepted` marks the finite, not yet refused ones.
        loop {
            let mut pick: Option<(usize, f32)> = None;
            for (j, (acc, c)) in ws.accepted.iter().zip(&ws.score).take(k).enumerate() {
                if *acc && pick.is_none_or(|(_, b)| *c < b) {
                    pick = Some((j, *c));
                }
            }
            let Some((j, c)) = pick else { return d };
            let mut v = filter.check_within(state, ws.trajectory(j, h), checks_left);
            checks_left = checks_left.saturating_sub(v.sweep_checks);
            d.sweep_checks = d.sweep_checks.saturating_add(v.sweep_checks);
            shield_first(filter, state, ws, j, &mut v, &mut d.sweep_checks);
            if let Some(stop) = ws.stop.get_mut(j) {
                *stop = v.stop;
            }
            if v.safe {
                let first = ws.actions.first().and_then(|row| row.get(j)).copied();
                if let Some(len) = ws.len.get_mut(j) {
                    *len = h as u32;
                }
                if let Some(a) = first {
                    d.action = bounds.clip(a);
                    d.best = Some(j as u32);
                    d.cost = c;
                    d.min_clearance = v.min_clearance;
                    // Leave only the chosen one marked.
                    for (i, acc) in ws.accepted.iter_mut().take(k).enumerate() {
                        *acc = i == j;
                    }
                    return d;
                }
            }
            if let Some(acc) = ws.accepted.get_mut(j) {
                *acc = false;
            }
            d.rejected += 1;
        }
    }
}

/// Settings of [`RandomShooting`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RandomShootingConfig {
    /// K (the thesis' N): candidate action sequences.
    pub candidates: usize,
    /// H.
    pub horizon: usize,
    /// Gain of the [`brake`] fallback when no candidate has a finite cost.
    pub brake_gain: f32,
}

/// Outcome of a random-shooting step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ShootingDecision {
    /// First action of the cheapest sequence (or the brake fallback).
    pub action: Action,
    /// Index of the cheapest candidate; `None` when no cost was finite.
    pub best: Option<u32>,
    /// Its cost C(τ).
    pub cost: f32,
}

/// Stage 1's MPC: random shooting (eq. 2.6-2.7).
#[derive(Clone, Copy, Debug)]
pub struct RandomShooting {
    config: RandomShootingConfig,
}

impl RandomShooting {
    /// Checked: K, H > 0, brake gain finite ≥ 0.
    pub fn new(config: RandomShootingConfig) -> Result<Self, ConfigError> {
        check_common(config.candidates, config.horizon, config.brake_gain)?;
        Ok(Self { config })
    }

    /// One MPC step: argmin over K sequences of C(τ), first action.
    pub fn step<
        const K: usize,
        const H: usize,
        const H1: usize,
        const H2: usize,
        C: TrajectoryCost,
        R: Rng + ?Sized,
    >(
        &self,
        dynamics: &LearnedDynamics<H1, H2>,
        bounds: &ActionBounds,
        cost: &C,
        state: &ArmState,
        rng: &mut R,
        ws: &mut Rollouts<K, H>,
    ) -> Result<ShootingDecision, StepError> {
        let (k, h) = (self.config.candidates, self.config.horizon);
        check_extent::<K, H>(k, h)?;
        if !state.is_finite() {
            return Err(StepError::NonFiniteState);
        }
        let best = shoot(dynamics, bounds, cost, state, k, h, rng, ws);
        let first = best.and_then(|(j, c)| ws.actions.first().and_then(|row| row.get(j)).map(|a| (j, c, *a)));
        Ok(match first {
            Some((j, c, a)) => ShootingDecision { action: bounds.clip(a), best: Some(j as u32), cost: c },
            None => ShootingDecision {
                action: brake(state, self.config.brake_gain, bounds),
                best: None,
                cost: f32::INFINITY,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::Obstacle;
    use crate::mlp::Activation;
    use crate::norm::Normalizer;
    use crate::policy::ObservationKind;

    type Small = Controller<13, 16, 16, 16, 16>;

    /// Random tanh nets for both the dynamics (small deltas: a smooth, made-up arm) and the
    /// policy, on Reacher's geometry and actuator range.
    fn small(seed: u64) -> Small {
        let mut c = Small::ZERO;
        let mut rng = ControlRng::seed_from_u64(seed);
        let mut u = |s: f32| ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * s;
        let d = &mut c.dynamics;
        d.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).unwrap();
        d.delta = Normalizer::new([0.0; 4], [0.05, 0.05, 1.0, 1.0], 1e-8).unwrap();
        d.net.hidden = Activation::Tanh;
        d.net.l1.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
        d.net.l2.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
        d.net.l3.weight.iter_mut().flatten().for_each(|w| *w = u(0.5));
        let p = &mut c.policy;
        p.obs = ObservationKind::Reacher13;
        p.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).unwrap();
        p.mean.hidden = Activation::Tanh;
        p.mean.output = Activation::Tanh;
        p.mean.l1.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
        p.mean.l2.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
        p.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = u(1.5));
        c.check().unwrap();
        c
    }

    /// K = 64, H = 8, δ 3 mm, the deployed sweep, σ 0.3, no exploration.
    fn sampler_64x8(
        resample_rounds: u32,
        evaluation: Evaluation,
        plant: Option<PlantBounds>,
        brake_tail: bool,
    ) -> SafeSampler {
        SafeSampler::new(SafeSamplerConfig {
            candidates: 64,
            horizon: 8,
            resample_rounds,
            layer: BoundaryLayer::new(0.003).unwrap(),
            sweep: SweepConfig::DEPLOYED,
            std: PolicyStd::new([0.3, 0.3]).unwrap(),
            rho: 0.0,
            brake_gain: 0.25,
            evaluation,
            plant,
            brake_tail,
        })
        .unwrap()
    }

    /// The deployed mode's mean-alone probe changes what a step costs, never what it decides:
    /// over random states, obstacles and policies, with and without it, the same action and
    /// status, the same plan in slot 0 when it was chosen, and the RNG left in the same state.
    #[test]
    fn the_mean_probe_decides_as_the_chunk_does() {
        let sampler = sampler_64x8(1, Evaluation::Lazy, Some(PlantBounds::REACHER), false);
        let none: &[&LearnedDynamics<16, 16>] = &[];
        let mut ws_a = Rollouts::<64, 8>::ZERO;
        let mut ws_b = Rollouts::<64, 8>::ZERO;
        let (mut probed, mut chunked, mut failed, mut bound) = (0, 0, 0, 0);
        for case in 0..400u64 {
            let c = small(case / 20);
            let mut r = ControlRng::seed_from_u64(case);
            let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0);
            let obs = [Obstacle::new([u(-0.2, 0.2), u(-0.2, 0.2)], u(0.01, 0.05)).unwrap()];
            let task = Task { goal: [u(-0.2, 0.2), u(-0.2, 0.2)], obstacles: &obs };
            let s = ArmState { q: [u(-3.0, 3.0), u(-2.5, 2.5)], qd: [u(-3.0, 3.0), u(-3.0, 3.0)] };
            let filter = sampler.filter(&c, &task, sampler.config().layer).unwrap();
            let (mut rng_a, mut rng_b) = (ControlRng::seed_from_u64(case), ControlRng::seed_from_u64(case));
            // Every other case with a step check budget that binds (the probe's refusal is not
            // paid for twice, so both runs spend the same).
            let checks = if case % 2 == 0 { u32::MAX } else { 48 };
            let a = sampler.run(
                &c.dynamics,
                &c.policy,
                &c,
                none,
                None,
                &s,
                &task,
                &mut rng_a,
                &mut ws_a,
                &filter,
                &Run { mean_first: true, budget: 64, probe: true, checks },
            );
            let b = sampler.run(
                &c.dynamics,
                &c.policy,
                &c,
                none,
                None,
                &s,
                &task,
                &mut rng_b,
                &mut ws_b,
                &filter,
                &Run { mean_first: true, budget: 64, probe: false, checks },
            );
            assert_eq!(a.0.action.map(f32::to_bits), b.0.action.map(f32::to_bits), "case {case}");
            assert_eq!(a.0.status, b.0.status, "case {case}");
            assert_eq!(a.1, b.1, "case {case}");
            assert_eq!(a.0.telemetry.sweep_checks, b.0.telemetry.sweep_checks, "case {case}");
            assert!(a.0.telemetry.sweep_checks <= checks, "case {case}");
            bound += u32::from(checks < u32::MAX && a.0.telemetry.sweep_checks + 8 > checks);
            assert_eq!(rng_a.next_u64(), rng_b.next_u64(), "case {case}");
            match (a.1, a.0.telemetry.candidates) {
                (Some(j), n) => {
                    for t in 0..8 {
                        assert_eq!(ws_a.states[t][j], ws_b.states[t][j], "case {case} step {t}");
                        assert_eq!(ws_a.actions[t][j], ws_b.actions[t][j], "case {case} step {t}");
                    }
                    assert_eq!(ws_a.stop[j], ws_b.stop[j], "case {case}");
                    if n == 1 { probed += 1 } else { chunked += 1 }
                }
                (None, _) => failed += 1,
            }
        }
        // The fixture exercises all three: the mean certified alone, a sample of a chunk, none.
        assert!(
            probed > 40 && chunked > 5 && failed > 20 && bound > 10,
            "probed {probed}, chunked {chunked}, none {failed}, near the check budget {bound}"
        );
    }

    /// The clearances the rollouts compute from the trig they share are the filter's own, bit
    /// for bit, for every state of every candidate; so every verdict from them is the one
    /// `SafetyFilter::check` gives (asserted too), in full and lazy rounds alike.
    #[test]
    fn the_rollouts_clearances_are_the_filters() {
        let mut checked = 0usize;
        for (evaluation, plant) in [
            (Evaluation::Full, Some(PlantBounds::REACHER)),
            (Evaluation::Lazy, None),
            (Evaluation::Full, None),
        ] {
            let sampler = sampler_64x8(0, evaluation, plant, true);
            let none: &[&LearnedDynamics<16, 16>] = &[];
            let mut ws = Rollouts::<64, 8>::ZERO;
            for case in 0..40u64 {
                let c = small(case / 4);
                let mut r = ControlRng::seed_from_u64(case + 1000);
                let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0);
                let obs = [Obstacle::new([u(-0.2, 0.2), u(-0.2, 0.2)], u(0.01, 0.05)).unwrap()];
                let task = Task { goal: [u(-0.2, 0.2), u(-0.2, 0.2)], obstacles: &obs };
                // Large angles too: the trig is of the unreduced angle, as the filter's is.
                let s = ArmState { q: [u(-30.0, 30.0), u(-2.5, 2.5)], qd: [u(-3.0, 3.0), u(-3.0, 3.0)] };
                let filter = sampler.filter(&c, &task, sampler.config().layer).unwrap();
                let mut rng = ControlRng::seed_from_u64(case);
                let run = Run { mean_first: false, budget: u32::MAX, probe: false, checks: u32::MAX };
                let (d, _) = sampler.run(
                    &c.dynamics,
                    &c.policy,
                    &c,
                    none,
                    None,
                    &s,
                    &task,
                    &mut rng,
                    &mut ws,
                    &filter,
                    &run,
                );
                let n = d.telemetry.candidates.min(64) as usize;
                let n = if evaluation == Evaluation::Lazy { n.min(LAZY_CHUNK) } else { n };
                for j in 0..n {
                    for t in 0..8 {
                        let want = filter.clearance(ws.states[t][j].q);
                        assert_eq!(ws.clearance[t][j].to_bits(), want.to_bits(), "case {case} j {j} t {t}");
                        checked += 1;
                    }
                    assert_eq!(
                        filter.check_scored(&s, ws.scored(j, 8)),
                        filter.check(&s, ws.trajectory(j, 8))
                    );
                }
            }
        }
        assert!(checked > 10_000, "{checked}");
    }
}
