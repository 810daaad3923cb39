//! f_θ for a system of `S` states and `A` actions (eq. 2.2-2.4).

use super::FeatureMap;
use crate::error::ConfigError;
use crate::mlp::{Block, LANES, Mlp, from_block};
use crate::norm::Normalizer;
use crate::zeroable::Zeroable;

/// A one-step model ŝ_{t+1} = f(s_t, a_t) of a system, over one control period.
pub trait SystemModel<const S: usize, const A: usize> {
    /// The predicted next state.
    fn predict(&self, s: &[f32; S], a: &[f32; A]) -> [f32; S];
    /// [`predict`](Self::predict) for a block of [`LANES`] candidates. An implementation
    /// must give `predict`'s bits lane by lane, so that a plan does not depend on the SIMD
    /// width.
    fn predict_block(&self, s: &[[f32; S]; LANES], a: &[[f32; A]; LANES], out: &mut [[f32; S]; LANES]) {
        for (o, (s, a)) in out.iter_mut().zip(s.iter().zip(a)) {
            *o = self.predict(s, a);
        }
    }
    /// False when the model cannot be trusted to predict (e.g. a non-finite weight).
    fn is_valid(&self) -> bool {
        true
    }
}

/// The learned dynamics of a system: an MLP `F -> H1 -> H2 -> S` that predicts the
/// normalized state change. Its input is the [`FeatureMap`]'s features of `(s, a)`
/// normalized by `input` (eq. 2.3); its output `y` is denormalized by `delta`,
/// `Δ̂ = μ_Δ + σ_Δ ⊙ y`, and `ŝ_{t+1} = s_t + Δ̂` (eq. 2.2). The arm's
/// [`LearnedDynamics`](crate::dynamics::LearnedDynamics) is this model for its fixed layout.
///
/// A large model (the thesis' 2 × 500) is allocated zeroed on the heap or in `.bss`
/// ([`Zeroable`]) and loaded in place: [`net_mut`](Self::net_mut), then
/// [`set_layout`](Self::set_layout).
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct DeltaModel<const S: usize, const A: usize, const F: usize, const H1: usize, const H2: usize> {
    net: Mlp<F, H1, H2, S>,
    input: Normalizer<F>,
    delta: Normalizer<S>,
    features: FeatureMap<F>,
}

// SAFETY: every field is Zeroable.
unsafe impl<const S: usize, const A: usize, const F: usize, const H1: usize, const H2: usize> Zeroable
    for DeltaModel<S, A, F, H1, H2>
{
}

impl<const S: usize, const A: usize, const F: usize, const H1: usize, const H2: usize>
    DeltaModel<S, A, F, H1, H2>
{
    /// Multiply-accumulates of one prediction.
    pub const MACS: usize = Mlp::<F, H1, H2, S>::MACS;

    /// Checked: the features fit `S` and `A` ([`ConfigError::Feature`]) and every weight is
    /// finite ([`ConfigError::Weights`]); the normalizers were checked when they were made.
    pub fn new(
        net: Mlp<F, H1, H2, S>,
        input: Normalizer<F>,
        delta: Normalizer<S>,
        features: FeatureMap<F>,
    ) -> Result<Self, ConfigError> {
        features.check(S, A)?;
        if !net.is_finite() {
            return Err(ConfigError::Weights);
        }
        Ok(Self { net, input, delta, features })
    }

    /// Sets the statistics and the layout of a model loaded in place; a layout that does not
    /// fit `S` and `A` is refused ([`ConfigError::Feature`]) and nothing changes. The weights
    /// are checked at every step ([`SystemModel::is_valid`]).
    pub fn set_layout(
        &mut self,
        input: Normalizer<F>,
        delta: Normalizer<S>,
        features: FeatureMap<F>,
    ) -> Result<(), ConfigError> {
        features.check(S, A)?;
        self.input = input;
        self.delta = delta;
        self.features = features;
        Ok(())
    }

    /// The network, to load weights into.
    pub fn net_mut(&mut self) -> &mut Mlp<F, H1, H2, S> {
        &mut self.net
    }

    /// The network.
    pub fn net(&self) -> &Mlp<F, H1, H2, S> {
        &self.net
    }

    /// The input statistics.
    pub fn input(&self) -> &Normalizer<F> {
        &self.input
    }

    /// The statistics of the state changes.
    pub fn delta_stats(&self) -> &Normalizer<S> {
        &self.delta
    }

    /// The input layout.
    pub fn features(&self) -> &FeatureMap<F> {
        &self.features
    }

    /// Δ̂ for one state-action pair.
    pub fn delta(&self, s: &[f32; S], a: &[f32; A]) -> [f32; S] {
        let x = self.input.normalize(&self.features.raw(s, a));
        self.delta.denormalize(&self.net.forward(&x))
    }
}

impl<const S: usize, const A: usize, const F: usize, const H1: usize, const H2: usize> SystemModel<S, A>
    for DeltaModel<S, A, F, H1, H2>
{
    fn predict(&self, s: &[f32; S], a: &[f32; A]) -> [f32; S] {
        let mut next = *s;
        for (x, d) in next.iter_mut().zip(self.delta(s, a)) {
            *x += d;
        }
        next
    }

    fn predict_block(&self, s: &[[f32; S]; LANES], a: &[[f32; A]; LANES], out: &mut [[f32; S]; LANES]) {
        // Feature-major input, each value normalized as `normalize` does it one by one.
        let mut x: Block<F> = [[0.0; LANES]; F];
        for (l, (s, a)) in s.iter().zip(a).enumerate() {
            let raw = self.features.raw(s, a);
            for (i, (row, v)) in x.iter_mut().zip(raw).enumerate() {
                if let Some(x) = row.get_mut(l) {
                    *x = self.input.normalize_one(i, v);
                }
            }
        }
        let mut y: Block<S> = [[0.0; LANES]; S];
        self.net.forward_block(&x, &mut y);
        let mut d = [[0.0f32; S]; LANES];
        from_block(&y, &mut d);
        for (o, (s, d)) in out.iter_mut().zip(s.iter().zip(&d)) {
            *o = *s;
            for (i, (x, d)) in o.iter_mut().zip(d).enumerate() {
                *x += self.delta.denormalize_one(i, *d);
            }
        }
    }

    fn is_valid(&self) -> bool {
        self.net.is_finite()
    }
}
