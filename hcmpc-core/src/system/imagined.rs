//! Alg. 2's safe interaction on a system (thesis 2.2.3.2, eq. 2.10-2.13): K imagined
//! trajectories of H steps whose actions a Gaussian policy draws, `a_t ~ N(μ_φ(ŝ_t), Σ)`
//! clipped to the range, through the learned model; those with a predicted state outside the
//! [`Constraint`] (`G(τ) > 0`) are filtered out; the first action of a safe one is applied;
//! when none is safe, up to N_r new sets are drawn, and then the step is a failure.
//!
//! The thesis samples τ* uniformly from T_safe. The candidates are independent and identically
//! distributed, so the first safe one in drawing order has that same distribution; drawing
//! them one by one and stopping at the first safe one is Alg. 2's choice at the cost of the
//! candidates before it (lazy evaluation), not of all K.
//!
//! Like every decision of the core, the filter certifies predictions: whether the system
//! itself stays in the set is the plant's matter (a cart on its rail is kept there by the
//! [`Rail`](super::Rail) shield whatever this proposes).

use super::features::FeatureMap;
use super::model::SystemModel;
use super::shooting::{Constraint, MAX_EXTENT, candidate_rng};
use crate::error::{ConfigError, StepError};
use crate::mlp::Mlp;
use crate::norm::Normalizer;
use crate::rng::{ControlRng, Rng, normal_pair};
use crate::zeroable::Zeroable;

/// A policy's mean action at a state (μ_φ of the Gaussian `N(μ_φ(s), Σ)`).
pub trait SystemPolicy<const S: usize, const A: usize> {
    /// μ_φ(s), not yet clipped to the action range.
    fn mean(&self, s: &[f32; S]) -> [f32; A];
    /// False when the parameters cannot be used (a non-finite weight).
    fn is_valid(&self) -> bool {
        true
    }
}

/// μ_φ as a perceptron over a feature layout of the state (the model's [`FeatureMap`]
/// without actions), its inputs normalized, hidden layers and output as the network says.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct PolicyNet<const S: usize, const F: usize, const H1: usize, const H2: usize, const A: usize> {
    net: Mlp<F, H1, H2, A>,
    input: Normalizer<F>,
    features: FeatureMap<F>,
}

// SAFETY: every field is Zeroable.
unsafe impl<const S: usize, const F: usize, const H1: usize, const H2: usize, const A: usize> Zeroable
    for PolicyNet<S, F, H1, H2, A>
{
}

impl<const S: usize, const F: usize, const H1: usize, const H2: usize, const A: usize>
    PolicyNet<S, F, H1, H2, A>
{
    /// Checked: the features read only the `S` state components, no action
    /// ([`ConfigError::Feature`]), and every weight is finite ([`ConfigError::Weights`]).
    pub fn new(
        net: Mlp<F, H1, H2, A>,
        input: Normalizer<F>,
        features: FeatureMap<F>,
    ) -> Result<Self, ConfigError> {
        features.check(S, 0)?;
        if !net.is_finite() {
            return Err(ConfigError::Weights);
        }
        Ok(Self { net, input, features })
    }

    /// Sets the statistics and layout of a policy loaded in place; a layout that reads an
    /// action or a component beyond `S` is refused and nothing changes.
    pub fn set_layout(&mut self, input: Normalizer<F>, features: FeatureMap<F>) -> Result<(), ConfigError> {
        features.check(S, 0)?;
        self.input = input;
        self.features = features;
        Ok(())
    }

    /// The network, to load weights into.
    pub fn net_mut(&mut self) -> &mut Mlp<F, H1, H2, A> {
        &mut self.net
    }

    /// The network's normalized input at `s` (what a trainer differentiates through).
    pub fn input_of(&self, s: &[f32; S]) -> [f32; F] {
        self.input.normalize(&self.features.raw(s, &[0.0f32; 0]))
    }
}

impl<const S: usize, const F: usize, const H1: usize, const H2: usize, const A: usize> SystemPolicy<S, A>
    for PolicyNet<S, F, H1, H2, A>
{
    fn mean(&self, s: &[f32; S]) -> [f32; A] {
        self.net.forward(&self.input_of(s))
    }

    fn is_valid(&self) -> bool {
        self.net.is_finite()
    }
}

/// Settings of [`ImaginedFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImaginedConfig<const A: usize> {
    /// K: imagined trajectories per set.
    pub candidates: usize,
    /// H: steps of each.
    pub horizon: usize,
    /// N_r: new sets drawn after the first finds no safe trajectory.
    pub resample_rounds: usize,
    /// Σ's standard deviations, per action.
    pub std: [f32; A],
    /// Lower end of each action's range.
    pub low: [f32; A],
    /// Upper end.
    pub high: [f32; A],
}

/// How a step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ImaginedStatus {
    /// A safe trajectory was found: in set `round` (0 = the first), at `index` within it.
    Safe {
        /// The set, 0 ..= N_r.
        round: u32,
        /// The trajectory within the set, 0 .. K.
        index: u32,
    },
    /// No set held a safe trajectory (Alg. 2's failure); the action is μ_φ(s) clipped.
    Failure,
}

/// What a step chose.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImaginedDecision<const A: usize> {
    /// The action to apply (within the range).
    pub action: [f32; A],
    /// The Gaussian draw before clipping, whose density a policy gradient needs (μ_φ(s) on a
    /// failure).
    pub draw: [f32; A],
    /// μ_φ(s).
    pub mean: [f32; A],
    /// Safe or failed.
    pub status: ImaginedStatus,
    /// Trajectories filtered out before the one chosen (all that were drawn, on a failure).
    pub rejected: u32,
    /// The chosen trajectory's smallest predicted margin (−∞ on a failure).
    pub min_margin: f32,
}

/// Alg. 2, lines 6-17, over any [`SystemModel`], [`SystemPolicy`] and [`Constraint`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImaginedFilter<const A: usize> {
    config: ImaginedConfig<A>,
}

impl<const A: usize> ImaginedFilter<A> {
    /// Checked: K and H in 1 ..= [`MAX_EXTENT`], N_r below it ([`ConfigError::Candidates`],
    /// [`ConfigError::Horizon`]), each std finite and > 0 ([`ConfigError::PolicyStd`]), a finite
    /// range with `low <= high` ([`ConfigError::ActionBounds`]).
    pub fn new(config: ImaginedConfig<A>) -> Result<Self, ConfigError> {
        let rounds = config.resample_rounds.checked_add(1).and_then(|r| r.checked_mul(config.candidates));
        if config.candidates == 0 || rounds.is_none_or(|n| n > MAX_EXTENT) {
            return Err(ConfigError::Candidates);
        }
        if config.horizon == 0 || config.horizon > MAX_EXTENT {
            return Err(ConfigError::Horizon);
        }
        if !config.std.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(ConfigError::PolicyStd);
        }
        let range_ok =
            config.low.iter().zip(&config.high).all(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo <= hi);
        if !range_ok {
            return Err(ConfigError::ActionBounds);
        }
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &ImaginedConfig<A> {
        &self.config
    }

    /// One step from the measured `state`: refuses a non-finite state
    /// ([`StepError::NonFiniteState`]) or an invalid model or policy (`Config(Weights)`)
    /// before anything runs. Draws one `u64` from `rng`; trajectory `j` of the step (set
    /// `j / K`, index `j % K`) draws from [`candidate_rng`] of it and `j`.
    pub fn step<const S: usize, M, P, G, R>(
        &self,
        model: &M,
        policy: &P,
        constraint: &G,
        state: &[f32; S],
        rng: &mut R,
    ) -> Result<ImaginedDecision<A>, StepError>
    where
        M: SystemModel<S, A> + ?Sized,
        P: SystemPolicy<S, A> + ?Sized,
        G: Constraint<S> + ?Sized,
        R: Rng + ?Sized,
    {
        if !state.iter().all(|x| x.is_finite()) {
            return Err(StepError::NonFiniteState);
        }
        if !model.is_valid() || !policy.is_valid() {
            return Err(StepError::Config(ConfigError::Weights));
        }
        let (k, h) = (self.config.candidates, self.config.horizon);
        let seed = rng.next_u64();
        let mean = policy.mean(state);
        let mut rejected = 0u32;
        for j in 0..k.saturating_mul(self.config.resample_rounds.saturating_add(1)) {
            let mut r = candidate_rng(seed, j);
            let mut s = *state;
            let first_draw = self.draw(&mut r, &mean);
            let mut a = self.clip(&first_draw);
            // A non-finite draw (a policy gone NaN) makes the trajectory unsafe.
            let mut finite = first_draw.iter().all(|x| x.is_finite());
            let first = a;
            let mut margin = f32::INFINITY;
            for t in 0..h {
                if t > 0 {
                    let d = self.draw(&mut r, &policy.mean(&s));
                    finite &= d.iter().all(|x| x.is_finite());
                    a = self.clip(&d);
                }
                s = model.predict(&s, &a);
                // A NaN margin or a non-finite prediction is unsafe (`g >= 0` is false).
                let g = constraint.margin(&s);
                margin = if finite && s.iter().all(|x| x.is_finite()) && g >= 0.0 {
                    margin.min(g)
                } else {
                    f32::NAN
                };
                if margin.is_nan() {
                    break;
                }
            }
            if margin >= 0.0 {
                let (round, index) = (j / k, j % k);
                return Ok(ImaginedDecision {
                    action: first,
                    draw: first_draw,
                    mean,
                    status: ImaginedStatus::Safe {
                        round: u32::try_from(round).unwrap_or(u32::MAX),
                        index: u32::try_from(index).unwrap_or(u32::MAX),
                    },
                    rejected,
                    min_margin: margin,
                });
            }
            rejected = rejected.saturating_add(1);
        }
        Ok(ImaginedDecision {
            action: self.clip(&mean),
            draw: mean,
            mean,
            status: ImaginedStatus::Failure,
            rejected,
            min_margin: f32::NEG_INFINITY,
        })
    }

    /// `μ + Σ^{1/2} n`, `n` standard normal (Box–Muller pairs, the odd one's twin unused).
    fn draw(&self, r: &mut ControlRng, mean: &[f32; A]) -> [f32; A] {
        let mut out = *mean;
        for (pair, outs) in out.chunks_mut(2).enumerate() {
            let n = normal_pair(r);
            for (i, (o, z)) in outs.iter_mut().zip(n).enumerate() {
                let sd = self.config.std.get(2 * pair + i).copied().unwrap_or(0.0);
                *o += sd * z;
            }
        }
        out
    }

    /// Each component within its range (a NaN to the middle of it).
    fn clip(&self, a: &[f32; A]) -> [f32; A] {
        core::array::from_fn(|i| {
            let (lo, hi) = (
                self.config.low.get(i).copied().unwrap_or(0.0),
                self.config.high.get(i).copied().unwrap_or(0.0),
            );
            let x = a.get(i).copied().unwrap_or(lo);
            if x.is_nan() { 0.5 * (lo + hi) } else { x.max(lo).min(hi) }
        })
    }
}
