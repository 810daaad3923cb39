//! The AVX-512 VNNI block kernel: `vpdpwssd` does two int16 multiply-accumulates per 32-bit
//! lane (32 per instruction), with the wrapping int32 adds of the format.
//!
//! The block is feature-major (`x[i][lane]`, 32 lanes: one zmm per input), and `vpdpwssd`
//! wants pairs of inputs in each 32-bit lane, so each pair of input rows is interleaved in
//! registers (`vpunpcklwd` / `vpunpckhwd`, once per pair for the whole tile). That permutes
//! the candidates within each 128-bit lane; `vpackssdw` (the saturation to i16 the format
//! needs anyway) undoes exactly that permutation, so the stores are in candidate order.
//! tanh is vectorised too: the table's entry pairs are gathered (`vpgatherdd`).
//! Chosen at run time (`cpuid`), like the f32 kernels.

use super::{LANES, QBlock, QDense, QMlp, Requant};
use crate::mlp::Activation;
use core::arch::x86_64::*;

const _: () = assert!(LANES == 32);

/// Output rows per tile: 12 x 2 accumulators (24 of the 32 zmm), as the f32 AVX-512 tile.
const ROWS: usize = 12;

/// Two weights as one 32-bit lane: `lo` in the low half, as `vpdpwssd` (and the AVX2
/// kernel's `vpmaddwd`) pair them.
#[inline(always)]
pub(super) fn pair(lo: i16, hi: i16) -> i32 {
    (lo as u16 as u32 | (hi as u16 as u32) << 16) as i32
}

/// `R` rows of outputs, written through `y` (the first of `R` consecutive rows).
///
/// # Safety
/// `y` is valid for writes of `R` rows of `LANES` values; only where avx512f, avx512bw and
/// avx512vnni are enabled.
#[inline(always)]
#[allow(clippy::indexing_slicing, clippy::needless_range_loop)] // r < R, 2k + 1 < I: loop ranges are the array lengths.
unsafe fn tile<const I: usize, const R: usize>(
    rows: &[[i16; I]; R],
    bias: &[i32; R],
    x: &QBlock<I>,
    y: *mut [i16; LANES],
    rq: Requant,
) {
    // SAFETY: every load and store is of one `[i16; 32]` (64 bytes, one zmm, unaligned
    // access): the inputs' rows and the caller's R output rows.
    unsafe {
        let mut lo = [_mm512_setzero_si512(); R];
        let mut hi = [_mm512_setzero_si512(); R];
        for r in 0..R {
            lo[r] = _mm512_set1_epi32(bias[r]);
            hi[r] = lo[r];
        }
        let (pairs, rest) = x.as_chunks::<2>();
        for (k, p) in pairs.iter().enumerate() {
            let a = _mm512_loadu_si512(p[0].as_ptr().cast());
            let b = _mm512_loadu_si512(p[1].as_ptr().cast());
            let (xl, xh) = (_mm512_unpacklo_epi16(a, b), _mm512_unpackhi_epi16(a, b));
            for r in 0..R {
                let w = _mm512_set1_epi32(pair(rows[r][2 * k], rows[r][2 * k + 1]));
                lo[r] = _mm512_dpwssd_epi32(lo[r], xl, w);
                hi[r] = _mm512_dpwssd_epi32(hi[r], xh, w);
            }
        }
        if let [last] = rest {
            // An odd input count: the last input paired with a zero weight.
            let a = _mm512_loadu_si512(last.as_ptr().cast());
            let z = _mm512_setzero_si512();
            let (xl, xh) = (_mm512_unpacklo_epi16(a, z), _mm512_unpackhi_epi16(a, z));
            for r in 0..R {
                let w = _mm512_set1_epi32(pair(rows[r][I - 1], 0));
                lo[r] = _mm512_dpwssd_epi32(lo[r], xl, w);
                hi[r] = _mm512_dpwssd_epi32(hi[r], xh, w);
            }
        }
        let half = _mm512_set1_epi32(rq.half);
        let count = _mm_cvtsi32_si128(rq.shift as i32);
        let zero = _mm512_setzero_si512();
        for r in 0..R {
            let (l, h) = match rq.act {
                Activation::Tanh => (tanh16(lo[r], rq.acc_frac), tanh16(hi[r], rq.acc_frac)),
                act => {
                    let mut l = _mm512_sra_epi32(_mm512_add_epi32(lo[r], half), count);
                    let mut h = _mm512_sra_epi32(_mm512_add_epi32(hi[r], half), count);
                    if act == Activation::Relu {
                        l = _mm512_max_epi32(l, zero);
                        h = _mm512_max_epi32(h, zero);
                    }
                    (l, h)
                }
            };
            _mm512_storeu_si512(y.add(r).cast(), _mm512_packs_epi32(l, h));
        }
    }
}

/// [`super::tanh_q`] of 16 accumulators, in u32 lanes: |i32::MIN| = 2³¹ is exact unsigned,
/// and clamping before a left shift (by k ≤ 16, of the limit 2¹⁹) equals the scalar
/// function's shift in i64 then clamp. The table's entry pair at `idx` is one gathered
/// 32-bit word.
#[inline(always)]
fn tanh16(acc: __m512i, acc_frac: u32) -> __m512i {
    use super::{TANH_ARG_FRAC, TANH_N, TANH_SHIFT, TANH_TABLE};
    let lim = (TANH_N as u32) << TANH_SHIFT;
    // SAFETY: register-only operations, and a gather of 32-bit words at byte offsets
    // 2·idx with idx ≤ TANH_N: inside the TANH_N + 2 entries of the table. Runs only where
    // avx512f is enabled.
    unsafe {
        let a = _mm512_abs_epi32(acc);
        let t = if acc_frac >= TANH_ARG_FRAC {
            let c = _mm_cvtsi32_si128((acc_frac - TANH_ARG_FRAC) as i32);
            _mm512_min_epu32(_mm512_srl_epi32(a, c), _mm512_set1_epi32(lim as i32))
        } else {
            let k = TANH_ARG_FRAC - acc_frac;
            let c = _mm_cvtsi32_si128(k as i32);
            _mm512_sll_epi32(_mm512_min_epu32(a, _mm512_set1_epi32((lim >> k) as i32)), c)
        };
        let idx = _mm512_srli_epi32::<TANH_SHIFT>(t);
        let frac = _mm512_and_si512(t, _mm512_set1_epi32((1 << TANH_SHIFT) - 1));
        let g = _mm512_i32gather_epi32::<2>(idx, TANH_TABLE.as_ptr().cast());
        let y0 = _mm512_and_si512(g, _mm512_set1_epi32(0xffff));
        let y1 = _mm512_srli_epi32::<16>(g);
        let d = _mm512_mullo_epi32(_mm512_sub_epi32(y1, y0), frac);
        let round = _mm512_set1_epi32(1 << (TANH_SHIFT - 1));
        let y = _mm512_add_epi32(y0, _mm512_srai_epi32::<TANH_SHIFT>(_mm512_add_epi32(d, round)));
        let neg = _mm512_cmplt_epi32_mask(acc, _mm512_setzero_si512());
        _mm512_mask_sub_epi32(y, neg, _mm512_setzero_si512(), y)
    }
}

/// A layer in tiles of [`ROWS`], then 4, 2, 1 rows.
///
/// # Safety
/// The CPU must support AVX-512F, AVX-512BW and AVX-512 VNNI and the OS save the zmm state
/// ([`vnni`] said so).
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn layer_vnni<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: &mut QBlock<O>,
    rq: Requant,
) {
    // SAFETY: y is O rows, borrowed mutably; the ISA is this function's.
    unsafe { rows_vnni(d, x, y.as_mut_ptr(), rq) }
}

/// The rows of a layer, written through `y`.
///
/// # Safety
/// `y` is valid for writes of `O` rows of `LANES` values; as [`tile`] for the ISA.
#[inline(always)]
unsafe fn rows_vnni<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: *mut [i16; LANES],
    rq: Requant,
) {
    let (rows_n, rest) = d.weight.as_chunks::<ROWS>();
    let (b_n, b_rest) = d.bias.as_chunks::<ROWS>();
    let (rows4, rest) = rest.as_chunks::<4>();
    let (b4, b_rest) = b_rest.as_chunks::<4>();
    let (rows2, rest) = rest.as_chunks::<2>();
    let (b2, b_rest) = b_rest.as_chunks::<2>();
    let mut r = 0usize;
    // SAFETY: the tiles cover rows 0..O once each (the chunks partition the weight rows), so
    // every y.add(r) tile is inside the caller's O rows.
    unsafe {
        for (rows, b) in rows_n.iter().zip(b_n) {
            tile::<I, ROWS>(rows, b, x, y.add(r), rq);
            r += ROWS;
        }
        for (rows, b) in rows4.iter().zip(b4) {
            tile::<I, 4>(rows, b, x, y.add(r), rq);
            r += 4;
        }
        for (rows, b) in rows2.iter().zip(b2) {
            tile::<I, 2>(rows, b, x, y.add(r), rq);
            r += 2;
        }
        for (row, b) in rest.iter().zip(b_rest) {
            tile::<I, 1>(core::array::from_ref(row), core::array::from_ref(b), x, y.add(r), rq);
            r += 1;
        }
    }
}

/// The network, its hidden activations never zeroed: each layer writes every value before
/// the next reads it (as the f32 `mlp_avx512`).
///
/// # Safety
/// As [`layer_vnni`].
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn mlp_vnni<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &QMlp<I, H1, H2, O>,
    x: &QBlock<I>,
    y: &mut QBlock<O>,
) {
    let mut h1 = core::mem::MaybeUninit::<QBlock<H1>>::uninit();
    let mut h2 = core::mem::MaybeUninit::<QBlock<H2>>::uninit();
    let (hidden, output) = (m.hidden, m.output);
    // SAFETY: `rows_vnni` writes all H1 (H2) rows of its output, so each buffer is
    // initialised before `assume_init_ref`; the pointers are the buffers' own.
    unsafe {
        rows_vnni(&m.l1, x, h1.as_mut_ptr().cast(), Requant::of(&m.l1, hidden));
        rows_vnni(&m.l2, h1.assume_init_ref(), h2.as_mut_ptr().cast(), Requant::of(&m.l2, hidden));
        rows_vnni(&m.l3, h2.assume_init_ref(), y.as_mut_ptr(), Requant::of(&m.l3, output));
    }
}

/// [`tanh16`] on an array, for the tests.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(test)]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn tanh_lanes(acc: &[i32; 16], acc_frac: u32) -> [i32; 16] {
    let mut out = [0i32; 16];
    // SAFETY: 64-byte loads and stores of 16-element i32 arrays.
    unsafe {
        let y = tanh16(_mm512_loadu_si512(acc.as_ptr().cast()), acc_frac);
        _mm512_storeu_si512(out.as_mut_ptr().cast(), y);
    }
    out
}

static VNNI: core::sync::atomic::AtomicU8 = core::sync::atomic::AtomicU8::new(0);

/// True when the CPU has AVX-512F, AVX-512BW and AVX-512 VNNI and the OS saves the opmask
/// and zmm state (cpuid leaf 7: EBX bits 16, 30, ECX bit 11; XCR0 bits 1-2 and 5-7). Asked
/// once.
pub(super) fn vnni() -> bool {
    use core::sync::atomic::Ordering;
    match VNNI.load(Ordering::Relaxed) {
        1 => return false,
        2 => return true,
        _ => {}
    }
    let c = crate::mlp::x86::cpu();
    let has = c.xcr0 & 0b1110_0110 == 0b1110_0110
        && c.l7_ebx & (1 << 16) != 0
        && c.l7_ebx & (1 << 30) != 0
        && c.l7_ecx & (1 << 11) != 0;
    VNNI.store(if has { 2 } else { 1 }, Ordering::Relaxed);
    has
}
