//! int16 fixed-point inference for the core's MLPs: int16 weights and
//! activations, int32 accumulation, integer ReLU and tanh, and a loader check that proves
//! the accumulators cannot overflow.
//!
//! # Number format
//! An integer `q` with `f` fraction bits stands for `q · 2^-f`. Scales are powers of two, one
//! per layer boundary, so rescaling is a shift and dequantizing is exact in f32.
//! - Activations are i16; a layer reads them with its `in_frac` (the previous layer's
//!   `out_frac`).
//! - Weights are i16 with the layer's `w_frac`; biases are i32 at the accumulator's scale,
//!   `acc_frac = in_frac + w_frac`.
//! - The accumulator is i32: `acc = b + Σ w·x` with wrapping adds (two's complement, what
//!   `vpdpwssd`, `smlad` and `smlal` do). Addition modulo 2³² is associative, so every
//!   kernel, in any order, gives the same bits; the loader's proof ([`QMlp::from_parts`]) shows the sum
//!   cannot leave the i32 range, so those bits are also the exact integer sum.
//! - Requantization: `sat16((acc + 2^(s−1)) >> s)` with `s = acc_frac − out_frac` in
//!   `0..=30` (round half up, arithmetic shift, saturation to i16). ReLU is `max(q, 0)` on
//!   the result.
//! - tanh reads the accumulator itself (full precision): |acc| as a Q16 argument (floor
//!   shift), a table of tanh at k/64 for k = 0..=512 in Q15 (built at compile time), linear
//!   interpolation rounded half up, odd symmetry; the output is Q15 (`out_frac` = 15).
//!   [`TANH_Q_MAX_ABS_ERROR`] bounds it.
//!
//! Only integer operations after the input's quantization (`libm::roundf`, software), so
//! every target gives the same bits by construction, not by a contract on rounding.
//!
//! # Overflow proof
//! Every kernel adds modulo 2³², so wrap-arounds of partial sums cancel and only the final
//! value `b + Σ w·x` (plus the rounding term `2^(s−1)`) must lie in the i32 range for the
//! result to be the exact sum. Every activation a layer reads is an i16 (inputs saturate,
//! requantization saturates): in `[-32 768, 32 767]`, or in `[0, 32 767]` after ReLU, where
//! each product has its weight's sign. So for output `o` the loader bounds
//! - signed inputs: `|b| + Σ|w|·32 768 + 2^(s−1)`,
//! - ReLU inputs: `max(b + 32 767·Σ_{w>0} w + 2^(s−1), −(b + 32 767·Σ_{w<0} w))`,
//!
//! and refuses the network unless the bound is ≤ 2³¹ − 1 for every output of every layer
//! ([`QuantError::Overflow`]). The bound needs no calibration: saturation makes the input
//! range a fact of the format.

#[cfg(target_arch = "x86_64")]
mod x86;

#[cfg(target_arch = "x86_64")]
mod avx2;

#[cfg(hcmpc_arm_dsp)]
mod cortex_m;

#[cfg(target_arch = "aarch64")]
mod neon;

use super::{Activation, Block, Dense, LANES, Mlp};
use crate::zeroable::Zeroable;

/// Largest fraction bits of any scale: keeps `acc_frac` ≤ 48 and 2^±f a normal f32.
pub const MAX_FRAC: u8 = 24;
/// Fraction bits of a tanh layer's output (Q15: ±32 767 is ±(1 − 2⁻¹⁵)).
pub const TANH_FRAC: u8 = 15;
/// Largest requantization shift (an i32 shift must stay below 32).
pub const MAX_SHIFT: u8 = 30;
/// Largest |tanh(x) − tanh_q(x)| over all arguments with at least 16 fraction bits, as
/// measured by the unit test `tanh_q_error_bound` (worst 5.8e-5: the table's and the
/// output's Q15 rounding, 1.5e-5 each, and the interpolation's 2.4e-5), with margin.
pub const TANH_Q_MAX_ABS_ERROR: f32 = 7.0e-5;

/// The quantizer sizes each activation scale for this multiple of the largest value the
/// calibration set reached, so that inputs and activations somewhat beyond it (a state the
/// calibration did not visit) do not saturate; one bit of resolution is its price.
pub const HEADROOM: f32 = 2.0;

/// A block of int16 activations: `x[feature][lane]`, as [`super::Block`].
pub type QBlock<const N: usize> = [[i16; LANES]; N];

/// Why a fixed-point network was refused (by the loader or the quantizer). `layer` counts
/// from 0 at the input, as in `docs/blob-format.md`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum QuantError {
    /// Output `output` of layer `layer` could overflow its int32 accumulator: the bound of
    /// the module docs ("Overflow proof"), `bound`, exceeds 2³¹ − 1.
    Overflow {
        /// The layer.
        layer: u8,
        /// The output row.
        output: u16,
        /// The proven bound that failed.
        bound: u64,
    },
    /// A fraction count above [`MAX_FRAC`], a requantization shift outside
    /// `0..=MAX_SHIFT`, a layer whose `in_frac` is not the previous `out_frac`, or a tanh
    /// layer whose output is not Q15.
    Scale {
        /// The layer.
        layer: u8,
    },
    /// A weight, bias or calibration value too large for any scale (layer 0's range also
    /// covers the inputs).
    Range {
        /// The layer.
        layer: u8,
    },
    /// A non-finite weight, calibration value or input.
    NonFinite,
}

impl core::fmt::Display for QuantError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            QuantError::Overflow { layer, output, bound } => {
                write!(f, "layer {layer} output {output}: int32 accumulator bound {bound} >= 2^31")
            }
            QuantError::Scale { layer } => write!(f, "layer {layer}: fixed-point scales inconsistent"),
            QuantError::Range { layer } => write!(f, "layer {layer}: value too large for int16"),
            QuantError::NonFinite => f.write_str("non-finite weight, calibration value or input"),
        }
    }
}

impl core::error::Error for QuantError {}

/// A fixed-point dense layer `y = act(requant(W x + b))`.
#[derive(Clone, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct QDense<const I: usize, const O: usize> {
    /// `weight[o][i]` with `w_frac` fraction bits.
    pub weight: [[i16; I]; O],
    /// One bias per output, at the accumulator's scale `in_frac + w_frac`.
    pub bias: [i32; O],
    /// Fraction bits of the inputs.
    pub in_frac: u8,
    /// Fraction bits of the weights.
    pub w_frac: u8,
    /// Fraction bits of the outputs.
    pub out_frac: u8,
}

// SAFETY: integer arrays and integers only.
unsafe impl<const I: usize, const O: usize> Zeroable for QDense<I, O> {}

/// `2^k` as an f32, exactly (normal for |k| ≤ 126).
#[inline(always)]
fn pow2(k: i32) -> f32 {
    f32::from_bits(((127 + k.clamp(-126, 127)) as u32) << 23)
}

/// `roundf(v)` (half away from zero) saturated to i16, NaN to 0: for every other `v` the same
/// value as `libm::roundf(v).clamp(-32768.0, 32767.0) as i16` (test `round_sat16_is_roundf`)
/// in a handful of instructions instead of libm's software `roundf` (a tenth of the int16
/// step's time on x86 before). Clamping first equals clamping after, as both ends are
/// integers; then `t` truncates exactly and `c − t` is exact (|c| ≤ 2¹⁵).
#[cfg(not(hcmpc_arm_vcvta))]
#[inline(always)]
pub(crate) fn round_sat16(v: f32) -> i16 {
    // max/min (not `clamp`, whose NaN check branches) and no branches below: the fractions
    // are random, a branch on them mispredicted every other input.
    #[allow(clippy::manual_clamp)]
    let c = v.max(-32768.0).min(32767.0);
    // NaN to 0, as the M7's `vcvta` does (`f32::max` returned −32 768 for it).
    let c = if v.is_nan() { 0.0 } else { c };
    // SAFETY: `c` is a finite value in [−32 768, 32 767] (NaN was replaced): in range for i32
    // (the checked `as` costs a NaN and range fix-up).
    let t: i32 = unsafe { c.to_int_unchecked() };
    let f = c - t as f32;
    (t + (f >= 0.5) as i32 - (f <= -0.5) as i32) as i16
}

/// The same on the Cortex-M7: `vcvta` rounds half away from zero to i32 (saturating; NaN to
/// 0), `ssat` saturates to 16 bits: 3 instructions instead of about 15.
#[cfg(all(hcmpc_arm_vcvta, hcmpc_arm_sreg))]
#[inline(always)]
pub(crate) fn round_sat16(v: f32) -> i16 {
    let r: i32;
    // SAFETY: register-only instructions of FPv5 and Armv7E-M (the `fpv5` feature promises
    // the CPU has them).
    unsafe {
        core::arch::asm!(
            "vcvta.s32.f32 {t}, {v}",
            "vmov {r}, {t}",
            "ssat {r}, #16, {r}",
            v = in(sreg) v,
            t = out(sreg) _,
            r = out(reg) r,
            options(pure, nomem, nostack),
        );
    }
    r as i16
}

/// The same on a single-precision FPv5 (Cortex-M33), where `asm!` has no s-register operands:
/// `v` arrives in a core register and goes through s0, declared clobbered.
#[cfg(all(hcmpc_arm_vcvta, not(hcmpc_arm_sreg)))]
#[inline(always)]
pub(crate) fn round_sat16(v: f32) -> i16 {
    let r: i32;
    // SAFETY: register-only instructions of FPv5 (which `hcmpc_arm_vcvta` promises) and of
    // Armv7-M/Armv8-M Mainline (`ssat`); s0 is declared as clobbered.
    unsafe {
        core::arch::asm!(
            "vmov s0, {v}",
            "vcvta.s32.f32 s0, s0",
            "vmov {r}, s0",
            "ssat {r}, #16, {r}",
            v = in(reg) v,
            r = out(reg) r,
            out("s0") _,
            options(pure, nomem, nostack),
        );
    }
    r as i16
}

#[inline(always)]
fn sat16(v: i32) -> i16 {
    v.clamp(i16::MIN as i32, i16::MAX as i32) as i16
}

/// A layer's requantization and activation, derived once per layer call.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Requant {
    act: Activation,
    shift: u32,
    half: i32,
    acc_frac: u32,
}

impl Requant {
    fn of<const I: usize, const O: usize>(d: &QDense<I, O>, act: Activation) -> Self {
        let acc_frac = d.in_frac as u32 + d.w_frac as u32;
        // Clamped so that an unchecked layer cannot make a shift panic; the loader refuses
        // what the clamp would change.
        let shift = acc_frac.saturating_sub(d.out_frac as u32).min(MAX_SHIFT as u32);
        let half = if shift == 0 { 0 } else { 1i32 << (shift - 1) };
        Self { act, shift, half, acc_frac }
    }

    /// The i16 output of one accumulator.
    #[inline(always)]
    pub(crate) fn apply(self, acc: i32) -> i16 {
        match self.act {
            Activation::Identity => sat16(acc.wrapping_add(self.half) >> self.shift),
            Activation::Relu => sat16(acc.wrapping_add(self.half) >> self.shift).max(0),
            Activation::Tanh => tanh_q(acc, self.acc_frac),
        }
    }
}

/// Table step 2⁻⁶, range [0, 8] (tanh(8) rounds to the Q15 maximum).
const TANH_STEP_BITS: u32 = 6;
const TANH_N: usize = 8 << TANH_STEP_BITS;
/// Fraction bits of tanh's internal argument.
const TANH_ARG_FRAC: u32 = 16;
/// Shift from the argument to the table index.
const TANH_SHIFT: u32 = TANH_ARG_FRAC - TANH_STEP_BITS;
/// The table and one copy of its last entry, so that the entry pair at any index ≤
/// `TANH_N` is one 32-bit read (the AVX-512 kernel gathers them so).
static TANH_TABLE: [i16; TANH_N + 2] = tanh_table();

/// e^y for 0 ≤ y ≤ 16 at compile time: a Taylor series on y/256, squared eight times
/// (relative error ~1e-14, far below the table's Q15 rounding). Const evaluation of floats
/// is IEEE arithmetic on the compiling machine, so the table's bits do not depend on the
/// target.
const fn exp_const(y: f64) -> f64 {
    let z = y / 256.0;
    let (mut term, mut sum, mut n) = (1.0, 1.0, 1);
    while n < 16 {
        term = term * z / n as f64;
        sum += term;
        n += 1;
    }
    let mut i = 0;
    while i < 8 {
        sum *= sum;
        i += 1;
    }
    sum
}

/// `round(tanh(k / 64) · 2¹⁵)`, at most 32 767, and the last entry once more.
#[allow(clippy::indexing_slicing)] // const evaluation: an out-of-range index fails the build.
const fn tanh_table() -> [i16; TANH_N + 2] {
    let mut t = [0i16; TANH_N + 2];
    let mut k = 0;
    while k <= TANH_N {
        let x = k as f64 / (1 << TANH_STEP_BITS) as f64;
        let v = 1.0 - 2.0 / (exp_const(2.0 * x) + 1.0);
        let q = v * 32768.0 + 0.5;
        t[k] = if q >= 32767.0 { 32767 } else { q as i16 };
        k += 1;
    }
    t[TANH_N + 1] = t[TANH_N];
    t
}

/// Fixed-point tanh of an accumulator with `acc_frac` fraction bits, Q15 out; odd:
/// `tanh_q(−a) = −tanh_q(a)`. 32-bit arithmetic only (the M7 has no cheap 64-bit shifts):
/// |i32::MIN| = 2³¹ is exact as a u32, and clamping to the table's end before a left shift
/// (the end, 2¹⁹, is a multiple of 2^k) equals shifting then clamping.
#[inline(always)]
pub fn tanh_q(acc: i32, acc_frac: u32) -> i16 {
    TanhArg::of(acc_frac).apply(acc)
}

/// [`tanh_q`] split at its accumulator scale, so that a layer derives the scaling once: the
/// table argument is `min(|acc| >> s, cap) << k`, with `s = acc_frac − 16` or `k = 16 −
/// acc_frac` (the other 0) and `cap` the table's end at that scale.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TanhArg {
    s: u32,
    cap: u32,
    k: u32,
}

impl TanhArg {
    pub(crate) const fn of(acc_frac: u32) -> Self {
        let lim = (TANH_N as u32) << TANH_SHIFT;
        if acc_frac >= TANH_ARG_FRAC {
            match acc_frac - TANH_ARG_FRAC {
                // |acc| ≤ 2³¹: a shift of 32 or more leaves 0, as cap 0 does.
                s @ 0..32 => Self { s, cap: lim, k: 0 },
                _ => Self { s: 0, cap: 0, k: 0 },
            }
        } else {
            let k = TANH_ARG_FRAC - acc_frac;
            Self { s: 0, cap: lim >> k, k }
        }
    }

    /// [`tanh_q`] of `acc` at this scale.
    #[inline(always)]
    pub(crate) fn apply(self, acc: i32) -> i16 {
        // The sign as a mask: |acc| = (acc ^ m) − m, exact as a u32 for i32::MIN; the same
        // on the result is the odd symmetry (two instructions each, no compare).
        let m = acc >> 31;
        let a = (acc ^ m).wrapping_sub(m) as u32;
        let t = ((a >> self.s).min(self.cap)) << self.k;
        let idx = (t >> TANH_SHIFT) as usize;
        let frac = (t & ((1 << TANH_SHIFT) - 1)) as i32;
        // SAFETY: t ≤ cap · 2^k ≤ TANH_N · 2^TANH_SHIFT, so idx ≤ TANH_N: entries idx and
        // idx + 1 are within the table's TANH_N + 2. One 32-bit read of the pair (LLVM splits
        // a read of `[i16; 2]` in two); unaligned, which x86 and the M7 allow.
        let pair = unsafe { TANH_TABLE.as_ptr().add(idx).cast::<u32>().read_unaligned() };
        let [b0, b1, b2, b3] = pair.to_ne_bytes();
        let (y0, y1) = (i16::from_ne_bytes([b0, b1]) as i32, i16::from_ne_bytes([b2, b3]) as i32);
        // |y1 − y0| · frac < 2¹⁵ · 2¹⁰: no overflow.
        let y = y0 + (((y1 - y0) * frac + (1 << (TANH_SHIFT - 1))) >> TANH_SHIFT);
        ((y ^ m) - m) as i16
    }
}

/// One row's accumulator: `b + Σ w·x`, wrapping (the order does not matter modulo 2³²).
/// The M7 has its own (`cortex_m::dot`, `smlad`).
#[cfg(not(hcmpc_arm_dsp))]
#[inline(always)]
fn dot(row: &[i16], x: &[i16], b: i32) -> i32 {
    row.iter().zip(x).fold(b, |acc, (&w, &x)| acc.wrapping_add((w as i32).wrapping_mul(x as i32)))
}

impl<const I: usize, const O: usize> QDense<I, O> {
    /// All weights, biases and fraction bits zero.
    pub const ZERO: Self = Self { weight: [[0; I]; O], bias: [0; O], in_frac: 0, w_frac: 0, out_frac: 0 };

    /// The layer for one input.
    pub fn forward(&self, x: &[i16; I], y: &mut [i16; O], act: Activation) {
        let rq = Requant::of(self, act);
        #[cfg(hcmpc_arm_dsp)]
        for ((row, &b), y) in self.weight.iter().zip(&self.bias).zip(y.iter_mut()) {
            *y = rq.apply(cortex_m::dot(row, x, b));
        }
        #[cfg(not(hcmpc_arm_dsp))]
        for ((row, &b), y) in self.weight.iter().zip(&self.bias).zip(y.iter_mut()) {
            *y = rq.apply(dot(row, x, b));
        }
    }

    /// The layer for a block of [`LANES`] inputs (feature-major) through the fastest kernel
    /// of this CPU; every kernel gives the same bits.
    pub fn forward_block(&self, x: &QBlock<I>, y: &mut QBlock<O>, act: Activation) {
        let rq = Requant::of(self, act);
        #[cfg(target_arch = "x86_64")]
        if x86::vnni() {
            // SAFETY: `vnni` found AVX-512F, AVX-512BW and AVX-512 VNNI usable.
            unsafe { x86::layer_vnni(self, x, y, rq) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if avx2::available() {
            // SAFETY: `available` found AVX2 usable.
            unsafe { avx2::layer_avx2(self, x, y, rq) };
            return;
        }
        #[cfg(hcmpc_arm_dsp)]
        cortex_m::layer(self, x, y, rq);
        #[cfg(target_arch = "aarch64")]
        neon::layer(self, x, y, rq);
        #[cfg(not(any(hcmpc_arm_dsp, target_arch = "aarch64")))]
        self.layer_portable(x, y, rq);
    }

    /// The block layer in plain Rust, four rows per tile.
    #[cfg_attr(hcmpc_arm_dsp, allow(dead_code))]
    #[cfg_attr(target_arch = "aarch64", allow(dead_code))] // the tests' reference there
    pub(crate) fn layer_portable(&self, x: &QBlock<I>, y: &mut QBlock<O>, rq: Requant) {
        let (rows4, rows_rest) = self.weight.as_chunks::<4>();
        let (b4, b_rest) = self.bias.as_chunks::<4>();
        let (y4, y_rest) = y.as_chunks_mut::<4>();
        for ((rows, b), y) in rows4.iter().zip(b4).zip(y4) {
            tile_portable::<I, 4>(rows, b, x, y, rq);
        }
        for ((row, b), y) in rows_rest.iter().zip(b_rest).zip(y_rest.iter_mut()) {
            tile_portable::<I, 1>(
                core::array::from_ref(row),
                core::array::from_ref(b),
                x,
                core::array::from_mut(y),
                rq,
            );
        }
    }

    /// The loader's checks of one layer: scales, and the overflow bound for inputs in
    /// `input` (module docs, "Overflow proof").
    fn check(&self, layer: u8, act: Activation, input: InputRange) -> Result<(), QuantError> {
        let (fi, fw, fo) = (self.in_frac as u32, self.w_frac as u32, self.out_frac as u32);
        let max = MAX_FRAC as u32;
        let acc = fi + fw;
        if fi > max || fw > max || fo > max || fo > acc || acc - fo > MAX_SHIFT as u32 {
            return Err(QuantError::Scale { layer });
        }
        if act == Activation::Tanh && self.out_frac != TANH_FRAC {
            return Err(QuantError::Scale { layer });
        }
        let half = if acc == fo { 0 } else { 1i64 << (acc - fo - 1) };
        for (o, (row, &b)) in self.weight.iter().zip(&self.bias).enumerate() {
            // Σ of the positive and of the negative weights (|Σ| < 2^15 · I: no overflow).
            let (pos, neg) = row
                .iter()
                .fold((0i64, 0i64), |(p, n), &w| if w > 0 { (p + w as i64, n) } else { (p, n + w as i64) });
            let (hi, lo) = match input {
                // x in [0, max]: each term has its weight's sign.
                InputRange::NonNegative(m) => (b as i64 + pos * m + half, b as i64 + neg * m),
                // x in [-max, max]: each term up to |w|·max either way.
                InputRange::Signed(m) => (b as i64 + (pos - neg) * m + half, b as i64 - (pos - neg) * m),
            };
            let bound = hi.max(-lo).unsigned_abs();
            if bound > i32::MAX as u64 {
                return Err(QuantError::Overflow {
                    layer,
                    output: u16::try_from(o).unwrap_or(u16::MAX),
                    bound,
                });
            }
        }
        Ok(())
    }
}

/// What a layer's inputs can be, by the format (saturation) and the activation before it.
#[derive(Clone, Copy, Debug)]
enum InputRange {
    /// In `[-m, m]`.
    Signed(i64),
    /// In `[0, m]` (after ReLU).
    NonNegative(i64),
}

/// `R` rows for `LANES` candidates.
#[inline(always)]
#[allow(clippy::indexing_slicing)] // r < R, i < I, l < LANES: loop ranges are the array lengths.
fn tile_portable<const I: usize, const R: usize>(
    rows: &[[i16; I]; R],
    bias: &[i32; R],
    x: &QBlock<I>,
    y: &mut [[i16; LANES]; R],
    rq: Requant,
) {
    let mut acc = [[0i32; LANES]; R];
    for r in 0..R {
        acc[r] = [bias[r]; LANES];
    }
    for i in 0..I {
        let xi = &x[i];
        for r in 0..R {
            let w = rows[r][i] as i32;
            for l in 0..LANES {
                acc[r][l] = acc[r][l].wrapping_add(w.wrapping_mul(xi[l] as i32));
            }
        }
    }
    for (y, acc) in y.iter_mut().zip(&acc) {
        for (y, &a) in y.iter_mut().zip(acc) {
            *y = rq.apply(a);
        }
    }
}

/// The range of a layer's inputs after `act` (and of the network's inputs: `Identity`).
fn input_range(act: Activation) -> InputRange {
    match act {
        Activation::Identity => InputRange::Signed(32_768),
        Activation::Relu => InputRange::NonNegative(32_767),
        Activation::Tanh => InputRange::Signed(32_767),
    }
}

/// A fixed-point perceptron `I -> H1 -> H2 -> O`, proven free of accumulator overflow:
/// the only constructors are the checked [`from_parts`](Self::from_parts) and
/// [`quantize`]. On Arm with the DSP extension it also holds its weights in the order of
/// the M7 network kernel (built by `from_parts`; about twice the weights' bytes).
#[derive(Clone, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct QMlp<const I: usize, const H1: usize, const H2: usize, const O: usize> {
    l1: QDense<I, H1>,
    l2: QDense<H1, H2>,
    l3: QDense<H2, O>,
    hidden: Activation,
    output: Activation,
    /// The layers in the M7 network kernel's order, built by the checked constructor.
    #[cfg(hcmpc_arm_dsp)]
    tiled: cortex_m::TiledMlp<I, H1, H2, O>,
}

// SAFETY: QDense is Zeroable and Activation's discriminant 0 (Identity) exists; all zero
// is a network the proof accepts (and an all-zero `tiled` is off, so it is never read).
unsafe impl<const I: usize, const H1: usize, const H2: usize, const O: usize> Zeroable
    for QMlp<I, H1, H2, O>
{
}

impl<const I: usize, const H1: usize, const H2: usize, const O: usize> QMlp<I, H1, H2, O> {
    /// All zero, identity activations (passes the proof).
    pub const ZERO: Self = Self {
        l1: QDense::ZERO,
        l2: QDense::ZERO,
        l3: QDense::ZERO,
        hidden: Activation::Identity,
        output: Activation::Identity,
        #[cfg(hcmpc_arm_dsp)]
        tiled: cortex_m::TiledMlp::ZERO,
    };

    /// The loader: accepts the layers only if the scales chain (each `in_frac` is the
    /// previous `out_frac`), every shift is in range, tanh layers give Q15, and no int32
    /// accumulator can overflow (module docs, "Overflow proof").
    pub fn from_parts(
        l1: QDense<I, H1>,
        l2: QDense<H1, H2>,
        l3: QDense<H2, O>,
        hidden: Activation,
        output: Activation,
    ) -> Result<Self, QuantError> {
        #[cfg(hcmpc_arm_dsp)]
        let tiled = cortex_m::TiledMlp::new(&l1, &l2, &l3, hidden, output);
        let m = Self {
            l1,
            l2,
            l3,
            hidden,
            output,
            #[cfg(hcmpc_arm_dsp)]
            tiled,
        };
        m.check()?;
        Ok(m)
    }

    fn check(&self) -> Result<(), QuantError> {
        if self.l2.in_frac != self.l1.out_frac {
            return Err(QuantError::Scale { layer: 1 });
        }
        if self.l3.in_frac != self.l2.out_frac {
            return Err(QuantError::Scale { layer: 2 });
        }
        self.l1.check(0, self.hidden, input_range(Activation::Identity))?;
        self.l2.check(1, self.hidden, input_range(self.hidden))?;
        self.l3.check(2, self.output, input_range(self.hidden))
    }

    /// Input to first hidden layer.
    pub fn l1(&self) -> &QDense<I, H1> {
        &self.l1
    }
    /// First to second hidden layer.
    pub fn l2(&self) -> &QDense<H1, H2> {
        &self.l2
    }
    /// Second hidden layer to output.
    pub fn l3(&self) -> &QDense<H2, O> {
        &self.l3
    }
    /// Activation of both hidden layers.
    pub fn hidden(&self) -> Activation {
        self.hidden
    }
    /// Activation of the output layer.
    pub fn output(&self) -> Activation {
        self.output
    }

    /// `round(x · 2^in_frac)`, saturated to i16; a non-finite input is refused.
    pub fn quantize_input(&self, x: &[f32; I]) -> Result<[i16; I], QuantError> {
        let s = pow2(self.l1.in_frac as i32);
        let mut q = [0i16; I];
        for (q, &x) in q.iter_mut().zip(x) {
            if !x.is_finite() {
                return Err(QuantError::NonFinite);
            }
            *q = round_sat16(x * s);
        }
        Ok(q)
    }

    /// [`quantize_input`](Self::quantize_input) of a block of [`LANES`] inputs (feature-major,
    /// as the block kernels take them): lane l's integers are `quantize_input` of lane l's
    /// values; `ok[l]` is cleared when one of them is not finite (that lane's integers are
    /// then meaningless, and the lanes are independent in every kernel). A loop over whole
    /// rows, which the compiler vectorises: per lane it was a tenth of the int16 step.
    pub fn quantize_block(&self, x: &Block<I>, y: &mut QBlock<I>, ok: &mut [bool; LANES]) {
        let s = pow2(self.l1.in_frac as i32);
        for (xr, yr) in x.iter().zip(y.iter_mut()) {
            for ((x, y), ok) in xr.iter().zip(yr.iter_mut()).zip(ok.iter_mut()) {
                *ok &= x.is_finite();
                *y = round_sat16(x * s);
            }
        }
    }

    /// `y · 2^-out_frac`, exact.
    pub fn dequantize_output(&self, y: &[i16; O]) -> [f32; O] {
        let s = pow2(-(self.l3.out_frac as i32));
        let mut out = [0.0f32; O];
        for (o, &y) in out.iter_mut().zip(y) {
            *o = y as f32 * s;
        }
        out
    }

    /// One input, integers in and out.
    pub fn forward_q(&self, x: &[i16; I]) -> [i16; O] {
        let mut h1 = [0i16; H1];
        let mut h2 = [0i16; H2];
        let mut y = [0i16; O];
        self.l1.forward(x, &mut h1, self.hidden);
        self.l2.forward(&h1, &mut h2, self.hidden);
        self.l3.forward(&h2, &mut y, self.output);
        y
    }

    /// One input in f32: quantized, evaluated in integers, dequantized.
    pub fn forward(&self, x: &[f32; I]) -> Result<[f32; O], QuantError> {
        Ok(self.dequantize_output(&self.forward_q(&self.quantize_input(x)?)))
    }

    /// A block of [`LANES`] inputs (feature-major), bit-identical to
    /// [`forward_q`](Self::forward_q) lane by lane. Hidden activations on the stack:
    /// `(H1 + H2) x LANES x 2` bytes (on the M7's network kernel `(I + H1 + H2) x 8`, and
    /// `24·N` for the raw accumulators and outputs of a tanh layer of `N`).
    pub fn forward_block_q(&self, x: &QBlock<I>, y: &mut QBlock<O>) {
        #[cfg(hcmpc_arm_dsp)]
        if self.tiled.forward((&self.l1, &self.l2, &self.l3), (self.hidden, self.output), x, y) {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if x86::vnni() {
            // SAFETY: `vnni` found AVX-512F, AVX-512BW and AVX-512 VNNI usable.
            unsafe { x86::mlp_vnni(self, x, y) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if avx2::available() {
            // SAFETY: `available` found AVX2 usable.
            unsafe { avx2::mlp_avx2(self, x, y) };
            return;
        }
        let mut h1 = [[0i16; LANES]; H1];
        let mut h2 = [[0i16; LANES]; H2];
        self.l1.forward_block(x, &mut h1, self.hidden);
        self.l2.forward_block(&h1, &mut h2, self.hidden);
        self.l3.forward_block(&h2, y, self.output);
    }
}

/// The block kernel this build runs on this CPU: `"avx512-vnni"` or `"avx2"` (x86-64, asked
/// at run time), `"cortex-m7-smlad"` (the M7 build), `"cortex-m-smlad"` (another Arm with
/// the DSP extension: a Cortex-M4F, M33), `"neon"` (aarch64) or `"portable"`.
pub fn kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if x86::vnni() {
        return "avx512-vnni";
    }
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        return "avx2";
    }
    #[cfg(all(hcmpc_arm_dsp, hcmpc_arm_sreg))]
    return "cortex-m7-smlad";
    #[cfg(all(hcmpc_arm_dsp, not(hcmpc_arm_sreg)))]
    return "cortex-m-smlad";
    #[cfg(target_arch = "aarch64")]
    return "neon";
    #[allow(unreachable_code)]
    "portable"
}

/// The largest fraction bits `f ≤ MAX_FRAC` with `max_abs · 2^f ≤ 32 767`, if any.
fn frac_for(max_abs: f32) -> Option<u8> {
    (0..=MAX_FRAC).rev().find(|&f| max_abs * pow2(f as i32) <= 32767.0)
}

/// The f32 layer at the given scales, or `None` if a bias does not fit an i32.
fn quantize_dense<const I: usize, const O: usize>(
    d: &Dense<I, O>,
    in_frac: u8,
    w_frac: u8,
    out_frac: u8,
) -> Option<QDense<I, O>> {
    let mut q = QDense::<I, O> { in_frac, w_frac, out_frac, ..QDense::ZERO };
    let sw = pow2(w_frac as i32);
    for (qr, r) in q.weight.iter_mut().zip(&d.weight) {
        for (q, &w) in qr.iter_mut().zip(r) {
            *q = libm::roundf(w * sw).clamp(-32768.0, 32767.0) as i16;
        }
    }
    let sb = libm::exp2((in_frac as u32 + w_frac as u32) as f64);
    for (q, &b) in q.bias.iter_mut().zip(&d.bias) {
        *q = i32::try_from(libm::round(b as f64 * sb) as i64).ok()?;
    }
    Some(q)
}

/// Layer `layer` from f32 at input scale `in_frac`: the finest weight scale that fits the
/// weights in i16 and passes the overflow proof; the output scale from the calibrated
/// output range `out_abs` (Q15 for tanh), never finer than the accumulator.
fn quantize_layer<const I: usize, const O: usize>(
    d: &Dense<I, O>,
    in_frac: u8,
    out_abs: f32,
    act: Activation,
    input: InputRange,
    layer: u8,
) -> Result<QDense<I, O>, QuantError> {
    let w_abs = d.weight.iter().flatten().fold(0.0f32, |m, w| m.max(w.abs()));
    let want_out = match act {
        Activation::Tanh => TANH_FRAC,
        _ => frac_for(out_abs * HEADROOM).ok_or(QuantError::Range { layer })?,
    };
    let mut fw = frac_for(w_abs).ok_or(QuantError::Range { layer })?;
    loop {
        let acc = in_frac + fw;
        // The output scale may not be finer than the accumulator (s ≥ 0) nor 30 bits
        // coarser; tanh needs exactly Q15.
        let out = match act {
            Activation::Tanh => want_out,
            _ => want_out.min(acc).max(acc.saturating_sub(MAX_SHIFT)),
        };
        let res = match quantize_dense(d, in_frac, fw, out) {
            Some(q) => q.check(layer, act, input).map(|()| q),
            None => Err(QuantError::Range { layer }),
        };
        match res {
            Ok(q) => return Ok(q),
            // A coarser weight scale shrinks every term of the bound.
            Err(QuantError::Overflow { .. } | QuantError::Range { .. } | QuantError::Scale { .. })
                if fw > 0 =>
            {
                fw -= 1
            }
            Err(e) => return Err(e),
        }
    }
}

/// The f32 network quantized: the input scale from the calibration inputs' range, each
/// layer's output scale from the range of its (activated) outputs over them (both times
/// [`HEADROOM`]), each weight
/// scale the finest that fits i16 and passes the overflow proof. Refuses a non-finite
/// network or calibration value, or a range no scale can hold.
pub fn quantize<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &Mlp<I, H1, H2, O>,
    calibration: &[[f32; I]],
) -> Result<QMlp<I, H1, H2, O>, QuantError> {
    if !m.is_finite() {
        return Err(QuantError::NonFinite);
    }
    let mut range = [0.0f32; 4];
    let amax = |xs: &[f32]| xs.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    for x in calibration {
        if !x.iter().all(|x| x.is_finite()) {
            return Err(QuantError::NonFinite);
        }
        let mut h1 = [0.0; H1];
        let mut h2 = [0.0; H2];
        let mut y = [0.0; O];
        m.l1.forward(x, &mut h1);
        m.hidden.apply_all(&mut h1);
        m.l2.forward(&h1, &mut h2);
        m.hidden.apply_all(&mut h2);
        m.l3.forward(&h2, &mut y);
        m.output.apply_all(&mut y);
        for (r, v) in range.iter_mut().zip([amax(x), amax(&h1), amax(&h2), amax(&y)]) {
            *r = r.max(v);
        }
    }
    let [rx, r1, r2, ry] = range;
    let f0 = frac_for(rx * HEADROOM).ok_or(QuantError::Range { layer: 0 })?;
    let l1 = quantize_layer(&m.l1, f0, r1, m.hidden, input_range(Activation::Identity), 0)?;
    let l2 = quantize_layer(&m.l2, l1.out_frac, r2, m.hidden, input_range(m.hidden), 1)?;
    let l3 = quantize_layer(&m.l3, l2.out_frac, ry, m.output, input_range(m.hidden), 2)?;
    QMlp::from_parts(l1, l2, l3, m.hidden, m.output)
}

#[cfg(test)]
mod tests;
