//! cargo-fuzz target `planner_step`: the properties are in `src/planner.rs` (see fuzz/README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: hcmpc_fuzz::planner::PlannerInput| {
    hcmpc_fuzz::planner::run(&input);
});
