//! Properties of the five cargo-fuzz targets (`fuzz_targets/*.rs` are thin wrappers), so that
//! the fuzz targets, the seed-corpus generator (`examples/gen_corpus.rs`) and the stable replay
//! test (`tests/replay.rs`) run exactly the same code. See `fuzz/README.md`.

pub mod blob;
pub mod blob_ref;
pub mod filter;
pub mod oracle;
pub mod planner;
pub mod qblob;
pub mod scene;
pub mod scene_oracle;
pub mod values;

use arbitrary::{Arbitrary, Unstructured};

/// Decodes `data` the way `libfuzzer_sys::fuzz_target!(|x: T| …)` does
/// (`T::arbitrary_take_rest`); `None` where libFuzzer would skip the input.
pub fn decode<'a, T: Arbitrary<'a>>(data: &'a [u8]) -> Option<T> {
    T::arbitrary_take_rest(Unstructured::new(data)).ok()
}

/// Runs the named target's properties on raw fuzzer bytes (replay of corpus and regressions).
pub fn run_target(target: &str, data: &[u8]) {
    match target {
        "safety_filter" => {
            if let Some(x) = decode::<filter::FilterInput>(data) {
                filter::run(&x)
            }
        }
        "blob" => {
            if let Some(x) = decode::<blob::BlobInput>(data) {
                blob::run(&x)
            }
        }
        "planner_step" => {
            if let Some(x) = decode::<planner::PlannerInput>(data) {
                planner::run(&x)
            }
        }
        "qblob" => {
            if let Some(x) = decode::<qblob::QBlobInput>(data) {
                qblob::run(&x)
            }
        }
        "scene" => {
            if let Some(x) = decode::<scene::SceneInput>(data) {
                scene::run(&x)
            }
        }
        other => panic!("unknown target {other}"),
    }
}

/// The targets, in the order CI runs them.
pub const TARGETS: [&str; 5] = ["safety_filter", "blob", "planner_step", "qblob", "scene"];
