//! The aarch64 kernels: NEON is part of the base architecture, so they are chosen at compile
//! time, with no detection. Each dense output is a chain of `fmla` (one rounding per
//! multiply-add) in the contract's order.
//!
//! The block is feature-major (`x[i][lane]`, [`LANES`] = 16 candidates: four q registers per
//! input). A tile holds [`ROWS`] output rows x 4 accumulators; four consecutive weights of a
//! row are one q register, and `fmla` by element (`vfmaq_laneq_f32`) multiplies the
//! candidates' values by one of them, so a weight costs a quarter of a load and no broadcast.
//! Per output and lane the chain still runs bias, input 0, input 1, …: only which register
//! holds the weight differs from the portable tile. ReLU and tanh are vectorised with the
//! scalar functions' operations (comparisons and selects, separate multiplies and adds, one
//! division), so they give the scalar bits.
//!
//! Every intrinsic needs the `neon` target feature, which every aarch64 target enables (the
//! `unsafe` blocks below say so once per function).

use super::{Activation, Block, LANES};
use core::arch::aarch64::*;

/// q registers per block row.
const Q: usize = LANES / 4;
const _: () = assert!(LANES == 16);

/// Output rows per tile: 4 x 4 accumulators, 4 weight quads and the input's 4 registers (24
/// of the 32 q registers). Sixteen independent chains cover the `fmla` latency of the cores
/// aarch64 robots carry (4 cycles at 2 per cycle on the Cortex-A76/A78, 7 on the A72)
/// without spilling.
pub(super) const ROWS: usize = 4;

/// The hardware `fmadd` on one float: the single-input kernel's fused multiply-add.
pub(super) struct Hw;
impl super::Fma for Hw {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        // SAFETY: register-only NEON (enabled on every aarch64 target). c + a · b, rounded
        // once: `fmadd`.
        unsafe { vfmas_lane_f32::<0>(c, a, vdup_n_f32(b)) }
    }
}

/// The candidates' values of one input as four q registers.
#[inline(always)]
fn load(x: &[f32; LANES]) -> [float32x4_t; Q] {
    let (quads, _) = x.as_chunks::<4>();
    // SAFETY: NEON (every aarch64 target); each load reads the four floats of one `q`.
    unsafe {
        let mut v = [vdupq_n_f32(0.0); Q];
        for (v, q) in v.iter_mut().zip(quads) {
            *v = vld1q_f32(q.as_ptr());
        }
        v
    }
}

/// One input's multiply-adds for every accumulator of the tile: the input's values `x` times
/// lane `J` of each row's weight quad.
#[inline(always)]
fn mac_lane<const R: usize, const J: i32>(
    acc: &mut [[float32x4_t; Q]; R],
    w: &[float32x4_t; R],
    x: &[f32; LANES],
) {
    let xs = load(x);
    for (acc, w) in acc.iter_mut().zip(w) {
        for (a, x) in acc.iter_mut().zip(&xs) {
            // SAFETY: register-only NEON (every aarch64 target).
            *a = unsafe { vfmaq_laneq_f32::<J>(*a, *x, *w) };
        }
    }
}

/// `max(x, 0)` as [`super::relu`]: a lane is cleared only where `x < 0`, which is false for
/// NaN and for −0 (`fmax` would turn −0 into +0).
#[inline(always)]
fn relu4(x: float32x4_t) -> float32x4_t {
    // SAFETY: register-only NEON (every aarch64 target).
    unsafe { vreinterpretq_f32_u32(vbicq_u32(vreinterpretq_u32_f32(x), vcltzq_f32(x))) }
}

/// [`super::tanh`] on four lanes: the same clamp (NaN compares false and stays), the same
/// multiplies and adds in the same order (never fused), the same correctly rounded division.
#[inline(always)]
fn tanh4(x: float32x4_t) -> float32x4_t {
    use super::tanh_k::{A1, A3, A5, A7, A9, A11, A13, B0, B2, B4, B6, CLAMP};
    // SAFETY: register-only NEON (every aarch64 target).
    unsafe {
        let (hi, lo) = (vdupq_n_f32(CLAMP), vdupq_n_f32(-CLAMP));
        let x = vbslq_f32(vcgtq_f32(x, hi), hi, x);
        let x = vbslq_f32(vcltq_f32(x, lo), lo, x);
        let x2 = vmulq_f32(x, x);
        let step = |p: float32x4_t, k: f32| vaddq_f32(vmulq_f32(p, x2), vdupq_n_f32(k));
        let p = vdupq_n_f32(A13);
        let p = step(p, A11);
        let p = step(p, A9);
        let p = step(p, A7);
        let p = step(p, A5);
        let p = step(p, A3);
        let p = step(p, A1);
        let p = vmulq_f32(p, x);
        let q = vdupq_n_f32(B6);
        let q = step(q, B4);
        let q = step(q, B2);
        let q = step(q, B0);
        vdivq_f32(p, q)
    }
}

/// `y = act(W x + b)` for `R` rows and the 16 candidates.
#[inline(always)]
fn tile<const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: &mut [[f32; LANES]; R],
    act: Activation,
) {
    // SAFETY: NEON (every aarch64 target). The weight loads read floats 4k .. 4k + 4 of a
    // row with k < I / 4 (so 4k + 3 < I); each store writes the four floats of one `q`.
    unsafe {
        let mut acc = [[vdupq_n_f32(0.0); Q]; R];
        for (acc, &b) in acc.iter_mut().zip(bias) {
            *acc = [vdupq_n_f32(b); Q];
        }
        // Inputs in fours: each row's four weights one load, then the four inputs in order.
        let (x4, x_rest) = x.as_chunks::<4>();
        for (k, x4) in x4.iter().enumerate() {
            let mut w = [vdupq_n_f32(0.0); R];
            for (w, row) in w.iter_mut().zip(rows) {
                *w = vld1q_f32(row.as_ptr().add(4 * k));
            }
            mac_lane::<R, 0>(&mut acc, &w, &x4[0]);
            mac_lane::<R, 1>(&mut acc, &w, &x4[1]);
            mac_lane::<R, 2>(&mut acc, &w, &x4[2]);
            mac_lane::<R, 3>(&mut acc, &w, &x4[3]);
        }
        // The last I mod 4 inputs, one weight each (still in order within each chain).
        for (acc, row) in acc.iter_mut().zip(rows) {
            for (xi, &w) in x_rest.iter().zip(row.as_chunks::<4>().1) {
                for (a, x) in acc.iter_mut().zip(&load(xi)) {
                    *a = vfmaq_n_f32(*a, *x, w);
                }
            }
        }
        for (y, acc) in y.iter_mut().zip(&acc) {
            let (quads, _) = y.as_chunks_mut::<4>();
            for (q, &a) in quads.iter_mut().zip(acc) {
                let v = match act {
                    Activation::Identity => a,
                    Activation::Relu => relu4(a),
                    Activation::Tanh => tanh4(a),
                };
                vst1q_f32(q.as_mut_ptr(), v);
            }
        }
    }
}

/// The NEON tile.
pub(super) struct Neon;
impl super::Tile for Neon {
    #[inline(always)]
    fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        act: Activation,
    ) {
        tile(rows, bias, x, y, act);
    }
}

/// `f` on an array of four, for the tests.
#[cfg(test)]
fn on_array(x: &[f32; 4], f: fn(float32x4_t) -> float32x4_t) -> [f32; 4] {
    let mut out = [0.0f32; 4];
    // SAFETY: NEON (every aarch64 target); a load and a store of four-float arrays.
    unsafe { vst1q_f32(out.as_mut_ptr(), f(vld1q_f32(x.as_ptr()))) };
    out
}

/// [`tanh4`] on an array, for the tests.
#[cfg(test)]
pub(super) fn tanh_lanes(x: &[f32; 4]) -> [f32; 4] {
    on_array(x, tanh4)
}

/// [`relu4`] on an array, for the tests.
#[cfg(test)]
pub(super) fn relu_lanes(x: &[f32; 4]) -> [f32; 4] {
    on_array(x, relu4)
}
