//! Fixed-size multilayer perceptrons: the dynamics model f_θ (eq. 2.2) and the policy mean
//! μ_φ (eq. 2.9) are both `Mlp`s with two hidden layers.
//!
//! # Arithmetic contract
//! Every output of a dense layer is the chain `fma(w₂, x₂, fma(w₁, x₁, fma(w₀, x₀, b)))…`:
//! the bias first, then one correctly rounded fused multiply-add (`w·x + acc`, rounded once)
//! per input, in increasing input order. The single-input kernel, the block kernel, every
//! target and the trainer's forward pass all follow it, so a network gives the same bits
//! everywhere: the same seed makes the same decisions on the desktop and on the controller.
//! What computes the fused multiply-add:
//!
//! | target | fused multiply-add |
//! |---|---|
//! | x86-64 with AVX-512F (+ FMA) | `vfmadd` on zmm (`_mm512_fmadd_ps`) |
//! | x86-64 with AVX2 + FMA | `vfmadd` on ymm (`_mm256_fmadd_ps`) |
//! | Cortex-M4F (FPv4-SP), M7, M33 (FPv5), Arm with VFPv4 | `vfma.f32` (`asm!`) |
//! | aarch64 (NEON) | `fmla` by element on q registers (`vfmaq_laneq_f32`), `fmadd` |
//! | the trainer (std) | `f32::mul_add` |
//! | anything else (an x86-64 CPU without FMA, …) | `libm::fmaf` (software) |
//!
//! x86-64 picks at run time (`cpuid`), aarch64 at compile time (NEON is part of the base
//! architecture), so a plain build runs the FMA kernels on a CPU that has
//! them; the software `fmaf` is never the path on a CPU with FMA. The activations are not part
//! of the chain: [`tanh`] is separate multiplies and adds, ReLU a comparison.
//!
//! # Layout
//! `weight[o]` is the row of output `o`, so the single-input kernel (CMSIS-DSP style: four
//! rows per pass, four accumulators) walks memory forward. The block kernel evaluates
//! [`LANES`] candidates at once with the activations stored feature-major
//! (`x[i][lane]`): one weight is broadcast against a vector of candidates, so the
//! order per output stays the contract's while the lanes vectorise.

#[cfg(target_arch = "x86_64")]
pub(crate) mod x86;

#[cfg(target_arch = "aarch64")]
mod neon;

pub mod fixed;

#[cfg(hcmpc_arm_vfma)]
mod cortex_m;

/// Candidates evaluated together by the block kernel: two zmm (or four ymm) registers per
/// output row on x86-64, whichever kernel runs (a plain build asks the CPU at run time),
/// four scalar accumulators per row on a core without float SIMD.
#[cfg(target_arch = "x86_64")]
pub const LANES: usize = 32;
/// Candidates evaluated together by the block kernel: four q registers per output row on
/// aarch64, so that a tile of `neon::ROWS` rows keeps 16 accumulators in flight.
#[cfg(target_arch = "aarch64")]
pub const LANES: usize = 16;
/// Candidates evaluated together by the block kernel.
#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
pub const LANES: usize = 4;

/// Output rows per pass of the portable block kernel (register blocking: `ROWS x LANES`
/// accumulators); x86-64 picks its own per kernel.
/// 32-bit Arm with `vfma` (s0-s31): two rows x four lanes, see `cortex_m::tile2`.
#[cfg(hcmpc_arm_vfma)]
const ROWS: usize = 2;
#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64", hcmpc_arm_vfma)))]
const ROWS: usize = 4;

/// The block kernel this build runs on this CPU: `"avx512"`, `"avx2"` (AVX2 + FMA; x86-64,
/// a plain build asks the CPU), `"cortex-m7"` (32-bit Arm with `vfma` and s-register
/// operands), `"cortex-m33"` or `"cortex-m4"` (an M-profile single-precision FPU, with or
/// without FPv5's `vsel`), `"neon"` (aarch64), or `"portable"` (the software `fmaf`).
/// Benchmarks print it beside their figures.
pub fn kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        match x86::detect() {
            x86::Isa::Avx512 => "avx512",
            x86::Isa::Avx2 => "avx2",
            x86::Isa::Portable => "portable",
        }
    }
    #[cfg(hcmpc_arm_sreg)]
    {
        "cortex-m7"
    }
    #[cfg(all(hcmpc_arm_vfma, not(hcmpc_arm_sreg), hcmpc_arm_fpv5))]
    {
        "cortex-m33"
    }
    #[cfg(all(hcmpc_arm_vfma, not(hcmpc_arm_sreg), not(hcmpc_arm_fpv5)))]
    {
        "cortex-m4"
    }
    #[cfg(target_arch = "aarch64")]
    {
        "neon"
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64", hcmpc_arm_vfma)))]
    {
        "portable"
    }
}

/// The contract's one operation, `a * b + c` rounded once, as each target computes it.
pub(crate) trait Fma {
    fn fma(a: f32, b: f32, c: f32) -> f32;
}

/// The software fused multiply-add (`libm::fmaf`, correctly rounded): targets with no
/// hardware one.
#[cfg_attr(hcmpc_arm_vfma, allow(dead_code))]
#[cfg_attr(target_arch = "aarch64", allow(dead_code))] // the tests' reference there
pub(crate) struct Soft;
impl Fma for Soft {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        libm::fmaf(a, b, c)
    }
}

/// What this target's kernels use outside x86-64 (which chooses at run time).
#[cfg(hcmpc_arm_vfma)]
type Native = cortex_m::Vfma;
#[cfg(target_arch = "aarch64")]
type Native = neon::Hw;
#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64", hcmpc_arm_vfma)))]
type Native = Soft;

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
    #[cfg_attr(target_arch = "aarch64", allow(dead_code))] // only the portable tile's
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
    pub fn forward(&self, x: &[f32; I], y: &mut [f32; O]) {
        #[cfg(target_arch = "x86_64")]
        match x86::detect() {
            // SAFETY: `detect` found FMA usable on this CPU.
            x86::Isa::Avx512 | x86::Isa::Avx2 => unsafe { x86::forward_fma(self, x, y) },
            x86::Isa::Portable => self.forward_with::<Soft>(x, y),
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.forward_with::<Native>(x, y);
    }

    /// [`forward`](Self::forward) with the fused multiply-add `F`.
    #[inline(always)]
    #[allow(clippy::indexing_slicing)] // i < I: every array here has length I or 4.
    pub(crate) fn forward_with<F: Fma>(&self, x: &[f32; I], y: &mut [f32; O]) {
        let (rows4, rows_rest) = self.weight.as_chunks::<4>();
        let (b4, b_rest) = self.bias.as_chunks::<4>();
        let (y4, y_rest) = y.as_chunks_mut::<4>();
        for ((rows, b), y) in rows4.iter().zip(b4).zip(y4) {
            let mut acc = *b;
            for i in 0..I {
                let xi = x[i];
                acc[0] = F::fma(rows[0][i], xi, acc[0]);
                acc[1] = F::fma(rows[1][i], xi, acc[1]);
                acc[2] = F::fma(rows[2][i], xi, acc[2]);
                acc[3] = F::fma(rows[3][i], xi, acc[3]);
            }
            *y = acc;
        }
        for ((row, b), y) in rows_rest.iter().zip(b_rest).zip(y_rest) {
            let mut acc = *b;
            for (&w, &xi) in row.iter().zip(x) {
                acc = F::fma(w, xi, acc);
            }
            *y = acc;
        }
    }

    /// y = W x + b for a block of [`LANES`] inputs stored feature-major. Register-blocked
    /// over several outputs x `LANES` candidates; the per-output order is the single
    /// kernel's. `act` is applied to the accumulators before they are stored (fused).
    pub fn forward_block(&self, x: &Block<I>, y: &mut Block<O>, act: Activation) {
        #[cfg(target_arch = "x86_64")]
        match x86::detect() {
            // SAFETY: `detect` found AVX-512F, AVX2 and FMA usable on this CPU and OS.
            x86::Isa::Avx512 => unsafe { x86::layer_avx512(self, x, y, act) },
            // SAFETY: `detect` found AVX2 and FMA usable on this CPU and OS.
            x86::Isa::Avx2 => unsafe { x86::layer_avx2(self, x, y, act) },
            x86::Isa::Portable => self.layer_with::<Portable<Soft>, 4>(x, y, act),
        }
        #[cfg(target_arch = "aarch64")]
        self.layer_with::<neon::Neon, { neon::ROWS }>(x, y, act);
        #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
        self.layer_with::<Portable<Native>, ROWS>(x, y, act);
    }

    /// The layer in tiles of `RW` output rows through the tile `T`; the tails (the 4- and
    /// 2-output layers are all tail) in tiles of 4, 2, 1 rows: enough independent
    /// accumulator chains to hide the FMA latency.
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
/// in-order reduction with gathers, so x86 gets the lane loop written out in `core::arch`.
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

/// The plain-Rust tile with the fused multiply-add `F` (and, on 32-bit Arm, the `vfma` tile
/// behind it).
#[cfg_attr(target_arch = "aarch64", allow(dead_code))] // the tests' reference there
pub(crate) struct Portable<F>(core::marker::PhantomData<F>);

impl<F: Fma> Tile for Portable<F> {
    #[inline(always)]
    fn tile<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        act: Activation,
    ) {
        tile_portable::<F, I, R>(rows, bias, x, y, act);
    }
}

/// The tile in plain Rust: targets without an explicit kernel. On 32-bit Arm with `vfma` it
/// hands two-row tiles to `cortex_m::tile2` and runs only a layer's odd last row itself.
#[inline(always)]
#[allow(clippy::indexing_slicing)] // r < R, i < I, l < LANES: loop ranges are the array lengths.
#[cfg_attr(target_arch = "aarch64", allow(dead_code))] // the tests' reference there
fn tile_portable<F: Fma, const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: &mut [[f32; LANES]; R],
    act: Activation,
) {
    #[cfg(hcmpc_arm_vfma)]
    if let (Ok(rows), Ok(bias), Ok(y)) = (
        <&[[f32; I]; 2]>::try_from(rows.as_slice()),
        <&[f32; 2]>::try_from(bias.as_slice()),
        <&mut [[f32; LANES]; 2]>::try_from(y.as_mut_slice()),
    ) {
        cortex_m::tile2(rows, bias, x, y, act);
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
                acc[r][l] = F::fma(w, xi[l], acc[r][l]);
            }
        }
    }
    for (y, acc) in y.iter_mut().zip(&acc) {
        for (y, a) in y.iter_mut().zip(acc) {
            *y = act.apply(*a);
        }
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
        #[cfg(target_arch = "x86_64")]
        match x86::detect() {
            // SAFETY: `detect` found AVX-512F, AVX2 and FMA usable on this CPU and OS.
            x86::Isa::Avx512 => return unsafe { x86::mlp_avx512(self, x, y) },
            // SAFETY: `detect` found AVX2 and FMA usable on this CPU and OS.
            x86::Isa::Avx2 => return unsafe { x86::mlp_avx2(self, x, y) },
            x86::Isa::Portable => {}
        }
        let mut h1 = [[0.0; LANES]; H1];
        let mut h2 = [[0.0; LANES]; H2];
        self.l1.forward_block(x, &mut h1, self.hidden);
        self.l2.forward_block(&h1, &mut h2, self.hidden);
        self.l3.forward_block(&h2, y, self.output);
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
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

    /// Plain reference: the arithmetic contract written as the most obvious loops, with std's
    /// fused multiply-add.
    fn reference<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        m: &Mlp<I, H1, H2, O>,
        x: &[f32],
    ) -> [f32; O] {
        fn layer(w: &[&[f32]], b: &[f32], x: &[f32], act: Activation) -> [f32; 64] {
            let mut out = [0.0f32; 64];
            for o in 0..b.len() {
                let mut acc = b[o];
                for i in 0..x.len() {
                    acc = w[o][i].mul_add(x[i], acc);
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

    fn same_bits(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits())
    }

    /// The kernels fuse: w·x is exact inside the chain. With w = x = 1 + 2⁻¹² the product
    /// 1 + 2⁻¹¹ + 2⁻²⁴ is not an f32; a separate multiply rounds it to 1 + 2⁻¹¹ and the bias
    /// −(1 + 2⁻¹¹) would cancel to 0, the fused chain leaves 2⁻²⁴.
    #[test]
    fn every_kernel_fuses() {
        let w = 1.0 + 2f32.powi(-12);
        let b = -(1.0 + 2f32.powi(-11));
        assert_eq!(w * w + b, 0.0);
        let want = 2f32.powi(-24);
        assert_eq!(w.mul_add(w, b), want);
        assert_eq!(Soft::fma(w, w, b), want);
        let d = Dense::<1, 1> { weight: [[w]], bias: [b] };
        let mut y = [0.0];
        d.forward(&[w], &mut y);
        assert_eq!(y, [want]);
        let mut yb: Block<1> = [[0.0; LANES]; 1];
        d.forward_block(&[[w; LANES]], &mut yb, Activation::Identity);
        assert!(yb[0].iter().all(|&v| v == want));
        d.layer_with::<Portable<Soft>, 4>(&[[w; LANES]], &mut yb, Activation::Identity);
        assert!(yb[0].iter().all(|&v| v == want));
    }

    /// The software fmaf (CPUs without FMA) is std's correctly rounded `mul_add` on awkward
    /// operands: cancellation, subnormal results, overflow, signed zeros, NaN.
    #[test]
    fn software_fma_is_correctly_rounded() {
        let tiny = f32::MIN_POSITIVE;
        let cases = [
            (1.0 + 2f32.powi(-12), 1.0 + 2f32.powi(-12), -(1.0 + 2f32.powi(-11))),
            (tiny, 0.5, 0.0),
            (tiny, 0.75, -tiny * 0.25),
            (f32::MAX, 2.0, -f32::MAX),
            (f32::MAX, 1.5, 0.0),
            (-0.0, 1.0, 0.0),
            (0.0, -1.0, -0.0),
            (f32::NAN, 1.0, 1.0),
            (3.0e-20, 3.0e-20, 1.0e-39),
        ];
        for (a, b, c) in cases {
            assert_eq!(Soft::fma(a, b, c).to_bits(), a.mul_add(b, c).to_bits(), "{a} {b} {c}");
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        for _ in 0..100_000 {
            let [a, b, c] = [0; 3].map(|_| f32::from_bits(rng.next_u32()));
            let (s, h) = (Soft::fma(a, b, c), a.mul_add(b, c));
            assert!(s.to_bits() == h.to_bits() || (s.is_nan() && h.is_nan()), "{a} {b} {c}");
        }
    }

    /// Every x86-64 kernel the dispatcher may pick (this CPU permitting) gives the portable
    /// tile's bits (the software fmaf), for every activation and for layer sizes that
    /// exercise every tail; the single-input kernel likewise.
    #[cfg(target_arch = "x86_64")]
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
                d.layer_with::<Portable<Soft>, 4>(&x, &mut want, act);
                let mut got: Block<O> = [[0.0; LANES]; O];
                if isa != x86::Isa::Portable {
                    // SAFETY: detect() said AVX2 and FMA are usable.
                    unsafe { x86::layer_avx2(&d, &x, &mut got, act) };
                    assert!(same_bits(got.as_flattened(), want.as_flattened()));
                }
                if isa == x86::Isa::Avx512 {
                    // SAFETY: detect() said AVX-512F is usable.
                    unsafe { x86::layer_avx512(&d, &x, &mut got, act) };
                    assert!(same_bits(got.as_flattened(), want.as_flattened()));
                }
                d.forward_block(&x, &mut got, act);
                assert!(same_bits(got.as_flattened(), want.as_flattened()));
            }
            #[allow(clippy::needless_range_loop)] // l indexes every row of the block.
            for l in 0..LANES {
                let xl: [f32; I] = core::array::from_fn(|i| x[i][l]);
                let mut want = [0.0; O];
                d.forward_with::<Soft>(&xl, &mut want);
                let mut got = [0.0; O];
                if isa != x86::Isa::Portable {
                    // SAFETY: detect() said FMA is usable.
                    unsafe { x86::forward_fma(&d, &xl, &mut got) };
                    assert!(same_bits(&got, &want));
                }
                d.forward(&xl, &mut got);
                assert!(same_bits(&got, &want));
            }
        }
        check::<7, 13>(1);
        check::<64, 64>(2);
        check::<13, 3>(3);
        check::<5, 1>(4);
        check::<33, 15>(5);
        check::<10, 37>(6);
        // Wider than the AVX2 kernel's narrow bound: its 6-row tiles and their 4-, 2- and
        // 1-row tails.
        check::<129, 23>(7);
        check::<200, 14>(8);
    }

    /// The NEON kernels (aarch64) give the portable tile's bits (the software fmaf) for every
    /// activation, at layer sizes that exercise every row tail (4, 2, 1) and every input tail
    /// (I mod 4 = 0..3), with outputs beyond the tanh clamp; the single-input kernel
    /// (`fmadd`) likewise.
    #[cfg(target_arch = "aarch64")]
    #[test]
    fn every_neon_kernel_gives_the_portable_bits() {
        fn check<const I: usize, const O: usize>(seed: u64) {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut d = Dense::<I, O>::ZERO;
            fill(&mut rng, d.weight.as_flattened_mut(), 0.7);
            fill(&mut rng, &mut d.bias, 0.2);
            let mut x: Block<I> = [[0.0; LANES]; I];
            // Wide enough that tanh clamps (|y| > 7.9) in some lanes.
            fill(&mut rng, x.as_flattened_mut(), 12.0);
            for act in [Activation::Identity, Activation::Relu, Activation::Tanh] {
                let mut want: Block<O> = [[0.0; LANES]; O];
                d.layer_with::<Portable<Soft>, 4>(&x, &mut want, act);
                let mut got: Block<O> = [[f32::NAN; LANES]; O];
                d.layer_with::<neon::Neon, { neon::ROWS }>(&x, &mut got, act);
                assert!(same_bits(got.as_flattened(), want.as_flattened()), "{I}x{O} {act:?}");
                let mut got: Block<O> = [[f32::NAN; LANES]; O];
                d.forward_block(&x, &mut got, act);
                assert!(same_bits(got.as_flattened(), want.as_flattened()), "{I}x{O} {act:?}");
            }
            #[allow(clippy::needless_range_loop)] // l indexes every row of the block.
            for l in 0..LANES {
                let xl: [f32; I] = core::array::from_fn(|i| x[i][l]);
                let mut want = [0.0; O];
                d.forward_with::<Soft>(&xl, &mut want);
                let mut got = [f32::NAN; O];
                d.forward_with::<neon::Hw>(&xl, &mut got);
                assert!(same_bits(&got, &want), "{I}x{O} lane {l}");
                let mut got = [f32::NAN; O];
                d.forward(&xl, &mut got);
                assert!(same_bits(&got, &want), "{I}x{O} lane {l}");
            }
        }
        check::<7, 13>(1);
        check::<64, 64>(2);
        check::<13, 3>(3);
        check::<5, 1>(4);
        check::<33, 15>(5);
        check::<10, 37>(6);
        check::<1, 1>(7);
        check::<2, 6>(8);
        check::<3, 2>(9);
        check::<4, 4>(10);
        check::<8, 64>(11);
        check::<64, 4>(12);
        check::<32, 2>(13);
        assert_eq!(kernel(), "neon");
    }

    /// The NEON tanh and ReLU are the scalar ones bit for bit: at the clamp and its
    /// neighbours, at ±0, subnormals, infinities, and over a stride of every bit pattern;
    /// NaN stays NaN.
    #[cfg(target_arch = "aarch64")]
    #[test]
    fn neon_tanh_and_relu_are_the_scalar_ones() {
        let c = tanh_k::CLAMP;
        let mut xs =
            std::vec![0.0f32, -0.0, 1e-45, -1e-45, f32::MIN_POSITIVE, f32::INFINITY, f32::NEG_INFINITY];
        for v in [c, -c, 1.0, -1.0, 0.5] {
            for d in 0..4u32 {
                xs.push(f32::from_bits(v.to_bits().wrapping_add(d)));
                xs.push(f32::from_bits(v.to_bits().wrapping_sub(d)));
            }
        }
        xs.extend((0..=u32::MAX).step_by(65_537).map(f32::from_bits));
        xs.retain(|x| !x.is_nan());
        while !xs.len().is_multiple_of(4) {
            xs.push(0.25);
        }
        for q in xs.chunks_exact(4) {
            let q: [f32; 4] = [q[0], q[1], q[2], q[3]];
            let (t, r) = (neon::tanh_lanes(&q), neon::relu_lanes(&q));
            for l in 0..4 {
                assert_eq!(t[l].to_bits(), tanh(q[l]).to_bits(), "tanh({:e})", q[l]);
                assert_eq!(r[l].to_bits(), relu(q[l]).to_bits(), "relu({:e})", q[l]);
            }
        }
        let nan = [f32::NAN, -f32::NAN, 1.0, -0.0];
        assert!(neon::tanh_lanes(&nan)[..2].iter().chain(&neon::relu_lanes(&nan)[..2]).all(|v| v.is_nan()));
        assert_eq!(neon::relu_lanes(&nan)[3].to_bits(), (-0.0f32).to_bits());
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

    /// The block network (on x86 with AVX-512 the fused kernel with uninitialised hidden
    /// buffers, the tiles of 12, 4, 2 and 1 rows) equals the single-input one bit for bit.
    #[test]
    fn block_equals_single_bitwise() {
        fn check<const I: usize, const H1: usize, const H2: usize, const O: usize>(
            seed: u64,
            hidden: Activation,
            output: Activation,
        ) {
            let m = random_mlp::<I, H1, H2, O>(seed, hidden, output);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed + 1);
            let mut xs = [[0.0f32; I]; LANES];
            xs.iter_mut().for_each(|x| fill(&mut rng, x, 2.0));
            let mut xb: Block<I> = [[0.0; LANES]; I];
            to_block(&xs, &mut xb);
            let mut yb: Block<O> = [[f32::NAN; LANES]; O];
            m.forward_block(&xb, &mut yb);
            for (l, x) in xs.iter().enumerate() {
                let y = m.forward(x);
                for o in 0..O {
                    assert_eq!(y[o].to_bits(), yb[o][l].to_bits(), "{I}-{H1}-{H2}-{O} lane {l} out {o}");
                }
            }
        }
        check::<8, 19, 11, 4>(5, Activation::Tanh, Activation::Tanh);
        check::<8, 64, 64, 4>(7, Activation::Relu, Activation::Identity);
        check::<10, 64, 64, 2>(9, Activation::Relu, Activation::Tanh);
        check::<13, 32, 32, 2>(11, Activation::Tanh, Activation::Tanh);
        check::<3, 25, 7, 5>(13, Activation::Relu, Activation::Relu);
        check::<8, 150, 131, 4>(15, Activation::Relu, Activation::Identity);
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
