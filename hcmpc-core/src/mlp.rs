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

/// Candidates evaluated together by the block kernel: one SIMD register row per output on
/// x86, four scalar accumulators per row on a core without float SIMD.
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
pub const LANES: usize = 32;
/// Candidates evaluated together by the block kernel.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2", not(target_feature = "avx512f")))]
pub const LANES: usize = 16;
/// Candidates evaluated together by the block kernel.
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
pub const LANES: usize = 8;
/// Candidates evaluated together by the block kernel.
#[cfg(not(target_arch = "x86_64"))]
pub const LANES: usize = 4;

/// Output rows per pass of the block kernel (register blocking: `ROWS x LANES` accumulators).
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
const ROWS: usize = 6;
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx512f")))]
const ROWS: usize = 4;
#[cfg(not(target_arch = "x86_64"))]
const ROWS: usize = 4;

/// A block of activations: `x[feature][lane]`.
pub type Block<const N: usize> = [[f32; LANES]; N];

/// Marker: the all-zero bit pattern is a valid value of this type (plain `f32`/integer
/// arrays and field-less enums whose discriminant 0 exists). Lets a std caller allocate a
/// large network or workspace directly on the heap, and firmware place it in `.bss`.
///
/// # Safety
/// Implement only for types whose every field is itself `Zeroable`.
pub unsafe trait Zeroable {}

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

/// Largest |tanh(x) - [`tanh`](x)| over all finite f32 inputs, as measured by the unit test
/// `tanh_error_bound` (2²⁴ points over [-10, 10] against f64 tanh: worst 4.3e-7) with margin.
pub const TANH_MAX_ABS_ERROR: f32 = 1.0e-6;

/// Fast tanh: a [13/6] odd rational approximation on |x| <= 7.905 (Eigen's
/// `generic_fast_tanh_float` coefficients), ±1 beyond. Only `+ * /`, so every IEEE target
/// gives the same bits; no libm call in the hot loop. NaN stays NaN.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_7e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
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
    /// over `ROWS` outputs x `LANES` candidates; the per-output order is the single kernel's.
    /// `act` is applied to the accumulators before they are stored (fused, branch-free).
    pub fn forward_block(&self, x: &Block<I>, y: &mut Block<O>, act: Activation) {
        let (rows_n, rows_rest) = self.weight.as_chunks::<ROWS>();
        let (b_n, b_rest) = self.bias.as_chunks::<ROWS>();
        let (y_n, y_rest) = y.as_chunks_mut::<ROWS>();
        for ((rows, b), y) in rows_n.iter().zip(b_n).zip(y_n) {
            block_tile::<I, ROWS>(rows, b, x, y, act);
        }
        // Tails (the 4- and 2-output layers are all tail) in tiles of 4, 2, 1 rows: enough
        // independent accumulator chains to hide the add latency.
        let (rows4, rows_rest) = rows_rest.as_chunks::<4>();
        let (b4, b_rest) = b_rest.as_chunks::<4>();
        let (y4, y_rest) = y_rest.as_chunks_mut::<4>();
        for ((rows, b), y) in rows4.iter().zip(b4).zip(y4) {
            block_tile::<I, 4>(rows, b, x, y, act);
        }
        let (rows2, rows_rest) = rows_rest.as_chunks::<2>();
        let (b2, b_rest) = b_rest.as_chunks::<2>();
        let (y2, y_rest) = y_rest.as_chunks_mut::<2>();
        for ((rows, b), y) in rows2.iter().zip(b2).zip(y2) {
            block_tile::<I, 2>(rows, b, x, y, act);
        }
        for ((row, b), y) in rows_rest.iter().zip(b_rest).zip(y_rest.iter_mut()) {
            block_tile::<I, 1>(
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
#[inline(always)]
fn block_tile<const I: usize, const R: usize>(
    rows: &[[f32; I]; R],
    bias: &[f32; R],
    x: &Block<I>,
    y: &mut [[f32; LANES]; R],
    act: Activation,
) {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
    x86::tile_avx512(rows, bias, x, y, act == Activation::Relu);
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2", not(target_feature = "avx512f")))]
    x86::tile_avx2(rows, bias, x, y, act == Activation::Relu);
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    if act == Activation::Tanh {
        y.iter_mut().flatten().for_each(|v| *v = tanh(*v));
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    tile_portable(rows, bias, x, y, act);
}

/// The tile in plain Rust: what a Cortex-M7 runs (`vmla.f32` per multiply-accumulate).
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

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod x86 {
    use super::{Block, LANES};
    use core::arch::x86_64::*;

    #[cfg(target_feature = "avx512f")]
    #[inline(always)]
    #[allow(clippy::indexing_slicing)] // r < R, i < I: loop ranges are the array lengths.
    pub(super) fn tile_avx512<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        relu: bool,
    ) {
        const { assert!(LANES == 32) };
        // SAFETY: every pointer below is into a `[f32; 32]` at offset 0 or 16, so each
        // 16-float unaligned load/store stays inside its array; avx512f is enabled at
        // compile time (this module is cfg'd on it).
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); 2]; R];
            for r in 0..R {
                let b = _mm512_set1_ps(bias[r]);
                acc[r] = [b, b];
            }
            for i in 0..I {
                let p = x[i].as_ptr();
                let x0 = _mm512_loadu_ps(p);
                let x1 = _mm512_loadu_ps(p.add(16));
                for r in 0..R {
                    let w = _mm512_set1_ps(rows[r][i]);
                    acc[r][0] = _mm512_add_ps(acc[r][0], _mm512_mul_ps(w, x0));
                    acc[r][1] = _mm512_add_ps(acc[r][1], _mm512_mul_ps(w, x1));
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
                _mm512_storeu_ps(p, acc[r][0]);
                _mm512_storeu_ps(p.add(16), acc[r][1]);
            }
        }
    }

    #[cfg(not(target_feature = "avx512f"))]
    #[inline(always)]
    #[allow(clippy::indexing_slicing)] // r < R, i < I: loop ranges are the array lengths.
    pub(super) fn tile_avx2<const I: usize, const R: usize>(
        rows: &[[f32; I]; R],
        bias: &[f32; R],
        x: &Block<I>,
        y: &mut [[f32; LANES]; R],
        relu: bool,
    ) {
        const { assert!(LANES == 16) };
        // SAFETY: as for avx512: 8-float loads/stores at offsets 0 and 8 of `[f32; 16]`.
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); 2]; R];
            for r in 0..R {
                let b = _mm256_set1_ps(bias[r]);
                acc[r] = [b, b];
            }
            for i in 0..I {
                let p = x[i].as_ptr();
                let x0 = _mm256_loadu_ps(p);
                let x1 = _mm256_loadu_ps(p.add(8));
                for r in 0..R {
                    let w = _mm256_set1_ps(rows[r][i]);
                    acc[r][0] = _mm256_add_ps(acc[r][0], _mm256_mul_ps(w, x0));
                    acc[r][1] = _mm256_add_ps(acc[r][1], _mm256_mul_ps(w, x1));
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
                _mm256_storeu_ps(p, acc[r][0]);
                _mm256_storeu_ps(p.add(8), acc[r][1]);
            }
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
