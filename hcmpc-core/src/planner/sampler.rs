//! HCMPC's safe sampler (Alg. 2): its settings, their checks, and the rounds of one step.

use super::*;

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

/// HCMPC's safe sampling step (Alg. 2, lines 6-23).
#[derive(Clone, Copy, Debug)]
pub struct SafeSampler {
    config: SafeSamplerConfig,
}

pub(super) fn check_extent<const K: usize, const H: usize>(k: usize, h: usize) -> Result<(), ConfigError> {
    if k == 0 || k > K {
        return Err(ConfigError::Candidates);
    }
    if h == 0 || h > H {
        return Err(ConfigError::Horizon);
    }
    Ok(())
}

/// The checks both planners' constructors share: K, H > 0, brake gain finite ≥ 0.
pub(super) fn check_common(k: usize, h: usize, brake_gain: f32) -> Result<(), ConfigError> {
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
pub(super) fn check_member<const K: usize, const H: usize, D: Model + ?Sized>(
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
