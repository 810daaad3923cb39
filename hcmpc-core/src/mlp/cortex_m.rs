//! The 32-bit Arm tile (Cortex-M7, M4F, M33 and other cores with `vfma.f32`). LLVM compiles
//! the portable tile to one `vldr` per value (its register allocator does not hand out the
//! consecutive registers that `vldm` needs): about 1.8 instructions per multiply-accumulate.
//! Written out, four inputs of four lanes are one `vldm` of 16 floats and four weights of a
//! row one `vldm` of 4, so 32 `vfma.f32` need three loads; with the loop unrolled twice and
//! the ReLU/tanh epilogue and the stores written out too, a 64x64 layer takes about 1.2
//! instructions per multiply-accumulate, bias, activation and stores included (measured by
//! `examples/firmware`).
//!
//! `vfma.f32` (VFPv4, FPv4 and FPv5) rounds once: each accumulator is the contract's chain of
//! fused multiply-adds in increasing input order, bit for bit. `core` has no `f32::mul_add`
//! on stable and `libm::fmaf` is a software routine here (it does not lower to `vfma`), so
//! [`fma`] is one `vfma.f32` in `asm!` too.
//!
//! Two variants of the same instructions. With `vfp2` (a double-precision VFP: the M7)
//! `asm!` takes s-register operands, so the accumulators stay in s24-s31 between the blocks
//! (`hcmpc_arm_sreg`). A single-precision M-profile FPU (M4F, M33) has no `sreg` class in
//! Rust; there the s-registers appear only as clobbers (`out("s0") _`, which rustc accepts
//! and LLVM honours: it keeps nothing in them across the block and saves s16-s31 as the
//! ABI asks), values enter and leave through core registers (`vmov`) or memory (`vldm`,
//! `vstm`), and one block does a tile's whole accumulation. The epilogues need `vsel` (FPv5:
//! M7, M33; `hcmpc_arm_fpv5`); elsewhere (M4F's FPv4, an Armv7-A) the Rust epilogue runs.
//! The tanh epilogue keeps `vmla`: [`super::tanh`] is separate multiplies and adds.

#[cfg(hcmpc_arm_fpv5)]
use super::tanh_k::{A1, A3, A5, A7, A9, A11, A13, B0, B2, B4, B6, CLAMP};
use super::{Activation, Block, LANES};
use core::arch::asm;

/// `a * b + c` rounded once: one `vfma.f32`.
#[cfg(hcmpc_arm_sreg)]
#[inline(always)]
pub(super) fn fma(a: f32, b: f32, c: f32) -> f32 {
    let mut d = c;
    // SAFETY: one register-only instruction, which this module's cfg (vfp2 with M-profile
    // FPv5, or vfp4) guarantees exists. Not `preserves_flags`: it sets FPSCR's cumulative
    // exception flags (inexact, overflow …), which that option would promise to keep.
    unsafe {
        asm!("vfma.f32 {d}, {a}, {b}", d = inout(sreg) d, a = in(sreg) a, b = in(sreg) b,
             options(pure, nomem, nostack));
    }
    d
}

/// `a * b + c` rounded once: one `vfma.f32` on s0-s2, the operands moved in and out through
/// core registers (no s-register operands without `vfp2`).
#[cfg(not(hcmpc_arm_sreg))]
#[inline(always)]
pub(super) fn fma(a: f32, b: f32, c: f32) -> f32 {
    let d: f32;
    // SAFETY: register-only instructions of every M-profile FPU, which this module's cfg
    // guarantees; s0-s2 are declared as clobbered. Not `preserves_flags` (FPSCR's flags).
    unsafe {
        asm!("vmov s0, {a}", "vmov s1, {b}", "vmov s2, {c}", "vfma.f32 s2, s0, s1", "vmov {d}, s2",
             a = in(reg) a, b = in(reg) b, c = in(reg) c, d = lateout(reg) d,
             out("s0") _, out("s1") _, out("s2") _, options(pure, nomem, nostack));
    }
    d
}

/// [`fma`] for the generic kernels.
pub(super) struct Vfma;
impl super::Fma for Vfma {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        fma(a, b, c)
    }
}

const _: () = assert!(LANES == 4);

/// [`super::tanh`]'s constants in the order the tanh epilogue loads them into s0-s12.
#[cfg(hcmpc_arm_fpv5)]
static TANH_K: [f32; 13] = [CLAMP, -CLAMP, A13, A11, A9, A7, A5, A3, A1, B6, B4, B2, B0];

/// One pass over four inputs: 16 floats of `x` (s0-s15), four weights of each row
/// (s16-s19, s20-s23), 32 fused multiply-adds into s24-s27 (row 0) and s28-s31 (row 1),
/// in input order.
macro_rules! pass {
    () => {
        concat!(
            "vldmia {x}!, {{s0-s15}}\n",
            "vldmia {w0}!, {{s16-s19}}\n",
            "vldmia {w1}!, {{s20-s23}}\n",
            "vfma.f32 s24, s16, s0\n",
            "vfma.f32 s25, s16, s1\n",
            "vfma.f32 s26, s16, s2\n",
            "vfma.f32 s27, s16, s3\n",
            "vfma.f32 s28, s20, s0\n",
            "vfma.f32 s29, s20, s1\n",
            "vfma.f32 s30, s20, s2\n",
            "vfma.f32 s31, s20, s3\n",
            "vfma.f32 s24, s17, s4\n",
            "vfma.f32 s25, s17, s5\n",
            "vfma.f32 s26, s17, s6\n",
            "vfma.f32 s27, s17, s7\n",
            "vfma.f32 s28, s21, s4\n",
            "vfma.f32 s29, s21, s5\n",
            "vfma.f32 s30, s21, s6\n",
            "vfma.f32 s31, s21, s7\n",
            "vfma.f32 s24, s18, s8\n",
            "vfma.f32 s25, s18, s9\n",
            "vfma.f32 s26, s18, s10\n",
            "vfma.f32 s27, s18, s11\n",
            "vfma.f32 s28, s22, s8\n",
            "vfma.f32 s29, s22, s9\n",
            "vfma.f32 s30, s22, s10\n",
            "vfma.f32 s31, s22, s11\n",
            "vfma.f32 s24, s19, s12\n",
            "vfma.f32 s25, s19, s13\n",
            "vfma.f32 s26, s19, s14\n",
            "vfma.f32 s27, s19, s15\n",
            "vfma.f32 s28, s23, s12\n",
            "vfma.f32 s29, s23, s13\n",
            "vfma.f32 s30, s23, s14\n",
            "vfma.f32 s31, s23, s15\n",
        )
    };
}

/// ReLU on s24-s31 against +0 in s0 (`vsel`, FPv5).
#[cfg(hcmpc_arm_fpv5)]
macro_rules! relu_body {
    () => {
        concat!(
            "vcmp.f32 s0, s24\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s24, s0, s24\n",
            "vcmp.f32 s0, s25\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s25, s0, s25\n",
            "vcmp.f32 s0, s26\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s26, s0, s26\n",
            "vcmp.f32 s0, s27\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s27, s0, s27\n",
            "vcmp.f32 s0, s28\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s28, s0, s28\n",
            "vcmp.f32 s0, s29\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s29, s0, s29\n",
            "vcmp.f32 s0, s30\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s30, s0, s30\n",
            "vcmp.f32 s0, s31\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s31, s0, s31\n",
        )
    };
}

/// [`super::tanh`] on s24-s31, its constants in s0-s12 (`vsel`, FPv5).
#[cfg(hcmpc_arm_fpv5)]
macro_rules! tanh_body {
    () => {
        concat!(
            "vcmp.f32 s24, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s24, s0, s24\n",
            "vcmp.f32 s1, s24\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s24, s1, s24\n",
            "vcmp.f32 s25, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s25, s0, s25\n",
            "vcmp.f32 s1, s25\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s25, s1, s25\n",
            "vmul.f32 s13, s24, s24\n",
            "vmul.f32 s17, s25, s25\n",
            "vmov.f32 s14, s3\n",
            "vmov.f32 s18, s3\n",
            "vmla.f32 s14, s2, s13\n",
            "vmla.f32 s18, s2, s17\n",
            "vmov.f32 s15, s4\n",
            "vmov.f32 s19, s4\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s5\n",
            "vmov.f32 s18, s5\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s6\n",
            "vmov.f32 s19, s6\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s7\n",
            "vmov.f32 s18, s7\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s8\n",
            "vmov.f32 s19, s8\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmul.f32 s14, s15, s24\n",
            "vmul.f32 s18, s19, s25\n",
            "vmov.f32 s16, s10\n",
            "vmov.f32 s20, s10\n",
            "vmla.f32 s16, s9, s13\n",
            "vmla.f32 s20, s9, s17\n",
            "vmov.f32 s15, s11\n",
            "vmov.f32 s19, s11\n",
            "vmla.f32 s15, s16, s13\n",
            "vmla.f32 s19, s20, s17\n",
            "vmov.f32 s16, s12\n",
            "vmov.f32 s20, s12\n",
            "vmla.f32 s16, s15, s13\n",
            "vmla.f32 s20, s19, s17\n",
            "vdiv.f32 s24, s14, s16\n",
            "vdiv.f32 s25, s18, s20\n",
            "vcmp.f32 s26, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s26, s0, s26\n",
            "vcmp.f32 s1, s26\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s26, s1, s26\n",
            "vcmp.f32 s27, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s27, s0, s27\n",
            "vcmp.f32 s1, s27\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s27, s1, s27\n",
            "vmul.f32 s13, s26, s26\n",
            "vmul.f32 s17, s27, s27\n",
            "vmov.f32 s14, s3\n",
            "vmov.f32 s18, s3\n",
            "vmla.f32 s14, s2, s13\n",
            "vmla.f32 s18, s2, s17\n",
            "vmov.f32 s15, s4\n",
            "vmov.f32 s19, s4\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s5\n",
            "vmov.f32 s18, s5\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s6\n",
            "vmov.f32 s19, s6\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s7\n",
            "vmov.f32 s18, s7\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s8\n",
            "vmov.f32 s19, s8\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmul.f32 s14, s15, s26\n",
            "vmul.f32 s18, s19, s27\n",
            "vmov.f32 s16, s10\n",
            "vmov.f32 s20, s10\n",
            "vmla.f32 s16, s9, s13\n",
            "vmla.f32 s20, s9, s17\n",
            "vmov.f32 s15, s11\n",
            "vmov.f32 s19, s11\n",
            "vmla.f32 s15, s16, s13\n",
            "vmla.f32 s19, s20, s17\n",
            "vmov.f32 s16, s12\n",
            "vmov.f32 s20, s12\n",
            "vmla.f32 s16, s15, s13\n",
            "vmla.f32 s20, s19, s17\n",
            "vdiv.f32 s26, s14, s16\n",
            "vdiv.f32 s27, s18, s20\n",
            "vcmp.f32 s28, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s28, s0, s28\n",
            "vcmp.f32 s1, s28\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s28, s1, s28\n",
            "vcmp.f32 s29, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s29, s0, s29\n",
            "vcmp.f32 s1, s29\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s29, s1, s29\n",
            "vmul.f32 s13, s28, s28\n",
            "vmul.f32 s17, s29, s29\n",
            "vmov.f32 s14, s3\n",
            "vmov.f32 s18, s3\n",
            "vmla.f32 s14, s2, s13\n",
            "vmla.f32 s18, s2, s17\n",
            "vmov.f32 s15, s4\n",
            "vmov.f32 s19, s4\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s5\n",
            "vmov.f32 s18, s5\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s6\n",
            "vmov.f32 s19, s6\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s7\n",
            "vmov.f32 s18, s7\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s8\n",
            "vmov.f32 s19, s8\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmul.f32 s14, s15, s28\n",
            "vmul.f32 s18, s19, s29\n",
            "vmov.f32 s16, s10\n",
            "vmov.f32 s20, s10\n",
            "vmla.f32 s16, s9, s13\n",
            "vmla.f32 s20, s9, s17\n",
            "vmov.f32 s15, s11\n",
            "vmov.f32 s19, s11\n",
            "vmla.f32 s15, s16, s13\n",
            "vmla.f32 s19, s20, s17\n",
            "vmov.f32 s16, s12\n",
            "vmov.f32 s20, s12\n",
            "vmla.f32 s16, s15, s13\n",
            "vmla.f32 s20, s19, s17\n",
            "vdiv.f32 s28, s14, s16\n",
            "vdiv.f32 s29, s18, s20\n",
            "vcmp.f32 s30, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s30, s0, s30\n",
            "vcmp.f32 s1, s30\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s30, s1, s30\n",
            "vcmp.f32 s31, s0\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s31, s0, s31\n",
            "vcmp.f32 s1, s31\n",
            "vmrs APSR_nzcv, fpscr\n",
            "vselgt.f32 s31, s1, s31\n",
            "vmul.f32 s13, s30, s30\n",
            "vmul.f32 s17, s31, s31\n",
            "vmov.f32 s14, s3\n",
            "vmov.f32 s18, s3\n",
            "vmla.f32 s14, s2, s13\n",
            "vmla.f32 s18, s2, s17\n",
            "vmov.f32 s15, s4\n",
            "vmov.f32 s19, s4\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s5\n",
            "vmov.f32 s18, s5\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s6\n",
            "vmov.f32 s19, s6\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmov.f32 s14, s7\n",
            "vmov.f32 s18, s7\n",
            "vmla.f32 s14, s15, s13\n",
            "vmla.f32 s18, s19, s17\n",
            "vmov.f32 s15, s8\n",
            "vmov.f32 s19, s8\n",
            "vmla.f32 s15, s14, s13\n",
            "vmla.f32 s19, s18, s17\n",
            "vmul.f32 s14, s15, s30\n",
            "vmul.f32 s18, s19, s31\n",
            "vmov.f32 s16, s10\n",
            "vmov.f32 s20, s10\n",
            "vmla.f32 s16, s9, s13\n",
            "vmla.f32 s20, s9, s17\n",
            "vmov.f32 s15, s11\n",
            "vmov.f32 s19, s11\n",
            "vmla.f32 s15, s16, s13\n",
            "vmla.f32 s19, s20, s17\n",
            "vmov.f32 s16, s12\n",
            "vmov.f32 s20, s12\n",
            "vmla.f32 s16, s15, s13\n",
            "vmla.f32 s20, s19, s17\n",
            "vdiv.f32 s30, s14, s16\n",
            "vdiv.f32 s31, s18, s20\n",
        )
    };
}

/// The asm block around `template`, accumulators in s24-s31, pointers advanced.
#[cfg(hcmpc_arm_sreg)]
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
#[cfg(hcmpc_arm_sreg)]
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
    for ((xi, &w0), &w1) in x.iter().zip(r0).zip(r1).skip(4 * quads) {
        let [x0, x1, x2, x3] = *xi;
        acc[0] = fma(w0, x0, acc[0]);
        acc[1] = fma(w0, x1, acc[1]);
        acc[2] = fma(w0, x2, acc[2]);
        acc[3] = fma(w0, x3, acc[3]);
        acc[4] = fma(w1, x0, acc[4]);
        acc[5] = fma(w1, x1, acc[5]);
        acc[6] = fma(w1, x2, acc[6]);
        acc[7] = fma(w1, x3, acc[7]);
    }
    match act {
        // relu(x) = (0 > x) ? 0 : x: `vcmp 0, x` is unordered for a NaN, so `vselgt` keeps
        // it, and keeps -0 (0 > -0 is false): the bits of `relu`. One `vstm` stores the
        // two rows (contiguous in `[[f32; 4]; 2]`). `vsel` is FPv5 (Armv8 FP): an M-profile
        // core with a double-precision FPU (`vfp2`: Cortex-M7, M55, M85) has it, a
        // Cortex-A7/A9 does not.
        #[cfg(hcmpc_arm_fpv5)]
        Activation::Relu => {
            // SAFETY: writes the 8 floats of `y` only; registers as declared.
            unsafe {
                asm!(
                    "movs {z}, #0",
                    "vmov s0, {z}",
                    relu_body!(),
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
        #[cfg(hcmpc_arm_fpv5)]
        Activation::Tanh => {
            // SAFETY: reads the 13 floats of TANH_K, writes the 8 floats of `y` only;
            // registers as declared.
            unsafe {
                asm!(
                    "vldmia {k}, {{s0-s12}}",
                    tanh_body!(),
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

/// One input of the four lanes (s0-s3) against one weight of each row (s16, s20): the
/// eight fused multiply-adds of a tile's last `I % 4` inputs, in the order of [`pass!`].
#[cfg(not(hcmpc_arm_sreg))]
macro_rules! tail1 {
    () => {
        concat!(
            "vldmia {x}!, {{s0-s3}}\n",
            "vldmia {w0}!, {{s16}}\n",
            "vldmia {w1}!, {{s20}}\n",
            "vfma.f32 s24, s16, s0\n",
            "vfma.f32 s25, s16, s1\n",
            "vfma.f32 s26, s16, s2\n",
            "vfma.f32 s27, s16, s3\n",
            "vfma.f32 s28, s20, s0\n",
            "vfma.f32 s29, s20, s1\n",
            "vfma.f32 s30, s20, s2\n",
            "vfma.f32 s31, s20, s3\n",
        )
    };
}

/// Every s-register, declared clobbered: the blocks of a single-precision M-profile FPU, which
/// cannot take them as operands, tell LLVM that they write them.
#[cfg(not(hcmpc_arm_sreg))]
macro_rules! clobber_s {
    ($($body:tt)*) => {
        asm!(
            $($body)*
            out("s0") _, out("s1") _, out("s2") _, out("s3") _,
            out("s4") _, out("s5") _, out("s6") _, out("s7") _,
            out("s8") _, out("s9") _, out("s10") _, out("s11") _,
            out("s12") _, out("s13") _, out("s14") _, out("s15") _,
            out("s16") _, out("s17") _, out("s18") _, out("s19") _,
            out("s20") _, out("s21") _, out("s22") _, out("s23") _,
            out("s24") _, out("s25") _, out("s26") _, out("s27") _,
            out("s28") _, out("s29") _, out("s30") _, out("s31") _,
            options(nostack),
        )
    };
}

/// Two outputs for the four lanes, on a single-precision M-profile FPU (Cortex-M4F, M33): the
/// same passes as the M7's, but one block loads the accumulators from memory, runs every
/// pass and the last `I % 4` inputs, and stores them back (no s-register operands to keep
/// them in s24-s31 between blocks); the FPv5 epilogue loads them again.
#[cfg(not(hcmpc_arm_sreg))]
#[inline(always)]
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
    // SAFETY: `I / 8` double passes, an odd pass if `(I / 4) % 2 == 1` and `I % 4` single
    // inputs: every input once, in order, each reading the next four floats of `x` per input
    // (`Block<I>` is contiguous: `4 I` floats) and the next float of each row (`I` each), so
    // all reads are in bounds; the only memory written is `acc` (8 floats). f32 arrays are
    // 4-aligned, as `vldm`/`vstm` require. Every s-register is declared clobbered; the core
    // registers it writes are its operands, and the flags (`subs`).
    unsafe {
        clobber_s!(
            "vldmia {acc}, {{s24-s31}}",
            ".if {pairs}",
            "2:",
            pass!(),
            pass!(),
            "subs {n}, {n}, #1",
            "bne 2b",
            ".endif",
            ".if {odd}",
            pass!(),
            ".endif",
            ".rept {rest}",
            tail1!(),
            ".endr",
            "vstmia {acc}, {{s24-s31}}",
            acc = in(reg) acc.as_mut_ptr(),
            x = inout(reg) x.as_ptr() => _,
            w0 = inout(reg) r0.as_ptr() => _,
            w1 = inout(reg) r1.as_ptr() => _,
            n = inout(reg) I / 8 => _,
            pairs = const (I / 8 > 0) as u32,
            odd = const (I / 4) % 2,
            rest = const I % 4,
        );
    }
    match act {
        // As on the M7 (`vselgt` keeps a NaN and -0), after one `vldm` of the accumulators.
        #[cfg(hcmpc_arm_fpv5)]
        Activation::Relu => {
            // SAFETY: reads the 8 floats of `acc`, writes the 8 floats of `y` only; every
            // s-register declared clobbered.
            unsafe {
                clobber_s!(
                    "vldmia {acc}, {{s24-s31}}",
                    "movs {z}, #0",
                    "vmov s0, {z}",
                    relu_body!(),
                    "vstmia {y}, {{s24-s31}}",
                    acc = in(reg) acc.as_ptr(),
                    y = in(reg) y.as_mut_ptr(),
                    z = out(reg) _,
                );
            }
        }
        #[cfg(hcmpc_arm_fpv5)]
        Activation::Tanh => {
            // SAFETY: reads the 8 floats of `acc` and the 13 of TANH_K, writes the 8 floats
            // of `y` only; every s-register declared clobbered.
            unsafe {
                clobber_s!(
                    "vldmia {acc}, {{s24-s31}}",
                    "vldmia {k}, {{s0-s12}}",
                    tanh_body!(),
                    "vstmia {y}, {{s24-s31}}",
                    acc = in(reg) acc.as_ptr(),
                    k = in(reg) TANH_K.as_ptr(),
                    y = in(reg) y.as_mut_ptr(),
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
