//! Puts the memory layout where cortex-m-rt's link.x finds it, as `memory.x` in OUT_DIR:
//! `memory-mps2-an500.x` (QEMU) or, with the `board` feature, `memory-stm32h743.x`. (No file in
//! the crate root is called `memory.x`: the linker would take it first.) Rebuilds when they
//! change.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap());
    let layout = if env::var_os("CARGO_FEATURE_BOARD").is_some() {
        "memory-stm32h743.x"
    } else {
        "memory-mps2-an500.x"
    };
    fs::copy(layout, out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    for f in ["memory-mps2-an500.x", "memory-stm32h743.x"] {
        println!("cargo:rerun-if-changed={f}");
    }
}
