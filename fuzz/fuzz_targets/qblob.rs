//! cargo-fuzz target `qblob`: the properties are in `src/qblob.rs` (see fuzz/README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: hcmpc_fuzz::qblob::QBlobInput| {
    hcmpc_fuzz::qblob::run(&input);
});
