//! The x86-64 kernels: each dense output a chain of `vfmadd` (one rounding per
//! multiply-add), in the contract's order. A build with AVX2 and FMA enabled at compile time
//! (e.g. `-C target-cpu=native`) inlines its tile into every layer; a plain build (SSE2 only)
//! asks the CPU once (`cpuid`, `xgetbv`; no std needed) and runs each layer through the widest
//! kernel it has: the same tiles, compiled with the features enabled for that one function. A
//! CPU without FMA gets the portable tile with the software `libm::fmaf`: the same bits, slowly.

use super::{Activation, Block, LANES};
use core::arch::x86_64::*;

/// 512-bit registers per block row.
const Z: usize = LANES / 16;
const _: () = assert!(LANES.is_multiple_of(16));

/// Output rows per AVX-512 tile: 12 x 2 accumulators (24 of the 32 zmm; the FMA latency
/// needs 8). Per input, 2 loads of the candidates' values and 12 weight broadcasts feed 24
/// FMAs: the load ports, not the FMA ports, bound a tile with fewer rows. Measured on the
/// Xeon (same run, best of 10): 64x64 layer 131 / 140 / 155 / 153 GFLOP/s with 4 / 6 / 8 /
/// 12 rows, 500x500 148 / 164 / 170 / 179.
pub(super) const AVX512_ROWS: usize = 12;
/// Output rows per AVX2 tile, which covers half a block (16 candidates, two ymm per row):
/// 4 rows x 2 accumulators for a layer of at most [`AVX2_NARROW`] inputs, 6 x 2 for a wider
/// one (12 accumulators, 2 inputs and the broadcast weight: 15 of the 16 ymm). Per input,
/// 2 loads of the candidates' values feed 2·R FMAs: the wide tile reads a third of the
/// inputs the whole-block 2 x 4 tile read per FMA, which counts when the inputs are not in
/// L1 (500 inputs x 32 candidates are 64 KB); on a narrow layer the shorter tile's lower
/// overhead wins. Measured on an AMD EPYC (AVX2, same run, best of 15, share of the FMA
/// peak): 64x64 0.92 with 2 x 4, 0.98 with 4 x 2, 0.86 with 6 x 2; 500x500 0.86, 0.82,
/// 0.90.
pub(super) const AVX2_ROWS_NARROW: usize = 4;
/// See [`AVX2_ROWS_NARROW`].
pub(super) const AVX2_ROWS_WIDE: usize = 6;
/// The widest layer (inputs) that takes [`AVX2_ROWS_NARROW`] rows per tile: 128 inputs of
/// a block are 16 KB, half of a 32 KB L1.
pub(super) const AVX2_NARROW: usize = 128;
/// Candidates per AVX2 tile: half a block.
const HALF: usize = LANES / 2;
const _: () = assert!(HALF == 16);

/// The hardware `vfmadd` on one float. Only inside functions with `fma` enabled.
pub(super) struct Hw;
impl super::Fma for Hw {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        // SAFETY: register-only; used only where `fma` is enabled (at compile time, or in a
        // `#[target_feature]` function run after `detect` found it).
        unsafe { _mm_cvtss_f32(_mm_fmadd_ss(_mm_set_ss(a), _mm_set_ss(b), _mm_set_ss(c))) }
    }
}

/// `R` rows of outputs, written through `y` (the first of `R` consecutive rows), then tanh
/// on them when asked.
///
/// # Safety
/// `y` is valid for writes (and, for tanh, reads after them) of `R` rows of `LANES` floats;
/// only where avx512f is enabled (at compile time, or in a function that enables it after
/// the CPU said it has it).
#[inline(always)]
#[allow(clippy::indexing_slicing, clippy::needless_range_loop)] // r < R, i < I, k < Z: loop ranges are the array lengths.
unsafe fn tile_avx512<const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: *mut [f32; LANES],
    act: Activation,
) {
    let relu = act == Activation::Relu;
    // SAFETY: every pointer below is into a `[f32; LANES]` at offset 16k < LANES (the inputs'
    // rows, and the caller's R output rows), so each 16-float unaligned load/store stays
    // inside its array.
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); Z]; R];
        for r in 0..R {
            acc[r] = [_mm512_set1_ps(bias[r]); Z];
        }
        for i in 0..I {
            let p = x[i].as_ptr();
            let mut xs = [_mm512_setzero_ps(); Z];
            for (k, v) in xs.iter_mut().enumerate() {
                *v = _mm512_loadu_ps(p.add(16 * k));
            }
            for r in 0..R {
                let w = _mm512_set1_ps(rows[r][i]);
                for k in 0..Z {
                    acc[r][k] = _mm512_fmadd_ps(w, xs[k], acc[r][k]);
                }
            }
        }
        if relu {
            // max(0, x) returns its second operand for NaN and for ±0: exactly `relu`.
            // Indexed, not `iter().flatten()`: that kept the accumulators in memory and
            // copied them out with a `memcpy` per tile (4 % of a small full-K step).
            let z = _mm512_setzero_ps();
            for r in 0..R {
                for k in 0..Z {
                    acc[r][k] = _mm512_max_ps(z, acc[r][k]);
                }
            }
        }
        for r in 0..R {
            let p = y.add(r).cast::<f32>();
            for k in 0..Z {
                _mm512_storeu_ps(p.add(16 * k), acc[r][k]);
            }
        }
        if act == Activation::Tanh {
            for r in 0..R {
                let p = y.add(r).cast::<f32>();
                for l in 0..LANES {
                    p.add(l).write(super::tanh(p.add(l).read()));
                }
            }
        }
    }
}

/// A tile written through a raw pointer: the networks' hidden buffers are uninitialised
/// until a layer writes them, so no `&mut` to them is made.
trait RawTile {
    /// `R` rows of outputs through `y` (the first of `R` consecutive rows), activated.
    ///
    /// # Safety
    /// `y` is valid for writes (and, for tanh, reads after them) of `R` rows of `LANES`
    /// floats; only where the tile's ISA is enabled.
    unsafe fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: *mut [f32; LANES],
        act: Activation,
    );
}

/// The AVX-512F tile ([`tile_avx512`]; tanh, when asked, after the stores).
struct Avx512;
impl RawTile for Avx512 {
    #[inline(always)]
    unsafe fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: *mut [f32; LANES],
        act: Activation,
    ) {
        // SAFETY: the caller's promises.
        unsafe { tile_avx512(rows, bias, x, y, act) }
    }
}

/// The AVX2 + FMA tile ([`tile_avx2`]).
struct Avx2;
impl RawTile for Avx2 {
    #[inline(always)]
    unsafe fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: *mut [f32; LANES],
        act: Activation,
    ) {
        // SAFETY: the caller's promises.
        unsafe { tile_avx2(rows, bias, x, y, act) }
    }
}

/// The rows of a layer through the tile `T`, written through `y`: tiles of `RW` rows, then
/// the tail in tiles of 4, 2, 1 (as `Dense::layer_with`).
///
/// # Safety
/// `y` is valid for writes of `O` rows of `LANES` floats; as [`RawTile::tile`] for the ISA.
#[inline(always)]
unsafe fn rows<T: RawTile, const I: usize, const O: usize, const RW: usize>(
    d: &super::Dense<I, O>,
    x: &Block<I>,
    y: *mut [f32; LANES],
    act: Activation,
) {
    let (rows_n, rest) = d.weight.as_chunks::<RW>();
    let (b_n, b_rest) = d.bias.as_chunks::<RW>();
    let (rows4, rest) = rest.as_chunks::<4>();
    let (b4, b_rest) = b_rest.as_chunks::<4>();
    let (rows2, rest) = rest.as_chunks::<2>();
    let (b2, b_rest) = b_rest.as_chunks::<2>();
    let mut r = 0usize;
    // SAFETY: the tiles cover rows 0..O once each (the chunks partition the weight rows), so
    // every y.add(r) tile is inside the caller's O rows.
    unsafe {
        for (w, b) in rows_n.iter().zip(b_n) {
            T::tile::<I, RW>(w, b, x, y.add(r), act);
            r += RW;
        }
        for (w, b) in rows4.iter().zip(b4) {
            T::tile::<I, 4>(w, b, x, y.add(r), act);
            r += 4;
        }
        for (w, b) in rows2.iter().zip(b2) {
            T::tile::<I, 2>(w, b, x, y.add(r), act);
            r += 2;
        }
        for (w, b) in rest.iter().zip(b_rest) {
            T::tile::<I, 1>(core::array::from_ref(w), core::array::from_ref(b), x, y.add(r), act);
            r += 1;
        }
    }
}

/// [`rows`] through the AVX-512F tile, [`AVX512_ROWS`] rows per tile.
///
/// # Safety
/// As [`rows`].
#[inline(always)]
unsafe fn rows_avx512<const I: usize, const O: usize>(
    d: &super::Dense<I, O>,
    x: &Block<I>,
    y: *mut [f32; LANES],
    act: Activation,
) {
    // SAFETY: the caller's promises.
    unsafe { rows::<Avx512, I, O, AVX512_ROWS>(d, x, y, act) }
}

/// The network through the AVX-512F tiles, its hidden activations never zeroed: each
/// layer writes every value before the next reads it (zeroing 2 × 8 KB per block and network
/// was about 4 % of the small full-K step).
///
/// # Safety
/// As [`layer_avx512`].
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn mlp_avx512<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &super::Mlp<I, H1, H2, O>,
    x: &Block<I>,
    y: &mut Block<O>,
) {
    let mut h1 = core::mem::MaybeUninit::<Block<H1>>::uninit();
    let mut h2 = core::mem::MaybeUninit::<Block<H2>>::uninit();
    // SAFETY: `rows_avx512` writes all H1 (H2) rows of its output, so each buffer is
    // initialised before `assume_init_ref`; the pointers are the buffers' own.
    unsafe {
        rows_avx512(&m.l1, x, h1.as_mut_ptr().cast(), m.hidden);
        rows_avx512(&m.l2, h1.assume_init_ref(), h2.as_mut_ptr().cast(), m.hidden);
        rows_avx512(&m.l3, h2.assume_init_ref(), y.as_mut_ptr(), m.output);
    }
}

/// `R` rows of outputs for the 16 candidates from `off` (0 or [`HALF`]), written through
/// `y` (the first of `R` consecutive rows), ReLU when asked.
///
/// # Safety
/// `off + 16 <= LANES`; `y` valid for writes of `R` rows of `LANES` floats; only where avx2
/// and fma are enabled.
#[inline(always)]
#[allow(clippy::indexing_slicing, clippy::needless_range_loop)] // r < R, i < I, k < 2: loop ranges are the array lengths.
unsafe fn half_avx2<const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: *mut [f32; LANES],
    relu: bool,
    off: usize,
) {
    // SAFETY: 8-float loads/stores at offsets off + 8k, k < 2, inside a `[f32; LANES]` (the
    // inputs' rows, and the caller's R output rows); run only where avx2 and fma are
    // enabled.
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); 2]; R];
        for r in 0..R {
            acc[r] = [_mm256_set1_ps(bias[r]); 2];
        }
        for i in 0..I {
            let p = x[i].as_ptr().add(off);
            let xs = [_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8))];
            for r in 0..R {
                let w = _mm256_set1_ps(rows[r][i]);
                for k in 0..2 {
                    acc[r][k] = _mm256_fmadd_ps(w, xs[k], acc[r][k]);
                }
            }
        }
        if relu {
            // max(0, x) returns its second operand for NaN and for ±0: exactly `relu`.
            let z = _mm256_setzero_ps();
            for r in 0..R {
                for k in 0..2 {
                    acc[r][k] = _mm256_max_ps(z, acc[r][k]);
                }
            }
        }
        for r in 0..R {
            let p = y.add(r).cast::<f32>().add(off);
            for k in 0..2 {
                _mm256_storeu_ps(p.add(8 * k), acc[r][k]);
            }
        }
    }
}

/// `R` rows of outputs for the block, in two halves, written through `y` (the first of `R`
/// consecutive rows), then tanh on them when asked.
///
/// # Safety
/// As [`tile_avx512`], for avx2 and fma.
#[inline(always)]
unsafe fn tile_avx2<const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: *mut [f32; LANES],
    act: Activation,
) {
    let relu = act == Activation::Relu;
    // SAFETY: the halves at 0 and HALF cover the LANES candidates; the caller's promises.
    unsafe {
        half_avx2(rows, bias, x, y, relu, 0);
        half_avx2(rows, bias, x, y, relu, HALF);
        if act == Activation::Tanh {
            for r in 0..R {
                let p = y.add(r).cast::<f32>();
                for l in 0..LANES {
                    p.add(l).write(super::tanh(p.add(l).read()));
                }
            }
        }
    }
}

/// [`rows`] through the AVX2 tile, with the tile height for `I` inputs
/// ([`AVX2_ROWS_NARROW`] or [`AVX2_ROWS_WIDE`]).
///
/// # Safety
/// As [`rows`].
#[inline(always)]
unsafe fn layer_rows_avx2<const I: usize, const O: usize>(
    d: &super::Dense<I, O>,
    x: &Block<I>,
    y: *mut [f32; LANES],
    act: Activation,
) {
    // SAFETY: the caller's promises.
    unsafe {
        if I <= AVX2_NARROW {
            rows::<Avx2, I, O, AVX2_ROWS_NARROW>(d, x, y, act)
        } else {
            rows::<Avx2, I, O, AVX2_ROWS_WIDE>(d, x, y, act)
        }
    }
}

/// The network through the AVX2 tiles, its hidden activations never zeroed (as
/// [`mlp_avx512`]; zeroing them was 4 % of the small full-K step on an AVX2 host).
///
/// # Safety
/// As [`layer_avx2`].
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn mlp_avx2<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &super::Mlp<I, H1, H2, O>,
    x: &Block<I>,
    y: &mut Block<O>,
) {
    let mut h1 = core::mem::MaybeUninit::<Block<H1>>::uninit();
    let mut h2 = core::mem::MaybeUninit::<Block<H2>>::uninit();
    // SAFETY: `layer_rows_avx2` writes all H1 (H2) rows of its output, so each buffer is
    // initialised before `assume_init_ref`; the pointers are the buffers' own.
    unsafe {
        layer_rows_avx2(&m.l1, x, h1.as_mut_ptr().cast(), m.hidden);
        layer_rows_avx2(&m.l2, h1.assume_init_ref(), h2.as_mut_ptr().cast(), m.hidden);
        layer_rows_avx2(&m.l3, h2.assume_init_ref(), y.as_mut_ptr(), m.output);
    }
}

/// What the CPU and the OS report: cpuid leaf 1 ECX, leaf 7 EBX and ECX, and XCR0 (0 when
/// the OS has not enabled xgetbv, OSXSAVE clear). The one place the core asks; the f32 and
/// int16 dispatchers read their bits from it and cache their verdicts.
#[derive(Clone, Copy, Debug)]
#[allow(dead_code)] // with AVX2 and FMA compiled in, the int16 dispatcher reads only leaf 7 and XCR0
pub(crate) struct Cpu {
    pub l1_ecx: u32,
    pub l7_ebx: u32,
    pub l7_ecx: u32,
    pub xcr0: u32,
}

#[allow(dead_code)] // with AVX2 and FMA compiled in, only the int16 dispatcher asks
pub(crate) fn cpu() -> Cpu {
    // SAFETY: cpuid exists on every x86-64 CPU; xgetbv is executed only when cpuid says
    // the OS enabled it (OSXSAVE).
    unsafe {
        let l1 = __cpuid(1);
        let l7 = if __get_cpuid_max(0).0 >= 7 {
            __cpuid_count(7, 0)
        } else {
            CpuidResult { eax: 0, ebx: 0, ecx: 0, edx: 0 }
        };
        let xcr0 = if l1.ecx & (1 << 27) != 0 {
            let (lo, _hi): (u32, u32);
            core::arch::asm!("xgetbv", in("ecx") 0u32, out("eax") lo, out("edx") _hi, options(nomem, nostack, preserves_flags));
            lo
        } else {
            0
        };
        Cpu { l1_ecx: l1.ecx, l7_ebx: l7.ebx, l7_ecx: l7.ecx, xcr0 }
    }
}

/// The widest kernel this CPU runs, asked once.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Isa {
    /// No usable FMA (or AVX2): the portable tile with the software `fmaf`.
    Portable,
    /// AVX2 and FMA (and the OS saves the ymm state).
    Avx2,
    /// AVX-512F, AVX2 and FMA (and the OS saves the zmm and opmask state).
    Avx512,
}

#[cfg(not(all(target_feature = "avx2", target_feature = "fma")))]
static ISA: core::sync::atomic::AtomicU8 = core::sync::atomic::AtomicU8::new(0);

/// What the CPU and the OS allow: cpuid leaf 1 (OSXSAVE, AVX, FMA) and leaf 7 (AVX2,
/// AVX-512F), and XCR0 (the OS saves the xmm/ymm state: bits 1-2; opmask and zmm: 5-7).
#[cfg(not(all(target_feature = "avx2", target_feature = "fma")))]
pub(crate) fn detect() -> Isa {
    use core::sync::atomic::Ordering;
    match ISA.load(Ordering::Relaxed) {
        1 => return Isa::Portable,
        2 => return Isa::Avx2,
        3 => return Isa::Avx512,
        _ => {}
    }
    let c = cpu();
    let fma = c.l1_ecx & (1 << 12) != 0;
    let avx = c.l1_ecx & (1 << 28) != 0;
    let ymm = avx && c.xcr0 & 0b110 == 0b110;
    let zmm = ymm && c.xcr0 & 0b1110_0000 == 0b1110_0000;
    let avx2_fma = ymm && fma && c.l7_ebx & (1 << 5) != 0;
    let isa = if avx2_fma && zmm && c.l7_ebx & (1 << 16) != 0 {
        Isa::Avx512
    } else if avx2_fma {
        Isa::Avx2
    } else {
        Isa::Portable
    };
    let code = match isa {
        Isa::Portable => 1,
        Isa::Avx2 => 2,
        Isa::Avx512 => 3,
    };
    ISA.store(code, Ordering::Relaxed);
    isa
}

/// The kernel that runs (a build with the features compiled in always runs it).
#[cfg(all(target_feature = "avx2", target_feature = "fma"))]
#[inline(always)]
pub(crate) fn detect() -> Isa {
    if cfg!(target_feature = "avx512f") { Isa::Avx512 } else { Isa::Avx2 }
}

/// A layer through the AVX-512F tile, compiled with the features enabled.
///
/// # Safety
/// The CPU must support AVX-512F, AVX2 and FMA and the OS save their state ([`detect`] said
/// `Avx512`).
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn layer_avx512<const I: usize, const O: usize>(
    d: &super::Dense<I, O>,
    x: &Block<I>,
    y: &mut Block<O>,
    act: Activation,
) {
    // SAFETY: `y` is O rows, borrowed mutably; the ISA is this function's.
    unsafe { rows_avx512(d, x, y.as_mut_ptr(), act) }
}

/// A layer through the AVX2 tile, compiled with the features enabled.
///
/// # Safety
/// The CPU must support AVX2 and FMA and the OS save their state ([`detect`] said `Avx2` or
/// `Avx512`).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn layer_avx2<const I: usize, const O: usize>(
    d: &super::Dense<I, O>,
    x: &Block<I>,
    y: &mut Block<O>,
    act: Activation,
) {
    // SAFETY: `y` is O rows, borrowed mutably; the ISA is this function's.
    unsafe { layer_rows_avx2(d, x, y.as_mut_ptr(), act) }
}

/// The single-input kernel with the hardware FMA.
///
/// # Safety
/// The CPU must support FMA ([`detect`] said `Avx2` or `Avx512`).
#[target_feature(enable = "fma")]
pub(super) unsafe fn forward_fma<const I: usize, const O: usize>(
    d: &super::Dense<I, O>,
    x: &[f32; I],
    y: &mut [f32; O],
) {
    d.forward_with::<Hw>(x, y);
}
