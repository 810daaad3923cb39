//! The learned dynamics f_θ (eq. 2.2-2.3): an MLP that predicts the normalized state delta.
//!
//! Input features, in this order (the contract the trainer and the weight blob share):
//! `[cos q1, sin q1, cos q2, sin q2, qd1, qd2, a1, a2]`, normalized by `input` (eq. 2.3;
//! the thesis' separate state and action statistics are its first six and last two
//! components). The network output `y` is denormalized by `delta`, `Δ̂ = μ_Δ + σ_Δ ⊙ y`, and
//! the prediction is `ŝ_{t+1} = s_t + Δ̂` over `[q1, q2, qd1, qd2]`.

use crate::arm::{ArmState, Trig, trig};
use crate::mlp::{Block, LANES, Mlp, from_block};
use crate::norm::Normalizer;
use crate::zeroable::Zeroable;

/// Input features of the dynamics network.
pub const FEATURES: usize = 8;
/// State components predicted (as deltas).
pub const STATE: usize = 4;
pub use crate::arm::{ACTION, Action};

/// A one-step model of the arm, ŝ_{t+1} = f(s_t, a_t), over one control period.
///
/// The planners roll candidates out through any model: the learned f_θ ([`LearnedDynamics`])
/// on the robot, or, in tests, the simulator's exact one-step map as a perfect model (so a
/// property about "the model" can be checked on the arm itself).
pub trait Model {
    /// The predicted next state.
    fn predict(&self, s: &ArmState, a: &Action) -> ArmState;
    /// [`predict`](Self::predict) for a block of [`LANES`] candidates. An implementation
    /// must give the same bits as `predict` lane by lane (the planners' decisions then do
    /// not depend on the SIMD width).
    fn predict_block(&self, s: &[ArmState; LANES], a: &[Action; LANES], out: &mut [ArmState; LANES]) {
        for (o, (s, a)) in out.iter_mut().zip(s.iter().zip(a)) {
            *o = self.predict(s, a);
        }
    }
    /// [`predict_block`](Self::predict_block) given each state's [`Trig`], `sc[l] =
    /// trig(s[l].q)` (the planners' rollouts compute it once per state); the same bits. A
    /// model that does not read the angles' sines ignores it (the default). Override it only
    /// where the model reads `s.q` solely through `sc`; a wrapper that changes the state it
    /// passes on (e.g. wraps the angles) must not pass `sc` on. The filter never reads `sc`:
    /// it checks the predicted states with their own trig, so a misuse changes the
    /// predictions (and breaks block = single), not what is certified about them.
    fn predict_block_trig(
        &self,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        a: &[Action; LANES],
        out: &mut [ArmState; LANES],
    ) {
        let _ = sc;
        self.predict_block(s, a, out)
    }
    /// False when the model cannot be trusted to predict (e.g. a non-finite weight).
    fn is_valid(&self) -> bool {
        true
    }
}

impl<const H1: usize, const H2: usize> Model for LearnedDynamics<H1, H2> {
    #[inline]
    fn predict(&self, s: &ArmState, a: &Action) -> ArmState {
        LearnedDynamics::predict(self, s, a)
    }
    #[inline]
    fn predict_block(&self, s: &[ArmState; LANES], a: &[Action; LANES], out: &mut [ArmState; LANES]) {
        LearnedDynamics::predict_block(self, s, a, out)
    }
    #[inline]
    fn predict_block_trig(
        &self,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        a: &[Action; LANES],
        out: &mut [ArmState; LANES],
    ) {
        LearnedDynamics::predict_block_trig(self, s, sc, a, out)
    }
    fn is_valid(&self) -> bool {
        self.is_finite()
    }
}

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
    features_from(s, trig(s.q), a)
}

/// [`features`] from the state's [`Trig`] `sc = trig(s.q)`.
#[inline]
pub fn features_from(s: &ArmState, sc: Trig, a: &Action) -> [f32; FEATURES] {
    let [s1, c1, s2, c2] = sc;
    [c1, s1, c2, s2, s.qd[0], s.qd[1], a[0], a[1]]
}

/// The features of a block of state-action pairs normalized by `input`, feature-major: row
/// i, lane l is `input.normalize_one(i, features_from(s[l], sc[l], a[l])[i])`, bit for bit,
/// built row by row over the lanes.
#[inline]
pub fn features_block(
    input: &Normalizer<FEATURES>,
    s: &[ArmState; LANES],
    sc: &[Trig; LANES],
    a: &[Action; LANES],
    out: &mut Block<FEATURES>,
) {
    for (i, row) in out.iter_mut().enumerate() {
        for (l, x) in row.iter_mut().enumerate() {
            let (Some(st), Some(&[s1, c1, s2, c2]), Some(act)) = (s.get(l), sc.get(l), a.get(l)) else {
                continue;
            };
            let v = match i {
                0 => c1,
                1 => s1,
                2 => c2,
                3 => s2,
                4 => st.qd[0],
                5 => st.qd[1],
                6 => act[0],
                _ => act[1],
            };
            *x = input.normalize_one(i, v);
        }
    }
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
        let mut next = s.to_array();
        for (x, d) in next.iter_mut().zip(self.delta(s, a)) {
            *x += d;
        }
        ArmState::from_array(next)
    }

    /// [`predict`](Self::predict) for a block of [`LANES`] candidates; bit-identical to it.
    pub fn predict_block(&self, s: &[ArmState; LANES], a: &[Action; LANES], out: &mut [ArmState; LANES]) {
        let sc: [Trig; LANES] = crate::arm::trig_block(s);
        self.predict_block_trig(s, &sc, a, out)
    }

    /// [`predict_block`](Self::predict_block) given `sc[l] = trig(s[l].q)`.
    pub fn predict_block_trig(
        &self,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        a: &[Action; LANES],
        out: &mut [ArmState; LANES],
    ) {
        let mut x: Block<FEATURES> = [[0.0; LANES]; FEATURES];
        features_block(&self.input, s, sc, a, &mut x);
        let mut y: Block<STATE> = [[0.0; LANES]; STATE];
        self.net.forward_block(&x, &mut y);
        let mut d = [[0.0f32; STATE]; LANES];
        from_block(&y, &mut d);
        for (o, (s, d)) in out.iter_mut().zip(s.iter().zip(&d)) {
            let mut next = s.to_array();
            for (i, (x, d)) in next.iter_mut().zip(d).enumerate() {
                *x += self.delta.denormalize_one(i, *d);
            }
            *o = ArmState::from_array(next);
        }
    }

    /// True when every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.net.is_finite()
    }
}
