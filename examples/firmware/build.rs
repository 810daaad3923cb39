//! Puts the memory layout where cortex-m-rt's link.x finds it, as `memory.x` in OUT_DIR:
//! `memory-mps2-an500.x` (QEMU's mps2-an500 and mps2-an386: the Cortex-M7 and M4F boards have
//! one map), `memory-mps2-an505.x` for `thumbv8m.main` (QEMU's Cortex-M33 board) or, with the
//! `board` feature, `memory-stm32h743.x`. (No file in the crate root is called `memory.x`: the
//! linker would take it first.) Names the board's SysTick clock for the firmware: `fw_systick_20mhz`
//! on mps2-an505 (25 MHz on the others). Rebuilds when they change.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap());
    let an505 = env::var("TARGET").is_ok_and(|t| t.starts_with("thumbv8m.main"));
    println!("cargo::rustc-check-cfg=cfg(fw_systick_20mhz)");
    let layout = if env::var_os("CARGO_FEATURE_BOARD").is_some() {
        "memory-stm32h743.x"
    } else if an505 {
        println!("cargo::rustc-cfg=fw_systick_20mhz");
        "memory-mps2-an505.x"
    } else {
        "memory-mps2-an500.x"
    };
    fs::copy(layout, out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    for f in ["memory-mps2-an500.x", "memory-mps2-an505.x", "memory-stm32h743.x"] {
        println!("cargo:rerun-if-changed={f}");
    }
}
