//! The learned dynamics f_θ (eq. 2.2-2.3): an MLP that predicts the normalized state delta.
//!
//! Input features, in this order (the contract the trainer and the weight blob share):
//! `[cos q1, sin q1, cos q2, sin q2, qd1, qd2, a1, a2]`, normalized by `input` (eq. 2.3;
//! the thesis' separate state and action statistics are its first six and last two
//! components). The network output `y` is denormalized by `delta`, `Δ̂ = μ_Δ + σ_Δ ⊙ y`, and
//! the prediction is `ŝ_{t+1} = s_t + Δ̂` over `[q1, q2, qd1, qd2]`.

use crate::arm::ArmState;
use crate::mlp::{Block, LANES, Mlp, Zeroable};
use crate::norm::Normalizer;

/// Input features of the dynamics network.
pub const FEATURES: usize = 8;
/// State components predicted (as deltas).
pub const STATE: usize = 4;
/// Action components.
pub const ACTION: usize = 2;

/// An action: normalized motor commands.
pub type Action = [f32; ACTION];

/// f_θ with hidden layers of `H1` and `H2` units.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct LearnedDynamics<const H1: usize, const H2: usize> {
    /// The network, `8 -> H1 -> H2 -> 4`.
    pub net: Mlp<FEATURES, H1, H2, STATE>,
    /// Statistics of the input features.
    pub input: Normalizer<FEATURES>,
    /// Statistics of the state deltas Δ = s_{t+1} − s_t.
    pub delta: Normalizer<STATE>,
}

// SAFETY: every field is Zeroable.
unsafe impl<const H1: usize, const H2: usize> Zeroable for LearnedDynamics<H1, H2> {}

/// The raw (unnormalized) features of one state-action pair.
#[inline]
pub fn features(s: &ArmState, a: &Action) -> [f32; FEATURES] {
    let (s1, c1) = libm::sincosf(s.q[0]);
    let (s2, c2) = libm::sincosf(s.q[1]);
    [c1, s1, c2, s2, s.qd[0], s.qd[1], a[0], a[1]]
}

impl<const H1: usize, const H2: usize> LearnedDynamics<H1, H2> {
    /// Zero network, identity statistics (a placeholder to load weights into).
    pub const ZERO: Self = Self { net: Mlp::ZERO, input: Normalizer::IDENTITY, delta: Normalizer::IDENTITY };

    /// Multiply-accumulates of one prediction.
    pub const MACS: usize = Mlp::<FEATURES, H1, H2, STATE>::MACS;

    /// Δ̂ for one state-action pair.
    pub fn delta(&self, s: &ArmState, a: &Action) -> [f32; STATE] {
        let x = self.input.normalize(&features(s, a));
        self.delta.denormalize(&self.net.forward(&x))
    }

    /// ŝ_{t+1} = s_t + Δ̂.
    pub fn predict(&self, s: &ArmState, a: &Action) -> ArmState {
        let d = self.delta(s, a);
        let s = s.to_array();
        ArmState::from_array(core::array::from_fn(|i| s[i] + d[i]))
    }

    /// [`predict`](Self::predict) for a block of [`LANES`] candidates; bit-identical to it.
    #[allow(clippy::indexing_slicing)] // l < LANES, i < FEATURES / STATE: array lengths.
    pub fn predict_block(&self, s: &[ArmState; LANES], a: &[Action; LANES], out: &mut [ArmState; LANES]) {
        let mut x: Block<FEATURES> = [[0.0; LANES]; FEATURES];
        for l in 0..LANES {
            let f = features(&s[l], &a[l]);
            for i in 0..FEATURES {
                x[i][l] = self.input.normalize_one(i, f[i]);
            }
        }
        let mut y: Block<STATE> = [[0.0; LANES]; STATE];
        self.net.forward_block(&x, &mut y);
        for l in 0..LANES {
            let s = s[l].to_array();
            out[l] =
                ArmState::from_array(core::array::from_fn(|i| s[i] + self.delta.denormalize_one(i, y[i][l])));
        }
    }

    /// True when every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.net.is_finite()
    }
}
