//! The AVX2 block kernel: `vpmaddwd` multiplies int16 pairs and adds each pair into one int32
//! (16 products per instruction), `vpaddd` accumulates with the wrapping int32 adds of the
//! format. `vpmaddwd`'s one overflowing case, (−2¹⁵)² + (−2¹⁵)², gives 0x8000_0000: the
//! wrapping sum. Sums modulo 2³² do not depend on their order, so every output is the
//! integer reference's bit for bit. The requantization is vectorised as in the AVX-512
//! kernel (tanh's table pairs gathered with `vpgatherdd`). Picked at run time on a CPU with
//! AVX2 and without AVX-512 VNNI.
//!
//! The block is feature-major (`x[i][lane]`, 32 lanes: two ymm per input). `vpmaddwd`
//! wants a pair of inputs in each 32-bit lane, so each pair of input rows is interleaved
//! (`vpunpcklwd` / `vpunpckhwd`): within each 128-bit half, the low four candidates go to
//! one register and the high four to the other. `vpackssdw` of the two (the saturation to
//! i16 the format needs anyway) interleaves them back by 128-bit halves: candidate order.

use super::x86::pair;
use super::{LANES, QBlock, QDense, QMlp, Requant};
use crate::mlp::Activation;
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

const _: () = assert!(LANES == 32);

/// Output rows per tile, which covers half a block (16 candidates: two registers of
/// candidate pairs per row), as the f32 AVX2 tile: 4 rows x 2 accumulators for a layer of
/// at most [`NARROW`] inputs, 6 x 2 for a wider one (with the 2 inputs and the broadcast
/// weight pair, 15 of the 16 ymm).
const ROWS_NARROW: usize = 4;
/// See [`ROWS_NARROW`].
const ROWS_WIDE: usize = 6;
/// The widest layer (inputs) that takes [`ROWS_NARROW`] rows per tile.
const NARROW: usize = 128;

/// The two inputs `a`, `b` of 32 candidates as four registers of candidate pairs:
/// candidates 0-3 and 8-11, 4-7 and 12-15, 16-19 and 24-27, 20-23 and 28-31.
///
/// # Safety
/// Only where avx2 is enabled.
#[inline(always)]
unsafe fn interleave(a: &[i16; LANES], b: &[i16; LANES]) -> [__m256i; 4] {
    // SAFETY: four 32-byte loads, each of 16 of the 32 values of `a` or `b`.
    unsafe {
        let (a0, a1) = (_mm256_loadu_si256(a.as_ptr().cast()), _mm256_loadu_si256(a.as_ptr().add(16).cast()));
        let (b0, b1) = (_mm256_loadu_si256(b.as_ptr().cast()), _mm256_loadu_si256(b.as_ptr().add(16).cast()));
        [
            _mm256_unpacklo_epi16(a0, b0),
            _mm256_unpackhi_epi16(a0, b0),
            _mm256_unpacklo_epi16(a1, b1),
            _mm256_unpackhi_epi16(a1, b1),
        ]
    }
}

/// `R` rows of outputs for the 16 candidates of half `h` (0 or 1: candidates `16h..16h+16`,
/// the registers `2h` and `2h + 1` of each pair), from the inputs interleaved in pairs
/// (`pairs[k]`: inputs 2k and 2k + 1, an odd last input with 0; [`interleave`]).
///
/// # Safety
/// `h < 2`; `y` is valid for writes of `R` rows of `LANES` values (the first of `R`
/// consecutive rows); only where avx2 is enabled.
#[inline(always)]
#[allow(clippy::indexing_slicing, clippy::needless_range_loop)] // r < R, q < 2, 2h + 1 < 4, 2k + 1 < I: loop ranges are the array lengths.
unsafe fn tile<const I: usize, const R: usize>(
    rows: &[[i16; I]; R],
    bias: &[i32; R],
    pairs: &[[__m256i; 4]],
    y: *mut [i16; LANES],
    rq: Requant,
    h: usize,
) {
    // SAFETY: register operations, and a 32-byte store of the 16 values of half h of one of
    // the caller's R output rows.
    unsafe {
        let mut acc = [[_mm256_setzero_si256(); 2]; R];
        for r in 0..R {
            acc[r] = [_mm256_set1_epi32(bias[r]); 2];
        }
        let (full, odd) = pairs.split_at(I / 2);
        for (k, p) in full.iter().enumerate() {
            let xs = [p[2 * h], p[2 * h + 1]];
            for r in 0..R {
                let w = _mm256_set1_epi32(pair(rows[r][2 * k], rows[r][2 * k + 1]));
                for q in 0..2 {
                    acc[r][q] = _mm256_add_epi32(acc[r][q], _mm256_madd_epi16(xs[q], w));
                }
            }
        }
        if let [p] = odd {
            // An odd input count: the last input paired with a zero weight.
            let xs = [p[2 * h], p[2 * h + 1]];
            for r in 0..R {
                let w = _mm256_set1_epi32(pair(rows[r][I - 1], 0));
                for q in 0..2 {
                    acc[r][q] = _mm256_add_epi32(acc[r][q], _mm256_madd_epi16(xs[q], w));
                }
            }
        }
        let half = _mm256_set1_epi32(rq.half);
        let count = _mm_cvtsi32_si128(rq.shift as i32);
        let zero = _mm256_setzero_si256();
        for r in 0..R {
            let [lo, hi] = acc[r];
            let (l, hh) = match rq.act {
                Activation::Tanh => (tanh8(lo, rq.acc_frac), tanh8(hi, rq.acc_frac)),
                act => {
                    let mut l = _mm256_sra_epi32(_mm256_add_epi32(lo, half), count);
                    let mut hh = _mm256_sra_epi32(_mm256_add_epi32(hi, half), count);
                    if act == Activation::Relu {
                        l = _mm256_max_epi32(l, zero);
                        hh = _mm256_max_epi32(hh, zero);
                    }
                    (l, hh)
                }
            };
            _mm256_storeu_si256(y.add(r).cast::<i16>().add(16 * h).cast(), _mm256_packs_epi32(l, hh));
        }
    }
}

/// [`super::tanh_q`] of 8 accumulators, as the AVX-512 kernel's `tanh16`: in u32 lanes
/// (|i32::MIN| = 2³¹ is exact unsigned; clamping before a left shift by k ≤ 16 of the limit
/// 2¹⁹ equals the scalar shift in i64 then clamp), the table's entry pair at `idx` one
/// gathered 32-bit word, the odd symmetry a blend.
///
/// # Safety
/// Only where avx2 is enabled.
#[inline(always)]
unsafe fn tanh8(acc: __m256i, acc_frac: u32) -> __m256i {
    use super::{TANH_ARG_FRAC, TANH_N, TANH_SHIFT, TANH_TABLE};
    let lim = (TANH_N as u32) << TANH_SHIFT;
    // SAFETY: register-only operations, and a gather of 32-bit words at byte offsets
    // 2·idx with idx ≤ TANH_N: inside the TANH_N + 2 entries of the table.
    unsafe {
        let a = _mm256_abs_epi32(acc);
        let t = if acc_frac >= TANH_ARG_FRAC {
            let c = _mm_cvtsi32_si128((acc_frac - TANH_ARG_FRAC) as i32);
            _mm256_min_epu32(_mm256_srl_epi32(a, c), _mm256_set1_epi32(lim as i32))
        } else {
            let k = TANH_ARG_FRAC - acc_frac;
            let c = _mm_cvtsi32_si128(k as i32);
            _mm256_sll_epi32(_mm256_min_epu32(a, _mm256_set1_epi32((lim >> k) as i32)), c)
        };
        let idx = _mm256_srli_epi32::<{ TANH_SHIFT as i32 }>(t);
        let frac = _mm256_and_si256(t, _mm256_set1_epi32((1 << TANH_SHIFT) - 1));
        let g = _mm256_i32gather_epi32::<2>(TANH_TABLE.as_ptr().cast(), idx);
        let y0 = _mm256_and_si256(g, _mm256_set1_epi32(0xffff));
        let y1 = _mm256_srli_epi32::<16>(g);
        let d = _mm256_mullo_epi32(_mm256_sub_epi32(y1, y0), frac);
        let round = _mm256_set1_epi32(1 << (TANH_SHIFT - 1));
        let y = _mm256_add_epi32(y0, _mm256_srai_epi32::<{ TANH_SHIFT as i32 }>(_mm256_add_epi32(d, round)));
        let zero = _mm256_setzero_si256();
        let neg = _mm256_cmpgt_epi32(zero, acc);
        _mm256_blendv_epi8(y, _mm256_sub_epi32(zero, y), neg)
    }
}

/// A layer in tiles of `RW` rows (then 4, 2, 1) over each half block, written through `y`.
/// The inputs are interleaved once for all the tiles (on the stack: `64·I` bytes);
/// interleaving them in every tile was a quarter of its vector instructions.
///
/// # Safety
/// `y` is valid for writes of `O` rows of `LANES` values; only where avx2 is enabled.
#[inline(always)]
unsafe fn rows_n<const I: usize, const O: usize, const RW: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: *mut [i16; LANES],
    rq: Requant,
) {
    // Room for I pairs, of which the first ⌈I/2⌉ are written and read.
    let mut buf = MaybeUninit::<[[__m256i; 4]; I]>::uninit();
    let base = buf.as_mut_ptr().cast::<[__m256i; 4]>();
    let (full, odd) = x.as_chunks::<2>();
    let (rows_n, rest) = d.weight.as_chunks::<RW>();
    let (b_n, b_rest) = d.bias.as_chunks::<RW>();
    let (rows4, rest) = rest.as_chunks::<4>();
    let (b4, b_rest) = b_rest.as_chunks::<4>();
    let (rows2, rest) = rest.as_chunks::<2>();
    let (b2, b_rest) = b_rest.as_chunks::<2>();
    // SAFETY: k < ⌈I/2⌉ <= I slots of `buf` are written, then exactly those are read as a
    // slice; the tiles cover rows 0..O once each (the chunks partition the weight rows), so
    // every y.add(r) tile is inside the caller's O rows; h < 2.
    unsafe {
        for (k, p) in full.iter().enumerate() {
            base.add(k).write(interleave(&p[0], &p[1]));
        }
        if let [last] = odd {
            base.add(full.len()).write(interleave(last, &[0; LANES]));
        }
        let pairs = core::slice::from_raw_parts(base, I.div_ceil(2));
        for h in 0..2 {
            let mut r = 0usize;
            for (w, b) in rows_n.iter().zip(b_n) {
                tile::<I, RW>(w, b, pairs, y.add(r), rq, h);
                r += RW;
            }
            for (w, b) in rows4.iter().zip(b4) {
                tile::<I, 4>(w, b, pairs, y.add(r), rq, h);
                r += 4;
            }
            for (w, b) in rows2.iter().zip(b2) {
                tile::<I, 2>(w, b, pairs, y.add(r), rq, h);
                r += 2;
            }
            for (w, b) in rest.iter().zip(b_rest) {
                tile::<I, 1>(core::array::from_ref(w), core::array::from_ref(b), pairs, y.add(r), rq, h);
                r += 1;
            }
        }
    }
}

/// [`rows_n`] with the tile height for `I` inputs ([`ROWS_NARROW`] or [`ROWS_WIDE`]).
///
/// # Safety
/// As [`rows_n`].
#[inline(always)]
unsafe fn rows<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: *mut [i16; LANES],
    rq: Requant,
) {
    // SAFETY: the caller's promises.
    unsafe {
        if I <= NARROW {
            rows_n::<I, O, ROWS_NARROW>(d, x, y, rq)
        } else {
            rows_n::<I, O, ROWS_WIDE>(d, x, y, rq)
        }
    }
}

/// A layer through [`rows`].
///
/// # Safety
/// The CPU must support AVX2 and the OS save the ymm state ([`available`] said so).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn layer_avx2<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: &mut QBlock<O>,
    rq: Requant,
) {
    // SAFETY: `y` is O rows, borrowed mutably; the ISA is this function's.
    unsafe { rows(d, x, y.as_mut_ptr(), rq) }
}

/// The network, its hidden activations never zeroed: each layer writes every value before
/// the next reads it (as the f32 kernels').
///
/// # Safety
/// As [`layer_avx2`].
#[target_feature(enable = "avx2")]
pub(super) unsafe fn mlp_avx2<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &QMlp<I, H1, H2, O>,
    x: &QBlock<I>,
    y: &mut QBlock<O>,
) {
    let mut h1 = MaybeUninit::<QBlock<H1>>::uninit();
    let mut h2 = MaybeUninit::<QBlock<H2>>::uninit();
    let (hidden, output) = (m.hidden, m.output);
    // SAFETY: `rows` writes all H1 (H2) rows of its output, so each buffer is initialised
    // before `assume_init_ref`; the pointers are the buffers' own.
    unsafe {
        rows(&m.l1, x, h1.as_mut_ptr().cast(), Requant::of(&m.l1, hidden));
        rows(&m.l2, h1.assume_init_ref(), h2.as_mut_ptr().cast(), Requant::of(&m.l2, hidden));
        rows(&m.l3, h2.assume_init_ref(), y.as_mut_ptr(), Requant::of(&m.l3, output));
    }
}

/// True when the CPU has AVX2 (with FMA, as the f32 kernels ask) and the OS saves the ymm
/// state: the f32 kernels' detection, asked once.
pub(super) fn available() -> bool {
    !matches!(crate::mlp::x86::detect(), crate::mlp::x86::Isa::Portable)
}

/// [`tanh8`] on an array, for the tests.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(test)]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn tanh_lanes(acc: &[i32; 8], acc_frac: u32) -> [i32; 8] {
    let mut out = [0i32; 8];
    // SAFETY: 32-byte loads and stores of 8-element i32 arrays.
    unsafe {
        let y = tanh8(_mm256_loadu_si256(acc.as_ptr().cast()), acc_frac);
        _mm256_storeu_si256(out.as_mut_ptr().cast(), y);
    }
    out
}
