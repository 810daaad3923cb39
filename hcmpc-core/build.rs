//! Names the 32-bit Arm conditions the kernels are chosen by, once, from the target's cfg
//! (`CARGO_CFG_TARGET_ARCH`, `CARGO_CFG_TARGET_FEATURE`), its triple (`TARGET`) and the `fpv5`
//! cargo feature; the code tests these names instead of writing the conditions out.
//!
//! - `hcmpc_arm_vfp2`: `asm!` may take s-register operands. Rust offers the `sreg` class
//!   only with `vfp2`, which it ties to a double-precision VFP: `-C target-cpu=cortex-m7`
//!   (or M55, M85), an A/R-profile core.
//! - `hcmpc_arm_sreg`: that, and `vfma.f32` exists (M-profile, or VFPv4): the Cortex-M7's
//!   kernels, whose operands are s-registers.
//! - `hcmpc_arm_vfma`: `vfma.f32` and `vsqrt.f32` exist. The above, or any M-profile FPU
//!   (`fpregs`: FPv4-SP of the Cortex-M4F, FPv5 of the M7 and M33), which Rust leaves without
//!   `vfp2` when it is single precision (an M4F, an M33), so the kernels move values through
//!   core registers there.
//! - `hcmpc_arm_vsqrt`: `vsqrt.f32` exists: `hcmpc_arm_vfp2` or an M-profile FPU.
//! - `hcmpc_arm_fpv5`: FPv5's `vsel` exists (the written-out ReLU and tanh epilogues): an
//!   M-profile FPU with `vfp2` (FPv5 is the only double-precision one), or the FPU of an
//!   Armv8-M Mainline core (`thumbv8m.main`, `thumbv8.1m.main`: FPv5 only). An M4F has FPv4:
//!   no `vsel`.
//! - `hcmpc_arm_vcvta`: FPv5's `vcvta` rounds an int16 input: an Armv8-M Mainline FPU, or a
//!   build that asks for it with the `fpv5` feature (the M7 firmware; an M7 build without
//!   it keeps the portable rounding, as it always has).
//! - `hcmpc_arm_dsp`: the DSP extension's `smlad` (Armv7E-M; an M33 with
//!   `-C target-cpu=cortex-m33`).
use std::env;

fn main() {
    let names = [
        "hcmpc_arm_vfp2",
        "hcmpc_arm_sreg",
        "hcmpc_arm_vfma",
        "hcmpc_arm_vsqrt",
        "hcmpc_arm_fpv5",
        "hcmpc_arm_vcvta",
        "hcmpc_arm_dsp",
    ];
    for n in names {
        println!("cargo::rustc-check-cfg=cfg({n})");
    }
    println!("cargo::rerun-if-changed=build.rs");
    if env::var("CARGO_CFG_TARGET_ARCH").as_deref() != Ok("arm") {
        return;
    }
    let features = env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let has = |f: &str| features.split(',').any(|x| x == f);
    let target = env::var("TARGET").unwrap_or_default();
    let v8m_main = target.starts_with("thumbv8m.main") || target.starts_with("thumbv8.1m.main");
    let mclass_fpu = has("mclass") && has("fpregs");
    let vfp2 = has("vfp2");
    let sreg = vfp2 && (has("mclass") || has("vfp4"));
    let vfma = sreg || mclass_fpu;
    let fpv5 = mclass_fpu && (vfp2 || v8m_main);
    let vcvta = has("fpregs") && ((has("mclass") && v8m_main) || env::var_os("CARGO_FEATURE_FPV5").is_some());
    let dsp = has("dsp");
    let vsqrt = vfp2 || mclass_fpu;
    for (n, on) in names.iter().zip([vfp2, sreg, vfma, vsqrt, fpv5, vcvta, dsp]) {
        if on {
            println!("cargo::rustc-cfg={n}");
        }
    }
}
