//! Replays the committed seed corpus and every saved reproducer through the targets'
//! properties on stable Rust, without libFuzzer (`cargo test` in `fuzz/`). A reproducer under
//! `regressions/<target>/` fails this test until the finding it records is fixed.

use std::path::Path;

fn replay(dir: &str, target: &str) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir).join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else { return 0 };
    let mut files: Vec<_> =
        entries.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_file()).collect();
    files.sort();
    for f in &files {
        if f.extension().is_some_and(|e| e == "md" || e == "txt") {
            continue;
        }
        let data = std::fs::read(f).unwrap();
        let r = std::panic::catch_unwind(|| hcmpc_fuzz::run_target(target, &data));
        assert!(r.is_ok(), "{target}: {} violates a property (see the panic above)", f.display());
    }
    files.len()
}

/// The seed corpus and every saved reproducer, under the fuzz runs' own settings (the reported
/// findings the targets tolerate unless strict, fuzz/FINDINGS.md, findings 2 and 3, pass here).
#[test]
fn seed_corpus_and_regressions_pass() {
    for t in hcmpc_fuzz::TARGETS {
        let n = replay("corpus", t);
        assert!(n > 0, "no seed corpus for {t}");
    }
    let mut failed = Vec::new();
    for t in hcmpc_fuzz::TARGETS {
        failed.extend(replay_collect("regressions", t));
    }
    assert!(failed.is_empty(), "reproducers that violate a property: {failed:#?}");
}

/// Every reproducer strictly (no tolerance, as `HCMPC_FUZZ_STRICT=1`): P7 and P7s then hold
/// every model to the supervisor's theorem, also models that do not brake within the plant
/// bounds, which is the theorem's hypothesis (fuzz/FINDINGS.md, finding 3), so the
/// `planner_step` reproducers of such models fail; every other reproducer passes (the
/// large-angle midpoints, finding 2, need no tolerance since the fix). Run with
/// `cargo test --release -- --ignored`.
#[test]
#[ignore = "strict P7 fails by design on models outside the plant bounds (fuzz/FINDINGS.md, finding 3)"]
fn regressions_pass_strictly() {
    hcmpc_fuzz::blob::set_strict(true);
    let mut failed = Vec::new();
    for t in hcmpc_fuzz::TARGETS {
        failed.extend(replay_collect("regressions", t));
    }
    assert!(failed.is_empty(), "reproducers that still violate a property: {failed:#?}");
}

fn replay_collect(dir: &str, target: &str) -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir).join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else { return Vec::new() };
    let mut failed = Vec::new();
    for f in entries.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_file()) {
        if f.extension().is_some_and(|e| e == "md" || e == "txt") {
            continue;
        }
        let data = std::fs::read(&f).unwrap();
        if std::panic::catch_unwind(|| hcmpc_fuzz::run_target(target, &data)).is_err() {
            failed.push(f.display().to_string());
        }
    }
    failed
}

/// A fallback that runs the same properties without libFuzzer: random byte strings from a
/// fixed-seed generator. `HCMPC_SMOKE_ITERS` sets the count per target (default 300).
#[test]
fn random_bytes_smoke() {
    let iters: u64 = std::env::var("HCMPC_SMOKE_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(300);
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for t in hcmpc_fuzz::TARGETS {
        for _ in 0..iters {
            let len = (next() % 600) as usize;
            let data: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            hcmpc_fuzz::run_target(t, &data);
        }
    }
}
