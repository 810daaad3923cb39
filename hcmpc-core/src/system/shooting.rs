//! Random-shooting MPC for a system (Alg. 1's π_MPC, eq. 2.6-2.7), optionally kept within a
//! constraint on the predicted states.

use super::SystemModel;
use crate::error::{ConfigError, StepError};
use crate::mlp::LANES;
use crate::rng::{ControlRng, Rng, uniform};

/// The cost C(τ) = Σ_t c(s_t, a_t, s_{t+1}) of a candidate: a system's negated reward on
/// predicted transitions.
pub trait StageCost<const S: usize, const A: usize> {
    /// The cost of the step from `s` under `a` to the predicted `next`.
    fn stage(&self, s: &[f32; S], a: &[f32; A], next: &[f32; S]) -> f32;
    /// Whether `next` ends the episode (a system's termination): the candidate's later steps
    /// add nothing to its cost, as an episode's reward stops at its end.
    fn terminal(&self, next: &[f32; S]) -> bool {
        let _ = next;
        false
    }
}

/// A constraint on the states, `margin(s) >= 0` where it holds (a cart's distance to the end
/// of its rail, less a boundary layer). The planner keeps only candidates whose predicted
/// states all hold it; a NaN margin does not.
pub trait Constraint<const S: usize> {
    /// The margin of `s`.
    fn margin(&self, s: &[f32; S]) -> f32;
}

/// No constraint: every state's margin is +∞.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Unconstrained;

impl<const S: usize> Constraint<S> for Unconstrained {
    #[inline]
    fn margin(&self, _: &[f32; S]) -> f32 {
        f32::INFINITY
    }
}

/// Settings of [`RandomShooting`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ShootingConfig<const A: usize> {
    /// K: candidate action sequences.
    pub candidates: usize,
    /// H: their length, in control periods.
    pub horizon: usize,
    /// Periods each drawn action is held (1: a new draw every period). A sequence of held
    /// actions pushes the same way for a while, which white noise at a short period averages
    /// away (a cart swinging its pole up needs pushes of a good part of a second).
    pub hold: usize,
    /// Lower bound of each action component (the actuators' range).
    pub low: [f32; A],
    /// Upper bound of each action component.
    pub high: [f32; A],
    /// What is applied when no candidate is acceptable (none has a finite cost and states
    /// within the constraint); within the range.
    pub fallback: [f32; A],
}

/// The outcome of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ShootingDecision<const A: usize> {
    /// The first action of the cheapest acceptable sequence, or the fallback.
    pub action: [f32; A],
    /// That sequence's index; `None` when none was acceptable and the fallback applies.
    pub best: Option<u32>,
    /// Its cost C(τ) (+∞ without one).
    pub cost: f32,
    /// The smallest constraint margin along it (+∞ unconstrained, −∞ without one).
    pub min_margin: f32,
    /// Candidates refused: a predicted state outside the constraint, or a non-finite cost or
    /// state.
    pub refused: u32,
}

/// Random-shooting MPC: K sequences of actions drawn uniformly from the range (π_RAND), each
/// draw held for `hold` periods, are
/// rolled out over H steps through the model and scored by the cost; the first action of the
/// cheapest acceptable one is applied (eq. 2.7). Candidate `j` draws from its own generator,
/// seeded from one draw of the caller's per step, so the choice is the same whatever the
/// block width. Ties go to the lowest index.
///
/// A [`Constraint`] on the predicted states is checked, not guaranteed for the future: it is
/// not recursively feasible by itself (from a state moving fast toward the boundary, no
/// sampled sequence may stay within), and the step then returns the configured fallback with
/// `best: None`. A system whose constraint must hold needs a backup known to keep it (the
/// arm's [`Supervisor`](crate::supervisor::Supervisor) with its certified brake).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RandomShooting<const A: usize> {
    config: ShootingConfig<A>,
}

/// The generator of candidate `j` in a step whose one draw from the caller's generator was
/// `round_seed`: candidate `j`'s actions are its uniform draws, component by component, step
/// by step, so a step can be replayed outside the planner (a peer benchmark, a log).
pub fn candidate_rng(round_seed: u64, j: usize) -> ControlRng {
    crate::planner::candidate_rng(round_seed, j)
}

/// The largest K and H accepted: far beyond any control period's budget, and small enough
/// that counts fit a `u32`.
pub const MAX_EXTENT: usize = 1 << 20;

impl<const A: usize> RandomShooting<A> {
    /// Checked: K and H in 1 ..= [`MAX_EXTENT`] ([`ConfigError::Candidates`],
    /// [`ConfigError::Horizon`]), the hold in 1 ..= H ([`ConfigError::Horizon`]), a finite range with `low <= high` and a fallback within it
    /// ([`ConfigError::ActionBounds`]).
    pub fn new(config: ShootingConfig<A>) -> Result<Self, ConfigError> {
        if config.candidates == 0 || config.candidates > MAX_EXTENT {
            return Err(ConfigError::Candidates);
        }
        if config.horizon == 0
            || config.horizon > MAX_EXTENT
            || config.hold == 0
            || config.hold > config.horizon
        {
            return Err(ConfigError::Horizon);
        }
        let range_ok = config
            .low
            .iter()
            .zip(&config.high)
            .zip(&config.fallback)
            .all(|((lo, hi), f)| lo.is_finite() && hi.is_finite() && lo <= hi && *lo <= *f && *f <= *hi);
        if !range_ok {
            return Err(ConfigError::ActionBounds);
        }
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &ShootingConfig<A> {
        &self.config
    }

    /// Multiply-accumulates of one step through a model of `macs` per prediction.
    pub fn macs(&self, macs: usize) -> usize {
        self.config.candidates.saturating_mul(self.config.horizon).saturating_mul(macs)
    }

    /// One step from the measured `state`: refuses a non-finite state
    /// ([`StepError::NonFiniteState`]) or an invalid model (`Config(Weights)`) before
    /// anything runs. Draws one `u64` from `rng`.
    pub fn step<const S: usize, M, C, G, R>(
        &self,
        model: &M,
        cost: &C,
        constraint: &G,
        state: &[f32; S],
        rng: &mut R,
    ) -> Result<ShootingDecision<A>, StepError>
    where
        M: SystemModel<S, A> + ?Sized,
        C: StageCost<S, A> + ?Sized,
        G: Constraint<S> + ?Sized,
        R: Rng + ?Sized,
    {
        if !state.iter().all(|x| x.is_finite()) {
            return Err(StepError::NonFiniteState);
        }
        if !model.is_valid() {
            return Err(StepError::Config(ConfigError::Weights));
        }
        let (k, h) = (self.config.candidates, self.config.horizon);
        let round_seed = rng.next_u64();
        let mut best: Option<(usize, f32, f32, [f32; A])> = None;
        let mut refused = 0u32;
        for base in (0..k).step_by(LANES) {
            let live = (k - base).min(LANES);
            let mut rngs: [ControlRng; LANES] = core::array::from_fn(|l| candidate_rng(round_seed, base + l));
            let mut cur = [*state; LANES];
            let mut next = [*state; LANES];
            let mut act = [[0.0f32; A]; LANES];
            let mut first = [[0.0f32; A]; LANES];
            let mut total = [0.0f32; LANES];
            let mut margin = [f32::INFINITY; LANES];
            let mut ended = [false; LANES];
            for t in 0..h {
                if t % self.config.hold.max(1) == 0 {
                    for (a, r) in act.iter_mut().zip(rngs.iter_mut()).take(live) {
                        *a = self.sample(r);
                    }
                }
                if t == 0 {
                    first = act;
                }
                model.predict_block(&cur, &act, &mut next);
                for l in 0..live {
                    let (Some(s), Some(a), Some(n)) = (cur.get(l), act.get(l), next.get(l)) else { continue };
                    let (Some(c), Some(m), Some(e)) = (total.get_mut(l), margin.get_mut(l), ended.get_mut(l))
                    else {
                        continue;
                    };
                    if !*e {
                        *c += cost.stage(s, a, n);
                        *e = cost.terminal(n);
                    }
                    // A NaN margin or a non-finite state makes the candidate unacceptable for
                    // good: NaN stays the minimum (`g < NaN` is false).
                    let g = constraint.margin(n);
                    if g.is_nan() || !n.iter().all(|x| x.is_finite()) {
                        *m = f32::NAN;
                    } else if g < *m {
                        *m = g;
                    }
                }
                core::mem::swap(&mut cur, &mut next);
            }
            for l in 0..live {
                let (Some(&c), Some(&m), Some(a)) = (total.get(l), margin.get(l), first.get(l)) else {
                    continue;
                };
                if !(c.is_finite() && m >= 0.0) {
                    refused = refused.saturating_add(1);
                    continue;
                }
                if best.is_none_or(|(_, b, _, _)| c < b) {
                    best = Some((base + l, c, m, *a));
                }
            }
        }
        Ok(match best {
            Some((j, c, m, a)) => {
                ShootingDecision { action: a, best: u32::try_from(j).ok(), cost: c, min_margin: m, refused }
            }
            None => ShootingDecision {
                action: self.config.fallback,
                best: None,
                cost: f32::INFINITY,
                min_margin: f32::NEG_INFINITY,
                refused,
            },
        })
    }

    /// One action drawn uniformly from the range.
    #[inline]
    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> [f32; A] {
        core::array::from_fn(|i| {
            let (lo, hi) = (
                self.config.low.get(i).copied().unwrap_or(0.0),
                self.config.high.get(i).copied().unwrap_or(0.0),
            );
            uniform(rng, lo, hi)
        })
    }
}
