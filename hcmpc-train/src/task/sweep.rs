//! Continuous collision checking within one env step.
//!
//! The joints reach ~40 rad/s, so the fingertip can cross a 2 cm obstacle between two 0.02 s
//! samples. The motion between consecutive RK4 steps is taken as the cubic Hermite curve
//! through their angles and velocities, and the minimum clearance over it is found by
//! branch and bound: clearance is 1-Lipschitz in the position of the arm's points, and
//! [`ArmGeometry::motion_bound`] bounds how far they move over a parameter interval, so an
//! interval is split until it cannot hide a clearance more than `tol + REL_SLACK * c` below
//! the best sample `c`. Near an obstacle that means checks no more than `tol` of arm motion
//! apart; far from one, a few checks suffice (nobody needs 0.1 mm accuracy on a 10 cm
//! clearance). So the result `c` is at most `tol + REL_SLACK * max(c, 0)` above the exact
//! minimum over the curve and never below it: a penetration deeper than `tol` is never
//! missed, and whether the arm entered a δ layer is decided to within `tol + REL_SLACK δ`.

use super::geometry::{ArmGeometry, Obstacle};
use crate::sim::{Arm, ArmState};

/// Relative accuracy granted to large clearances.
pub const REL_SLACK: f64 = 0.05;

/// Hard stop on subdivision (2^-40 of an RK4 step is far below any useful tolerance).
const MAX_DEPTH: u32 = 40;

/// Cubic Hermite interpolant of the joint angles over one RK4 step, in `s in [0, 1]`.
struct Hermite {
    q0: [f64; 2],
    m0: [f64; 2],
    q1: [f64; 2],
    m1: [f64; 2],
}

impl Hermite {
    fn new(a: &ArmState, b: &ArmState, h: f64) -> Self {
        Self { q0: a.q, m0: [h * a.qd[0], h * a.qd[1]], q1: b.q, m1: [h * b.qd[0], h * b.qd[1]] }
    }

    fn at(&self, s: f64) -> [f64; 2] {
        let s2 = s * s;
        let s3 = s2 * s;
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        std::array::from_fn(|i| h00 * self.q0[i] + h10 * self.m0[i] + h01 * self.q1[i] + h11 * self.m1[i])
    }

    /// max over `[sa, sb]` of `|dq_i/ds|` (a quadratic in `s`) for each joint.
    fn max_rate(&self, sa: f64, sb: f64) -> [f64; 2] {
        std::array::from_fn(|i| {
            let (q0, m0, q1, m1) = (self.q0[i], self.m0[i], self.q1[i], self.m1[i]);
            let a = 6.0 * q0 + 3.0 * m0 - 6.0 * q1 + 3.0 * m1;
            let b = -6.0 * q0 - 4.0 * m0 + 6.0 * q1 - 2.0 * m1;
            let c = m0;
            let f = |s: f64| (a * s * s + b * s + c).abs();
            let mut m = f(sa).max(f(sb));
            if a != 0.0 {
                let v = -b / (2.0 * a);
                if v > sa && v < sb {
                    m = m.max(f(v));
                }
            }
            m
        })
    }
}

/// Minimum clearance over the motion through `states` (the state before the step followed by
/// the state after each RK4 step of length `h`), to within `tol` metres.
pub fn min_clearance(
    geo: &ArmGeometry,
    obstacles: &[Obstacle],
    states: &[ArmState],
    h: f64,
    tol: f64,
) -> f64 {
    worst_pose(geo, obstacles, states, h, tol).0
}

/// Like [`min_clearance`], also returning the configuration where it occurs.
pub fn worst_pose(
    geo: &ArmGeometry,
    obstacles: &[Obstacle],
    states: &[ArmState],
    h: f64,
    tol: f64,
) -> (f64, [f64; 2]) {
    let Some(first) = states.first() else {
        return (f64::INFINITY, [0.0; 2]);
    };
    if obstacles.is_empty() {
        return (f64::INFINITY, first.q);
    }
    let mut ca = geo.clearance(first.q, obstacles);
    let mut best = Best { c: ca, q: first.q };
    for w in states.windows(2) {
        let seg = Hermite::new(&w[0], &w[1], h);
        let cb = geo.clearance(w[1].q, obstacles);
        best.offer(cb, w[1].q);
        refine(geo, obstacles, &seg, (0.0, ca), (1.0, cb), &mut best, tol, 0);
        ca = cb;
    }
    (best.c, best.q)
}

/// Clearance over one env step from `start` under `action`, re-simulated with its substeps.
pub fn step_clearance(
    arm: &Arm,
    geo: &ArmGeometry,
    obstacles: &[Obstacle],
    start: ArmState,
    action: [f64; 2],
    tol: f64,
) -> (f64, [f64; 2]) {
    let mut s = start;
    let mut subs = Vec::with_capacity(arm.params().frame_skip);
    arm.step_recording(&mut s, action, &mut subs);
    subs.insert(0, start);
    worst_pose(geo, obstacles, &subs, arm.params().timestep, tol)
}

struct Best {
    c: f64,
    q: [f64; 2],
}

impl Best {
    fn offer(&mut self, c: f64, q: [f64; 2]) {
        if c < self.c {
            *self = Best { c, q };
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn refine(
    geo: &ArmGeometry,
    obstacles: &[Obstacle],
    seg: &Hermite,
    (sa, ca): (f64, f64),
    (sb, cb): (f64, f64),
    best: &mut Best,
    tol: f64,
    depth: u32,
) {
    let rate = seg.max_rate(sa, sb);
    let w = geo.motion_bound(rate[0], rate[1]) * (sb - sa);
    // Lowest clearance anywhere in the interval, given both ends and the motion bound.
    let lower = 0.5 * (ca + cb - w);
    let slack = tol + REL_SLACK * best.c.max(0.0);
    if lower > best.c - slack || lower.is_nan() || w <= tol || depth >= MAX_DEPTH {
        return;
    }
    let sm = 0.5 * (sa + sb);
    let qm = seg.at(sm);
    let cm = geo.clearance(qm, obstacles);
    best.offer(cm, qm);
    refine(geo, obstacles, seg, (sa, ca), (sm, cm), best, tol, depth + 1);
    refine(geo, obstacles, seg, (sm, cm), (sb, cb), best, tol, depth + 1);
}
