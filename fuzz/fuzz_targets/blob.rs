//! cargo-fuzz target `blob`: the properties are in `src/blob.rs` (see fuzz/README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: hcmpc_fuzz::blob::BlobInput| {
    hcmpc_fuzz::blob::run(&input);
});
