//! The bound of second order: distances and their gradients at a configuration.

use super::*;

// ---------------------------------------------------------------------------------------------
// The bound of second order (`SweepConfig::second_order`).
//
// In the frame of one link, an obstacle's centre p moves along a curve y as the joints move,
// and its distance to the link's segment, fixed in that frame, is a convex function D of y
// with |∇D| = 1. Convexity gives D(y) ≥ D(y₀) + ∇D(y₀)·(y − y₀), and y − y₀ is its first-order
// change plus a remainder of at most Y/2 times the squared step, Y bounding |y''| along it. So
// from one evaluation of every link–obstacle distance and its joint-space gradient (a `Jet`):
// * on a joint box c ± h: d ≥ d(c) − |∂d/∂q₁|·h₁ − |∂d/∂q₂|·h₂ − Y/2 (the Lipschitz bound
//   charges every point the arm's largest speed instead of the rate towards the obstacle);
// * on a motion piece [u_a, u_b], from both ends: d ≥ d_a + d'_a·(u − u_a) − Y/2·(u − u_a)²
//   and d ≥ d_b − d'_b·(u_b − u) − Y/2·(u_b − u)²; the larger of the two parabolas is smallest
//   at an end or where they cross (their difference is linear in u).
// The error of either bound shrinks with the square of the piece, the Lipschitz bound's with
// its width: near the layer it settles with a few evaluations what bisection needs dozens for.
// Y per pair, with joint rates |q'| ≤ r, accelerations |q''| ≤ a along the curve (r = h and
// a = 0 across a box, along the line through it), φ = q₁ + q₂ and the elbow e at l₁:
// link 1, y = R(−q₁)p: |y''| ≤ (a₁ + r₁²)|p|;
// link 2, y = R(−φ)(p − e) = R(−φ)p − l₁R(−q₂)x̂: |y''| ≤ (a_φ + r_φ²)|p| + l₁(a₂ + r₂²).
// Rounding: the distances' is the filter's slack; a gradient's relative error is about
// ε·extent/d (the direction p − x is a difference of coordinates of the scene's size), so
// the allowance charges ε·extent/d_min of the piece's Lipschitz bound, plus 1e-5 of it and
// of the curvature term for the products and sums.

/// Most obstacles [`SweepConfig::second_order`] serves (two link–obstacle pairs each); with
/// more, the filter keeps the Lipschitz bound alone.
pub const MAX_JET_OBSTACLES: usize = 2;
pub(super) const JET_PAIRS: usize = 2 * MAX_JET_OBSTACLES;

/// Every link–obstacle distance at one configuration and its joint-space gradient: pair 2k
/// is link 1 and obstacle k, 2k + 1 link 2.
#[derive(Clone, Copy)]
pub(super) struct Jet {
    pub(super) d: [f32; JET_PAIRS],
    pub(super) g: [[f32; 2]; JET_PAIRS],
}

impl Jet {
    pub(super) const NONE: Self = Self { d: [f32::NAN; JET_PAIRS], g: [[f32::NAN; 2]; JET_PAIRS] };
}

/// A motion piece and, once the Lipschitz bound has left it (or its parent) open, the jets of
/// its ends.
#[derive(Clone, Copy)]
pub(super) struct JetInterval {
    pub(super) iv: Interval,
    pub(super) ends: Option<(Jet, Jet)>,
}

/// A stop-box cell and its centre's jet.
#[derive(Clone, Copy)]
pub(super) struct JetCell {
    pub(super) q: [f32; 2],
    pub(super) c: f32,
    pub(super) half: [f32; 2],
    pub(super) depth: u8,
    pub(super) jet: Option<Jet>,
}

impl<'a> SafetyFilter<'a> {
    #[inline]
    pub(super) fn jets(&self) -> bool {
        self.sweep.second_order && self.obstacles.len() <= MAX_JET_OBSTACLES
    }

    /// The clearance of `q` ([`clearance`](Self::clearance): the same bits) and its jet.
    pub(super) fn jet(&self, q: [f32; 2]) -> (f32, Jet) {
        let (elbow, tip) = self.geometry.kinematics_from(crate::arm::trig(q));
        let mut jet = Jet::NONE;
        let mut best = f32::INFINITY;
        // −∇d·(∂x/∂q): turning q₁ moves a point x of the arm by J·x, q₂ a point of link 2 by
        // J·(x − e) (J a quarter turn), and d = |p − x| falls by their part along p − x.
        let rate = |v: Point, x: Point, d: f32| -(v[1] * x[0] - v[0] * x[1]) / d;
        for (k, o) in self.obstacles.iter().enumerate() {
            let p = o.centre();
            let (d1, t1, v1) = segment_closest([0.0, 0.0], elbow, p);
            let (d2, t2, v2) = segment_closest(elbow, tip, p);
            best = min_nan(best, min_nan(d1, d2) - o.radius() - self.geometry.radius());
            let x1 = [t1 * elbow[0], t1 * elbow[1]];
            let r2 = [t2 * (tip[0] - elbow[0]), t2 * (tip[1] - elbow[1])];
            let x2 = [elbow[0] + r2[0], elbow[1] + r2[1]];
            let pairs = [(d1, [rate(v1, x1, d1), 0.0]), (d2, [rate(v2, x2, d2), rate(v2, r2, d2)])];
            for (i, (d, g)) in pairs.into_iter().enumerate() {
                if let (Some(jd), Some(jg)) = (jet.d.get_mut(2 * k + i), jet.g.get_mut(2 * k + i)) {
                    (*jd, *jg) = (d, g);
                }
            }
        }
        (if q[0].is_finite() && q[1].is_finite() { best } else { f32::NAN }, jet)
    }

    /// |y''| per link (see above) for joint rates `r`, accelerations `a`, obstacle `pn` from
    /// the shoulder.
    #[inline]
    pub(super) fn curvature(&self, r: [f32; 2], a: [f32; 2], pn: f32) -> [f32; 2] {
        let l1 = self.geometry.l1();
        let (rp, ap) = (r[0] + r[1], a[0] + a[1]);
        [(a[0] + r[0] * r[0]) * pn, (ap + rp * rp) * pn + l1 * (a[1] + r[1] * r[1])]
    }

    /// The allowance for f32 rounding in a bound of second order (see above): `b` the
    /// Lipschitz bound of the piece or cell, `y` its curvature term, `dmin` the smallest
    /// link–obstacle distance its jets saw (0 or NaN: nothing is certified on it).
    #[inline]
    pub(super) fn rounding(&self, b: f32, y: f32, dmin: f32) -> f32 {
        let extent = self.slack * (1.0 / FP_SLACK);
        4.0 * f32::EPSILON * extent / dmin * b + 1e-5 * (b + y)
    }

    /// The lower bound of second order of the clearance on the box `half` around a jet's
    /// configuration.
    pub(super) fn cell_lower(&self, jet: &Jet, half: [f32; 2]) -> f32 {
        let mut best = f32::INFINITY;
        let (mut ymax, mut dmin) = (0.0f32, f32::INFINITY);
        for (k, o) in self.obstacles.iter().enumerate() {
            let p = o.centre();
            let y = self.curvature(half, [0.0; 2], crate::lanes::sqrtf(p[0] * p[0] + p[1] * p[1]));
            for (i, yi) in y.into_iter().enumerate() {
                let (Some(&d), Some(&g)) = (jet.d.get(2 * k + i), jet.g.get(2 * k + i)) else {
                    return f32::NAN;
                };
                let lo = d - libm::fabsf(g[0]) * half[0] - libm::fabsf(g[1]) * half[1] - 0.5 * yi;
                best = min_nan(best, lo - o.radius() - self.geometry.radius());
                ymax = max_f(ymax, yi);
                dmin = min_nan(dmin, d);
            }
        }
        best - self.rounding(self.geometry.sweep_bound(half), ymax, dmin)
    }

    /// The lower bound of second order of the clearance along the motion's curve over the
    /// piece, from its ends' jets, and the `u` where the bound is smallest. `b` is the piece's
    /// Lipschitz bound (it bounds |d'|·w, so it scales the rounding allowance).
    pub(super) fn piece_lower(&self, m: &Motion, iv: &Interval, ends: &(Jet, Jet), b: f32) -> (f32, f32) {
        let (ja, jb) = ends;
        let (va, vb) = (m.rate(iv.ua), m.rate(iv.ub));
        let w = iv.ub - iv.ua;
        // q' is linear in u (largest at an end), q'' = 2κ.
        let r =
            [max_f(libm::fabsf(va[0]), libm::fabsf(vb[0])), max_f(libm::fabsf(va[1]), libm::fabsf(vb[1]))];
        let a = [2.0 * libm::fabsf(m.kappa[0]), 2.0 * libm::fabsf(m.kappa[1])];
        let mut best = (f32::INFINITY, 0.5 * w);
        let (mut ymax, mut dmin) = (0.0f32, f32::INFINITY);
        for (k, o) in self.obstacles.iter().enumerate() {
            let p = o.centre();
            let y = self.curvature(r, a, crate::lanes::sqrtf(p[0] * p[0] + p[1] * p[1]));
            for (i, yi) in y.into_iter().enumerate() {
                let j = 2 * k + i;
                let (Some(&da), Some(&ga), Some(&db), Some(&gb)) =
                    (ja.d.get(j), ja.g.get(j), jb.d.get(j), jb.g.get(j))
                else {
                    return (f32::NAN, iv.ua + 0.5 * w);
                };
                dmin = min_nan(dmin, min_nan(da, db));
                let sa = ga[0] * va[0] + ga[1] * va[1];
                let sb = gb[0] * vb[0] + gb[1] * vb[1];
                let (lo, at) = parabola_lower((da, sa), (db, sb), yi, w);
                let c = lo - o.radius() - self.geometry.radius();
                if !(c >= best.0) {
                    // Smaller, or NaN (which stays: nothing is certified on it).
                    best = (c, at);
                }
                if best.0.is_nan() {
                    return (f32::NAN, iv.ua + 0.5 * w);
                }
                ymax = max_f(ymax, yi);
            }
        }
        (best.0 - self.rounding(b, ymax * w * w, dmin), iv.ua + best.1)
    }

    /// [`certify`](Self::certify) with the bound of second order beside the Lipschitz one.
    pub(super) fn certify_jets(&self, m: &Motion, root: Interval, checks: &mut u32) -> bool {
        // Depth-first: at most one pending sibling per level (see `certify`); the pending ones
        // in a stack that costs nothing until a piece is split.
        let mut pending: heapless::Vec<JetInterval, { MAX_DEPTH + 2 }> = heapless::Vec::new();
        let mut cur = JetInterval { iv: root, ends: None };
        loop {
            match self.piece_jets(m, &cur, checks) {
                Some(None) => match pending.pop() {
                    Some(next) => cur = next,
                    None => return true,
                },
                Some(Some((upper, lower))) => {
                    if pending.push(upper).is_err() {
                        return false;
                    }
                    cur = lower;
                }
                None => return false,
            }
        }
    }

    /// One piece of [`certify_jets`](Self::certify_jets): `Some(None)` certified, `None`
    /// rejected, else its upper and lower parts, split where the bound of second order is
    /// smallest (within the middle half), so that a motion that does dip below the
    /// requirement is found at once.
    pub(super) fn piece_jets(
        &self,
        m: &Motion,
        cur: &JetInterval,
        checks: &mut u32,
    ) -> Option<Option<(JetInterval, JetInterval)>> {
        let iv = &cur.iv;
        let b = self.geometry.sweep_bound(m.length(iv.ua, iv.ub));
        let lower = min_nan(min_nan(iv.ca, iv.cb), 0.5 * (iv.ca + iv.cb - b));
        let req = if iv.ra > iv.rb { iv.ra } else { iv.rb };
        let need = req + m.margin_on(iv.ua, iv.ub);
        if lower >= need {
            return Some(None);
        }
        if !(lower.is_finite() && iv.ca >= iv.ra + m.margin_at(iv.ua) && iv.cb >= iv.rb + m.margin_at(iv.ub))
        {
            return None;
        }
        // The ends' jets, once per piece the Lipschitz bound leaves open (a root's: its
        // samples'; a half's come from its parent). Evaluated whatever the budget, which only
        // cuts the sequence short: so a larger budget or a lower requirement (the re-check of
        // a plan's remainder) never refuses what this accepted.
        let (ja, jb) = match cur.ends {
            Some(e) => e,
            None => {
                if self.sweep.max_checks.saturating_sub(*checks) < 2 {
                    return None;
                }
                *checks = checks.saturating_add(2);
                (self.jet(m.at(iv.ua)).1, self.jet(m.at(iv.ub)).1)
            }
        };
        let (so, at) = self.piece_lower(m, iv, &(ja, jb), b);
        if so >= need {
            return Some(None);
        }
        if 0.5 * b <= self.sweep.tolerance
            || iv.depth as usize >= MAX_DEPTH
            || *checks >= self.sweep.max_checks
        {
            return None;
        }
        // Split where the bound is smallest, within the piece's middle half (a NaN `at`
        // keeps the midpoint): a motion that dips below the requirement is found there.
        let q = 0.25 * (iv.ub - iv.ua);
        let um = if at >= iv.ua + q && at <= iv.ub - q {
            at
        } else if at > iv.ub - q {
            iv.ub - q
        } else if at < iv.ua + q {
            iv.ua + q
        } else {
            0.5 * (iv.ua + iv.ub)
        };
        let qm = m.at(um);
        // The requirement is linear along the motion (exactly itself when constant).
        // As a weighted sum: monotone in both ends (the re-check of a plan asks less of each).
        let rm = if iv.ra == iv.rb {
            iv.ra
        } else {
            let f = (um - iv.ua) / (iv.ub - iv.ua);
            iv.ra * (1.0 - f) + iv.rb * f
        };
        let (cm, jm) = self.jet(qm);
        *checks = checks.saturating_add(1);
        if !(cm >= rm + m.margin_at(um)) {
            return None;
        }
        let d = iv.depth + 1;
        Some(Some((
            JetInterval { iv: Interval { ua: um, ca: cm, ra: rm, depth: d, ..*iv }, ends: Some((jm, jb)) },
            JetInterval { iv: Interval { ub: um, cb: cm, rb: rm, depth: d, ..*iv }, ends: Some((ja, jm)) },
        )))
    }

    /// [`certify_box`](Self::certify_box)'s cells with the bound of second order beside the
    /// Lipschitz one (the whole box's first-order test has failed; the centre passed).
    pub(super) fn certify_box_jets(
        &self,
        centre: [f32; 2],
        c_centre: f32,
        half: [f32; 2],
        req: f32,
        checks: &mut u32,
    ) -> bool {
        let mut pending: heapless::Vec<JetCell, { MAX_BOX_DEPTH + 2 }> = heapless::Vec::new();
        let mut cell = JetCell { q: reduced_pose(centre), c: c_centre, half, depth: 0, jet: None };
        loop {
            let b = self.geometry.sweep_bound(cell.half);
            if !(cell.c >= req) {
                return false;
            }
            let settled = cell.c - b >= req || {
                // The centre's jet (the root's, once; a half's came with its clearance),
                // whatever the budget, which only cuts the sequence short (see `piece_jets`).
                let jet = match cell.jet {
                    Some(j) => j,
                    None => {
                        if self.sweep.max_checks.saturating_sub(*checks) < 1 {
                            return false;
                        }
                        *checks = checks.saturating_add(1);
                        self.jet(cell.q).1
                    }
                };
                self.cell_lower(&jet, cell.half) >= req
            };
            if settled {
                match pending.pop() {
                    Some(next) => cell = next,
                    None => return true,
                }
                continue;
            }
            if b <= self.sweep.tolerance
                || cell.depth as usize >= MAX_BOX_DEPTH
                || self.sweep.max_checks.saturating_sub(*checks) < 2
            {
                return false;
            }
            let Some((qa, qb, h)) = self.split_cell(cell.q, cell.half) else { return false };
            let ((ca, ja), (cb, jb)) = (self.jet(qa), self.jet(qb));
            *checks = checks.saturating_add(2);
            let d = cell.depth + 1;
            if pending.push(JetCell { q: qb, c: cb, half: h, depth: d, jet: Some(jb) }).is_err() {
                return false;
            }
            cell = JetCell { q: qa, c: ca, half: h, depth: d, jet: Some(ja) };
        }
    }
}

/// min over s in [0, w] of max(T_a(s), T_b(s)), T_a = d_a + s_a·s − y/2·s² and
/// T_b = d_b − s_b·(w − s) − y/2·(w − s)², and the s where it is: an end's value or the
/// crossing's (T_a − T_b is linear, so each side of the crossing has one concave parabola,
/// smallest at that side's ends). NaN in, NaN out.
#[inline]
pub(super) fn parabola_lower(a: (f32, f32), b: (f32, f32), y: f32, w: f32) -> (f32, f32) {
    let ((da, sa), (db, sb)) = (a, b);
    if !(da.is_finite() && sa.is_finite() && db.is_finite() && sb.is_finite()) {
        return (f32::NAN, 0.5 * w);
    }
    let mut lo = if da < db { (da, 0.0) } else { (db, w) };
    let den = sb - sa + y * w;
    if den != 0.0 {
        let s = (da - db + sb * w + 0.5 * y * w * w) / den;
        if s > 0.0 && s < w {
            let t = da + sa * s - 0.5 * y * s * s;
            if !(t >= lo.0) {
                lo = (t, s);
            }
        }
    }
    lo
}
