//! cargo-fuzz target `safety_filter`: the properties are in `src/filter.rs` (see fuzz/README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: hcmpc_fuzz::filter::FilterInput| {
    hcmpc_fuzz::filter::run(&input);
});
