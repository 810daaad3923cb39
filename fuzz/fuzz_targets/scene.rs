//! cargo-fuzz target `scene`: the properties are in `src/scene.rs` (see fuzz/README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: hcmpc_fuzz::scene::SceneInput| {
    hcmpc_fuzz::scene::run(&input);
});
