//! μ_φ in int16 fixed point: the policy mean of [`crate::policy`] with its network quantized
//! ([`crate::mlp::fixed`]), the observation and its normalization kept in f32. A
//! [`MeanPolicy`], so the planners and the deployed mode draw their candidates around it
//! (`SafeSampler::step_with`, `Supervisor::step_with`); what it proposes is certified by the
//! same filter as any other candidate.
//!
//! Per evaluation: the observation and its normalization as f32 μ_φ, the input quantized
//! (`round(x · 2^f)`, saturated), the network in integers (tanh by the Q15 table), the output
//! dequantized (exact). A non-finite observation gives a NaN mean, which the actuator clip
//! turns into its lower bound and the filter then judges like any other action.

use crate::arm::{Action, ArmGeometry, ArmState, Task, Trig, trig};
use crate::dynamics::ACTION;
use crate::mlp::fixed::{QBlock, QMlp, QuantError, quantize};
use crate::mlp::{Block, LANES};
use crate::norm::Normalizer;
use crate::policy::{GaussianPolicy, MeanPolicy, ObservationKind};
use crate::zeroable::Zeroable;

/// μ_φ with an int16 network of hidden sizes `P1`, `P2` over `O` observation values, proven
/// free of accumulator overflow ([`QMlp`]).
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct QuantizedPolicy<const O: usize, const P1: usize, const P2: usize> {
    /// The network, `O -> P1 -> P2 -> 2`.
    pub net: QMlp<O, P1, P2, ACTION>,
    /// Statistics of the observation (f32 μ_φ's).
    pub obs_norm: Normalizer<O>,
    /// Layout of the observation.
    pub obs: ObservationKind,
}

// SAFETY: every field is Zeroable; ObservationKind's discriminant 0 exists.
unsafe impl<const O: usize, const P1: usize, const P2: usize> Zeroable for QuantizedPolicy<O, P1, P2> {}

impl<const O: usize, const P1: usize, const P2: usize> QuantizedPolicy<O, P1, P2> {
    /// `p` with its mean network quantized on `calibration` (normalized observations, from
    /// [`GaussianPolicy::observation`] of the states the policy acts in).
    pub fn quantize(p: &GaussianPolicy<O, P1, P2>, calibration: &[[f32; O]]) -> Result<Self, QuantError> {
        Ok(Self { net: quantize(&p.mean, calibration)?, obs_norm: p.obs_norm.clone(), obs: p.obs })
    }
}

impl<const O: usize, const P1: usize, const P2: usize> MeanPolicy for QuantizedPolicy<O, P1, P2> {
    fn mean_action(&self, g: &ArmGeometry, s: &ArmState, task: &Task<'_>) -> Action {
        match self.net.quantize_input(&self.obs.observe_normalized(g, s, trig(s.q), task, &self.obs_norm)) {
            Ok(x) => self.net.dequantize_output(&self.net.forward_q(&x)),
            Err(_) => [f32::NAN; ACTION],
        }
    }

    /// Bit-identical to `mean_action` lane by lane: the same f32 steps per lane, and the
    /// block kernel gives the single-input kernel's integers.
    fn mean_block(&self, g: &ArmGeometry, s: &[ArmState; LANES], task: &Task<'_>, out: &mut [Action; LANES]) {
        let sc: [Trig; LANES] = crate::arm::trig_block(s);
        self.mean_block_trig(g, s, &sc, task, out)
    }

    fn mean_block_trig(
        &self,
        g: &ArmGeometry,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        task: &Task<'_>,
        out: &mut [Action; LANES],
    ) {
        let mut ob: Block<O> = [[0.0; LANES]; O];
        self.obs.observe_block(g, s, sc, task, &self.obs_norm, &mut ob);
        let mut ok = [true; LANES];
        let mut x: QBlock<O> = [[0; LANES]; O];
        self.net.quantize_block(&ob, &mut x, &mut ok);
        let mut y: QBlock<ACTION> = [[0; LANES]; ACTION];
        self.net.forward_block_q(&x, &mut y);
        for (l, (o, ok)) in out.iter_mut().zip(ok).enumerate() {
            let yl: [i16; ACTION] =
                core::array::from_fn(|i| y.get(i).and_then(|r| r.get(l)).copied().unwrap_or(0));
            *o = if ok { self.net.dequantize_output(&yl) } else { [f32::NAN; ACTION] };
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::arm::Obstacle;
    use crate::mlp::Activation;
    use rand_core::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use std::vec::Vec;

    fn u(rng: &mut Xoshiro256PlusPlus) -> f32 {
        (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
    }

    fn state(rng: &mut Xoshiro256PlusPlus) -> ArmState {
        ArmState::from_array([u(rng) * 3.0, u(rng) * 3.0, u(rng) * 5.0, u(rng) * 5.0])
    }

    const G: ArmGeometry = ArmGeometry::REACHER;

    fn policy() -> (std::boxed::Box<GaussianPolicy<13, 16, 16>>, std::boxed::Box<QuantizedPolicy<13, 16, 16>>)
    {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut p = std::boxed::Box::new(GaussianPolicy::<13, 16, 16>::ZERO);
        p.obs = ObservationKind::Reacher13;
        p.mean.hidden = Activation::Tanh;
        p.mean.output = Activation::Tanh;
        p.mean.l1.weight.iter_mut().flatten().for_each(|w| *w = u(&mut rng) * 0.5);
        p.mean.l2.weight.iter_mut().flatten().for_each(|w| *w = u(&mut rng) * 0.4);
        p.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = u(&mut rng) * 0.4);
        let obstacles = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
        let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
        let calib: Vec<[f32; 13]> = (0..500).map(|_| p.observation(&G, &state(&mut rng), &task)).collect();
        let q = std::boxed::Box::new(QuantizedPolicy::quantize(&p, &calib).unwrap());
        (p, q)
    }

    #[test]
    fn block_equals_single_bitwise_close_to_f32_and_nan_fails_closed() {
        let (p, q) = policy();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(6);
        let obstacles = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
        let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
        let mut worst = 0.0f32;
        for _ in 0..20 {
            let mut s: [ArmState; LANES] = core::array::from_fn(|_| state(&mut rng));
            s[3] = ArmState::from_array([f32::NAN, 0.0, 0.0, 0.0]);
            let mut out = [[0.0; ACTION]; LANES];
            q.mean_block(&G, &s, &task, &mut out);
            for (s, o) in s.iter().zip(&out) {
                let single = q.mean_action(&G, s, &task);
                assert_eq!(single.map(f32::to_bits), o.map(f32::to_bits));
                if s.is_finite() {
                    let f = p.mean_action(&G, s, &task);
                    worst = worst.max((f[0] - o[0]).abs()).max((f[1] - o[1]).abs());
                }
            }
            assert!(out[3].iter().all(|v| v.is_nan()), "a NaN state gives a NaN mean");
        }
        // Actions in [-1, 1]: the Q15 tanh and the int16 activations cost a few 1e-3.
        assert!(worst < 1e-2, "|int16 - f32| = {worst}");
    }
}
