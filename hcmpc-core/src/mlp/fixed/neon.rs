//! The aarch64 int16 block kernel (NEON, chosen at compile time): `smlal` / `smlal2` by
//! element (`vmlal_laneq_s16`, `vmlal_high_laneq_s16`) widen four int16 products each to
//! int32 and add them with the wrapping adds of the format. The product of two int16 is
//! exact in int32, and sums modulo 2³² do not depend on their order, so every output is the
//! integer reference's bit for bit.
//!
//! The block is feature-major (`x[i][lane]`, 16 lanes: two q registers per input, four int32
//! accumulators per output row). Eight consecutive weights of a row are one q register, and
//! the by-element form multiplies the candidates' values by one of its lanes: no broadcast,
//! no interleaving, the candidates stay in order. The requantization is vectorised as the
//! x86 kernels do it (a wrapping add of the rounding term, an arithmetic shift, saturation to
//! int16, ReLU as a max); tanh too, except its table: NEON has no gather, so the entry pairs
//! are four scalar loads per register.
//!
//! Every intrinsic needs the `neon` target feature, which every aarch64 target enables (the
//! `unsafe` blocks below say so once per function).

use super::{LANES, QBlock, QDense, Requant, TANH_SHIFT, TANH_TABLE, TanhArg};
use crate::mlp::Activation;
use core::arch::aarch64::*;

const _: () = assert!(LANES == 16);

/// Output rows per tile: 4 x 4 accumulators, 4 weight registers (by-element `smlal` on
/// halfwords reads its weight from v0-v15) and the input's two: 22 of the 32 q registers.
const ROWS: usize = 4;

/// The candidates' values of one input as two q registers.
#[inline(always)]
fn load(x: &[i16; LANES]) -> [int16x8_t; 2] {
    let (halves, _) = x.as_chunks::<8>();
    // SAFETY: NEON (every aarch64 target); each load reads the eight values of one `h`.
    unsafe {
        let mut v = [vdupq_n_s16(0); 2];
        for (v, h) in v.iter_mut().zip(halves) {
            *v = vld1q_s16(h.as_ptr());
        }
        v
    }
}

/// One input's multiply-accumulates for every accumulator of the tile: the candidates'
/// values `x` times lane `J` of each row's weight register.
#[inline(always)]
fn mac_lane<const R: usize, const J: i32>(
    acc: &mut [[int32x4_t; 4]; R],
    w: &[int16x8_t; R],
    x: &[i16; LANES],
) {
    let [x0, x1] = load(x);
    // SAFETY: register-only NEON (every aarch64 target).
    unsafe {
        let (x0l, x1l) = (vget_low_s16(x0), vget_low_s16(x1));
        for (a, w) in acc.iter_mut().zip(w) {
            a[0] = vmlal_laneq_s16::<J>(a[0], x0l, *w);
            a[1] = vmlal_high_laneq_s16::<J>(a[1], x0, *w);
            a[2] = vmlal_laneq_s16::<J>(a[2], x1l, *w);
            a[3] = vmlal_high_laneq_s16::<J>(a[3], x1, *w);
        }
    }
}

/// [`super::TanhArg::apply`] on four accumulators: |acc| as a u32 (`abs` wraps i32::MIN to
/// itself, which is 2³¹ unsigned, as the scalar mask arithmetic gives), the same shifts and
/// clamp, the table pair per lane, the same interpolation and rounding, the sign as a mask.
#[inline(always)]
fn tanh4(acc: int32x4_t, ta: TanhArg) -> int32x4_t {
    // SAFETY: NEON (every aarch64 target); the stores and loads are of four-element arrays,
    // and t ≤ cap · 2^k ≤ TANH_N · 2^TANH_SHIFT (`TanhArg::of`), so each index i ≤ TANH_N
    // and the table's entries i and i + 1 are within its TANH_N + 2.
    unsafe {
        let m = vshrq_n_s32::<31>(acc);
        let a = vreinterpretq_u32_s32(vabsq_s32(acc));
        // `ushl` by a negative count shifts right; s < 32, k ≤ 16.
        let a = vshlq_u32(a, vdupq_n_s32(-(ta.s as i32)));
        let t = vshlq_u32(vminq_u32(a, vdupq_n_u32(ta.cap)), vdupq_n_s32(ta.k as i32));
        let idx = vshrq_n_u32::<{ TANH_SHIFT as i32 }>(t);
        let frac = vreinterpretq_s32_u32(vandq_u32(t, vdupq_n_u32((1 << TANH_SHIFT) - 1)));
        let mut ids = [0u32; 4];
        vst1q_u32(ids.as_mut_ptr(), idx);
        let (mut y0, mut y1) = ([0i32; 4], [0i32; 4]);
        for ((&i, y0), y1) in ids.iter().zip(&mut y0).zip(&mut y1) {
            // One unaligned 32-bit read, split by bytes as the scalar code does (either
            // endianness).
            let pair = TANH_TABLE.as_ptr().add(i as usize).cast::<u32>().read_unaligned();
            let [b0, b1, b2, b3] = pair.to_ne_bytes();
            *y0 = i16::from_ne_bytes([b0, b1]) as i32;
            *y1 = i16::from_ne_bytes([b2, b3]) as i32;
        }
        let (y0, y1) = (vld1q_s32(y0.as_ptr()), vld1q_s32(y1.as_ptr()));
        // |y1 − y0| · frac < 2¹⁵ · 2¹⁰: no overflow.
        let d = vmulq_s32(vsubq_s32(y1, y0), frac);
        let round = vdupq_n_s32(1 << (TANH_SHIFT - 1));
        let y = vaddq_s32(y0, vshrq_n_s32::<{ TANH_SHIFT as i32 }>(vaddq_s32(d, round)));
        vsubq_s32(veorq_s32(y, m), m)
    }
}

/// `R` rows of outputs for the 16 candidates.
#[inline(always)]
fn tile<const I: usize, const R: usize>(
    rows: &[[i16; I]; R],
    bias: &[i32; R],
    x: &QBlock<I>,
    y: &mut [[i16; LANES]; R],
    rq: Requant,
) {
    // SAFETY: NEON (every aarch64 target). The weight loads read values 8k .. 8k + 8 of a
    // row with k < I / 8 (so 8k + 7 < I); each store writes the eight values of one `h`.
    unsafe {
        let mut acc = [[vdupq_n_s32(0); 4]; R];
        for (a, &b) in acc.iter_mut().zip(bias) {
            *a = [vdupq_n_s32(b); 4];
        }
        // Inputs in eights: each row's eight weights one load.
        let (x8, x_rest) = x.as_chunks::<8>();
        for (k, x8) in x8.iter().enumerate() {
            let mut w = [vdupq_n_s16(0); R];
            for (w, row) in w.iter_mut().zip(rows) {
                *w = vld1q_s16(row.as_ptr().add(8 * k));
            }
            mac_lane::<R, 0>(&mut acc, &w, &x8[0]);
            mac_lane::<R, 1>(&mut acc, &w, &x8[1]);
            mac_lane::<R, 2>(&mut acc, &w, &x8[2]);
            mac_lane::<R, 3>(&mut acc, &w, &x8[3]);
            mac_lane::<R, 4>(&mut acc, &w, &x8[4]);
            mac_lane::<R, 5>(&mut acc, &w, &x8[5]);
            mac_lane::<R, 6>(&mut acc, &w, &x8[6]);
            mac_lane::<R, 7>(&mut acc, &w, &x8[7]);
        }
        // The last I mod 8 inputs, one weight each.
        for (a, row) in acc.iter_mut().zip(rows) {
            for (xi, &w) in x_rest.iter().zip(row.as_chunks::<8>().1) {
                let [x0, x1] = load(xi);
                a[0] = vmlal_n_s16(a[0], vget_low_s16(x0), w);
                a[1] = vmlal_high_n_s16(a[1], x0, w);
                a[2] = vmlal_n_s16(a[2], vget_low_s16(x1), w);
                a[3] = vmlal_high_n_s16(a[3], x1, w);
            }
        }
        let half = vdupq_n_s32(rq.half);
        // `sshl` by a negative count is an arithmetic shift right (truncating, as `>>`).
        let shift = vdupq_n_s32(-(rq.shift as i32));
        let ta = TanhArg::of(rq.acc_frac);
        for (y, a) in y.iter_mut().zip(&acc) {
            let (halves, _) = y.as_chunks_mut::<8>();
            for (h, a) in halves.iter_mut().zip(a.as_chunks::<2>().0) {
                let v = match rq.act {
                    // The result is within ±32 767: narrowing truncates as the scalar `as i16`.
                    Activation::Tanh => vmovn_high_s32(vmovn_s32(tanh4(a[0], ta)), tanh4(a[1], ta)),
                    act => {
                        let q = |a: int32x4_t| vshlq_s32(vaddq_s32(a, half), shift);
                        // `sqxtn`: saturation to int16.
                        let v = vqmovn_high_s32(vqmovn_s32(q(a[0])), q(a[1]));
                        if act == Activation::Relu { vmaxq_s16(v, vdupq_n_s16(0)) } else { v }
                    }
                };
                vst1q_s16(h.as_mut_ptr(), v);
            }
        }
    }
}

/// A layer in tiles of [`ROWS`], then 2, then 1 row.
pub(super) fn layer<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: &mut QBlock<O>,
    rq: Requant,
) {
    let (rows_n, rows_rest) = d.weight.as_chunks::<ROWS>();
    let (b_n, b_rest) = d.bias.as_chunks::<ROWS>();
    let (y_n, y_rest) = y.as_chunks_mut::<ROWS>();
    for ((rows, b), y) in rows_n.iter().zip(b_n).zip(y_n) {
        tile::<I, ROWS>(rows, b, x, y, rq);
    }
    let (rows2, rows_rest) = rows_rest.as_chunks::<2>();
    let (b2, b_rest) = b_rest.as_chunks::<2>();
    let (y2, y_rest) = y_rest.as_chunks_mut::<2>();
    for ((rows, b), y) in rows2.iter().zip(b2).zip(y2) {
        tile::<I, 2>(rows, b, x, y, rq);
    }
    for ((row, b), y) in rows_rest.iter().zip(b_rest).zip(y_rest.iter_mut()) {
        tile::<I, 1>(core::array::from_ref(row), core::array::from_ref(b), x, core::array::from_mut(y), rq);
    }
}

/// [`tanh4`] on an array, for the tests.
#[cfg(test)]
pub(super) fn tanh_lanes(acc: &[i32; 4], acc_frac: u32) -> [i32; 4] {
    let mut out = [0i32; 4];
    // SAFETY: NEON (every aarch64 target); a load and a store of four-element i32 arrays.
    unsafe { vst1q_s32(out.as_mut_ptr(), tanh4(vld1q_s32(acc.as_ptr()), TanhArg::of(acc_frac))) };
    out
}
