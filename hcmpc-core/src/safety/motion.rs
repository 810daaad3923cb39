//! One motion of a trajectory and the pieces its bisection splits it into.

/// A piece `[ua, ub]` of one motion's reference curve, bisected depth-first.
#[derive(Clone, Copy)]
pub(super) struct Interval {
    pub(super) ua: f32,
    pub(super) ca: f32,
    /// Requirement at `ua` (the layer is interpolated linearly along a motion).
    pub(super) ra: f32,
    pub(super) ub: f32,
    pub(super) cb: f32,
    pub(super) rb: f32,
    pub(super) depth: u8,
}

/// What one bisection step decides about an [`Interval`].
pub(super) enum Piece {
    Certified,
    Rejected,
    /// Its upper and lower halves; `None` when the midpoint's own check fails.
    Split(Option<(Interval, Interval)>),
}

/// One motion of the trajectory: the reference curve from `qa` to `qb`,
/// `q(u) = qa + u·(qb − qa) + u(u − 1)·kappa`, and the tube around it that holds the real
/// path, whose clearance cost is `margin · 4u(1 − u)` (zero at both ends).
#[derive(Clone, Copy, Debug)]
pub(super) struct Motion {
    pub(super) qa: [f32; 2],
    pub(super) dq: [f32; 2],
    pub(super) kappa: [f32; 2],
    pub(super) margin: f32,
}

impl Motion {
    #[inline]
    pub(super) fn at(&self, u: f32) -> [f32; 2] {
        let b = u * (u - 1.0);
        [self.qa[0] + u * self.dq[0] + b * self.kappa[0], self.qa[1] + u * self.dq[1] + b * self.kappa[1]]
    }
    /// q'(u) = dq + κ(2u − 1), per joint.
    #[inline]
    pub(super) fn rate(&self, u: f32) -> [f32; 2] {
        let t = 2.0 * u - 1.0;
        [self.dq[0] + t * self.kappa[0], self.dq[1] + t * self.kappa[1]]
    }
    /// Joint-space path length of the curve over `[ua, ub]`, per joint: q'(u) = dq + κ(2u − 1)
    /// is linear in u, so |q'| is largest at an end.
    #[inline]
    pub(super) fn length(&self, ua: f32, ub: f32) -> [f32; 2] {
        let w = ub - ua;
        core::array::from_fn(|j| {
            let (d, k) =
                (self.dq.get(j).copied().unwrap_or(f32::NAN), self.kappa.get(j).copied().unwrap_or(f32::NAN));
            let (sa, sb) = (libm::fabsf(d + k * (2.0 * ua - 1.0)), libm::fabsf(d + k * (2.0 * ub - 1.0)));
            (if sa > sb { sa } else { sb }) * w
        })
    }
    /// Largest tube cost on `[ua, ub]`.
    #[inline]
    pub(super) fn margin_on(&self, ua: f32, ub: f32) -> f32 {
        let shape = |u: f32| 4.0 * u * (1.0 - u);
        let peak = if ua <= 0.5 && 0.5 <= ub {
            1.0
        } else if ub < 0.5 {
            shape(ub)
        } else {
            shape(ua)
        };
        self.margin * peak
    }
    #[inline]
    pub(super) fn margin_at(&self, u: f32) -> f32 {
        self.margin * 4.0 * u * (1.0 - u)
    }
}
