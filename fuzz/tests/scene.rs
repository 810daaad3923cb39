//! The `scene` target on stable Rust: its committed seeds and reproducers through S1–S7, that
//! they reach every property, and its oracle against hand-derived values.

use std::path::Path;

use hcmpc_fuzz::scene::{self, STATS};
use hcmpc_fuzz::scene_oracle::{self as oracle, RawShape};

fn files(dir: &str) -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir).join("scene");
    let Ok(entries) = std::fs::read_dir(&dir) else { return Vec::new() };
    let mut files: Vec<_> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && !p.extension().is_some_and(|e| e == "md" || e == "txt"))
        .collect();
    files.sort();
    files
}

/// Every seed and reproducer passes, and together the seeds reach each property past its
/// preconditions: a seed corpus that only ever met refusals would check little.
#[test]
fn seeds_and_regressions_pass_and_reach_every_property() {
    let seeds = files("corpus");
    assert!(seeds.len() >= 20, "only {} scene seeds", seeds.len());
    for f in seeds.iter().chain(&files("regressions")) {
        let data = std::fs::read(f).unwrap();
        let r = std::panic::catch_unwind(|| hcmpc_fuzz::run_target("scene", &data));
        assert!(r.is_ok(), "{} violates a property (see the panic above)", f.display());
    }
    let stats: Vec<u64> = STATS.iter().map(|s| s.load(std::sync::atomic::Ordering::Relaxed)).collect();
    let worst = scene::worst_ratios();
    println!(
        "scene: inputs {}, chains {}, S3 {}, S4 contacts {}, S6 {}, S7 samples {}, S5 {}; \
         largest error / tolerance: points {:.3}, clearance {:.3}, sweep {:.3}",
        stats[0], stats[1], stats[2], stats[3], stats[4], stats[5], stats[6], worst[0], worst[1], worst[2]
    );
    for (i, name) in [(1, "accepted chains"), (2, "S3"), (3, "S4"), (4, "S6"), (5, "S7"), (6, "S5")] {
        assert!(stats[i] > 0, "no seed reaches {name}");
    }
    assert!(worst.iter().all(|w| *w <= 1.0), "{worst:?}");
}

// ---------------------------------------------------------------- the oracle, by hand

#[test]
fn oracle_distances_match_hand_derived_values() {
    let ss = oracle::segment_segment;
    // An X, a T, parallel, collinear apart, overlapping, a point against a segment.
    assert_eq!(ss([0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]), 0.0);
    assert!(ss([0.0, 0.0], [1.0, 0.0], [0.5, 0.0], [0.5, 1.0]).abs() < 1e-15);
    assert!((ss([0.0, 0.0], [1.0, 0.0], [0.5, 0.25], [2.0, 0.25]) - 0.25).abs() < 1e-15);
    assert!((ss([0.0, 0.0], [1.0, 0.0], [1.5, 0.0], [3.0, 0.0]) - 0.5).abs() < 1e-15);
    assert!(ss([0.0, 0.0], [1.0, 0.0], [0.25, 0.0], [0.75, 0.0]).abs() < 1e-15);
    assert!((ss([0.0, 0.0], [0.0, 0.0], [3.0, -1.0], [3.0, 1.0]) - 3.0).abs() < 1e-15);
    // Skew, nearest at an end of one: (2, 1) to the segment (0, 0)–(1, 0) is √2.
    assert!((ss([2.0, 1.0], [3.0, 4.0], [0.0, 0.0], [1.0, 0.0]) - 2f64.sqrt()).abs() < 1e-15);
    // A crossing near an end: (0.999, −1)–(0.999, 1) crosses the unit segment.
    assert!(ss([0.0, 0.0], [1.0, 0.0], [0.999, -1.0], [0.999, 1.0]).abs() < 1e-15);
    assert!((oracle::point_segment([0.5, 2.0], [0.0, 0.0], [1.0, 0.0]) - 2.0).abs() < 1e-15);
    assert!((oracle::point_segment([-3.0, 4.0], [0.0, 0.0], [1.0, 0.0]) - 5.0).abs() < 1e-15);
}

#[test]
fn oracle_chain_matches_hand_derived_values() {
    // A 3-link chain folded into a square's three sides: q = (0, π/2, π/2).
    let h = core::f32::consts::FRAC_PI_2;
    let p = oracle::chain_points(&[1.0, 1.0, 1.0], &[0.0, h, h]);
    for (got, want) in p.iter().zip([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) {
        assert!(oracle::dist(*got, want) < 1e-7, "{got:?} vs {want:?}");
    }
    // Its clearance (links of radius 0.1) to the floor 0.5 below the base: 0.5 − 0.1; to a
    // disc of radius 0.2 at the square's centre: 0.5 − 0.2 − 0.1; to a bar along the open
    // side, 0.3 away: 0.3 − 0.1 (nearest to the base and to link 2's end); to a bar across
    // link 0: −0.1.
    let floor = RawShape::HalfPlane { normal: [0.0, 1.0], offset: -0.5 };
    let disc = RawShape::Disc { centre: [0.5, 0.5], radius: 0.2 };
    let c = |s: RawShape| oracle::clearance(&[1.0; 3], &[0.1; 3], &[0.0, h, h], &[s]);
    assert!((c(floor) - 0.4).abs() < 1e-7);
    assert!((c(disc) - 0.2).abs() < 1e-7);
    let bar = RawShape::Capsule { a: [-0.3, 0.0], b: [-0.3, 1.0], radius: 0.0 };
    assert!((c(bar) - 0.2).abs() < 1e-7);
    let across = RawShape::Capsule { a: [0.5, -0.5], b: [0.5, 0.5], radius: 0.0 };
    assert!((c(across) + 0.1).abs() < 1e-7);
    // A wall given with a normal of length 1.0005 is the same wall.
    let wall = RawShape::HalfPlane { normal: [0.0, 1.0005], offset: -0.5 };
    assert!((c(wall) - 0.4).abs() < 1e-7);
    // Sweep bound: reach_j = 3, 2, 1.
    assert_eq!(oracle::sweep_bound(&[1.0; 3], &[1.0, -2.0, 0.5]), 3.0 + 4.0 + 0.5);
    // Margins: joint 1 is 0.25 from its upper limit; an unlimited chain has none.
    let inf = f32::INFINITY;
    assert_eq!(oracle::range_margin(&[-1.0, -inf], &[1.0, 0.5], &[0.0, 0.25]), 0.25);
    assert_eq!(oracle::range_margin(&[-inf, -inf], &[inf, inf], &[3.0, -7.0]), f64::INFINITY);
}
