//! Joint ranges: each joint's limits, and the margin of a pose to them, a constraint beside
//! the shapes.

use crate::arm::min_nan;
use crate::error::ConfigError;

/// The range `[lo, hi]` of one joint's angle, rad. `lo = −∞` or `hi = +∞` leaves that side
/// unlimited; [`UNLIMITED`](Self::UNLIMITED) is a joint without limits.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct JointRange {
    lo: f32,
    hi: f32,
}

impl JointRange {
    /// No limit on either side.
    pub const UNLIMITED: Self = Self { lo: f32::NEG_INFINITY, hi: f32::INFINITY };

    /// Checked: neither bound NaN, `lo < hi` (so `lo` is not `+∞` nor `hi` `−∞`). A range
    /// checked alone reports joint 0 ([`ConfigError::JointRange`]); [`JointRanges::new`] names
    /// the joint. A `const fn`.
    pub const fn new(lo: f32, hi: f32) -> Result<Self, ConfigError> {
        if lo < hi { Ok(Self { lo, hi }) } else { Err(ConfigError::JointRange { joint: 0 }) }
    }
    /// Lower limit (`−∞`: none).
    pub const fn lo(&self) -> f32 {
        self.lo
    }
    /// Upper limit (`+∞`: none).
    pub const fn hi(&self) -> f32 {
        self.hi
    }
    /// A finite limit on at least one side.
    pub const fn is_limited(&self) -> bool {
        self.lo.is_finite() || self.hi.is_finite()
    }
    /// `min(q − lo, hi − q)`: negative beyond a limit, `+∞` for an unlimited joint. NaN for a
    /// `q` that is not finite.
    #[inline]
    pub fn margin(&self, q: f32) -> f32 {
        if q.is_finite() { min_nan(q - self.lo, self.hi - q) } else { f32::NAN }
    }
}

/// The ranges of the `N` joints of a chain.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct JointRanges<const N: usize> {
    ranges: [JointRange; N],
}

impl<const N: usize> JointRanges<N> {
    /// Every joint unlimited: every margin is `+∞`.
    pub const UNLIMITED: Self = Self { ranges: [JointRange::UNLIMITED; N] };

    /// Checked per joint like [`JointRange::new`]; the first refused joint is named
    /// ([`ConfigError::JointRange`]). A `const fn`.
    pub const fn new(lo: [f32; N], hi: [f32; N]) -> Result<Self, ConfigError> {
        let mut ranges = [JointRange::UNLIMITED; N];
        let mut i = 0;
        while i < N {
            #[allow(clippy::indexing_slicing)] // i < N: the loop bound is the arrays' length.
            match JointRange::new(lo[i], hi[i]) {
                Ok(r) => ranges[i] = r,
                Err(_) => return Err(ConfigError::JointRange { joint: i }),
            }
            i += 1;
        }
        Ok(Self { ranges })
    }
    /// From ranges already checked.
    pub const fn from_ranges(ranges: [JointRange; N]) -> Self {
        Self { ranges }
    }
    /// Each joint's range.
    pub const fn ranges(&self) -> [JointRange; N] {
        self.ranges
    }

    /// The least margin of `q` to the limits: the minimum over limited joints of
    /// `min(q_j − lo_j, hi_j − q_j)`, negative when a joint is beyond a limit; `+∞` when no
    /// joint is limited. NaN when a component of `q` is not finite (callers treat NaN as
    /// unsafe). The filter treats it as a constraint beside the scene's clearance.
    #[inline]
    pub fn margin(&self, q: &[f32; N]) -> f32 {
        self.ranges.iter().zip(q).fold(f32::INFINITY, |m, (r, &q)| min_nan(m, r.margin(q)))
    }

    /// An upper bound on how far [`margin`](Self::margin) changes when the joints move by
    /// `dq`: `max |dq_j|` over limited joints (each joint's margin is 1-Lipschitz in its
    /// angle, and a minimum of such is 1-Lipschitz in the largest of them). 0 when no joint is
    /// limited; NaN for a NaN component of a limited joint.
    #[inline]
    pub fn sweep_bound(&self, dq: &[f32; N]) -> f32 {
        self.ranges.iter().zip(dq).fold(0.0, |b, (r, &d)| {
            if r.is_limited() {
                let d = libm::fabsf(d);
                if d.is_nan() || b.is_nan() {
                    f32::NAN
                } else if d > b {
                    d
                } else {
                    b
                }
            } else {
                b
            }
        })
    }
}
