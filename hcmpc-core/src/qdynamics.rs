//! f_θ in int16 fixed point: the learned dynamics of [`crate::dynamics`] with its network
//! quantized ([`crate::mlp::fixed`]), the normalizers and the features kept in f32. A
//! [`Model`], so the planners and the deployed mode roll candidates out through it
//! (`SafeSampler::step_model`, `Supervisor::step_model`) and its predicted states feed the
//! same filter.
//!
//! Per prediction: features and normalization as f32 f_θ, then the input quantized
//! (`round(x · 2^f)`, saturated), the network in integers, the output dequantized (exact) and
//! denormalized. A non-finite state or action gives a NaN prediction, which the filter
//! refuses (fail closed, as f32 f_θ's NaN does).

use crate::arm::{ArmState, Trig};
use crate::dynamics::{Action, FEATURES, LearnedDynamics, Model, STATE, features, features_block};
use crate::mlp::fixed::{QBlock, QMlp, QuantError, quantize};
use crate::mlp::{Block, LANES};
use crate::norm::Normalizer;
use crate::zeroable::Zeroable;

/// f_θ with an int16 network of hidden sizes `H1`, `H2`, proven free of accumulator overflow
/// ([`QMlp`]).
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct QuantizedDynamics<const H1: usize, const H2: usize> {
    /// The network, `8 -> H1 -> H2 -> 4`.
    pub net: QMlp<FEATURES, H1, H2, STATE>,
    /// Statistics of the input features (f32 f_θ's).
    pub input: Normalizer<FEATURES>,
    /// Statistics of the state deltas (f32 f_θ's).
    pub delta: Normalizer<STATE>,
}

// SAFETY: every field is Zeroable.
unsafe impl<const H1: usize, const H2: usize> Zeroable for QuantizedDynamics<H1, H2> {}

impl<const H1: usize, const H2: usize> QuantizedDynamics<H1, H2> {
    /// Zero network, identity statistics (a placeholder to load into).
    pub const ZERO: Self = Self { net: QMlp::ZERO, input: Normalizer::IDENTITY, delta: Normalizer::IDENTITY };

    /// The network's input for one state-action pair: what the quantizer calibrates on.
    pub fn calibration_input(f: &LearnedDynamics<H1, H2>, s: &ArmState, a: &Action) -> [f32; FEATURES] {
        f.input.normalize(&features(s, a))
    }

    /// `f` with its network quantized on `calibration` (network inputs, from
    /// [`calibration_input`](Self::calibration_input) of the data f_θ was trained on).
    pub fn quantize(
        f: &LearnedDynamics<H1, H2>,
        calibration: &[[f32; FEATURES]],
    ) -> Result<Self, QuantError> {
        Ok(Self { net: quantize(&f.net, calibration)?, input: f.input.clone(), delta: f.delta.clone() })
    }

    /// ŝ_{t+1} = s_t + Δ̂ from the network's int16 output (NaN if the input was refused).
    fn next(&self, s: &ArmState, y: Option<&[i16; STATE]>) -> ArmState {
        let mut next = s.to_array();
        match y {
            Some(y) => {
                for (i, (x, d)) in next.iter_mut().zip(self.net.dequantize_output(y)).enumerate() {
                    *x += self.delta.denormalize_one(i, d);
                }
            }
            None => next = [f32::NAN; STATE],
        }
        ArmState::from_array(next)
    }
}

impl<const H1: usize, const H2: usize> Model for QuantizedDynamics<H1, H2> {
    fn predict(&self, s: &ArmState, a: &Action) -> ArmState {
        let x = self.net.quantize_input(&self.input.normalize(&features(s, a))).ok();
        self.next(s, x.map(|x| self.net.forward_q(&x)).as_ref())
    }

    /// Bit-identical to `predict` lane by lane: the same f32 steps per lane, and the block
    /// kernel gives the single-input kernel's integers.
    fn predict_block(&self, s: &[ArmState; LANES], a: &[Action; LANES], out: &mut [ArmState; LANES]) {
        let sc: [Trig; LANES] = crate::arm::trig_block(s);
        self.predict_block_trig(s, &sc, a, out)
    }

    fn predict_block_trig(
        &self,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        a: &[Action; LANES],
        out: &mut [ArmState; LANES],
    ) {
        let mut fb: Block<FEATURES> = [[0.0; LANES]; FEATURES];
        features_block(&self.input, s, sc, a, &mut fb);
        let mut ok = [true; LANES];
        let mut x: QBlock<FEATURES> = [[0; LANES]; FEATURES];
        self.net.quantize_block(&fb, &mut x, &mut ok);
        let mut y: QBlock<STATE> = [[0; LANES]; STATE];
        self.net.forward_block_q(&x, &mut y);
        for (l, ((o, s), ok)) in out.iter_mut().zip(s).zip(ok).enumerate() {
            let yl: [i16; STATE] =
                core::array::from_fn(|i| y.get(i).and_then(|r| r.get(l)).copied().unwrap_or(0));
            *o = self.next(s, ok.then_some(&yl));
        }
    }

    /// The loader proved the network; the normalizers were f32 f_θ's, checked there.
    fn is_valid(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::mlp::Activation;
    use rand_core::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use std::vec::Vec;

    fn u(rng: &mut Xoshiro256PlusPlus) -> f32 {
        (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
    }

    fn model() -> (
        std::boxed::Box<LearnedDynamics<16, 16>>,
        std::boxed::Box<QuantizedDynamics<16, 16>>,
        Xoshiro256PlusPlus,
    ) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut f = std::boxed::Box::new(LearnedDynamics::<16, 16>::ZERO);
        f.net.hidden = Activation::Relu;
        let s = [0.6f32, 0.35, 0.35];
        f.net.l1.weight.iter_mut().flatten().for_each(|w| *w = u(&mut rng) * s[0]);
        f.net.l2.weight.iter_mut().flatten().for_each(|w| *w = u(&mut rng) * s[1]);
        f.net.l3.weight.iter_mut().flatten().for_each(|w| *w = u(&mut rng) * s[2]);
        f.input = Normalizer::new(
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.7, 0.7, 0.7, 0.7, 3.0, 3.0, 0.6, 0.6],
            1e-8,
        )
        .unwrap();
        f.delta = Normalizer::new([0.0; 4], [0.01, 0.01, 0.3, 0.3], 1e-8).unwrap();
        let calib: Vec<[f32; FEATURES]> = (0..500)
            .map(|_| {
                let s = ArmState::from_array([
                    u(&mut rng) * 3.0,
                    u(&mut rng) * 3.0,
                    u(&mut rng) * 5.0,
                    u(&mut rng) * 5.0,
                ]);
                QuantizedDynamics::calibration_input(&f, &s, &[u(&mut rng), u(&mut rng)])
            })
            .collect();
        let q = std::boxed::Box::new(QuantizedDynamics::quantize(&f, &calib).unwrap());
        (f, q, rng)
    }

    #[test]
    fn block_equals_single_bitwise_and_nan_fails_closed() {
        let (_, q, mut rng) = model();
        let mut s: [ArmState; LANES] = core::array::from_fn(|_| {
            ArmState::from_array([u(&mut rng) * 3.0, u(&mut rng) * 3.0, u(&mut rng) * 5.0, u(&mut rng) * 5.0])
        });
        let a: [Action; LANES] = core::array::from_fn(|_| [u(&mut rng), u(&mut rng)]);
        s[1] = ArmState::from_array([f32::NAN, 0.0, 0.0, 0.0]);
        let mut out = [ArmState::from_array([0.0; 4]); LANES];
        q.predict_block(&s, &a, &mut out);
        for ((s, a), o) in s.iter().zip(&a).zip(&out) {
            let p = q.predict(s, a);
            assert_eq!(p.to_array().map(f32::to_bits), o.to_array().map(f32::to_bits));
        }
        assert!(out[1].to_array().iter().all(|v| v.is_nan()));
        assert!(out[0].is_finite());
    }

    #[test]
    fn predictions_are_close_to_f32() {
        let (f, q, mut rng) = model();
        let mut worst = [0.0f32; 4];
        for _ in 0..2000 {
            let s = ArmState::from_array([
                u(&mut rng) * 3.0,
                u(&mut rng) * 3.0,
                u(&mut rng) * 5.0,
                u(&mut rng) * 5.0,
            ]);
            let a = [u(&mut rng), u(&mut rng)];
            let (pf, pq) = (f.predict(&s, &a).to_array(), q.predict(&s, &a).to_array());
            for (w, (x, y)) in worst.iter_mut().zip(pf.iter().zip(&pq)) {
                *w = w.max((x - y).abs());
            }
        }
        std::println!("|int16 - f32| worst per state component: {worst:?}");
        // Deltas of 1e-2 rad and 0.3 rad/s per unit of network output; measured 2.1e-6 rad,
        // 6.5e-5 rad/s.
        assert!(worst[0] < 1e-5 && worst[1] < 1e-5 && worst[2] < 5e-4 && worst[3] < 5e-4, "{worst:?}");
    }
}
