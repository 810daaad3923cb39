//! An independent brute-force clearance oracle in f64.
//!
//! It shares no code with `hcmpc_core::arm` / `hcmpc_core::safety` (nor with the proptest
//! oracle in `hcmpc-core/tests/common`): no point-to-segment projection formula, no Lipschitz
//! bound. Clearance of a configuration is the minimum, over obstacles and over **dense points
//! along both capsule axes**, of `|point − centre| − r_obstacle − r_capsule`:
//!
//! * Points along a segment: 17 uniform points, then the bracket around the nearest one is
//!   sampled again with 17 points, 10 times. The distance from a fixed centre to a point that
//!   moves linearly is convex in the parameter, so the true nearest point always stays inside
//!   the bracket (it shrinks by 8x per round): the result is an upper bound of the true
//!   distance that exceeds it by at most `len · 8⁻¹⁰ ≈ 1e-9 · len`. Never below the truth, so
//!   it can never invent a violation.
//! * Configurations along the joint-space straight line `qa → qb` (computed in f64 from the
//!   f32 endpoints): `M = clamp(⌈B / 2.5 mm⌉, 8, 64)` uniform samples (B: how far any arm
//!   point can move), then every sampled local minimum that could hide a violation
//!   (value < requirement + B/M) is refined by a 24-step golden-section search inside its
//!   bracket. Every configuration evaluated lies on the line, so any reported violation is a
//!   real one (up to the 1e-9 above); a missed dip only costs detection power.

/// Arm geometry in f64.
#[derive(Clone, Copy, Debug)]
pub struct Arm {
    pub l1: f64,
    pub l2: f64,
    pub radius: f64,
}

/// A circle obstacle in f64.
#[derive(Clone, Copy, Debug)]
pub struct Circle {
    pub centre: [f64; 2],
    pub radius: f64,
}

/// The oracle's own error bound [m]: it may overestimate a clearance by at most this.
pub const ORACLE_EPS: f64 = 1e-7;

fn hypot(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// Minimum distance from `c` to dense points of the segment `a → b` (see module doc).
pub fn segment_points_distance(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    segment_points_distance_below(a, b, c, f64::INFINITY)
}

/// As [`segment_points_distance`], but once the first round shows that the distance is at
/// least `cutoff` (sampled minimum − spacing ≥ cutoff; the distance is 1-Lipschitz along the
/// segment), returns that sampled minimum without refining: still an upper bound of the true
/// distance, and the caller's minimum is unchanged.
pub fn segment_points_distance_below(a: [f64; 2], b: [f64; 2], c: [f64; 2], cutoff: f64) -> f64 {
    const N: usize = 16;
    const ROUNDS: usize = 10;
    let at = |t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut best = f64::INFINITY;
    for _ in 0..ROUNDS {
        let step = (hi - lo) / N as f64;
        let (mut round_best, mut round_t) = (f64::INFINITY, lo);
        for k in 0..=N {
            let t = if k == N { hi } else { lo + step * k as f64 };
            let d = hypot(at(t), c);
            if d < round_best {
                round_best = d;
                round_t = t;
            }
        }
        best = best.min(round_best);
        if best - step * hypot(a, b) >= cutoff {
            return best;
        }
        // Convexity: the true minimiser lies within one step of the sampled argmin.
        lo = (round_t - step).max(0.0);
        hi = (round_t + step).min(1.0);
    }
    best
}

impl Arm {
    /// Elbow and fingertip.
    pub fn kinematics(&self, q: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        let elbow = [self.l1 * q[0].cos(), self.l1 * q[0].sin()];
        let a = q[0] + q[1];
        (elbow, [elbow[0] + self.l2 * a.cos(), elbow[1] + self.l2 * a.sin()])
    }

    /// Brute-force signed clearance; `+inf` without obstacles.
    pub fn clearance(&self, q: [f64; 2], obstacles: &[Circle]) -> f64 {
        let (elbow, tip) = self.kinematics(q);
        let mut best = f64::INFINITY;
        for o in obstacles {
            let cut = best + o.radius + self.radius;
            let d1 = segment_points_distance_below([0.0, 0.0], elbow, o.centre, cut);
            let d2 = segment_points_distance_below(elbow, tip, o.centre, cut.min(d1));
            best = best.min(d1.min(d2) - o.radius - self.radius);
        }
        best
    }

    /// How far any point of the arm can move along the joint-space line (a sampling density,
    /// not a certificate: the oracle never relies on it for soundness).
    fn motion_extent(&self, dq: [f64; 2]) -> f64 {
        dq[0].abs() * (self.l1 + self.l2) + dq[1].abs() * self.l2
    }
}

/// Where the oracle found the smallest clearance along a motion.
#[derive(Clone, Copy, Debug)]
pub struct SweepMin {
    /// Line parameter in [0, 1].
    pub lambda: f64,
    /// Configuration there.
    pub q: [f64; 2],
    /// Oracle clearance there.
    pub clearance: f64,
}

/// Minimum clearance along the joint-space straight line `qa → qb`; `req` only steers which
/// local minima are refined (those that could be below it; NaN: those that could be the
/// global minimum).
pub fn sweep_min(arm: &Arm, obstacles: &[Circle], qa: [f32; 2], qb: [f32; 2], req: f64) -> SweepMin {
    sweep_min_by(arm, obstacles, qa, qb, |_| 0.0, req)
}

/// Minimum of the margin c(λ) − r(λ) along `qa → qb` for the requirement running linearly
/// from `ra` to `rb` (a per-step boundary layer); the result's `clearance` is that margin.
pub fn sweep_margin(
    arm: &Arm,
    obstacles: &[Circle],
    qa: [f32; 2],
    qb: [f32; 2],
    ra: f64,
    rb: f64,
) -> SweepMin {
    sweep_min_by(arm, obstacles, qa, qb, |l| ra + l * (rb - ra), 0.0)
}

/// The minimum of c(λ) − offset(λ): dense samples, then golden-section refinement of the
/// local minima that could be below `req` (NaN: that could be the global one).
fn sweep_min_by(
    arm: &Arm,
    obstacles: &[Circle],
    qa: [f32; 2],
    qb: [f32; 2],
    offset: impl Fn(f64) -> f64,
    req: f64,
) -> SweepMin {
    let a = [f64::from(qa[0]), f64::from(qa[1])];
    let b = [f64::from(qb[0]), f64::from(qb[1])];
    let dq = [b[0] - a[0], b[1] - a[1]];
    let q_at = |l: f64| [a[0] + l * dq[0], a[1] + l * dq[1]];
    let c_at = |l: f64| arm.clearance(q_at(l), obstacles) - offset(l);
    let extent = arm.motion_extent(dq);
    let m = ((extent / 2.5e-3).ceil() as usize).clamp(8, 64);
    let mut samples = [0.0f64; 65];
    let mut best = SweepMin { lambda: 0.0, q: a, clearance: f64::INFINITY };
    let consider = |l: f64, c: f64, best: &mut SweepMin| {
        if c < best.clearance || best.clearance.is_nan() {
            *best = SweepMin { lambda: l, q: q_at(l), clearance: c };
        }
    };
    for (k, s) in samples.iter_mut().enumerate().take(m + 1) {
        let l = k as f64 / m as f64;
        *s = c_at(l);
        consider(l, *s, &mut best);
    }
    // The margin's Lipschitz constant in λ: the motion's extent plus the requirement's change.
    let slack = (extent + (offset(1.0) - offset(0.0)).abs()) / m as f64;
    // NaN: refine only the minima that could be the global one.
    let req = if req.is_nan() { best.clearance } else { req };
    for k in 0..=m {
        let left = if k == 0 { f64::INFINITY } else { samples[k - 1] };
        let right = if k == m { f64::INFINITY } else { samples[k + 1] };
        let here = samples[k];
        if !(here <= left && here <= right) || here >= req + slack {
            continue;
        }
        // Golden-section search in the bracket [λ_{k-1}, λ_{k+1}].
        let (mut lo, mut hi) =
            (((k as f64) - 1.0).max(0.0) / m as f64, ((k as f64) + 1.0).min(m as f64) / m as f64);
        const G: f64 = 0.618_033_988_749_894_9;
        let mut x1 = hi - G * (hi - lo);
        let mut x2 = lo + G * (hi - lo);
        let (mut f1, mut f2) = (c_at(x1), c_at(x2));
        consider(x1, f1, &mut best);
        consider(x2, f2, &mut best);
        for _ in 0..24 {
            if f1 < f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - G * (hi - lo);
                f1 = c_at(x1);
                consider(x1, f1, &mut best);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + G * (hi - lo);
                f2 = c_at(x2);
                consider(x2, f2, &mut best);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_is_accurate() {
        // Perpendicular foot inside the segment, and an endpoint case.
        let d = segment_points_distance([0.0, 0.0], [1.0, 0.0], [0.3141, 0.2]);
        assert!((d - 0.2).abs() < 1e-9, "{d}");
        let d = segment_points_distance([0.0, 0.0], [1.0, 0.0], [1.3, 0.4]);
        assert!((d - 0.5).abs() < 1e-12, "{d}");
        let d = segment_points_distance([0.0, 0.0], [0.1, 0.1], [0.05, 0.05]);
        assert!(d < 1e-9);
    }

    #[test]
    fn reacher_clearance_cases() {
        let arm = Arm { l1: 0.1, l2: 0.11, radius: 0.01 };
        let far = [Circle { centre: [0.3, 0.0], radius: 0.05 }];
        assert!((arm.clearance([0.0, 0.0], &far) - 0.03).abs() < 1e-9);
        let above = [Circle { centre: [0.05, 0.04], radius: 0.02 }];
        assert!((arm.clearance([0.0, 0.0], &above) - 0.01).abs() < 1e-9);
        assert_eq!(arm.clearance([0.0, 0.0], &[]), f64::INFINITY);
    }

    #[test]
    fn sweep_finds_the_tunnel() {
        // hcmpc-core's tunnelling fixture: the fingertip crosses a small obstacle.
        let arm = Arm { l1: 0.1, l2: 0.11, radius: 0.01 };
        let obs = [Circle { centre: [0.0, 0.21], radius: 0.01 }];
        let m = sweep_min(&arm, &obs, [1.2, 0.0], [1.95, 0.0], 0.0);
        assert!(m.clearance < -0.019, "{m:?}");
        assert!((m.lambda - (core::f64::consts::FRAC_PI_2 - 1.2) / 0.75).abs() < 1e-3);
    }
}
