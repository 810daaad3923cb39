//! libm's `sincosf` and `logf` for a block of lanes, bit for bit libm's (and its `sqrtf`,
//! one instruction on Arm).
//!
//! Each lane goes through the same operations in the same order as libm's code for its
//! argument: for `sincosf` the case of |x| ≤ 9π/4 (one of five quadrant reductions in f64,
//! then both of libm's f64 kernels), for `logf` a normal positive x. Written as straight-line
//! code over arrays, with selects instead of branches, so the compiler vectorises it; on
//! x86-64 it runs in a function compiled for AVX-512F when the CPU has it (chosen at run
//! time), on aarch64 with NEON (baseline there; two f64 per q register). Lanes outside that
//! range go through libm itself. IEEE arithmetic without contraction gives the same bits in
//! every lane width, so the results are libm's on every target (tests: exhaustive over the
//! Gaussian draw's inputs and, `--ignored`, over every f32 in the fast range). Other targets
//! call libm per lane (the Cortex-M7 has no float SIMD to gain from).
//!
//! The rollouts need three `sincosf` and one `logf` per candidate and horizon step (the
//! state's two angles, the Box–Muller angle and radius); per lane in libm they were about a
//! tenth of the small full-K step on x86.

/// libm's multiples of π/2 (its `S1PIO2` … `S4PIO2`).
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
const P1: f64 = core::f64::consts::FRAC_PI_2;
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
const P2: f64 = 2.0 * P1;
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
const P3: f64 = 3.0 * P1;
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
const P4: f64 = 4.0 * P1;

/// libm's `k_sinf` (its constants as it spells them).
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[inline(always)]
#[allow(clippy::excessive_precision)]
fn k_sin(x: f64) -> f32 {
    const S1: f64 = -0.166666666416265235595;
    const S2: f64 = 0.0083333293858894631756;
    const S3: f64 = -0.000198393348360966317347;
    const S4: f64 = 0.0000027183114939898219064;
    let z = x * x;
    let w = z * z;
    let r = S3 + z * S4;
    let s = z * x;
    ((x + s * (S1 + z * S2)) + s * w * r) as f32
}

/// libm's `k_cosf`.
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[inline(always)]
#[allow(clippy::excessive_precision)]
fn k_cos(x: f64) -> f32 {
    const C0: f64 = -0.499999997251031003120;
    const C1: f64 = 0.0416666233237390631894;
    const C2: f64 = -0.00138867637746099294692;
    const C3: f64 = 0.0000243904487962774090654;
    let z = x * x;
    let w = z * z;
    let r = C2 + z * C3;
    (((1.0 + z * C0) + w * C1) + (w * z) * r) as f32
}

/// One lane of `sincosf` for |x| ≤ 9π/4 (libm's bounds, by the bits of |x|), and whether
/// `x` is in that range (if not, the values are meaningless).
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[inline(always)]
fn sincos_fast(x: f32) -> (f32, f32, bool) {
    let bits = x.to_bits();
    let ix = bits & 0x7fff_ffff;
    let sign = bits >> 31 != 0;
    let xd = x as f64;
    // libm's five cases: the reduced argument `±x + offset`, whether sin and cos trade
    // places, and the signs of the results.
    let (a, b, c, d) = (ix <= 0x3f49_0fda, ix <= 0x4016_cbe3, ix <= 0x407b_53d1, ix <= 0x40af_eddf);
    let (arg, swap, neg_s, neg_c) = if a {
        (xd, false, false, false)
    } else if b {
        if sign { (xd + P1, true, true, false) } else { (P1 - xd, true, false, false) }
    } else if c {
        (if sign { xd + P2 } else { xd - P2 }, false, true, true)
    } else if d {
        if sign { (xd + P3, true, false, true) } else { (xd - P3, true, true, false) }
    } else {
        (if sign { xd + P4 } else { xd - P4 }, false, false, false)
    };
    let (ks, kc) = (k_sin(arg), k_cos(arg));
    let (s, c) = if swap { (kc, ks) } else { (ks, kc) };
    let s = if neg_s { -s } else { s };
    let c = if neg_c { -c } else { c };
    // |x| < 2^-12: libm returns (x, 1).
    let tiny = ix < 0x3980_0000;
    let (s, c) = if tiny { (x, 1.0) } else { (s, c) };
    (s, c, ix <= 0x40e2_31d5)
}

/// One lane of `logf` for a normal positive `x`, and whether `x` is one.
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[inline(always)]
#[allow(clippy::excessive_precision)]
fn log_fast(x: f32) -> (f32, bool) {
    const LN2_HI: f32 = 6.9313812256e-01;
    const LN2_LO: f32 = 9.0580006145e-06;
    const LG1: f32 = 0.66666662693;
    const LG2: f32 = 0.40000972152;
    const LG3: f32 = 0.28498786688;
    const LG4: f32 = 0.24279078841;
    let ix0 = x.to_bits();
    let ok = (0x0080_0000..0x7f80_0000).contains(&ix0);
    let ix = ix0.wrapping_add(0x3f80_0000 - 0x3f35_04f3);
    let k = ((ix >> 23) as i32).wrapping_sub(0x7f);
    let xr = f32::from_bits((ix & 0x007f_ffff) + 0x3f35_04f3);
    let f = xr - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * LG4);
    let t2 = z * (LG1 + w * LG3);
    let r = t2 + t1;
    let hfsq = 0.5 * f * f;
    let dk = k as f32;
    // libm returns exactly 0 for x = 1; the formula gives +0 there too (f = 0, k = 0).
    (s * (hfsq + r) + dk * LN2_LO - hfsq + f + dk * LN2_HI, ok)
}

#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[inline(always)]
fn sincos_body<const N: usize>(x: &[f32; N], s: &mut [f32; N], c: &mut [f32; N]) {
    let mut fast = [false; N];
    for (((x, s), c), f) in x.iter().zip(s.iter_mut()).zip(c.iter_mut()).zip(fast.iter_mut()) {
        (*s, *c, *f) = sincos_fast(*x);
    }
    for (((x, s), c), f) in x.iter().zip(s.iter_mut()).zip(c.iter_mut()).zip(&fast) {
        if !*f {
            (*s, *c) = libm::sincosf(*x);
        }
    }
}

#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[inline(always)]
fn log_body<const N: usize>(x: &[f32; N], y: &mut [f32; N]) {
    let mut fast = [false; N];
    for ((x, y), f) in x.iter().zip(y.iter_mut()).zip(fast.iter_mut()) {
        (*y, *f) = log_fast(*x);
    }
    for ((x, y), f) in x.iter().zip(y.iter_mut()).zip(&fast) {
        if !*f {
            *y = libm::logf(*x);
        }
    }
}

/// # Safety
/// The CPU must support AVX-512F ([`crate::mlp::x86::detect`] said `Avx512`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn sincos_avx512<const N: usize>(x: &[f32; N], s: &mut [f32; N], c: &mut [f32; N]) {
    sincos_body(x, s, c)
}

/// # Safety
/// As [`sincos_avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn log_avx512<const N: usize>(x: &[f32; N], y: &mut [f32; N]) {
    log_body(x, y)
}

/// `(s[l], c[l]) = libm::sincosf(x[l])` for every lane, bit for bit.
#[inline]
pub fn sincos_lanes<const N: usize>(x: &[f32; N], s: &mut [f32; N], c: &mut [f32; N]) {
    #[cfg(target_arch = "x86_64")]
    {
        if crate::mlp::x86::detect() == crate::mlp::x86::Isa::Avx512 {
            // SAFETY: `detect` found AVX-512F, AVX2 and FMA usable on this CPU and OS.
            unsafe { sincos_avx512(x, s, c) };
        } else {
            sincos_body(x, s, c);
        }
    }
    // NEON is baseline on aarch64: the straight-line code vectorises there as it is.
    #[cfg(target_arch = "aarch64")]
    sincos_body(x, s, c);
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    for ((x, s), c) in x.iter().zip(s.iter_mut()).zip(c.iter_mut()) {
        (*s, *c) = libm::sincosf(*x);
    }
}

/// `y[l] = libm::logf(x[l])` for every lane, bit for bit.
#[inline]
pub fn log_lanes<const N: usize>(x: &[f32; N], y: &mut [f32; N]) {
    #[cfg(target_arch = "x86_64")]
    {
        if crate::mlp::x86::detect() == crate::mlp::x86::Isa::Avx512 {
            // SAFETY: as in `sincos_lanes`.
            unsafe { log_avx512(x, y) };
        } else {
            log_body(x, y);
        }
    }
    #[cfg(target_arch = "aarch64")]
    log_body(x, y);
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    for (x, y) in x.iter().zip(y.iter_mut()) {
        *y = libm::logf(*x);
    }
}

/// Whether [`sqrtf`] is the hardware instruction on this build (`vsqrt.f32`): the firmware
/// prints it, and its CI requires it, so that the fast path cannot compile out unnoticed.
/// On aarch64 it is `fsqrt`.
pub const HW_SQRT: bool = cfg!(any(hcmpc_arm_vsqrt, target_arch = "aarch64"));

/// `libm::sqrtf`: IEEE 754 requires a correctly rounded square root, so every
/// implementation gives the same bits for every input whose root is not NaN (a NaN's payload
/// and sign may differ: libm returns `0x7fc00000`, `vsqrt` keeps a NaN input's). Assumes the
/// FPU's defaults, as all the core's float arithmetic does (round to nearest, no flush to
/// zero). On 32-bit Arm with a VFP it is one `vsqrt.f32` (on a single-precision M-profile
/// FPU with a move in and out): libm 0.2.16 has no
/// Arm implementation and computes it in integer arithmetic there (about 50 instructions
/// on the Cortex-M7, twice per clearance). On aarch64 one `fsqrt` (libm's own aarch64
/// routine is that instruction too, behind a call). Elsewhere libm (`sqrtss` on x86-64).
#[inline(always)]
pub fn sqrtf(x: f32) -> f32 {
    #[cfg(hcmpc_arm_vfp2)]
    {
        let r: f32;
        // SAFETY: one register-only instruction of every VFP, which the cfg guarantees. Not
        // `preserves_flags`: it sets FPSCR's inexact and invalid flags.
        unsafe {
            core::arch::asm!("vsqrt.f32 {r}, {x}", r = lateout(sreg) r, x = in(sreg) x,
                options(pure, nomem, nostack));
        }
        r
    }
    // An M-profile single-precision FPU (Cortex-M4F, M33): no s-register operands, so `x`
    // comes in a core register and goes through s0, declared clobbered.
    #[cfg(all(hcmpc_arm_vsqrt, not(hcmpc_arm_vfp2)))]
    {
        let r: f32;
        // SAFETY: register-only instructions of every VFP, which `hcmpc_arm_vsqrt` guarantees;
        // s0 is declared as clobbered. Not `preserves_flags`: `vsqrt` sets FPSCR's flags.
        unsafe {
            core::arch::asm!("vmov s0, {x}", "vsqrt.f32 s0, s0", "vmov {r}, s0", x = in(reg) x,
                r = lateout(reg) r, out("s0") _, options(pure, nomem, nostack));
        }
        r
    }
    #[cfg(target_arch = "aarch64")]
    {
        use core::arch::aarch64::{vdup_n_f32, vget_lane_f32, vsqrt_f32};
        // SAFETY: register-only NEON, which every aarch64 target enables; the lane is
        // `fsqrt` on one float.
        unsafe { vget_lane_f32::<0>(vsqrt_f32(vdup_n_f32(x))) }
    }
    #[cfg(not(any(hcmpc_arm_vsqrt, target_arch = "aarch64")))]
    {
        libm::sqrtf(x)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    fn check_sincos(xs: &[f32]) {
        let mut x = [0.0f32; 64];
        for chunk in xs.chunks(64) {
            x[..chunk.len()].copy_from_slice(chunk);
            let (mut s, mut c) = ([0.0f32; 64], [0.0f32; 64]);
            sincos_lanes(&x, &mut s, &mut c);
            for l in 0..chunk.len() {
                let (ws, wc) = libm::sincosf(x[l]);
                assert_eq!(
                    (s[l].to_bits(), c[l].to_bits()),
                    (ws.to_bits(), wc.to_bits()),
                    "sincosf({:e} = {:#010x})",
                    x[l],
                    x[l].to_bits()
                );
            }
        }
    }

    fn check_log(xs: &[f32]) {
        let mut x = [1.0f32; 64];
        for chunk in xs.chunks(64) {
            x[..chunk.len()].copy_from_slice(chunk);
            let mut y = [0.0f32; 64];
            log_lanes(&x, &mut y);
            for l in 0..chunk.len() {
                assert_eq!(
                    y[l].to_bits(),
                    libm::logf(x[l]).to_bits(),
                    "logf({:e} = {:#010x})",
                    x[l],
                    x[l].to_bits()
                );
            }
        }
    }

    /// Every input the Gaussian draw gives them (`rng::normal_pair`): ln(1 − k/2²⁴) and
    /// sincos(τ·k/2²⁴) for all k < 2²⁴.
    #[test]
    fn equal_libm_on_every_gaussian_input() {
        let u: std::vec::Vec<f32> = (0..1u32 << 24).map(|k| k as f32 * (1.0 / 16_777_216.0)).collect();
        check_log(&u.iter().map(|u| 1.0 - u).collect::<std::vec::Vec<_>>());
        check_sincos(&u.iter().map(|u| core::f32::consts::TAU * u).collect::<std::vec::Vec<_>>());
    }

    /// The case boundaries and their neighbours, the specials, and a stride through every
    /// bit pattern (both signs, every exponent: the fast cases and libm's own).
    #[test]
    fn equal_libm_at_the_boundaries_and_across_the_range() {
        let mut xs = std::vec::Vec::new();
        for b in
            [0x3980_0000u32, 0x3f49_0fda, 0x4016_cbe3, 0x407b_53d1, 0x40af_eddf, 0x40e2_31d5, 0x3f80_0000]
        {
            for d in 0..8u32 {
                for v in [b.wrapping_add(d), b.wrapping_sub(d)] {
                    xs.push(f32::from_bits(v));
                    xs.push(-f32::from_bits(v));
                }
            }
        }
        xs.extend([
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            1e-45,
            f32::MAX,
            1e30,
        ]);
        xs.extend((0..=u32::MAX).step_by(4099).map(f32::from_bits));
        let xs: std::vec::Vec<f32> = xs.into_iter().filter(|x| !x.is_nan()).collect();
        check_sincos(&xs);
        check_log(&xs);
        // NaN in, NaN out (the bits of libm's NaN are not a contract).
        let (mut s, mut c, mut y) = ([0.0f32; 16], [0.0f32; 16], [0.0f32; 16]);
        sincos_lanes(&[f32::NAN; 16], &mut s, &mut c);
        log_lanes(&[f32::NAN; 16], &mut y);
        assert!(s.iter().chain(&c).chain(&y).all(|v| v.is_nan()));
    }

    /// Every f32 of the fast ranges (about 2·10⁹ for sincos): run once per change of this
    /// file, `cargo test --release -p hcmpc-core lanes -- --ignored`.
    #[test]
    #[ignore = "slow tier: cargo test --release -- --ignored"]
    fn equal_libm_on_every_fast_input() {
        let mut batch = std::vec::Vec::with_capacity(1 << 20);
        for hi in [0u32, 0x8000_0000] {
            for bits in (0..=0x40e2_31d5u32).step_by(1 << 20) {
                batch.clear();
                batch.extend((bits..(bits + (1 << 20)).min(0x40e2_31d6)).map(|b| f32::from_bits(b | hi)));
                check_sincos(&batch);
            }
        }
        for bits in (0x0080_0000..0x7f80_0000u32).step_by(1 << 20) {
            batch.clear();
            batch.extend((bits..(bits + (1 << 20)).min(0x7f80_0000)).map(f32::from_bits));
            check_log(&batch);
        }
    }
}
