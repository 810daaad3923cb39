//! The checked constructors that are `const fn` (so a controller can be a `static` built at
//! compile time) accept and refuse exactly what their previous, iterator-based versions did,
//! with the same values, whether the compiler or the program evaluates them.
//! (`Normalizer::new`'s bitwise check of `1/(σ + ε)` is its unit test in `norm.rs`.)

use core::hint::black_box;
use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::error::ConfigError;
use hcmpc_core::policy::{ActionBounds, PolicyStd};

const VALUES: [f32; 14] = [
    0.0,
    -0.0,
    1e-45,
    0.01,
    0.1,
    0.11,
    1.0,
    99.99,
    100.0,
    -1.0,
    f32::MAX,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
];

/// The previous `ArmGeometry::new` (a closure over a range).
fn geometry_before(l1: f32, l2: f32, radius: f32) -> Result<[u32; 3], ConfigError> {
    let sane = |v: f32| v.is_finite() && (0.0..100.0).contains(&v);
    if sane(l1) && sane(l2) && sane(radius) && l1 > 0.0 && l2 > 0.0 {
        Ok([l1, l2, radius].map(f32::to_bits))
    } else {
        Err(ConfigError::Geometry)
    }
}

/// The previous `ActionBounds::new` (zip/all).
fn bounds_before(low: [f32; 2], high: [f32; 2]) -> Result<[u32; 4], ConfigError> {
    let ok = low.iter().zip(&high).all(|(l, h)| l.is_finite() && h.is_finite() && l < h);
    if ok { Ok([low[0], low[1], high[0], high[1]].map(f32::to_bits)) } else { Err(ConfigError::ActionBounds) }
}

/// The previous `PolicyStd::new`.
fn std_before(std: [f32; 2]) -> Result<[u32; 2], ConfigError> {
    if std.iter().all(|s| s.is_finite() && *s > 0.0) {
        Ok(std.map(f32::to_bits))
    } else {
        Err(ConfigError::PolicyStd)
    }
}

#[test]
fn geometry_as_before() {
    for l1 in VALUES {
        for l2 in VALUES {
            for r in VALUES {
                let now = ArmGeometry::new(l1, l2, r).map(|g| [g.l1(), g.l2(), g.radius()].map(f32::to_bits));
                assert_eq!(now, geometry_before(l1, l2, r), "{l1:e} {l2:e} {r:e}");
            }
        }
    }
}

#[test]
fn bounds_as_before() {
    for a in VALUES {
        for b in VALUES {
            for (low, high) in [([a, -1.0], [b, 1.0]), ([-1.0, a], [1.0, b]), ([a, a], [b, b])] {
                let now = ActionBounds::new(low, high)
                    .map(|x| [x.low()[0], x.low()[1], x.high()[0], x.high()[1]].map(f32::to_bits));
                assert_eq!(now, bounds_before(low, high), "{low:?} {high:?}");
            }
        }
    }
}

#[test]
fn policy_std_as_before() {
    for a in VALUES {
        for b in VALUES {
            let now = PolicyStd::new([a, b]).map(|s| s.get().map(f32::to_bits));
            assert_eq!(now, std_before([a, b]), "{a:e} {b:e}");
        }
    }
}

// Evaluated by the compiler, as in a generated `static` controller.
const GEOMETRY: Result<ArmGeometry, ConfigError> = ArmGeometry::new(0.1, 0.11, 0.01);
const BOUNDS: Result<ActionBounds, ConfigError> = ActionBounds::new([-1.0, -0.5], [1.0, 0.5]);
const STD: Result<PolicyStd, ConfigError> = PolicyStd::new([1.0, 1.3]);
const _: () = assert!(matches!(ArmGeometry::new(f32::NAN, 0.11, 0.01), Err(ConfigError::Geometry)));
const _: () = assert!(matches!(ArmGeometry::new(0.1, 0.11, -0.01), Err(ConfigError::Geometry)));
const _: () = assert!(matches!(ActionBounds::new([1.0, -1.0], [1.0, 1.0]), Err(ConfigError::ActionBounds)));
const _: () = assert!(matches!(PolicyStd::new([1.0, f32::NAN]), Err(ConfigError::PolicyStd)));
const _: () = assert!(matches!(PolicyStd::new([-1.0, 1.0]), Err(ConfigError::PolicyStd)));

#[test]
fn compile_time_equals_run_time() {
    assert_eq!(GEOMETRY, Ok(ArmGeometry::REACHER));
    assert_eq!(GEOMETRY, ArmGeometry::new(black_box(0.1), black_box(0.11), black_box(0.01)));
    assert_eq!(BOUNDS, ActionBounds::new(black_box([-1.0, -0.5]), black_box([1.0, 0.5])));
    assert_eq!(STD, PolicyStd::new(black_box([1.0, 1.3])));
    assert!(BOUNDS.is_ok() && STD.is_ok());
    assert_eq!(ActionBounds::new([-1.0; 2], [1.0; 2]), Ok(ActionBounds::UNIT));
}
