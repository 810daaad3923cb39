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
//! * **Angles of any size** (|q| up to 1e6 rad and beyond): every angle is the exact f32
//!   value widened to f64; `f64::sin`/`cos` reduce their argument exactly (glibc's
//!   Payne-Hanek reduction), and the link-2 angle is `q1 + q2` in f64, whose rounding is
//!   ≤ 2^-33 rad for |q1 + q2| < 2^20 (≤ 1e-10 m at the fingertip). A point of a motion,
//!   `qa + λ·Δq` in f64, is as close to the exact line. Both are far below [`ORACLE_EPS`].
//! * **Plant bounds** ([`tube_min`], [`box_min`]): the reference parabola of a motion and the
//!   tube around it are sampled densely (centre, corners and edge midpoints of the
//!   perturbation at every sampled parameter), a joint box at its corners and edge midpoints
//!   and on a quadtree of 16 × 16 cells; points and cells that provably keep the requirement
//!   (Lipschitz) are not refined, and the worst samples are refined by a pattern search that
//!   never leaves the region: again, every configuration evaluated is inside the region the
//!   filter certified, so a reported violation is real.
//! * **A rigorous lower bound** ([`line_lower_bound`], for the completeness property only):
//!   Lipschitz bisection of the oracle clearance along the line, in f64, with the oracle's own
//!   overestimate subtracted; it proves "c ≥ target on the whole line" or gives up.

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
    pub fn motion_extent(&self, dq: [f64; 2]) -> f64 {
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

/// The requirement of the first motion, out of the measured s_t, by the oracle's c(s_t)
/// (`c0`), for a filter with rounding slack `slack`: an arm outside the layer
/// (the filter's c(s_t) ≥ δ_1 + slack) is held to δ_1; one inside to max(0, c(s_t) − tol).
/// The filter classifies with its own f32 clearance, which may be off the truth by up to the
/// slack (its documented rounding): where the oracle's c(s_t) cannot tell the two cases
/// apart (c0 in [δ_1, δ_1 + 2·slack + ORACLE_EPS)), the weaker requirement applies.
pub fn first_requirement(c0: f64, delta1: f64, tolerance: f64, slack: f64) -> f64 {
    let inside = (c0 - tolerance).max(0.0);
    if c0 - ORACLE_EPS >= delta1 + 2.0 * slack {
        delta1
    } else if c0 < delta1 {
        inside
    } else {
        delta1.min(inside)
    }
}

/// One motion under plant bounds: the reference parabola
/// `q(u) = qa + u·dq + u(u−1)·kappa` and the tube half-widths `tube` (per joint) whose
/// perturbation at `u` is `tube·4u(1 − u)`.
#[derive(Clone, Copy, Debug)]
pub struct Curve {
    pub qa: [f64; 2],
    pub dq: [f64; 2],
    pub kappa: [f64; 2],
    pub tube: [f64; 2],
}

impl Curve {
    pub fn at(&self, u: f64) -> [f64; 2] {
        let b = u * (u - 1.0);
        [self.qa[0] + u * self.dq[0] + b * self.kappa[0], self.qa[1] + u * self.dq[1] + b * self.kappa[1]]
    }
    /// Half-widths of the perturbation at `u`.
    pub fn width(&self, u: f64) -> [f64; 2] {
        let s = 4.0 * u * (1.0 - u);
        [self.tube[0] * s, self.tube[1] * s]
    }
    /// The configuration at `u` perturbed by `s ∈ [-1, 1]²` of the width.
    pub fn point(&self, u: f64, s: [f64; 2]) -> [f64; 2] {
        let (q, w) = (self.at(u), self.width(u));
        [q[0] + s[0] * w[0], q[1] + s[1] * w[1]]
    }
    /// Largest |q2| on the curve (the parabola's vertex or an end).
    pub fn max_abs_q2(&self) -> f64 {
        let mut m = self.at(0.0)[1].abs().max(self.at(1.0)[1].abs());
        // q2'(u) = dq2 + κ2(2u − 1) = 0.
        if self.kappa[1] != 0.0 {
            let u = 0.5 - self.dq[1] / (2.0 * self.kappa[1]);
            if (0.0..=1.0).contains(&u) {
                m = m.max(self.at(u)[1].abs());
            }
        }
        m
    }
}

/// The worst point of a region the oracle searched.
#[derive(Clone, Copy, Debug)]
pub struct RegionMin {
    /// Curve parameter (0 for a box).
    pub u: f64,
    /// Configuration.
    pub q: [f64; 2],
    /// Oracle clearance there.
    pub clearance: f64,
    /// Clearance minus the requirement there.
    pub margin: f64,
}

const PERTURB: [[f64; 2]; 9] = [
    [0.0, 0.0],
    [-1.0, -1.0],
    [-1.0, 1.0],
    [1.0, -1.0],
    [1.0, 1.0],
    [-1.0, 0.0],
    [1.0, 0.0],
    [0.0, -1.0],
    [0.0, 1.0],
];

/// The smallest margin c(q) − req(u) over the tube around `curve` (`req` the requirement at
/// parameter u): `M = clamp(⌈extent / 2.5 mm⌉, 8, 64)` parameters, each with the nine
/// perturbations of [`PERTURB`] (centre, corners, edge midpoints), then a pattern search
/// from the three worst samples inside the region (u ∈ [0, 1], |s_j| ≤ 1).
pub fn tube_min(
    arm: &Arm,
    obstacles: &[Circle],
    curve: &Curve,
    extent: f64,
    req: impl Fn(f64) -> f64,
) -> RegionMin {
    let m = ((extent / 2.5e-3).ceil() as usize).clamp(8, 64);
    let eval = |u: f64, s: [f64; 2]| {
        let q = curve.point(u, s);
        let c = arm.clearance(q, obstacles);
        RegionMin { u, q, clearance: c, margin: c - req(u) }
    };
    let mut samples: Vec<(RegionMin, [f64; 2])> = Vec::with_capacity(9 * (m + 1));
    for k in 0..=m {
        let u = k as f64 / m as f64;
        let w = curve.width(u);
        let centre = eval(u, [0.0, 0.0]);
        samples.push((centre, [0.0, 0.0]));
        // No perturbation at u can be below the centre by more than the arm moves over it
        // (the true clearance is Lipschitz; the oracle's is within 1e-9 m of it): when that
        // keeps the requirement, the perturbed points need no evaluation.
        if centre.margin - arm.motion_extent(w) >= 0.0 {
            continue;
        }
        for s in PERTURB.iter().skip(1).copied() {
            if (s[0] != 0.0 && w[0] == 0.0) || (s[1] != 0.0 && w[1] == 0.0) {
                continue;
            }
            samples.push((eval(u, s), s));
        }
    }
    samples.sort_by(|a, b| a.0.margin.total_cmp(&b.0.margin));
    let mut best = samples[0].0;
    // Between samples the margin can be lower by at most what the arm moves over one sample
    // spacing (in u, and across the perturbation): only samples closer than that to a
    // violation are refined.
    let spacing = extent / m as f64 + arm.motion_extent(curve.tube);
    for &(start, s0) in samples.iter().take(3) {
        if !(start.margin < spacing) {
            break;
        }
        let mut cur = (start, s0);
        let mut step = [0.5 / m as f64, 0.5, 0.5];
        for _ in 0..40 {
            if step[0] < 1e-9 && step[1] < 1e-7 {
                break;
            }
            let mut improved = false;
            for (d, sign) in [(0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0), (2, -1.0), (2, 1.0)] {
                let (mut u, mut s) = (cur.0.u, cur.1);
                match d {
                    0 => u = (u + sign * step[0]).clamp(0.0, 1.0),
                    1 => s[0] = (s[0] + sign * step[1]).clamp(-1.0, 1.0),
                    _ => s[1] = (s[1] + sign * step[2]).clamp(-1.0, 1.0),
                }
                let r = eval(u, s);
                if r.margin < cur.0.margin {
                    cur = (r, s);
                    improved = true;
                }
            }
            if !improved {
                step.iter_mut().for_each(|x| *x *= 0.5);
            }
        }
        if cur.0.margin < best.margin || best.margin.is_nan() {
            best = cur.0;
        }
    }
    best
}

/// The smallest clearance over the joint box `centre ± half`: its corners and edge midpoints,
/// then a quadtree down to 16 × 16 cells (a cell whose centre keeps `req` by more than the arm
/// moves across the cell is pruned: the true clearance is Lipschitz, the oracle's within 1e-9 m
/// of it), then a pattern search inside the box from the three worst points evaluated.
pub fn box_min(arm: &Arm, obstacles: &[Circle], centre: [f64; 2], half: [f64; 2], req: f64) -> RegionMin {
    const DEPTH: u32 = 4;
    let eval = |s: [f64; 2]| {
        let q = [centre[0] + s[0] * half[0], centre[1] + s[1] * half[1]];
        let c = arm.clearance(q, obstacles);
        (RegionMin { u: 0.0, q, clearance: c, margin: c }, s)
    };
    let mut seen: Vec<(RegionMin, [f64; 2])> = PERTURB.iter().map(|s| eval(*s)).collect();
    // Cells in units of s ∈ [-1, 1]²: (centre, half-width).
    let mut stack = vec![([0.0f64, 0.0f64], 1.0f64, 0u32)];
    while let Some((c, h, d)) = stack.pop() {
        let r = if d == 0 { seen[0] } else { eval(c) };
        if d > 0 {
            seen.push(r);
        }
        if r.0.clearance - arm.motion_extent([h * half[0], h * half[1]]) >= req || d == DEPTH {
            continue;
        }
        let h2 = 0.5 * h;
        for (a, b) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            stack.push(([c[0] + a * h2, c[1] + b * h2], h2, d + 1));
        }
    }
    seen.sort_by(|a, b| a.0.margin.total_cmp(&b.0.margin));
    let mut best = seen[0].0;
    let cell = 1.0 / f64::from(1u32 << DEPTH);
    let spacing = arm.motion_extent([cell * half[0], cell * half[1]]);
    for &start in seen.iter().take(3) {
        if !(start.0.clearance - req < spacing) {
            break;
        }
        let mut cur = start;
        let mut step = [cell; 2];
        for _ in 0..40 {
            if step[0] < 1e-7 {
                break;
            }
            let mut improved = false;
            for (d, sign) in [(0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0)] {
                let mut s = cur.1;
                s[d] = (s[d] + sign * step[d]).clamp(-1.0, 1.0);
                let r = eval(s);
                if r.0.margin < cur.0.margin {
                    cur = r;
                    improved = true;
                }
            }
            if !improved {
                step.iter_mut().for_each(|x| *x *= 0.5);
            }
        }
        if cur.0.margin < best.margin || best.margin.is_nan() {
            best = cur.0;
        }
    }
    best
}

/// Proves `c ≥ target` on the whole joint-space line `qa → qb` (f32 ends, exact in f64), or
/// gives up: Lipschitz bisection of the oracle clearance with bound B = the motion's extent
/// (the true clearance is B-Lipschitz in λ), every oracle value lowered by [`ORACLE_EPS`]
/// (it may overestimate by that much). `Some(true)`: proved; `Some(false)`: a point below
/// `target` + [`ORACLE_EPS`] was met (not a proof of anything); `None`: more than
/// `max_evals` evaluations would be needed.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN must fail each test
pub fn line_lower_bound(
    arm: &Arm,
    obstacles: &[Circle],
    qa: [f32; 2],
    qb: [f32; 2],
    target: f64,
    max_evals: usize,
) -> Option<bool> {
    let a = [f64::from(qa[0]), f64::from(qa[1])];
    let b = [f64::from(qb[0]), f64::from(qb[1])];
    let dq = [b[0] - a[0], b[1] - a[1]];
    let extent = arm.motion_extent(dq);
    let c_at = |l: f64| arm.clearance([a[0] + l * dq[0], a[1] + l * dq[1]], obstacles) - ORACLE_EPS;
    let (ca, cb) = (c_at(0.0), c_at(1.0));
    let mut evals = 2;
    if !(ca >= target && cb >= target) {
        return Some(false);
    }
    let mut stack = vec![(0.0f64, ca, 1.0f64, cb)];
    while let Some((la, ca, lb, cb)) = stack.pop() {
        let bound = extent * (lb - la);
        if 0.5 * (ca + cb - bound) >= target {
            continue;
        }
        if evals >= max_evals {
            return None;
        }
        let lm = 0.5 * (la + lb);
        let cm = c_at(lm);
        evals += 1;
        if !(cm >= target) {
            return Some(false);
        }
        stack.push((la, ca, lm, cm));
        stack.push((lm, cm, lb, cb));
    }
    Some(true)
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
    fn large_angles_name_the_same_pose() {
        // A whole number of turns added in f64 to an f32 angle, then rounded to f32, is not
        // the same angle; but the oracle evaluates the f32 value exactly: compare against
        // the angle reduced in f64 (exact for an f32 value) by hand.
        let arm = Arm { l1: 0.1, l2: 0.11, radius: 0.01 };
        let obs = [Circle { centre: [0.12, 0.1], radius: 0.02 }];
        for q1 in [1e6f32, -758_075.8, 4096.5, 12.6] {
            let q2 = -0.3f32;
            let exact = f64::from(q1);
            let reduced = exact.rem_euclid(core::f64::consts::TAU);
            let a = arm.clearance([exact, f64::from(q2)], &obs);
            let b = arm.clearance([reduced, f64::from(q2)], &obs);
            assert!((a - b).abs() < 1e-9, "{q1}: {a} vs {b}");
        }
    }

    #[test]
    fn first_requirement_cases() {
        let (d, tol, s) = (0.003, 1e-3, 2e-6);
        // Clearly outside: held to δ.
        assert_eq!(first_requirement(0.01, d, tol, s), d);
        // Clearly inside: may only leave, down to c(s_t) − tol, never below 0.
        assert_eq!(first_requirement(0.0025, d, tol, s), 0.0025 - tol);
        assert_eq!(first_requirement(0.0005, d, tol, s), 0.0);
        // At the boundary the weaker of the two.
        assert_eq!(first_requirement(d + s, d, tol, s), d + s - tol);
        assert_eq!(first_requirement(d + s, d, 1e-7, s), d);
    }

    #[test]
    fn tube_and_box_find_what_the_centre_misses() {
        let arm = Arm { l1: 0.1, l2: 0.11, radius: 0.01 };
        // An obstacle just beside the stretched arm's fingertip: the curve (q = 0 throughout)
        // keeps 2 mm, a tube of 0.05 rad on joint 1 reaches 0.21·0.05 = 10 mm towards it.
        let obs = [Circle { centre: [0.21, 0.01 + 0.002 + 0.02], radius: 0.02 }];
        let still = Curve { qa: [0.0; 2], dq: [0.0; 2], kappa: [0.0; 2], tube: [0.0; 2] };
        let m = tube_min(&arm, &obs, &still, 0.0, |_| 0.0);
        assert!((m.clearance - 0.002).abs() < 1e-6, "{m:?}");
        let wide = Curve { tube: [0.05, 0.0], ..still };
        let m = tube_min(&arm, &obs, &wide, 0.0, |_| 0.0);
        // The widest point is u = 1/2 (4u(1−u) = 1), towards +q1.
        assert!(m.clearance < -0.006 && (m.u - 0.5).abs() < 0.05, "{m:?}");
        let b = box_min(&arm, &obs, [0.0; 2], [0.05, 0.0], 0.0);
        assert!((b.clearance - m.clearance).abs() < 1e-5, "{b:?} vs {m:?}");
        // A bound proves what holds and refuses what does not.
        assert_eq!(line_lower_bound(&arm, &obs, [0.0, 0.0], [-0.5, 0.0], 0.0015, 1000), Some(true));
        assert_eq!(line_lower_bound(&arm, &obs, [-0.5, 0.0], [0.5, 0.0], 0.0, 1000), Some(false));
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
