//! The scene's geometry against an f64 oracle written here independently (absolute angles as
//! f64 sums, positions from `sin`/`cos` of the sums, distances by closed forms, ternary search
//! and dense sampling in f64), against the 2-link arm bit for bit, and hand-derived cases.
extern crate std;
use super::*;
use crate::arm::{self, ArmGeometry, MAX_COORD, Obstacle};
use crate::error::{ConfigError, ShapeError};
use crate::rng::{ControlRng, Rng, SeedableRng, uniform};
use std::vec::Vec;

/// f32's unit roundoff.
const U: f64 = 1.0 / 16_777_216.0;

type P64 = [f64; 2];

// ---------------------------------------------------------------- the f64 oracle

/// Link end points: absolute angle `θ_j = Σ_{i<=j} q_i` summed in f64, `p_j = p_{j−1} + l_j (cos θ_j, sin θ_j)`.
fn oracle_points<const N: usize>(lengths: &[f32; N], q: &[f32; N]) -> [P64; N] {
    let (mut theta, mut p) = (0.0f64, [0.0f64; 2]);
    let mut out = [[0.0; 2]; N];
    for j in 0..N {
        theta += q[j] as f64;
        p = [p[0] + lengths[j] as f64 * theta.cos(), p[1] + lengths[j] as f64 * theta.sin()];
        out[j] = p;
    }
    out
}

/// Axis segments of the links: `(start, end)`, from the base.
fn oracle_links<const N: usize>(pts: &[P64; N]) -> [(P64, P64); N] {
    core::array::from_fn(|j| (if j == 0 { [0.0, 0.0] } else { pts[j - 1] }, pts[j]))
}

fn lerp(a: P64, b: P64, s: f64) -> P64 {
    [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]
}

fn dist(a: P64, b: P64) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Point to segment by projection, clamped.
fn point_segment(p: P64, a: P64, b: P64) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, lerp(a, b, t))
}

/// Segment to segment: `s ↦ dist(a + s(b − a), cd)` is convex (the distance to a convex set
/// along a line), so a ternary search finds its minimum; no crossing test involved.
fn segment_segment(a: P64, b: P64, c: P64, d: P64) -> f64 {
    let f = |s: f64| point_segment(lerp(a, b, s), c, d);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if f(m1) <= f(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0))
}

/// A shape as the test wrote it (the half-plane's normal before normalisation).
#[derive(Clone, Copy, Debug)]
enum Raw {
    Disc { c: [f32; 2], r: f32 },
    Capsule { a: [f32; 2], b: [f32; 2], r: f32 },
    HalfPlane { n: [f32; 2], offset: f32 },
}

fn to64(p: [f32; 2]) -> P64 {
    [p[0] as f64, p[1] as f64]
}

impl Raw {
    fn shape(&self) -> Shape {
        match *self {
            Raw::Disc { c, r } => Disc::new(c, r).unwrap().into(),
            Raw::Capsule { a, b, r } => Capsule::new(a, b, r).unwrap().into(),
            Raw::HalfPlane { n, offset } => HalfPlane::new(n, offset).unwrap().into(),
        }
    }
    /// Signed distance to the capsule `a`–`b` of radius `r`, in f64.
    fn oracle(&self, a: P64, b: P64, r: f64) -> f64 {
        match *self {
            Raw::Disc { c, r: ro } => point_segment(to64(c), a, b) - ro as f64 - r,
            Raw::Capsule { a: ca, b: cb, r: ro } => segment_segment(a, b, to64(ca), to64(cb)) - ro as f64 - r,
            Raw::HalfPlane { n, offset } => {
                // Dense samples of the axis, with the normal normalised here.
                let len = (n[0] as f64).hypot(n[1] as f64);
                let n = [n[0] as f64 / len, n[1] as f64 / len];
                let h = (0..=64)
                    .map(|k| lerp(a, b, k as f64 / 64.0))
                    .map(|p| n[0] * p[0] + n[1] * p[1])
                    .fold(f64::INFINITY, f64::min);
                h - offset as f64 - r
            }
        }
    }
    /// The largest magnitude the shape brings into the f32 arithmetic.
    fn extent(&self) -> f64 {
        let m = |p: [f32; 2]| (p[0].abs().max(p[1].abs())) as f64;
        match *self {
            Raw::Disc { c, r } => m(c) + r as f64,
            Raw::Capsule { a, b, r } => m(a).max(m(b)) + r as f64,
            Raw::HalfPlane { offset, .. } => offset.abs() as f64,
        }
    }
}

fn oracle_clearance<const N: usize>(g: &ChainGeometry<N>, q: &[f32; N], scene: &[Raw]) -> f64 {
    let links = oracle_links(&oracle_points(&g.lengths(), q));
    let mut best = f64::INFINITY;
    for s in scene {
        for (j, (a, b)) in links.iter().enumerate() {
            best = best.min(s.oracle(*a, *b, g.radii()[j] as f64));
        }
    }
    best
}

// ---------------------------------------------------------------- random cases

fn u(r: &mut ControlRng, lo: f32, hi: f32) -> f32 {
    uniform(r, lo, hi)
}

fn chain<const N: usize>(r: &mut ControlRng) -> ChainGeometry<N> {
    let lengths = core::array::from_fn(|_| u(r, 0.05, 0.5));
    let radii = core::array::from_fn(|_| u(r, 0.0, 0.05));
    ChainGeometry::new(lengths, radii).unwrap()
}

/// Angles within ±π, one pose in four with large angles (up to ±4096 rad).
fn pose<const N: usize>(r: &mut ControlRng) -> [f32; N] {
    let span = if r.next_u32().is_multiple_of(4) { arm::MAX_ANGLE } else { core::f32::consts::PI };
    core::array::from_fn(|_| u(r, -span, span))
}

fn point(r: &mut ControlRng, s: f32) -> [f32; 2] {
    [u(r, -s, s), u(r, -s, s)]
}

/// A shape near a chain of reach `s`: kind 0 disc, 1 capsule, 2 half-plane (its normal's
/// length off 1 by up to 5e-4).
fn raw(r: &mut ControlRng, kind: u32, s: f32) -> Raw {
    match kind {
        0 => Raw::Disc { c: point(r, 1.5 * s), r: u(r, 0.0, 0.3 * s) },
        1 => Raw::Capsule { a: point(r, 1.5 * s), b: point(r, 1.5 * s), r: u(r, 0.0, 0.1 * s) },
        _ => {
            let phi = u(r, -core::f32::consts::PI, core::f32::consts::PI);
            let len = 1.0 + u(r, -5e-4, 5e-4);
            Raw::HalfPlane {
                n: [len * libm::cosf(phi), len * libm::sinf(phi)],
                offset: u(r, -1.2 * s, 1.2 * s),
            }
        }
    }
}

/// Eight shapes, of `kind` (0, 1, 2) or of every kind mixed (3).
fn scene(r: &mut ControlRng, kind: u32, s: f32) -> Vec<Raw> {
    (0..MAX_SHAPES)
        .map(|_| {
            let k = if kind < 3 { kind } else { r.next_u32() % 3 };
            raw(r, k, s)
        })
        .collect()
}

fn shapes(raw: &[Raw]) -> Scene8 {
    Scene8::new_checked(&raw.iter().map(Raw::shape).collect::<Vec<_>>()).unwrap()
}

/// The stated bound on the f32 clearance's error: `(5N + 2)·u·reach` for the points (the
/// rustdoc of `points`; a shape's clearance is 1-Lipschitz in them), and for the distance
/// evaluation about 16 roundings at the largest magnitude involved (the differences, the
/// projection, the square root, the two radius subtractions; the normal's normalisation).
fn tolerance<const N: usize>(g: &ChainGeometry<N>, scene: &[Raw]) -> f64 {
    let reach = g.reach() as f64;
    let extent = scene.iter().map(Raw::extent).fold(reach, f64::max);
    ((5 * N + 2) as f64 * reach + 16.0 * extent) * U
}

// ---------------------------------------------------------------- against the oracle

fn points_against_oracle<const N: usize>(seed: u64) -> f64 {
    let mut r = ControlRng::seed_from_u64(seed);
    let mut worst = 0.0f64;
    for _ in 0..5_000 {
        let g = chain::<N>(&mut r);
        let q = pose::<N>(&mut r);
        let got = g.points(&chain_trig(&q));
        let want = oracle_points(&g.lengths(), &q);
        let tol = (5 * N + 2) as f64 * U * g.reach() as f64;
        for (p, w) in got.iter().zip(&want) {
            let e = dist(to64(*p), *w);
            assert!(e <= tol, "N {N} q {q:?}: error {e:e} > {tol:e}");
            worst = worst.max(e / tol);
        }
    }
    worst
}

#[test]
fn points_match_the_f64_oracle() {
    let w = [points_against_oracle::<2>(1), points_against_oracle::<3>(2), points_against_oracle::<4>(3)];
    std::println!("points: largest error / tolerance, N = 2, 3, 4: {w:.3?}");
}

fn clearance_against_oracle<const N: usize>(seed: u64) -> [f64; 4] {
    let mut r = ControlRng::seed_from_u64(seed);
    let mut worst = [0.0f64; 4];
    for case in 0..4_000 {
        let kind = case % 4;
        let g = chain::<N>(&mut r);
        let q = pose::<N>(&mut r);
        let raw = scene(&mut r, kind, g.reach());
        let sc = shapes(&raw);
        let got = g.clearance(&q, &chain_trig(&q), sc.as_slice()) as f64;
        let want = oracle_clearance(&g, &q, &raw);
        let tol = tolerance(&g, &raw);
        let e = (got - want).abs();
        assert!(e <= tol, "N {N} kind {kind} q {q:?} {raw:?}: {got} vs {want}, {e:e} > {tol:e}");
        worst[kind as usize] = worst[kind as usize].max(e / tol);
    }
    worst
}

#[test]
fn clearance_matches_the_f64_oracle_for_every_shape() {
    for w in
        [clearance_against_oracle::<2>(4), clearance_against_oracle::<3>(5), clearance_against_oracle::<4>(6)]
    {
        std::println!("clearance: largest error / tolerance (disc, capsule, half-plane, mixed): {w:.3?}");
    }
}

#[test]
fn each_shape_matches_the_oracle_on_single_segments() {
    // Shapes against arbitrary segments (not only a chain's links), some degenerate.
    let mut r = ControlRng::seed_from_u64(7);
    for case in 0..20_000u32 {
        let (a, mut b) = (point(&mut r, 1.0), point(&mut r, 1.0));
        if case.is_multiple_of(10) {
            b = a;
        }
        let rad = u(&mut r, 0.0, 0.05);
        let s = raw(&mut r, case % 3, 1.0);
        let got = s.shape().clearance(a, b, rad) as f64;
        let want = s.oracle(to64(a), to64(b), rad as f64);
        let tol = 24.0 * U * s.extent().max(2.0);
        assert!((got - want).abs() <= tol, "{s:?} {a:?} {b:?}: {got} vs {want}");
    }
}

// ---------------------------------------------------------------- N = 2 is the arm, bit for bit

fn arm_and_chain(r: &mut ControlRng) -> (ArmGeometry, ChainGeometry<2>) {
    let a = ArmGeometry::new(u(r, 0.01, 2.0), u(r, 0.01, 2.0), u(r, 0.0, 0.1)).unwrap();
    let c = ChainGeometry::new([a.l1(), a.l2()], [a.radius(); 2]).unwrap();
    assert_eq!(c, ChainGeometry::from(a));
    (a, c)
}

#[test]
fn two_links_have_the_arms_points_bit_for_bit() {
    let mut r = ControlRng::seed_from_u64(8);
    for i in 0..100_000 {
        let (a, c) = if i == 0 {
            (ArmGeometry::REACHER, ChainGeometry::from(ArmGeometry::REACHER))
        } else {
            arm_and_chain(&mut r)
        };
        let q = pose::<2>(&mut r);
        let t = chain_trig(&q);
        let at = arm::trig(q);
        assert_eq!(t.as_flattened().iter().map(|v| v.to_bits()).collect::<Vec<_>>(), at.map(f32::to_bits));
        let (e, tip) = a.kinematics_from(at);
        let [pe, pt] = c.points(&t);
        assert_eq!(
            (pe.map(f32::to_bits), pt.map(f32::to_bits)),
            (e.map(f32::to_bits), tip.map(f32::to_bits))
        );
    }
}

#[test]
fn two_links_have_the_arms_clearance_to_discs_bit_for_bit() {
    let mut r = ControlRng::seed_from_u64(9);
    for _ in 0..50_000 {
        let (a, c) = arm_and_chain(&mut r);
        let s = a.l1() + a.l2();
        let n = (r.next_u32() % 9) as usize;
        let obs: Vec<Obstacle> =
            (0..n).map(|_| Obstacle::new(point(&mut r, 1.5 * s), u(&mut r, 0.0, 0.3 * s)).unwrap()).collect();
        let scene = Scene8::from_obstacles(&obs).unwrap();
        assert_eq!(scene.len(), n);
        let q = pose::<2>(&mut r);
        let want = a.clearance_from(q, arm::trig(q), &obs);
        let got = c.clearance(&q, &chain_trig(&q), scene.as_slice());
        assert_eq!(got.to_bits(), want.to_bits(), "{q:?} {obs:?}");
        let near = c.clearance_nearest(&q, &chain_trig(&q), scene.as_slice());
        assert_eq!(near.clearance.to_bits(), want.to_bits());
    }
    // A pose that is not finite: NaN, as the arm's.
    let (a, c) = arm_and_chain(&mut r);
    let obs = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
    let scene = Scene8::try_from(&obs[..]).unwrap();
    for q in [[f32::NAN, 0.0], [0.0, f32::INFINITY]] {
        assert!(a.clearance(q, &obs).is_nan());
        assert!(c.clearance(&q, &chain_trig(&q), scene.as_slice()).is_nan());
    }
}

#[test]
fn two_links_have_the_arms_sweep_bound_bit_for_bit() {
    let mut r = ControlRng::seed_from_u64(10);
    for i in 0..100_000 {
        let (a, c) = arm_and_chain(&mut r);
        let dq = if i % 100 == 0 { [f32::NAN, 1.0] } else { [u(&mut r, -5.0, 5.0), u(&mut r, -5.0, 5.0)] };
        assert_eq!(c.sweep_bound(&dq).to_bits(), a.sweep_bound(dq).to_bits(), "{dq:?}");
    }
}

// ---------------------------------------------------------------- the sweep bound

fn sweep_bound_holds<const N: usize>(seed: u64) -> f64 {
    let mut r = ControlRng::seed_from_u64(seed);
    let mut tightest = 0.0f64;
    for _ in 0..300 {
        let g = chain::<N>(&mut r);
        let q = pose::<N>(&mut r);
        let dq: [f32; N] = core::array::from_fn(|_| u(&mut r, -2.0, 2.0));
        let bound = g.sweep_bound(&dq) as f64;
        // Eleven points on each link's axis at q + u·dq, all in f64 (a straight line in joint space).
        let axes = |u: f64| {
            let mut theta = 0.0f64;
            let mut p = [0.0f64; 2];
            let mut samples = Vec::with_capacity(N * 11);
            for j in 0..N {
                theta += q[j] as f64 + u * dq[j] as f64;
                let dir = [theta.cos(), theta.sin()];
                for k in 0..=10 {
                    let s = g.lengths()[j] as f64 * k as f64 / 10.0;
                    samples.push([p[0] + s * dir[0], p[1] + s * dir[1]]);
                }
                p = [p[0] + g.lengths()[j] as f64 * dir[0], p[1] + g.lengths()[j] as f64 * dir[1]];
            }
            samples
        };
        let start = axes(0.0);
        for step in 1..=200 {
            let at = axes(step as f64 / 200.0);
            for (x0, x) in start.iter().zip(&at) {
                let moved = dist(*x0, *x);
                assert!(moved <= bound * (1.0 + 4.0 * N as f64 * U) + 1e-12, "{moved} > {bound}");
                tightest = tightest.max(moved / bound);
            }
        }
    }
    tightest
}

#[test]
fn the_sweep_bound_is_never_exceeded() {
    let t = [sweep_bound_holds::<2>(11), sweep_bound_holds::<3>(12), sweep_bound_holds::<4>(13)];
    std::println!("sweep: largest displacement / bound, N = 2, 3, 4: {t:.3?}");
    // Hand-derived tightness: a straight chain turned by a small dq_0 moves its tip on an arc
    // of chord 2·reach·sin(dq_0/2), so the bound (reach·dq_0) is attained to 1 − dq_0²/24.
    let g = ChainGeometry::new([0.1, 0.2, 0.3], [0.0; 3]).unwrap();
    let dq0 = 0.01f32;
    let tip = oracle_points(&g.lengths(), &[dq0, 0.0, 0.0])[2];
    let moved = dist(tip, [0.6, 0.0]);
    let bound = g.sweep_bound(&[dq0, 0.0, 0.0]) as f64;
    assert!((moved / bound - (1.0 - 1e-4 / 24.0)).abs() < 1e-6, "{moved} {bound}");
    // reach_j: joint 1 moves links 1 and 2, joint 2 link 2 only.
    assert!((g.sweep_bound(&[0.0, 1.0, -2.0]) - (0.5 + 2.0 * 0.3)).abs() < 1e-6);
    assert!((g.reach() - 0.6).abs() < 1e-7);
}

fn clearance_change_within_sweep_bound<const N: usize>(seed: u64) {
    let mut r = ControlRng::seed_from_u64(seed);
    for case in 0..3_000 {
        let g = chain::<N>(&mut r);
        let q = pose::<N>(&mut r);
        let dq: [f32; N] = core::array::from_fn(|_| u(&mut r, -0.5, 0.5));
        let q1: [f32; N] = core::array::from_fn(|j| q[j] + dq[j]);
        // The motion actually made in f32 (q + dq rounded).
        let dq_made: [f32; N] = core::array::from_fn(|j| q1[j] - q[j]);
        let raw = scene(&mut r, case % 4, g.reach());
        let sc = shapes(&raw);
        let c0 = g.clearance(&q, &chain_trig(&q), sc.as_slice());
        let c1 = g.clearance(&q1, &chain_trig(&q1), sc.as_slice());
        let b = g.sweep_bound(&dq_made) as f64 * (1.0 + 4.0 * N as f64 * U);
        let tol = 2.0 * tolerance(&g, &raw);
        assert!(((c1 - c0) as f64).abs() <= b + tol, "{c0} -> {c1} by more than {b}");
    }
}

#[test]
fn the_clearance_changes_by_at_most_the_sweep_bound() {
    clearance_change_within_sweep_bound::<2>(14);
    clearance_change_within_sweep_bound::<3>(15);
    clearance_change_within_sweep_bound::<4>(16);
}

// ---------------------------------------------------------------- hand-derived cases

#[test]
fn segment_segment_distance_cases() {
    let d = segment_segment_distance;
    // Crossing (an X), touching at an end (a T), parallel, collinear apart, a point.
    assert_eq!(d([0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]), 0.0);
    assert_eq!(d([0.0, 0.0], [1.0, 0.0], [0.5, 0.0], [0.5, 1.0]), 0.0);
    assert!((d([0.0, 0.0], [1.0, 0.0], [0.5, 0.2], [0.5, 1.0]) - 0.2).abs() < 1e-7);
    assert!((d([0.0, 0.0], [1.0, 0.0], [0.5, 0.25], [2.0, 0.25]) - 0.25).abs() < 1e-7);
    assert!((d([0.0, 0.0], [1.0, 0.0], [1.5, 0.0], [3.0, 0.0]) - 0.5).abs() < 1e-7);
    assert!((d([0.0, 0.0], [0.0, 0.0], [3.0, -1.0], [3.0, 1.0]) - 3.0).abs() < 1e-7);
    assert!((d([0.0, 0.0], [1.0, 0.0], [0.25, 0.0], [0.75, 0.0])).abs() < 1e-7);
    assert!(d([f32::NAN, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, -1.0]).is_nan());
}

#[test]
fn crossing_capsules_give_no_clearance() {
    let mut r = ControlRng::seed_from_u64(17);
    for case in 0..20_000u32 {
        // Two segments through a common point at an angle of at least 0.2 rad.
        let x = point(&mut r, 1.0);
        let phi = u(&mut r, -3.2, 3.2);
        let psi = phi + u(&mut r, 0.2, core::f32::consts::PI - 0.2);
        let seg = |r: &mut ControlRng, a: f32| {
            let (t0, t1) = (u(r, 0.01, 1.0), u(r, 0.01, 1.0));
            let v = [libm::cosf(a), libm::sinf(a)];
            ([x[0] - t0 * v[0], x[1] - t0 * v[1]], [x[0] + t1 * v[0], x[1] + t1 * v[1]])
        };
        let ((a, b), (c, e)) = (seg(&mut r, phi), seg(&mut r, psi));
        assert_eq!(segment_segment_distance(a, b, c, e), 0.0, "{a:?} {b:?} {c:?} {e:?}");
        let (ro, rl) = (u(&mut r, 0.0, 0.1), if case.is_multiple_of(2) { 0.0 } else { u(&mut r, 0.0, 0.1) });
        let cap = Capsule::new(c, e, ro).unwrap();
        assert!(cap.clearance(a, b, rl) <= 0.0);
        assert_eq!(cap.clearance(a, b, rl), 0.0 - ro - rl);
    }
    // A capsule across a link of a chain: the chain's clearance is at most 0, and it is that
    // capsule and that link which bind.
    for _ in 0..5_000 {
        let g = chain::<3>(&mut r);
        let q = pose::<3>(&mut r);
        let t = chain_trig(&q);
        let pts = g.points(&t);
        let k = (r.next_u32() % 3) as usize;
        let a = if k == 0 { [0.0, 0.0] } else { pts[k - 1] };
        let b = pts[k];
        let s = u(&mut r, 0.1, 0.9);
        let x = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
        let along = libm::atan2f(b[1] - a[1], b[0] - a[0]);
        let psi = along + u(&mut r, 0.3, core::f32::consts::PI - 0.3);
        let v = [libm::cosf(psi), libm::sinf(psi)];
        let cap = Capsule::new(
            [x[0] - 0.05 * v[0], x[1] - 0.05 * v[1]],
            [x[0] + 0.05 * v[0], x[1] + 0.05 * v[1]],
            0.0,
        )
        .unwrap();
        let far = Disc::new([50.0, 50.0], 1.0).unwrap();
        let scene = Scene8::new_checked(&[far.into(), cap.into()]).unwrap();
        let near = g.clearance_nearest(&q, &t, scene.as_slice());
        assert!(near.clearance <= -g.radii()[k], "{near:?}");
        assert_eq!(near.clearance.to_bits(), g.clearance(&q, &t, scene.as_slice()).to_bits());
        // That capsule binds (a folded chain may cross it with another link first).
        assert_eq!(near.contact.map(|c| c.shape), Some(1));
    }
}

#[test]
fn half_plane_signs_and_values() {
    // The floor 5 cm below the base, free side up; a straight chain along +x, radius 1 cm.
    let floor = HalfPlane::new([0.0, 1.0], -0.05).unwrap();
    let g = ChainGeometry::new([0.1, 0.1], [0.01, 0.01]).unwrap();
    let c = |q: [f32; 2]| g.clearance(&q, &chain_trig(&q), &[floor.into()]);
    assert!((c([0.0, 0.0]) - 0.04).abs() < 1e-7);
    // Pointing down: the tip is 0.2 below the base, 0.15 into the floor, then the radius.
    assert!((c([-core::f32::consts::FRAC_PI_2, 0.0]) + 0.16).abs() < 1e-6);
    // Up: the base is the lowest point.
    assert!((c([core::f32::consts::FRAC_PI_2, 0.0]) - 0.04).abs() < 1e-6);
    // The wall x <= 0.15 (normal −x, offset −0.15): the tip at x = 0.2 is 5 cm beyond it.
    let wall = HalfPlane::new([-1.0, 0.0], -0.15).unwrap();
    assert!((g.clearance(&[0.0, 0.0], &chain_trig(&[0.0, 0.0]), &[wall.into()]) + 0.06).abs() < 1e-6);
    // The same line seen from the other side: a segment clear of one side penetrates the other.
    let mut r = ControlRng::seed_from_u64(18);
    for _ in 0..20_000 {
        let (a, b) = (point(&mut r, 1.0), point(&mut r, 1.0));
        let Raw::HalfPlane { n, offset } = raw(&mut r, 2, 1.0) else { unreachable!() };
        let h = HalfPlane::new(n, offset).unwrap();
        let flip = HalfPlane::new([-n[0], -n[1]], -offset).unwrap();
        let want = Raw::HalfPlane { n, offset }.oracle(to64(a), to64(b), 0.0);
        let (got, other) = (h.clearance(a, b, 0.0), flip.clearance(a, b, 0.0));
        if want.abs() > 1e-5 {
            assert_eq!(got > 0.0, want > 0.0, "{a:?} {b:?} {h:?}");
        }
        if got > 1e-5 {
            assert!(other < 0.0);
        }
        // Both ends' heights: a segment straddling the line penetrates both sides.
        if got < -1e-5 && other < -1e-5 {
            let m = h.normal();
            let ha = m[0] * a[0] + m[1] * a[1] - offset;
            let hb = m[0] * b[0] + m[1] * b[1] - offset;
            assert!(ha * hb < 0.0);
        }
    }
}

#[test]
fn empty_scenes_and_poses_that_are_not_finite() {
    let mut r = ControlRng::seed_from_u64(19);
    let g = chain::<4>(&mut r);
    let q = [0.1, 0.2, -0.3, 1.0];
    let t = chain_trig(&q);
    assert_eq!(g.clearance(&q, &t, &[]), f32::INFINITY);
    assert_eq!(g.clearance_nearest(&q, &t, &[]), Nearest { clearance: f32::INFINITY, contact: None });
    let raw = scene(&mut r, 3, g.reach());
    let sc = shapes(&raw);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for j in 0..4 {
            let mut qb = q;
            qb[j] = bad;
            let tb = chain_trig(&qb);
            assert!(g.clearance(&qb, &tb, sc.as_slice()).is_nan());
            assert!(g.clearance(&qb, &tb, &[]).is_nan());
            let n = g.clearance_nearest(&qb, &tb, sc.as_slice());
            assert!(n.clearance.is_nan() && n.contact.is_none());
        }
    }
}

#[test]
fn the_nearest_pair_is_the_first_attaining_the_minimum() {
    let mut r = ControlRng::seed_from_u64(20);
    for case in 0..5_000 {
        let g = chain::<3>(&mut r);
        let q = pose::<3>(&mut r);
        let t = chain_trig(&q);
        let sc = shapes(&scene(&mut r, case % 4, g.reach()));
        let pts = g.points(&t);
        // Every pair's value, in scan order.
        let mut all = Vec::new();
        for (i, s) in sc.as_slice().iter().enumerate() {
            for k in 0..3 {
                let a = if k == 0 { [0.0, 0.0] } else { pts[k - 1] };
                all.push((i, k, s.clearance(a, pts[k], g.radii()[k])));
            }
        }
        let min = all.iter().map(|p| p.2).fold(f32::INFINITY, f32::min);
        let first = all.iter().find(|p| p.2 == min).unwrap();
        let near = g.clearance_nearest(&q, &t, sc.as_slice());
        assert_eq!(near.clearance, min);
        assert_eq!(near.clearance.to_bits(), g.clearance(&q, &t, sc.as_slice()).to_bits());
        assert_eq!(near.contact, Some(Contact { shape: first.0, link: first.1 }));
    }
}

// ---------------------------------------------------------------- joint ranges

#[test]
fn joint_range_margins() {
    let r = JointRange::new(-1.0, 2.0).unwrap();
    assert_eq!(r.margin(0.5), 1.5);
    assert_eq!(r.margin(1.5), 0.5);
    assert_eq!(r.margin(-0.75), 0.25);
    assert_eq!(r.margin(2.5), -0.5);
    assert_eq!(r.margin(-3.0), -2.0);
    assert_eq!(JointRange::UNLIMITED.margin(1e30), f32::INFINITY);
    assert!(!JointRange::UNLIMITED.is_limited() && r.is_limited());
    let upper = JointRange::new(f32::NEG_INFINITY, 1.0).unwrap();
    assert_eq!(upper.margin(-100.0), 101.0);
    assert_eq!(upper.margin(1.25), -0.25);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        assert!(r.margin(bad).is_nan() && JointRange::UNLIMITED.margin(bad).is_nan());
    }
    let rs = JointRanges::new([-1.0, f32::NEG_INFINITY, -3.0], [2.0, f32::INFINITY, 0.5]).unwrap();
    assert_eq!(rs.margin(&[0.5, 1e6, 0.0]), 0.5); // joint 2: 0.5 − 0
    assert_eq!(rs.margin(&[1.75, 1e6, 0.0]), 0.25); // joint 0: 2 − 1.75
    assert_eq!(rs.margin(&[0.0, 0.0, 1.0]), -0.5); // joint 2 beyond its limit
    assert!(rs.margin(&[0.0, f32::NAN, 0.0]).is_nan());
    assert_eq!(JointRanges::<3>::UNLIMITED.margin(&[1.0, 2.0, 3.0]), f32::INFINITY);
    assert_eq!(JointRanges::<0>::UNLIMITED.margin(&[]), f32::INFINITY);
    assert_eq!(rs.ranges()[1], JointRange::UNLIMITED);
    assert_eq!(JointRanges::from_ranges(rs.ranges()), rs);

    // Random ranges against an f64 oracle, and the margin's sweep bound over a motion.
    let mut g = ControlRng::seed_from_u64(21);
    for _ in 0..20_000 {
        let lo: [f32; 4] = core::array::from_fn(|_| {
            if g.next_u32().is_multiple_of(4) { f32::NEG_INFINITY } else { u(&mut g, -3.0, 0.0) }
        });
        let hi: [f32; 4] = core::array::from_fn(|_| {
            if g.next_u32().is_multiple_of(4) { f32::INFINITY } else { u(&mut g, 0.01, 3.0) }
        });
        let rs = JointRanges::new(lo, hi).unwrap();
        let q: [f32; 4] = core::array::from_fn(|_| u(&mut g, -4.0, 4.0));
        let want = (0..4)
            .map(|j| (q[j] as f64 - lo[j] as f64).min(hi[j] as f64 - q[j] as f64))
            .fold(f64::INFINITY, f64::min);
        let got = rs.margin(&q) as f64;
        assert!(got == want || (got - want).abs() <= 8.0 * U * 4.0, "{got} vs {want}");
        let dq: [f32; 4] = core::array::from_fn(|_| u(&mut g, -1.0, 1.0));
        let q1: [f32; 4] = core::array::from_fn(|j| q[j] + dq[j]);
        let made: [f32; 4] = core::array::from_fn(|j| q1[j] - q[j]);
        let change = (rs.margin(&q1) - rs.margin(&q)).abs();
        assert!(change.is_nan() || change <= rs.sweep_bound(&made) + 1e-6, "{change}");
        let limited =
            (0..4).filter(|&j| rs.ranges()[j].is_limited()).map(|j| made[j].abs()).fold(0.0, f32::max);
        assert_eq!(rs.sweep_bound(&made), limited);
    }
    assert!(rs.sweep_bound(&[0.0, f32::NAN, 0.0]) == 0.0); // joint 1 is unlimited
    assert!(rs.sweep_bound(&[f32::NAN, 0.0, 0.0]).is_nan());
}

// ---------------------------------------------------------------- checked constructors

#[test]
fn constructors_refuse_bad_input() {
    use ShapeError::*;
    fn shape<T>(e: ShapeError) -> Result<T, ConfigError> {
        Err(ConfigError::Shape(e))
    }
    let bad_coords = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, MAX_COORD, -MAX_COORD, 2e3];
    let bad_radii = [f32::NAN, f32::INFINITY, -1e-6, -1.0, 1e3, 5e3];
    for &v in &bad_coords {
        assert_eq!(Disc::new([v, 0.0], 0.1), shape(DiscCentre));
        assert_eq!(Disc::new([0.0, v], 0.1), shape(DiscCentre));
        assert_eq!(Capsule::new([v, 0.0], [0.0, 0.0], 0.1), shape(CapsuleEnd));
        assert_eq!(Capsule::new([0.0, 0.0], [0.0, v], 0.1), shape(CapsuleEnd));
        assert_eq!(HalfPlane::new([0.0, 1.0], v), shape(HalfPlaneOffset));
    }
    for &v in &bad_radii {
        assert_eq!(Disc::new([0.0, 0.0], v), shape(DiscRadius));
        assert_eq!(Capsule::new([0.0, 0.0], [1.0, 0.0], v), shape(CapsuleRadius));
    }
    for n in [
        [0.0, 0.0],
        [f32::NAN, 1.0],
        [0.0, f32::INFINITY],
        [0.5, 0.0],
        [0.0, 1.0011],
        [0.998, 0.0],
        [1.0, 1.0],
    ] {
        assert_eq!(HalfPlane::new(n, 0.0), shape(HalfPlaneNormal), "{n:?}");
    }
    // The largest values accepted.
    let edge = 999.999_94f32;
    assert!(Disc::new([edge, -edge], 999.999_94).is_ok() && Disc::new([0.0, 0.0], 0.0).is_ok());
    assert!(Capsule::new([edge, 0.0], [edge, 0.0], 0.0).is_ok());
    // A normal within the tolerance is normalised, keeping its direction; a unit one is kept.
    for n in [[0.0, 1.0009], [0.7072f32, 0.7070], [-0.6, 0.8], [0.999_2, 0.0]] {
        let h = HalfPlane::new(n, 0.5).unwrap();
        let m = h.normal();
        assert!(((m[0] as f64).hypot(m[1] as f64) - 1.0).abs() < 2.0 * U, "{m:?}");
        assert!((m[0] as f64 * n[1] as f64 - m[1] as f64 * n[0] as f64).abs() < 2.0 * U);
        assert!(m[0] * n[0] + m[1] * n[1] > 0.0 && h.offset() == 0.5);
    }
    assert_eq!(HalfPlane::new([0.0, -1.0], 0.0).unwrap().normal(), [0.0, -1.0]);
    assert_eq!(HalfPlane::new([1.0, 0.0], 0.0).unwrap().normal(), [1.0, 0.0]);

    // Chains: every bad length or radius, naming the link.
    for &v in &[0.0, -0.1, f32::NAN, f32::INFINITY, 100.0] {
        assert_eq!(ChainGeometry::new([0.1, 0.1, v], [0.0; 3]), Err(ConfigError::ChainLink { link: 2 }));
        assert_eq!(ChainGeometry::new([v, 0.1], [0.0; 2]), Err(ConfigError::ChainLink { link: 0 }));
    }
    for &v in &[-1e-6, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 100.0] {
        assert_eq!(ChainGeometry::new([0.1; 4], [0.0, v, 0.0, 0.0]), Err(ConfigError::ChainLink { link: 1 }));
    }
    assert_eq!(ChainGeometry::<0>::new([], []), Err(ConfigError::ChainLink { link: 0 }));
    assert!(ChainGeometry::new([99.99], [99.99]).is_ok());

    // Scenes: more shapes than the capacity.
    let d: Shape = Disc::new([0.5, 0.5], 0.1).unwrap().into();
    assert_eq!(Scene8::new_checked(&[d; 9]), Err(ConfigError::TooManyShapes));
    let mut s = Scene8::new_checked(&[d; 8]).unwrap();
    assert_eq!(s.len(), 8);
    assert_eq!(s.push(d), Err(ConfigError::TooManyShapes));
    assert_eq!(s.as_slice(), &[d; 8]);
    let mut small = Scene::<2>::new();
    assert!(small.is_empty() && small.capacity() == 2);
    assert!(small.push(d).is_ok() && small.push(d).is_ok());
    assert_eq!(small.push(d), Err(ConfigError::TooManyShapes));
    let obs = [Obstacle::new([0.1, 0.1], 0.02).unwrap(); 9];
    assert_eq!(Scene8::from_obstacles(&obs), Err(ConfigError::TooManyShapes));
    let from = Scene8::from_obstacles(&obs[..3]).unwrap();
    assert_eq!(from.as_slice(), &[Shape::Disc(Disc::new([0.1, 0.1], 0.02).unwrap()); 3]);

    // Joint ranges: empty, reversed, NaN or inverted infinite bounds; the joint is named.
    for (lo, hi) in [(1.0, 1.0), (2.0, 1.0), (f32::NAN, 1.0), (0.0, f32::NAN), (f32::INFINITY, f32::INFINITY)]
    {
        assert_eq!(JointRange::new(lo, hi), Err(ConfigError::JointRange { joint: 0 }));
        assert_eq!(JointRanges::new([0.0, lo], [1.0, hi]), Err(ConfigError::JointRange { joint: 1 }));
    }
    assert!(JointRange::new(f32::NEG_INFINITY, f32::NEG_INFINITY).is_err());
}

#[test]
fn constructors_run_at_compile_time_and_errors_name_the_culprit() {
    const FLOOR: Result<HalfPlane, ConfigError> = HalfPlane::new([0.0, 1.0], -0.1);
    const BAR: Result<Capsule, ConfigError> = Capsule::new([0.1, 0.2], [0.3, 0.2], 0.01);
    const BALL: Result<Disc, ConfigError> = Disc::new([0.1, 0.1], 0.02);
    const ARM: Result<ChainGeometry<3>, ConfigError> = ChainGeometry::new([0.1, 0.1, 0.05], [0.01; 3]);
    const RANGES: Result<JointRanges<3>, ConfigError> =
        JointRanges::new([f32::NEG_INFINITY, -2.5, -2.0], [f32::INFINITY, 2.5, 2.0]);
    const EMPTY: Scene8 = Scene8::new();
    assert!(
        FLOOR.is_ok() && BAR.is_ok() && BALL.is_ok() && ARM.is_ok() && RANGES.is_ok() && EMPTY.is_empty()
    );

    let text = |e: ConfigError| std::format!("{e}");
    assert!(text(ConfigError::ChainLink { link: 2 }).contains("chain link 2"));
    assert!(text(ConfigError::JointRange { joint: 1 }).contains("joint 1"));
    assert!(text(ConfigError::TooManyShapes).contains("more shapes"));
    for (e, word) in [
        (ShapeError::DiscCentre, "disc centre"),
        (ShapeError::DiscRadius, "disc radius"),
        (ShapeError::CapsuleEnd, "capsule end"),
        (ShapeError::CapsuleRadius, "capsule radius"),
        (ShapeError::HalfPlaneNormal, "half-plane normal"),
        (ShapeError::HalfPlaneOffset, "half-plane offset"),
    ] {
        let t = text(ConfigError::Shape(e));
        assert!(t.starts_with("scene shape refused: ") && t.contains(word), "{t}");
    }
}

// Refusals at compile time, as a firmware's `const` scene would meet them.
const _: () =
    assert!(matches!(HalfPlane::new([0.0, 0.0], 0.0), Err(ConfigError::Shape(ShapeError::HalfPlaneNormal))));
const _: () = assert!(matches!(Disc::new([0.0, 0.0], -1.0), Err(ConfigError::Shape(ShapeError::DiscRadius))));
const _: () = assert!(matches!(
    Capsule::new([f32::NAN, 0.0], [0.0, 0.0], 0.0),
    Err(ConfigError::Shape(ShapeError::CapsuleEnd))
));
const _: () =
    assert!(matches!(ChainGeometry::new([0.1, 0.0], [0.0; 2]), Err(ConfigError::ChainLink { link: 1 })));
const _: () =
    assert!(matches!(JointRanges::new([0.0, 1.0], [1.0, 1.0]), Err(ConfigError::JointRange { joint: 1 })));
