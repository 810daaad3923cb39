//! Fixed-size multilayer perceptrons: the dynamics model f_θ (eq. 2.2) and the policy mean
//! μ_φ (eq. 2.9) are both `Mlp`s with two hidden layers.
//!
//! # Arithmetic contract
//! Every output of a dense layer is `((b + w₀x₀) + w₁x₁) + …`: the bias first, then the
//! products in increasing input order, each multiply and add rounded separately (no FMA).
//! The single-input kernel, the block kernel, every target (x86 with any SIMD width, a
//! Cortex-M7's `vmla.f32`) and the trainer's forward pass all follow it, so a network gives
//! the same bits everywhere: the same seed makes the same decisions on the desktop and on the
//! controller.
//!
//! # Layout
//! `weight[o]` is the row of output `o`, so the single-input kernel (CMSIS-DSP style: four
//! rows per pass, four accumulators) walks memory forward. The block kernel evaluates
//! [`LANES`] candidates at once with the activations stored feature-major
//! (`x[i][lane]`): one weight is broadcast against a vector of candidates, so the
//! summation order per output stays the contract's while the lanes vectorise.

/// Candidates evaluated together by the block kernel: two zmm (or four ymm) registers per
/// output row on x86-64, whichever kernel runs (a plain build asks the CPU at run time),
/// four scalar accumulators per row on a core without float SIMD.
#[cfg(target_arch = "x86_64")]
pub const LANES: usize = 32;
/// Candidates evaluated together by the block kernel.
#[cfg(not(target_arch = "x86_64"))]
pub const LANES: usize = 4;

/// Output rows per pass of the portable block kernel (register blocking: `ROWS x LANES`
/// accumulators); x86-64 picks its own per kernel.
/// Cortex-M (and other 32-bit Arm with a VFP): two rows x four lanes, see `arm::tile2`.
#[cfg(all(target_arch = "arm", target_feature = "vfp2"))]
const ROWS: usize = 2;
#[cfg(not(any(target_arch = "x86_64", all(target_arch = "arm", target_feature = "vfp2"))))]
const ROWS: usize = 4;

/// The block kernel this build runs on this CPU: `"avx512"`, `"avx2"` (x86-64; a plain
/// build asks the CPU), `"cortex-m7"` (32-bit Arm with FPv5), or `"portable"`. Benchmarks
/// print it beside their figures.
pub fn kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        match x86::detect() {
            x86::Isa::Avx512 => "avx512",
            x86::Isa::Avx2 => "avx2",
            x86::Isa::Sse2 => "portable",
        }
    }
    #[cfg(all(target_arch = "arm", target_feature = "vfp2"))]
    {
        "cortex-m7"
    }
    #[cfg(not(any(target_arch = "x86_64", all(target_arch = "arm", target_feature = "vfp2"))))]
    {
        "portable"
    }
}

/// A block of activations: `x[feature][lane]`.
pub type Block<const N: usize> = [[f32; LANES]; N];

pub use crate::zeroable::Zeroable;

/// Nonlinearity applied after a layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Activation {
    /// y = x.
    Identity = 0,
    /// y = max(x, 0); a NaN stays NaN so that a corrupted activation cannot turn finite.
    Relu = 1,
    /// y = [`tanh`] (rational approximation, |error| <= [`TANH_MAX_ABS_ERROR`]).
    Tanh = 2,
}

impl Activation {
    /// The activation with this wire code (see `docs/blob-format.md`).
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Activation::Identity),
            1 => Some(Activation::Relu),
            2 => Some(Activation::Tanh),
            _ => None,
        }
    }

    #[inline(always)]
    fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::Relu => relu(x),
            Activation::Tanh => tanh(x),
        }
    }

    #[inline(always)]
    fn apply_all(self, xs: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => xs.iter_mut().for_each(|x| *x = relu(*x)),
            Activation::Tanh => xs.iter_mut().for_each(|x| *x = tanh(*x)),
        }
    }
}

#[inline(always)]
fn relu(x: f32) -> f32 {
    // `x < 0` is false for NaN, so NaN passes through (f32::max would return 0).
    if x < 0.0 { 0.0 } else { x }
}

/// Largest |tanh(x) − [`tanh`]\(x)| over all finite f32 inputs, as measured by the unit test
/// `tanh_error_bound` (2²⁴ points over [-10, 10] against f64 tanh: worst 4.3e-7) with margin.
pub const TANH_MAX_ABS_ERROR: f32 = 1.0e-6;

/// [`tanh`]'s clamp and coefficients; the Cortex-M7 tile evaluates the same operations in the
/// same order from them.
mod tanh_k {
    pub(super) const CLAMP: f32 = 7.905_311;
    pub(super) const A1: f32 = 4.893_524_6e-3;
    pub(super) const A3: f32 = 6.372_619_3e-4;
    pub(super) const A5: f32 = 1.485_722_4e-5;
    pub(super) const A7: f32 = 5.122_297e-8;
    pub(super) const A9: f32 = -8.604_672e-11;
    pub(super) const A11: f32 = 2.000_188e-13;
    pub(super) const A13: f32 = -2.760_768_5e-16;
    pub(super) const B0: f32 = 4.893_525e-3;
    pub(super) const B2: f32 = 2.268_434_7e-3;
    pub(super) const B4: f32 = 1.185_347_1e-4;
    pub(super) const B6: f32 = 1.198_258_4e-6;
}

/// Fast tanh: a [13/6] odd rational approximation on |x| <= 7.905 (Eigen's
/// `generic_fast_tanh_float` coefficients), ±1 beyond. Only `+ * /`, so every IEEE target
/// gives the same bits; no libm call in the hot loop. NaN stays NaN.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    use tanh_k::{A1, A3, A5, A7, A9, A11, A13, B0, B2, B4, B6, CLAMP};
    // Comparisons (not f32::clamp/min/max) keep a NaN a NaN.
    #[allow(clippy::manual_clamp)]
    let x = if x > CLAMP {
        CLAMP
    } else if x < -CLAMP {
        -CLAMP
    } else {
        x
    };
    let x2 = x * x;
    let p = A13;
    let p = p * x2 + A11;
    let p = p * x2 + A9;
    let p = p * x2 + A7;
    let p = p * x2 + A5;
    let p = p * x2 + A3;
    let p = p * x2 + A1;
    let p = p * x;
    let q = B6;
    let q = q * x2 + B4;
    let q = q * x2 + B2;
    let q = q * x2 + B0;
    p / q
}

/// A dense layer y = W x + b with `O` outputs of `I` inputs each.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct Dense<const I: usize, const O: usize> {
    /// `weight[o][i]`: row `o` holds the weights of output `o`.
    pub weight: [[f32; I]; O],
    /// One bias per output.
    pub bias: [f32; O],
}

// SAFETY: only f32 arrays.
unsafe impl<const I: usize, const O: usize> Zeroable for Dense<I, O> {}

impl<const I: usize, const O: usize> Dense<I, O> {
    /// All weights and biases zero.
    pub const ZERO: Self = Self { weight: [[0.0; I]; O], bias: [0.0; O] };

    /// True when every weight and bias is finite.
    pub fn is_finite(&self) -> bool {
        self.bias.iter().all(|b| b.is_finite()) && self.weight.iter().flatten().all(|w| w.is_finite())
    }

    /// y = W x + b for one input: four rows per pass with four independent accumulators,
    /// each walking its row forward (CMSIS-DSP's `arm_mat_vec_mult_f32` shape).
    #[allow(clippy::indexing_slicing)] // i < I: every array here has length I or 4.
    pub fn forward(&self, x: &[f32; I], y: &mut [f32; O]) {
        let (rows4, rows_rest) = self.weight.as_chunks::<4>();
        let (b4, b_rest) = self.bias.as_chunks::<4>();
        let (y4, y_rest) = y.as_chunks_mut::<4>();
        for ((rows, b), y) in rows4.iter().zip(b4).zip(y4) {
            let mut acc = *b;
            for i in 0..I {
                let xi = x[i];
                acc[0] += rows[0][i] * xi;
                acc[1] += rows[1][i] * xi;
                acc[2] += rows[2][i] * xi;
                acc[3] += rows[3][i] * xi;
            }
            *y = acc;
        }
        for ((row, b), y) in rows_rest.iter().zip(b_rest).zip(y_rest) {
            let mut acc = *b;
            for (w, xi) in row.iter().zip(x) {
                acc += w * xi;
            }
            *y = acc;
        }
    }

    /// y = W x + b for a block of [`LANES`] inputs stored feature-major. Register-blocked
    /// over several outputs x `LANES` candidates; the per-output order is the single
    /// kernel's. `act` is applied to the accumulators before they are stored (fused).
    pub fn forward_block(&self, x: &Block<I>, y: &mut Block<O>, act: Activation) {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
        self.layer_with::<x86::Avx512, 6>(x, y, act);
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2", not(target_feature = "avx512f")))]
        self.layer_with::<x86::Avx2, 2>(x, y, act);
        #[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
        match x86::detect() {
            // SAFETY: `detect` found AVX-512F usable on this CPU and OS.
            x86::Isa::Avx512 => unsafe { x86::layer_avx512(self, x, y, act) },
            // SAFETY: `detect` found AVX2 usable on this CPU and OS.
            x86::Isa::Avx2 => unsafe { x86::layer_avx2(self, x, y, act) },
            x86::Isa::Sse2 => self.layer_with::<Portable, 4>(x, y, act),
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.layer_with::<Portable, ROWS>(x, y, act);
    }

    /// The layer in tiles of `RW` output rows through the tile `T`; the tails (the 4- and
    /// 2-output layers are all tail) in tiles of 4, 2, 1 rows: enough independent
    /// accumulator chains to hide the add latency.
    #[inline(always)]
    pub(crate) fn layer_with<T: Tile, const RW: usize>(
        &self,
        x: &Block<I>,
        y: &mut Block<O>,
        act: Activation,
    ) {
        let (rows_n, rows_rest) = self.weight.as_chunks::<RW>();
        let (b_n, b_rest) = self.bias.as_chunks::<RW>();
        let (y_n, y_rest) = y.as_chunks_mut::<RW>();
        for ((rows, b), y) in rows_n.iter().zip(b_n).zip(y_n) {
            T::tile::<I, RW>(rows, b, x, y, act);
        }
        let (rows4, rows_rest) = rows_rest.as_chunks::<4>();
        let (b4, b_rest) = b_rest.as_chunks::<4>();
        let (y4, y_rest) = y_rest.as_chunks_mut::<4>();
        for ((rows, b), y) in rows4.iter().zip(b4).zip(y4) {
            T::tile::<I, 4>(rows, b, x, y, act);
        }
        let (rows2, rows_rest) = rows_rest.as_chunks::<2>();
        let (b2, b_rest) = b_rest.as_chunks::<2>();
        let (y2, y_rest) = y_rest.as_chunks_mut::<2>();
        for ((rows, b), y) in rows2.iter().zip(b2).zip(y2) {
            T::tile::<I, 2>(rows, b, x, y, act);
        }
        for ((row, b), y) in rows_rest.iter().zip(b_rest).zip(y_rest.iter_mut()) {
            T::tile::<I, 1>(
                core::array::from_ref(row),
                core::array::from_ref(b),
                x,
                core::array::from_mut(y),
                act,
            );
        }
    }
}

/// `R` outputs for `LANES` candidates; the accumulators stay in registers.
///
/// LLVM would vectorise the portable loop over `i` (the contiguous weight row) as an
/// in-order reduction with gathers, so x86 gets the lane loop written out in `core::arch`
/// (separate multiply and add: the arithmetic contract forbids FMA).
pub(crate) trait Tile {
    /// `y = act(W x + b)` for the `R` rows.
    fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        act: Activation,
    );
}

/// The plain-Rust tile (and, on 32-bit Arm, the M7 tile behind it).
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx2"), allow(dead_code))]
pub(crate) struct Portable;

impl Tile for Portable {
    #[inline(always)]
    fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        act: Activation,
    ) {
        tile_portable(rows, bias, x, y, act);
    }
}

/// The tile in plain Rust: targets without an explicit kernel. On 32-bit Arm it hands
/// two-row tiles to `arm::tile2` and runs only a layer's odd last row itself.
#[inline(always)]
#[allow(clippy::indexing_slicing)] // r < R, i < I, l < LANES: loop ranges are the array lengths.
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx2"), allow(dead_code))]
fn tile_portable<const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: &mut [[f32; LANES]; R],
    act: Activation,
) {
    #[cfg(all(target_arch = "arm", target_feature = "vfp2"))]
    if let (Ok(rows), Ok(bias), Ok(y)) = (
        <&[[f32; I]; 2]>::try_from(rows.as_slice()),
        <&[f32; 2]>::try_from(bias.as_slice()),
        <&mut [[f32; LANES]; 2]>::try_from(y.as_mut_slice()),
    ) {
        arm::tile2(rows, bias, x, y, act);
        return;
    }
    let mut acc = [[0.0f32; LANES]; R];
    for r in 0..R {
        acc[r] = [bias[r]; LANES];
    }
    for i in 0..I {
        let xi = &x[i];
        for r in 0..R {
            let w = rows[r][i];
            for l in 0..LANES {
                acc[r][l] += w * xi[l];
            }
        }
    }
    for (y, acc) in y.iter_mut().zip(&acc) {
        for (y, a) in y.iter_mut().zip(acc) {
            *y = act.apply(*a);
        }
    }
}

/// The Cortex-M7 tile. LLVM compiles the portable tile to one `vldr` per value (its register
/// allocator does not hand out the consecutive registers that `vldm` needs): about 1.8
/// instructions per multiply-accumulate. Written out, four inputs of four lanes are one
/// `vldm` of 16 floats and four weights of a row one `vldm` of 4, so 32 `vmla.f32` need three
/// loads; with the loop unrolled twice and the ReLU/tanh epilogue and the stores written out
/// too, a 64x64 layer takes about 1.2 instructions per multiply-accumulate, bias, activation
/// and stores included (measured by `examples/firmware`).
///
/// `vmla.f32` rounds the product and then the sum (it is not fused), and each accumulator
/// takes its products in increasing input order: the arithmetic contract, bit for bit. The
/// loop needs `vfp2` (s0-s31 for `asm!`; a double-precision VFP); the epilogues need `vsel`
/// (FPv5), so they are M-profile only (Cortex-M7, M55, M85), elsewhere the Rust epilogue runs.
#[cfg(all(target_arch = "arm", target_feature = "vfp2"))]
mod arm {
    #[cfg(target_feature = "mclass")]
    use super::tanh_k::{A1, A3, A5, A7, A9, A11, A13, B0, B2, B4, B6, CLAMP};
    use super::{Activation, Block, LANES};
    use core::arch::asm;

    const _: () = assert!(LANES == 4);

    /// [`super::tanh`]'s constants in the order the tanh epilogue loads them into s0-s12.
    #[cfg(target_feature = "mclass")]
    static TANH_K: [f32; 13] = [CLAMP, -CLAMP, A13, A11, A9, A7, A5, A3, A1, B6, B4, B2, B0];

    /// One pass over four inputs: 16 floats of `x` (s0-s15), four weights of each row
    /// (s16-s19, s20-s23), 32 multiply-accumulates into s24-s27 (row 0) and s28-s31 (row 1),
    /// in input order.
    macro_rules! pass {
        () => {
            concat!(
                "vldmia {x}!, {{s0-s15}}\n",
                "vldmia {w0}!, {{s16-s19}}\n",
                "vldmia {w1}!, {{s20-s23}}\n",
                "vmla.f32 s24, s16, s0\n",
                "vmla.f32 s25, s16, s1\n",
                "vmla.f32 s26, s16, s2\n",
                "vmla.f32 s27, s16, s3\n",
                "vmla.f32 s28, s20, s0\n",
                "vmla.f32 s29, s20, s1\n",
                "vmla.f32 s30, s20, s2\n",
                "vmla.f32 s31, s20, s3\n",
                "vmla.f32 s24, s17, s4\n",
                "vmla.f32 s25, s17, s5\n",
                "vmla.f32 s26, s17, s6\n",
                "vmla.f32 s27, s17, s7\n",
                "vmla.f32 s28, s21, s4\n",
                "vmla.f32 s29, s21, s5\n",
                "vmla.f32 s30, s21, s6\n",
                "vmla.f32 s31, s21, s7\n",
                "vmla.f32 s24, s18, s8\n",
                "vmla.f32 s25, s18, s9\n",
                "vmla.f32 s26, s18, s10\n",
                "vmla.f32 s27, s18, s11\n",
                "vmla.f32 s28, s22, s8\n",
                "vmla.f32 s29, s22, s9\n",
                "vmla.f32 s30, s22, s10\n",
                "vmla.f32 s31, s22, s11\n",
                "vmla.f32 s24, s19, s12\n",
                "vmla.f32 s25, s19, s13\n",
                "vmla.f32 s26, s19, s14\n",
                "vmla.f32 s27, s19, s15\n",
                "vmla.f32 s28, s23, s12\n",
                "vmla.f32 s29, s23, s13\n",
                "vmla.f32 s30, s23, s14\n",
                "vmla.f32 s31, s23, s15\n",
            )
        };
    }

    /// The asm block around `template`, accumulators in s24-s31, pointers advanced.
    macro_rules! tile_asm {
        ($template:expr, $x:ident, $w0:ident, $w1:ident, $n:expr, $acc:ident) => {
            asm!(
                $template,
                x = inout(reg) $x,
                w0 = inout(reg) $w0,
                w1 = inout(reg) $w1,
                n = inout(reg) $n => _,
                inout("s24") $acc[0], inout("s25") $acc[1], inout("s26") $acc[2], inout("s27") $acc[3],
                inout("s28") $acc[4], inout("s29") $acc[5], inout("s30") $acc[6], inout("s31") $acc[7],
                out("s0") _, out("s1") _, out("s2") _, out("s3") _,
                out("s4") _, out("s5") _, out("s6") _, out("s7") _,
                out("s8") _, out("s9") _, out("s10") _, out("s11") _,
                out("s12") _, out("s13") _, out("s14") _, out("s15") _,
                out("s16") _, out("s17") _, out("s18") _, out("s19") _,
                out("s20") _, out("s21") _, out("s22") _, out("s23") _,
                options(nostack, readonly),
            )
        };
    }

    /// Two outputs for the four lanes.
    #[inline(always)]
    #[allow(clippy::indexing_slicing)] // acc[0..8] of a [f32; 8]: constant, in range.
    pub(super) fn tile2<const I: usize>(
        rows: &[[f32; I]; 2],
        bias: &[f32; 2],
        x: &Block<I>,
        y: &mut [[f32; LANES]; 2],
        act: Activation,
    ) {
        let [r0, r1] = rows;
        let [b0, b1] = *bias;
        let mut acc = [b0, b0, b0, b0, b1, b1, b1, b1];
        let quads = I / 4;
        let mut xp = x.as_ptr();
        let mut w0 = r0.as_ptr();
        let mut w1 = r1.as_ptr();
        // SAFETY (both blocks): together they make `quads` passes, each reading the next 16
        // floats of `x` (four inputs x four lanes, contiguous in `Block<I>`) and the next four
        // of each row, so they read `x[..4 * quads]`, `r0[..4 * quads]` and `r1[..4 * quads]`:
        // in bounds, as 4 * quads <= I. They write only the declared registers and the flags;
        // f32 arrays are 4-aligned, as `vldm` requires.
        if quads >= 2 {
            let pairs = quads / 2;
            unsafe {
                tile_asm!(
                    concat!("2:\n", pass!(), pass!(), "subs {n}, {n}, #1\n", "bne 2b\n"),
                    xp,
                    w0,
                    w1,
                    pairs,
                    acc
                );
            }
        }
        if quads % 2 == 1 {
            unsafe {
                tile_asm!(concat!("@ {n}\n", pass!()), xp, w0, w1, 0u32, acc);
            }
        }
        let _ = (xp, w0, w1);
        // The last I % 4 inputs, in order.
        for ((xi, w0), w1) in x.iter().zip(r0).zip(r1).skip(4 * quads) {
            let [x0, x1, x2, x3] = *xi;
            acc[0] += w0 * x0;
            acc[1] += w0 * x1;
            acc[2] += w0 * x2;
            acc[3] += w0 * x3;
            acc[4] += w1 * x0;
            acc[5] += w1 * x1;
            acc[6] += w1 * x2;
            acc[7] += w1 * x3;
        }
        match act {
            // relu(x) = (0 > x) ? 0 : x: `vcmp 0, x` is unordered for a NaN, so `vselgt` keeps
            // it, and keeps -0 (0 > -0 is false): the bits of `relu`. One `vstm` stores the
            // two rows (contiguous in `[[f32; 4]; 2]`). `vsel` is FPv5 (Armv8 FP): an M-profile
            // core with a double-precision FPU (`vfp2`: Cortex-M7, M55, M85) has it, a
            // Cortex-A7/A9 does not.
            #[cfg(target_feature = "mclass")]
            Activation::Relu => {
                // SAFETY: writes the 8 floats of `y` only; registers as declared.
                unsafe {
                    asm!(
                        "movs {z}, #0",
                        "vmov s0, {z}",
                        "vcmp.f32 s0, s24",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s24, s0, s24",
                        "vcmp.f32 s0, s25",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s25, s0, s25",
                        "vcmp.f32 s0, s26",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s26, s0, s26",
                        "vcmp.f32 s0, s27",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s27, s0, s27",
                        "vcmp.f32 s0, s28",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s28, s0, s28",
                        "vcmp.f32 s0, s29",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s29, s0, s29",
                        "vcmp.f32 s0, s30",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s30, s0, s30",
                        "vcmp.f32 s0, s31",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s31, s0, s31",
                        "vstmia {y}, {{s24-s31}}",
                        y = in(reg) y.as_mut_ptr(),
                        z = out(reg) _,
                        inout("s24") acc[0] => _, inout("s25") acc[1] => _,
                        inout("s26") acc[2] => _, inout("s27") acc[3] => _,
                        inout("s28") acc[4] => _, inout("s29") acc[5] => _,
                        inout("s30") acc[6] => _, inout("s31") acc[7] => _,
                        out("s0") _,
                        options(nostack),
                    );
                }
            }
            // `tanh`'s operations in `tanh`'s order (clamp by `vcmp`/`vselgt`, which keeps a
            // NaN; each `p * x2 + A` a `vmla` onto a copy of A), two elements interleaved, the
            // constants in s0-s12.
            #[cfg(target_feature = "mclass")]
            Activation::Tanh => {
                // SAFETY: reads the 13 floats of TANH_K, writes the 8 floats of `y` only;
                // registers as declared.
                unsafe {
                    asm!(
                        "vldmia {k}, {{s0-s12}}",
                        "vcmp.f32 s24, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s24, s0, s24",
                        "vcmp.f32 s1, s24",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s24, s1, s24",
                        "vcmp.f32 s25, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s25, s0, s25",
                        "vcmp.f32 s1, s25",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s25, s1, s25",
                        "vmul.f32 s13, s24, s24",
                        "vmul.f32 s17, s25, s25",
                        "vmov.f32 s14, s3",
                        "vmov.f32 s18, s3",
                        "vmla.f32 s14, s2, s13",
                        "vmla.f32 s18, s2, s17",
                        "vmov.f32 s15, s4",
                        "vmov.f32 s19, s4",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s5",
                        "vmov.f32 s18, s5",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s6",
                        "vmov.f32 s19, s6",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s7",
                        "vmov.f32 s18, s7",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s8",
                        "vmov.f32 s19, s8",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmul.f32 s14, s15, s24",
                        "vmul.f32 s18, s19, s25",
                        "vmov.f32 s16, s10",
                        "vmov.f32 s20, s10",
                        "vmla.f32 s16, s9, s13",
                        "vmla.f32 s20, s9, s17",
                        "vmov.f32 s15, s11",
                        "vmov.f32 s19, s11",
                        "vmla.f32 s15, s16, s13",
                        "vmla.f32 s19, s20, s17",
                        "vmov.f32 s16, s12",
                        "vmov.f32 s20, s12",
                        "vmla.f32 s16, s15, s13",
                        "vmla.f32 s20, s19, s17",
                        "vdiv.f32 s24, s14, s16",
                        "vdiv.f32 s25, s18, s20",
                        "vcmp.f32 s26, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s26, s0, s26",
                        "vcmp.f32 s1, s26",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s26, s1, s26",
                        "vcmp.f32 s27, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s27, s0, s27",
                        "vcmp.f32 s1, s27",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s27, s1, s27",
                        "vmul.f32 s13, s26, s26",
                        "vmul.f32 s17, s27, s27",
                        "vmov.f32 s14, s3",
                        "vmov.f32 s18, s3",
                        "vmla.f32 s14, s2, s13",
                        "vmla.f32 s18, s2, s17",
                        "vmov.f32 s15, s4",
                        "vmov.f32 s19, s4",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s5",
                        "vmov.f32 s18, s5",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s6",
                        "vmov.f32 s19, s6",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s7",
                        "vmov.f32 s18, s7",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s8",
                        "vmov.f32 s19, s8",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmul.f32 s14, s15, s26",
                        "vmul.f32 s18, s19, s27",
                        "vmov.f32 s16, s10",
                        "vmov.f32 s20, s10",
                        "vmla.f32 s16, s9, s13",
                        "vmla.f32 s20, s9, s17",
                        "vmov.f32 s15, s11",
                        "vmov.f32 s19, s11",
                        "vmla.f32 s15, s16, s13",
                        "vmla.f32 s19, s20, s17",
                        "vmov.f32 s16, s12",
                        "vmov.f32 s20, s12",
                        "vmla.f32 s16, s15, s13",
                        "vmla.f32 s20, s19, s17",
                        "vdiv.f32 s26, s14, s16",
                        "vdiv.f32 s27, s18, s20",
                        "vcmp.f32 s28, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s28, s0, s28",
                        "vcmp.f32 s1, s28",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s28, s1, s28",
                        "vcmp.f32 s29, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s29, s0, s29",
                        "vcmp.f32 s1, s29",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s29, s1, s29",
                        "vmul.f32 s13, s28, s28",
                        "vmul.f32 s17, s29, s29",
                        "vmov.f32 s14, s3",
                        "vmov.f32 s18, s3",
                        "vmla.f32 s14, s2, s13",
                        "vmla.f32 s18, s2, s17",
                        "vmov.f32 s15, s4",
                        "vmov.f32 s19, s4",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s5",
                        "vmov.f32 s18, s5",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s6",
                        "vmov.f32 s19, s6",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s7",
                        "vmov.f32 s18, s7",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s8",
                        "vmov.f32 s19, s8",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmul.f32 s14, s15, s28",
                        "vmul.f32 s18, s19, s29",
                        "vmov.f32 s16, s10",
                        "vmov.f32 s20, s10",
                        "vmla.f32 s16, s9, s13",
                        "vmla.f32 s20, s9, s17",
                        "vmov.f32 s15, s11",
                        "vmov.f32 s19, s11",
                        "vmla.f32 s15, s16, s13",
                        "vmla.f32 s19, s20, s17",
                        "vmov.f32 s16, s12",
                        "vmov.f32 s20, s12",
                        "vmla.f32 s16, s15, s13",
                        "vmla.f32 s20, s19, s17",
                        "vdiv.f32 s28, s14, s16",
                        "vdiv.f32 s29, s18, s20",
                        "vcmp.f32 s30, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s30, s0, s30",
                        "vcmp.f32 s1, s30",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s30, s1, s30",
                        "vcmp.f32 s31, s0",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s31, s0, s31",
                        "vcmp.f32 s1, s31",
                        "vmrs APSR_nzcv, fpscr",
                        "vselgt.f32 s31, s1, s31",
                        "vmul.f32 s13, s30, s30",
                        "vmul.f32 s17, s31, s31",
                        "vmov.f32 s14, s3",
                        "vmov.f32 s18, s3",
                        "vmla.f32 s14, s2, s13",
                        "vmla.f32 s18, s2, s17",
                        "vmov.f32 s15, s4",
                        "vmov.f32 s19, s4",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s5",
                        "vmov.f32 s18, s5",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s6",
                        "vmov.f32 s19, s6",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmov.f32 s14, s7",
                        "vmov.f32 s18, s7",
                        "vmla.f32 s14, s15, s13",
                        "vmla.f32 s18, s19, s17",
                        "vmov.f32 s15, s8",
                        "vmov.f32 s19, s8",
                        "vmla.f32 s15, s14, s13",
                        "vmla.f32 s19, s18, s17",
                        "vmul.f32 s14, s15, s30",
                        "vmul.f32 s18, s19, s31",
                        "vmov.f32 s16, s10",
                        "vmov.f32 s20, s10",
                        "vmla.f32 s16, s9, s13",
                        "vmla.f32 s20, s9, s17",
                        "vmov.f32 s15, s11",
                        "vmov.f32 s19, s11",
                        "vmla.f32 s15, s16, s13",
                        "vmla.f32 s19, s20, s17",
                        "vmov.f32 s16, s12",
                        "vmov.f32 s20, s12",
                        "vmla.f32 s16, s15, s13",
                        "vmla.f32 s20, s19, s17",
                        "vdiv.f32 s30, s14, s16",
                        "vdiv.f32 s31, s18, s20",
                        "vstmia {y}, {{s24-s31}}",
                        k = in(reg) TANH_K.as_ptr(),
                        y = in(reg) y.as_mut_ptr(),
                        inout("s24") acc[0] => _, inout("s25") acc[1] => _,
                        inout("s26") acc[2] => _, inout("s27") acc[3] => _,
                        inout("s28") acc[4] => _, inout("s29") acc[5] => _,
                        inout("s30") acc[6] => _, inout("s31") acc[7] => _,
                        out("s0") _, out("s1") _, out("s2") _, out("s3") _,
                        out("s4") _, out("s5") _, out("s6") _, out("s7") _,
                        out("s8") _, out("s9") _, out("s10") _, out("s11") _,
                        out("s12") _, out("s13") _, out("s14") _, out("s15") _,
                        out("s16") _, out("s17") _, out("s18") _, out("s19") _,
                        out("s20") _,
                        options(nostack),
                    );
                }
            }
            _ => {
                act.apply_all(&mut acc);
                let [a0, a1, a2, a3, c0, c1, c2, c3] = acc;
                *y = [[a0, a1, a2, a3], [c0, c1, c2, c3]];
            }
        }
    }
}

/// The x86-64 tiles. A build with AVX-512F or AVX2 enabled at compile time (e.g. `-C
/// target-cpu=native`) inlines its tile into every layer; a plain build (SSE2 only) asks
/// the CPU once (`cpuid`, `xgetbv`; no std needed) and runs each layer through the widest
/// kernel it has: the same tiles, compiled with the feature enabled for that one function.
/// The per-output order is the contract's in every one of them, so they agree bit for bit.
#[cfg(target_arch = "x86_64")]
// A build with a feature compiled in uses one kernel; the others stay for the plain build.
#[allow(dead_code)]
mod x86 {
    use super::{Activation, Block, LANES};
    use core::arch::x86_64::*;

    /// 512-bit registers per block row.
    const Z: usize = LANES / 16;
    /// 256-bit registers per block row.
    const Y: usize = LANES / 8;
    const _: () = assert!(LANES.is_multiple_of(16));

    #[inline(always)]
    #[allow(clippy::indexing_slicing, clippy::needless_range_loop)] // r < R, i < I, k < Z: loop ranges are the array lengths.
    pub(super) fn tile_avx512<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        relu: bool,
    ) {
        // SAFETY: every pointer below is into a `[f32; LANES]` at offset 16k < LANES, so each
        // 16-float unaligned load/store stays inside its array. Callers run this only where
        // avx512f is enabled (at compile time, or in a function that enables it after the
        // CPU said it has it).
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
                        acc[r][k] = _mm512_add_ps(acc[r][k], _mm512_mul_ps(w, xs[k]));
                    }
                }
            }
            if relu {
                // max(0, x) returns its second operand for NaN and for ±0: exactly `relu`.
                let z = _mm512_setzero_ps();
                for a in acc.iter_mut().flatten() {
                    *a = _mm512_max_ps(z, *a);
                }
            }
            for r in 0..R {
                let p = y[r].as_mut_ptr();
                for k in 0..Z {
                    _mm512_storeu_ps(p.add(16 * k), acc[r][k]);
                }
            }
        }
    }

    #[inline(always)]
    #[allow(clippy::indexing_slicing, clippy::needless_range_loop)] // r < R, i < I, k < Y: loop ranges are the array lengths.
    pub(super) fn tile_avx2<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        relu: bool,
    ) {
        // SAFETY: as for avx512: 8-float loads/stores at offsets 8k < LANES of
        // `[f32; LANES]`; run only where avx2 is enabled.
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); Y]; R];
            for r in 0..R {
                acc[r] = [_mm256_set1_ps(bias[r]); Y];
            }
            for i in 0..I {
                let p = x[i].as_ptr();
                let mut xs = [_mm256_setzero_ps(); Y];
                for (k, v) in xs.iter_mut().enumerate() {
                    *v = _mm256_loadu_ps(p.add(8 * k));
                }
                for r in 0..R {
                    let w = _mm256_set1_ps(rows[r][i]);
                    for k in 0..Y {
                        acc[r][k] = _mm256_add_ps(acc[r][k], _mm256_mul_ps(w, xs[k]));
                    }
                }
            }
            if relu {
                // max(0, x) returns its second operand for NaN and for ±0: exactly `relu`.
                let z = _mm256_setzero_ps();
                for a in acc.iter_mut().flatten() {
                    *a = _mm256_max_ps(z, *a);
                }
            }
            for r in 0..R {
                let p = y[r].as_mut_ptr();
                for k in 0..Y {
                    _mm256_storeu_ps(p.add(8 * k), acc[r][k]);
                }
            }
        }
    }

    /// The AVX-512F tile (tanh, when asked, after the stores).
    pub(crate) struct Avx512;
    impl super::Tile for Avx512 {
        #[inline(always)]
        fn tile<const I: usize, const R: usize>(
            rows: &[[f32; I]; R],
            bias: &[f32; R],
            x: &Block<I>,
            y: &mut [[f32; LANES]; R],
            act: Activation,
        ) {
            tile_avx512(rows, bias, x, y, act == Activation::Relu);
            if act == Activation::Tanh {
                y.iter_mut().flatten().for_each(|v| *v = super::tanh(*v));
            }
        }
    }

    /// The AVX2 tile (tanh, when asked, after the stores).
    pub(crate) struct Avx2;
    impl super::Tile for Avx2 {
        #[inline(always)]
        fn tile<const I: usize, const R: usize>(
            rows: &[[f32; I]; R],
            bias: &[f32; R],
            x: &Block<I>,
            y: &mut [[f32; LANES]; R],
            act: Activation,
        ) {
            tile_avx2(rows, bias, x, y, act == Activation::Relu);
            if act == Activation::Tanh {
                y.iter_mut().flatten().for_each(|v| *v = super::tanh(*v));
            }
        }
    }

    /// The widest kernel this CPU runs, asked once.
    #[derive(Clone, Copy, PartialEq, Eq, Debug)]
    pub(crate) enum Isa {
        /// Neither AVX2 nor AVX-512F usable (the plain Rust tile).
        Sse2,
        /// AVX2 (and the OS saves the ymm state).
        Avx2,
        /// AVX-512F (and the OS saves the zmm and opmask state).
        Avx512,
    }

    #[cfg(not(target_feature = "avx2"))]
    static ISA: core::sync::atomic::AtomicU8 = core::sync::atomic::AtomicU8::new(0);

    /// What the CPU and the OS allow: cpuid leaf 1 (OSXSAVE, AVX) and leaf 7 (AVX2,
    /// AVX-512F), and XCR0 (the OS saves the xmm/ymm state: bits 1-2; opmask and zmm: 5-7).
    #[cfg(not(target_feature = "avx2"))]
    pub(crate) fn detect() -> Isa {
        use core::sync::atomic::Ordering;
        match ISA.load(Ordering::Relaxed) {
            1 => return Isa::Sse2,
            2 => return Isa::Avx2,
            3 => return Isa::Avx512,
            _ => {}
        }
        // SAFETY: cpuid exists on every x86-64 CPU; xgetbv is executed only when cpuid says
        // the OS enabled it (OSXSAVE).
        let isa = unsafe {
            let l1 = __cpuid(1);
            let osxsave = l1.ecx & (1 << 27) != 0;
            let avx = l1.ecx & (1 << 28) != 0;
            let l7 = if __get_cpuid_max(0).0 >= 7 {
                __cpuid_count(7, 0)
            } else {
                CpuidResult { eax: 0, ebx: 0, ecx: 0, edx: 0 }
            };
            let xcr0 = if osxsave {
                let (lo, _hi): (u32, u32);
                core::arch::asm!("xgetbv", in("ecx") 0u32, out("eax") lo, out("edx") _hi, options(nomem, nostack, preserves_flags));
                lo
            } else {
                0
            };
            let ymm = osxsave && avx && xcr0 & 0b110 == 0b110;
            let zmm = ymm && xcr0 & 0b1110_0000 == 0b1110_0000;
            if zmm && l7.ebx & (1 << 16) != 0 {
                Isa::Avx512
            } else if ymm && l7.ebx & (1 << 5) != 0 {
                Isa::Avx2
            } else {
                Isa::Sse2
            }
        };
        let code = match isa {
            Isa::Sse2 => 1,
            Isa::Avx2 => 2,
            Isa::Avx512 => 3,
        };
        ISA.store(code, Ordering::Relaxed);
        isa
    }

    /// The kernel that runs (a build with the feature compiled in always runs it).
    #[cfg(target_feature = "avx2")]
    pub(crate) fn detect() -> Isa {
        if cfg!(target_feature = "avx512f") { Isa::Avx512 } else { Isa::Avx2 }
    }

    /// A layer through the AVX-512F tile, compiled with the feature enabled.
    ///
    /// # Safety
    /// The CPU must support AVX-512F and the OS save its state ([`detect`] said so).
    #[cfg(not(target_feature = "avx512f"))]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn layer_avx512<const I: usize, const O: usize>(
        d: &super::Dense<I, O>,
        x: &Block<I>,
        y: &mut Block<O>,
        act: Activation,
    ) {
        d.layer_with::<Avx512, 6>(x, y, act);
    }

    /// A layer through the AVX2 tile, compiled with the feature enabled.
    ///
    /// # Safety
    /// The CPU must support AVX2 and the OS save its state ([`detect`] said so).
    #[cfg(not(target_feature = "avx2"))]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn layer_avx2<const I: usize, const O: usize>(
        d: &super::Dense<I, O>,
        x: &Block<I>,
        y: &mut Block<O>,
        act: Activation,
    ) {
        d.layer_with::<Avx2, 2>(x, y, act);
    }
}

/// Candidate-major `rows[lane][i]` to a feature-major block. Feature-outer order keeps
/// every store contiguous (lane-outer would scatter).
#[inline(always)]
#[allow(clippy::indexing_slicing)] // i < N, l < LANES: loop ranges are the array lengths.
pub fn to_block<const N: usize>(rows: &[[f32; N]; LANES], out: &mut Block<N>) {
    for i in 0..N {
        for l in 0..LANES {
            out[i][l] = rows[l][i];
        }
    }
}

/// Feature-major block back to candidate-major rows.
#[inline(always)]
#[allow(clippy::indexing_slicing)] // i < N, l < LANES: loop ranges are the array lengths.
pub fn from_block<const N: usize>(block: &Block<N>, rows: &mut [[f32; N]; LANES]) {
    for l in 0..LANES {
        for i in 0..N {
            rows[l][i] = block[i][l];
        }
    }
}

/// A perceptron with two hidden layers: `I -> H1 -> H2 -> O`.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct Mlp<const I: usize, const H1: usize, const H2: usize, const O: usize> {
    /// Input to first hidden layer.
    pub l1: Dense<I, H1>,
    /// First to second hidden layer.
    pub l2: Dense<H1, H2>,
    /// Second hidden layer to output.
    pub l3: Dense<H2, O>,
    /// Activation of both hidden layers.
    pub hidden: Activation,
    /// Activation of the output layer.
    pub output: Activation,
}

// SAFETY: Dense is Zeroable and Activation's discriminant 0 (Identity) exists.
unsafe impl<const I: usize, const H1: usize, const H2: usize, const O: usize> Zeroable for Mlp<I, H1, H2, O> {}

impl<const I: usize, const H1: usize, const H2: usize, const O: usize> Mlp<I, H1, H2, O> {
    /// All weights zero, identity activations.
    pub const ZERO: Self = Self {
        l1: Dense::ZERO,
        l2: Dense::ZERO,
        l3: Dense::ZERO,
        hidden: Activation::Identity,
        output: Activation::Identity,
    };

    /// Multiply-accumulates of one forward pass.
    pub const MACS: usize = I * H1 + H1 * H2 + H2 * O;

    /// True when every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.l1.is_finite() && self.l2.is_finite() && self.l3.is_finite()
    }

    /// One input.
    pub fn forward(&self, x: &[f32; I]) -> [f32; O] {
        let mut h1 = [0.0; H1];
        let mut h2 = [0.0; H2];
        let mut y = [0.0; O];
        self.l1.forward(x, &mut h1);
        self.hidden.apply_all(&mut h1);
        self.l2.forward(&h1, &mut h2);
        self.hidden.apply_all(&mut h2);
        self.l3.forward(&h2, &mut y);
        self.output.apply_all(&mut y);
        y
    }

    /// A block of [`LANES`] inputs (feature-major). Hidden activations live on the stack:
    /// `(H1 + H2) x LANES x 4` bytes.
    pub fn forward_block(&self, x: &Block<I>, y: &mut Block<O>) {
        let mut h1 = [[0.0; LANES]; H1];
        let mut h2 = [[0.0; LANES]; H2];
        self.l1.forward_block(x, &mut h1, self.hidden);
        self.l2.forward_block(&h1, &mut h2, self.hidden);
        self.l3.forward_block(&h2, y, self.output);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn fill(rng: &mut Xoshiro256PlusPlus, xs: &mut [f32], scale: f32) {
        for x in xs {
            *x = ((rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0) * scale;
        }
    }

    fn random_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        seed: u64,
        hidden: Activation,
        output: Activation,
    ) -> Mlp<I, H1, H2, O> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut m = Mlp::<I, H1, H2, O>::ZERO;
        m.l1.weight.iter_mut().for_each(|r| fill(&mut rng, r, 0.5));
        m.l2.weight.iter_mut().for_each(|r| fill(&mut rng, r, 0.3));
        m.l3.weight.iter_mut().for_each(|r| fill(&mut rng, r, 0.3));
        fill(&mut rng, &mut m.l1.bias, 0.1);
        fill(&mut rng, &mut m.l2.bias, 0.1);
        fill(&mut rng, &mut m.l3.bias, 0.1);
        m.hidden = hidden;
        m.output = output;
        m
    }

    /// Plain reference: the arithmetic contract written as the most obvious loops.
    fn reference<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        m: &Mlp<I, H1, H2, O>,
        x: &[f32],
    ) -> [f32; O] {
        fn layer(w: &[&[f32]], b: &[f32], x: &[f32], act: Activation) -> [f32; 64] {
            let mut out = [0.0f32; 64];
            for o in 0..b.len() {
                let mut acc = b[o];
                for i in 0..x.len() {
                    acc += w[o][i] * x[i];
                }
                out[o] = match act {
                    Activation::Identity => acc,
                    Activation::Relu => {
                        if acc < 0.0 {
                            0.0
                        } else {
                            acc
                        }
                    }
                    Activation::Tanh => libm::tanh(acc as f64) as f32,
                };
            }
            out
        }
        let w1: [&[f32]; H1] = core::array::from_fn(|o| &m.l1.weight[o][..]);
        let w2: [&[f32]; H2] = core::array::from_fn(|o| &m.l2.weight[o][..]);
        let w3: [&[f32]; O] = core::array::from_fn(|o| &m.l3.weight[o][..]);
        let h1 = layer(&w1, &m.l1.bias, x, m.hidden);
        let h2 = layer(&w2, &m.l2.bias, &h1[..H1], m.hidden);
        let y = layer(&w3, &m.l3.bias, &h2[..H2], m.output);
        core::array::from_fn(|o| y[o])
    }

    #[test]
    fn forward_matches_reference_bitwise_without_tanh() {
        // Odd sizes exercise the 4-row and ROWS-row tails.
        let m = random_mlp::<7, 13, 9, 3>(1, Activation::Relu, Activation::Identity);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        for _ in 0..200 {
            let mut x = [0.0; 7];
            fill(&mut rng, &mut x, 2.0);
            assert_eq!(m.forward(&x), reference(&m, &x));
        }
    }

    /// Every x86-64 kernel the dispatcher may pick (this CPU permitting) gives the portable
    /// tile's bits, for every activation and for layer sizes that exercise every tail.
    #[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
    #[test]
    fn every_x86_kernel_gives_the_portable_bits() {
        fn check<const I: usize, const O: usize>(seed: u64) {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut d = Dense::<I, O>::ZERO;
            fill(&mut rng, d.weight.as_flattened_mut(), 0.7);
            fill(&mut rng, &mut d.bias, 0.2);
            let mut x: Block<I> = [[0.0; LANES]; I];
            fill(&mut rng, x.as_flattened_mut(), 3.0);
            let isa = x86::detect();
            for act in [Activation::Identity, Activation::Relu, Activation::Tanh] {
                let mut want: Block<O> = [[0.0; LANES]; O];
                d.layer_with::<Portable, 4>(&x, &mut want, act);
                let mut got: Block<O> = [[0.0; LANES]; O];
                if isa != x86::Isa::Sse2 {
                    // SAFETY: detect() said AVX2 (at least) is usable.
                    unsafe { x86::layer_avx2(&d, &x, &mut got, act) };
                    assert!(
                        got.as_flattened()
                            .iter()
                            .zip(want.as_flattened())
                            .all(|(a, b)| a.to_bits() == b.to_bits())
                    );
                }
                if isa == x86::Isa::Avx512 {
                    // SAFETY: detect() said AVX-512F is usable.
                    unsafe { x86::layer_avx512(&d, &x, &mut got, act) };
                    assert!(
                        got.as_flattened()
                            .iter()
                            .zip(want.as_flattened())
                            .all(|(a, b)| a.to_bits() == b.to_bits())
                    );
                }
                d.forward_block(&x, &mut got, act);
                assert!(
                    got.as_flattened()
                        .iter()
                        .zip(want.as_flattened())
                        .all(|(a, b)| a.to_bits() == b.to_bits())
                );
            }
        }
        check::<7, 13>(1);
        check::<64, 64>(2);
        check::<13, 3>(3);
        check::<5, 1>(4);
        check::<33, 15>(5);
    }

    #[test]
    fn forward_with_tanh_is_within_the_stated_bound() {
        let m = random_mlp::<10, 32, 32, 2>(3, Activation::Tanh, Activation::Tanh);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
        for _ in 0..200 {
            let mut x = [0.0; 10];
            fill(&mut rng, &mut x, 3.0);
            let (a, b) = (m.forward(&x), reference(&m, &x));
            for (a, b) in a.iter().zip(&b) {
                // The tanh error propagates through two layers with |w| <= 0.5.
                assert!((a - b).abs() < 1e-4, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn block_equals_single_bitwise() {
        let m = random_mlp::<8, 19, 11, 4>(5, Activation::Tanh, Activation::Tanh);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(6);
        let mut xs = [[0.0f32; 8]; LANES];
        xs.iter_mut().for_each(|x| fill(&mut rng, x, 2.0));
        let mut xb: Block<8> = [[0.0; LANES]; 8];
        for (l, x) in xs.iter().enumerate() {
            for i in 0..8 {
                xb[i][l] = x[i];
            }
        }
        let mut yb: Block<4> = [[0.0; LANES]; 4];
        m.forward_block(&xb, &mut yb);
        for (l, x) in xs.iter().enumerate() {
            let y = m.forward(x);
            for o in 0..4 {
                assert_eq!(y[o].to_bits(), yb[o][l].to_bits());
            }
        }
    }

    #[test]
    fn relu_and_tanh_keep_nan() {
        assert!(relu(f32::NAN).is_nan());
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(relu(-1.0), 0.0);
        assert_eq!(tanh(f32::INFINITY), tanh(100.0));
        assert!((tanh(100.0) - 1.0).abs() <= TANH_MAX_ABS_ERROR);
        let m = random_mlp::<3, 4, 4, 2>(7, Activation::Relu, Activation::Identity);
        assert!(m.forward(&[f32::NAN, 0.0, 0.0]).iter().all(|y| y.is_nan()));
    }

    #[test]
    fn tanh_error_bound() {
        // 2^24 evenly spaced points over [-10, 10] and the odd symmetry.
        let n = 1u32 << 24;
        let mut worst = 0.0f64;
        for k in 0..=n {
            let x = -10.0 + 20.0 * (k as f64) / (n as f64);
            let xf = x as f32;
            let e = (tanh(xf) as f64 - libm::tanh(xf as f64)).abs();
            worst = worst.max(e);
            assert_eq!(tanh(-xf), -tanh(xf));
        }
        assert!(worst <= TANH_MAX_ABS_ERROR as f64, "worst {worst:e}");
        assert!(worst > 0.0);
    }

    #[test]
    fn activation_codes_round_trip() {
        for a in [Activation::Identity, Activation::Relu, Activation::Tanh] {
            assert_eq!(Activation::from_code(a as u8), Some(a));
        }
        assert_eq!(Activation::from_code(3), None);
    }
}
