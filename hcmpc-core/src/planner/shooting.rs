//! Random-shooting MPC (stage 1, eq. 2.6-2.7) and its safe variant on the same filter.

use super::*;

/// Rolls out K uniform random action sequences (π_RAND) through `dynamics` and scores each
/// by C(τ): `accepted[j]` = finite cost and states, `score[j]` = the cost. Returns the
/// cheapest finite one.
#[allow(clippy::too_many_arguments)]
pub(super) fn shoot<const K: usize, const H: usize, M: Model + ?Sized, C: TrajectoryCost, R: Rng + ?Sized>(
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
