//! The stop box: the joint box that holds the arm's path under the brake until rest.

use super::*;

impl SafetyFilter<'_> {
    /// A box cell `q ± half` split in two across the joint with the larger share of its
    /// Lipschitz bound: the halves' centres and half-widths.
    #[inline]
    pub(super) fn split_cell(&self, q: [f32; 2], half: [f32; 2]) -> Option<([f32; 2], [f32; 2], [f32; 2])> {
        let (l1, l2) = (self.geometry.l1(), self.geometry.l2());
        let j = if half[0] * (l1 + l2) >= half[1] * l2 { 0 } else { 1 };
        let mut h = half;
        let hj = h.get_mut(j)?;
        *hj *= 0.5;
        let off = *hj;
        let (mut qa, mut qb) = (q, q);
        let (a, b) = (qa.get_mut(j)?, qb.get_mut(j)?);
        *a -= off;
        *b += off;
        Some((qa, qb, h))
    }
}

/// Deepest split of a stop box (2^20 cells; the check budget ends it long before).
pub const MAX_BOX_DEPTH: usize = 20;

/// The joint box that holds the arm's path under the brake until rest: `centre ± half` per
/// joint (angles in the frame of the state it was computed from).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StopBox {
    /// Centre of the box.
    pub centre: [f32; 2],
    /// Half-widths per joint (∞: not certifiable).
    pub half: [f32; 2],
}

impl StopBox {
    /// True when `self` lies inside `outer` (angles compared modulo 2π), up to `tol` rad.
    pub fn inside(&self, outer: &StopBox, tol: f32) -> bool {
        (0..2).all(|j| {
            let (Some(c), Some(co), Some(h), Some(ho)) =
                (self.centre.get(j), outer.centre.get(j), self.half.get(j), outer.half.get(j))
            else {
                return false;
            };
            libm::fabsf(angle_diff(*c, *co)) + h <= *ho + tol
        })
    }
}

/// a − b reduced into [−π, π].
#[inline]
pub(crate) fn angle_diff(a: f32, b: f32) -> f32 {
    crate::arm::reduce_angle(a - b)
}

/// The stop box of `s`: how far each joint may travel under the brake, per direction.
///
/// Each joint may travel its stop length L either way (the brake may overshoot through
/// zero). Joint 2's soft limit is treated explicitly: beyond the limit by p, the limit's
/// spring (stiffness K) holds energy that can give the joint a speed of up to √(v² + K·p²),
/// so L is taken from that speed; and a motion that reaches the limit may bounce off it,
/// with the held brake torque (computed before the bounce) pushing the same way for the
/// rest of that period: the speed after it is at most v + T·dt·min(1, g·v), and the joint
/// may then travel that speed's stop length inward from the limit. Every bound shrinks as
/// the brake slows the arm, so the box of a later state lies inside an earlier one's.
pub fn stop_box(bounds: &PlantBounds, brake_gain: f32, s: &ArmState) -> StopBox {
    let q2 = s.q[1];
    let (lo, hi) = limit_aware_stop(bounds, brake_gain, q2, q2, s.qd);
    let l1 = lo[0];
    StopBox { centre: [s.q[0], q2 + 0.5 * (hi[1] - lo[1])], half: [l1, 0.5 * (hi[1] + lo[1])] }
}

/// Travel bounds from a joint-2 position anywhere in `[q2_a, q2_b]` with speeds up to `qd`:
/// `(back, forward)` per joint, where joint 2 may reach `[min(q2) − back[1], max(q2) +
/// forward[1]]` and joint 1 `± back[0]` (= forward[0]).
pub(crate) fn limit_aware_stop(
    bounds: &PlantBounds,
    brake_gain: f32,
    q2_a: f32,
    q2_b: f32,
    qd: [f32; 2],
) -> ([f32; 2], [f32; 2]) {
    let lim = bounds.q2_limit();
    let (lo2, hi2) = if q2_a < q2_b { (q2_a, q2_b) } else { (q2_b, q2_a) };
    let far = if libm::fabsf(lo2) > libm::fabsf(hi2) { libm::fabsf(lo2) } else { libm::fabsf(hi2) };
    let pen = far - lim;
    let v2 = if pen > 0.0 {
        crate::lanes::sqrtf(qd[1] * qd[1] + bounds.limit_stiffness_bound() * pen * pen)
    } else {
        libm::fabsf(qd[1])
    };
    let l = bounds.stop_length([qd[0], v2], brake_gain);
    let (mut back, mut fwd) = (l, l);
    if !(l[0].is_finite() && l[1].is_finite()) {
        return ([f32::INFINITY; 2], [f32::INFINITY; 2]);
    }
    let reaches_hi = hi2 + l[1] >= lim;
    let reaches_lo = lo2 - l[1] <= -lim;
    if reaches_hi || reaches_lo {
        let m = if brake_gain * v2 < 1.0 { brake_gain * v2 } else { 1.0 };
        let vb = v2 + bounds.torque_accel_bound() * bounds.dt() * m;
        let lb = bounds.stop_length([qd[0], vb], brake_gain)[1];
        if !lb.is_finite() {
            return ([f32::INFINITY; 2], [f32::INFINITY; 2]);
        }
        // Bounced off +lim: back down to lim − lb at least; off −lim: up to −lim + lb.
        if reaches_hi {
            let inner = lo2 - (lim - lb);
            if inner > back[1] {
                back[1] = inner;
            }
        }
        if reaches_lo {
            let inner = (-lim + lb) - hi2;
            if inner > fwd[1] {
                fwd[1] = inner;
            }
        }
    }
    (back, fwd)
}

/// The largest magnitude in `[lo, hi]` (NaN: ∞).
#[inline]
pub(super) fn max_abs(i: [f32; 2]) -> f32 {
    let (a, b) = (libm::fabsf(i[0]), libm::fabsf(i[1]));
    if a.is_nan() || b.is_nan() {
        f32::INFINITY
    } else if a > b {
        a
    } else {
        b
    }
}

#[inline]
pub(super) fn max_f(a: f32, b: f32) -> f32 {
    if a > b || b.is_nan() { a } else { b }
}
