extern crate std;
use super::*;
use crate::rng::{ControlRng, Rng, SeedableRng};

fn u(r: &mut ControlRng, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0)
}

/// Scenes of one or two obstacles near the arm's reach.
fn scene(r: &mut ControlRng) -> ([Obstacle; 2], usize) {
    let mut o = || Obstacle::new([u(r, -0.25, 0.25), u(r, -0.25, 0.25)], u(r, 0.0, 0.05)).unwrap();
    let obs = [o(), o()];
    (obs, 1 + (r.next_u32() % 2) as usize)
}

fn filter(obs: &[Obstacle]) -> SafetyFilter<'_> {
    SafetyFilter::new(ArmGeometry::REACHER, obs, BoundaryLayer::NONE, SweepConfig::ROUND).unwrap()
}

#[test]
fn a_jets_clearance_is_the_filters_bit_for_bit() {
    let mut r = ControlRng::seed_from_u64(1);
    for _ in 0..20_000 {
        let (obs, n) = scene(&mut r);
        let f = filter(&obs[..n]);
        let q = [u(&mut r, -40.0, 40.0), u(&mut r, -3.0, 3.0)];
        assert_eq!(f.jet(q).0.to_bits(), f.clearance(q).to_bits(), "{q:?}");
    }
    let obs = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
    assert!(filter(&obs).jet([f32::NAN, 0.0]).0.is_nan());
}

#[test]
fn a_jets_gradient_is_the_distances() {
    let mut r = ControlRng::seed_from_u64(2);
    let mut worst = 0.0f64;
    for _ in 0..20_000 {
        let (obs, n) = scene(&mut r);
        let f = filter(&obs[..n]);
        let q = [u(&mut r, -3.0, 3.0), u(&mut r, -3.0, 3.0)];
        let j = f.jet(q).1;
        for i in 0..2 * n {
            // Away from the segment and from where the closest point jumps ends.
            if !(j.d[i] > 0.01) {
                continue;
            }
            for k in 0..2 {
                let h = 1e-3f32;
                let (mut a, mut b) = (q, q);
                a[k] -= h;
                b[k] += h;
                let (da, db) = (f.jet(a).1.d[i] as f64, f.jet(b).1.d[i] as f64);
                let fd = (db - da) / (2.0 * h as f64);
                worst = worst.max((fd - j.g[i][k] as f64).abs());
            }
        }
    }
    // Central differences of step 1e-3 rad: curvature terms of a few 1e-4 m/rad.
    assert!(worst < 2e-3, "gradient off by {worst}");
}

/// A stop box of negative half-widths is refused, not mirrored: the bound of second
/// order reads them with their sign (before this was refused, 622 of 2 135 such boxes that
/// are not clear over ±|half| were accepted).
#[test]
fn a_box_of_negative_half_widths_is_refused() {
    let mut r = ControlRng::seed_from_u64(4);
    for _ in 0..2_000 {
        let (obs, n) = scene(&mut r);
        for sweep in [SweepConfig::DEFAULT, SweepConfig::ROUND] {
            let f = SafetyFilter::new(ArmGeometry::REACHER, &obs[..n], BoundaryLayer::NONE, sweep).unwrap();
            let centre = [u(&mut r, -3.0, 3.0), u(&mut r, -3.0, 3.0)];
            let half = [-u(&mut r, 0.0, 0.3), u(&mut r, -0.3, 0.3)];
            let (b1, b2) = (StopBox { centre, half }, StopBox { centre, half: [half[1], half[0]] });
            assert!(!f.box_is_clear(&b1, &mut 0) && !f.box_is_clear(&b2, &mut 0), "{centre:?} {half:?}");
        }
    }
}

/// Motions that graze an obstacle: its radius is chosen from the exact f64 distance
/// of its centre to the arm along the joint-space line (dense samples, then a zoom), so
/// that the motion's clearance is δ ± (1e-9 … 1e-3) m. Every accepted one keeps δ up to
/// the slack, and most of those clear by more than the tolerance are accepted.
#[test]
fn grazing_motions_accepted_are_clear_in_f64() {
    fn seg(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
        let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
        let l = ab[0] * ab[0] + ab[1] * ab[1];
        let t = if l > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / l).clamp(0.0, 1.0) } else { 0.0 };
        ((ap[0] - t * ab[0]).powi(2) + (ap[1] - t * ab[1]).powi(2)).sqrt()
    }
    let g = ArmGeometry::REACHER;
    let (l1, l2, cap) = (g.l1() as f64, g.l2() as f64, g.radius() as f64);
    let mut r = ControlRng::seed_from_u64(5);
    let (mut accepted, mut tight, mut clear_by_tol, mut clear_accepted) = (0, 0, 0, 0);
    for case in 0..3_000 {
        let delta = u(&mut r, 0.0, 0.01);
        let qa = [u(&mut r, -3.0, 3.0), u(&mut r, -2.5, 2.5)];
        let qb = [qa[0] + u(&mut r, -0.4, 0.4), qa[1] + u(&mut r, -0.4, 0.4)];
        let c = [u(&mut r, -0.25, 0.25), u(&mut r, -0.25, 0.25)];
        let p = [c[0] as f64, c[1] as f64];
        // The exact distance of the centre to the arm along the motion.
        let dist = |t: f64| {
            let q = [qa[0] as f64 + t * (qb[0] - qa[0]) as f64, qa[1] as f64 + t * (qb[1] - qa[1]) as f64];
            let e = [l1 * q[0].cos(), l1 * q[0].sin()];
            let tip = [e[0] + l2 * (q[0] + q[1]).cos(), e[1] + l2 * (q[0] + q[1]).sin()];
            seg([0.0; 2], e, p).min(seg(e, tip, p))
        };
        let n = 4_000;
        let (mut m, mut at) = (f64::INFINITY, 0.0);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            if dist(t) < m {
                (m, at) = (dist(t), t);
            }
        }
        for k in 0..=400 {
            m = m.min(dist((at + (k as f64 / 200.0 - 1.0) / n as f64).clamp(0.0, 1.0)));
        }
        let eps = 10f64.powf(u(&mut r, -9.0, -3.0) as f64) * if case % 2 == 0 { 1.0 } else { -1.0 };
        let rad = (m - cap - delta as f64 - eps) as f32;
        let Ok(o) = Obstacle::new(c, rad) else { continue };
        let obs = [o];
        let min = m - rad as f64 - cap;
        let start = ArmState { q: qa, qd: [0.0; 2] };
        let f = SafetyFilter::new(
            g,
            &obs,
            BoundaryLayer::new(delta).unwrap(),
            SweepConfig { max_checks: 1 << 20, ..SweepConfig::ROUND },
        )
        .unwrap();
        if !(f.clearance(qa) >= delta + f.slack()) {
            continue;
        }
        let safe = f.check(&start, &[ArmState { q: qb, qd: [0.0; 2] }]).safe;
        if safe {
            accepted += 1;
            tight += u32::from(min < delta as f64 + 1e-5);
            assert!(min >= delta as f64 - f.slack() as f64, "case {case}: accepted at {min} < δ {delta}");
        }
        if min >= delta as f64 + 1.1e-3 {
            clear_by_tol += 1;
            clear_accepted += u32::from(safe);
        }
    }
    assert!(accepted > 300 && tight > 30, "fixture: {accepted} accepted, {tight} within 0.01 mm of δ");
    assert_eq!(clear_accepted, clear_by_tol, "clear by the tolerance but refused");
}

/// The box bound against a dense grid of the box, and the motion bound against dense
/// samples of the curve: never above the clearance they bound.
#[test]
fn the_second_order_bounds_are_lower_bounds() {
    let mut r = ControlRng::seed_from_u64(3);
    let (mut boxes, mut pieces, mut tight) = (0, 0, 0);
    for _ in 0..4_000 {
        let (obs, n) = scene(&mut r);
        let f = filter(&obs[..n]);
        let c = [u(&mut r, -3.0, 3.0), u(&mut r, -3.0, 3.0)];
        let half = [u(&mut r, 0.0, 0.3), u(&mut r, 0.0, 0.3)];
        let lo = f.cell_lower(&f.jet(c).1, half);
        let mut min = f32::INFINITY;
        for a in 0..=40 {
            for b in 0..=40 {
                let q = [c[0] + half[0] * (a as f32 / 20.0 - 1.0), c[1] + half[1] * (b as f32 / 20.0 - 1.0)];
                min = min.min(f.clearance(q));
            }
        }
        assert!(lo <= min + 1e-6, "box {c:?} ± {half:?}: bound {lo} > {min}");
        boxes += 1;
        // A motion with curvature, and a piece of it.
        let qa = c;
        let dq = [u(&mut r, -0.6, 0.6), u(&mut r, -0.6, 0.6)];
        let kappa = [u(&mut r, -0.1, 0.1), u(&mut r, -0.1, 0.1)];
        let m = Motion { qa, dq, kappa, margin: 0.0 };
        let (ua, ub) = {
            let (x, y) = (u(&mut r, 0.0, 1.0), u(&mut r, 0.0, 1.0));
            if x < y { (x, y) } else { (y, x) }
        };
        if ub - ua < 1e-3 {
            continue;
        }
        let iv = Interval { ua, ca: 0.0, ra: 0.0, ub, cb: 0.0, rb: 0.0, depth: 0 };
        let b = f.geometry.sweep_bound(m.length(ua, ub));
        let (lo, at) = f.piece_lower(&m, &iv, &(f.jet(m.at(ua)).1, f.jet(m.at(ub)).1), b);
        let mut min = f32::INFINITY;
        for i in 0..=2000 {
            min = min.min(f.clearance(m.at(ua + (ub - ua) * i as f32 / 2000.0)));
        }
        assert!(lo <= min + 1e-6, "motion {m:?} on [{ua}, {ub}]: bound {lo} > {min}");
        assert!((ua..=ub).contains(&at) || lo.is_nan());
        tight += u32::from(min - lo < 0.1 * b);
        pieces += 1;
    }
    // And it is tight where it matters: mostly far closer than the Lipschitz bound.
    assert!(boxes == 4_000 && pieces > 3_000 && tight > pieces / 2, "{boxes} {pieces} {tight}");
}
