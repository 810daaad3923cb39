//! dm_control's `rewards.tolerance` (`dm_control/utils/rewards.py`, 1.0.54): 1 inside the
//! bounds, falling off outside them as a sigmoid of the distance in units of the margin.

use std::fmt;

/// The fall-off outside the bounds, as `rewards._sigmoids` defines it, of the distance `d` in
/// margins, with `v` the value at `d = 1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sigmoid {
    /// `exp(-0.5 (d s)²)`, `s = sqrt(-2 ln v)`; needs `0 < v < 1`.
    Gaussian,
    /// `1 − (d s)²` where `|d s| < 1`, else 0; `s = sqrt(1 − v)`; needs `0 ≤ v < 1`.
    Quadratic,
}

/// A tolerance parameter outside dm_control's domain, named.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ToleranceError {
    /// `lower > upper`, or a bound is NaN.
    Bounds,
    /// A negative or NaN margin.
    Margin,
    /// `value_at_margin` outside the sigmoid's range.
    ValueAtMargin,
}

impl fmt::Display for ToleranceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self {
            Self::Bounds => "bounds: lower must be <= upper",
            Self::Margin => "margin must be non-negative",
            Self::ValueAtMargin => "value_at_margin outside the sigmoid's range",
        };
        write!(f, "tolerance: {what}")
    }
}

impl std::error::Error for ToleranceError {}

/// `tolerance(x, bounds, margin, sigmoid, value_at_margin)` with its parameters checked once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    lower: f64,
    upper: f64,
    margin: f64,
    sigmoid: Sigmoid,
    value_at_margin: f64,
}

impl Tolerance {
    /// dm_control's default `value_at_margin`.
    pub const DEFAULT_VALUE_AT_MARGIN: f64 = 0.1;

    /// The tolerance of `bounds = (lower, upper)`; refuses what dm_control refuses (`lower >
    /// upper`, a negative margin, `value_at_margin` outside the sigmoid's range) and NaNs.
    pub const fn new(
        lower: f64,
        upper: f64,
        margin: f64,
        sigmoid: Sigmoid,
        value_at_margin: f64,
    ) -> Result<Self, ToleranceError> {
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(ToleranceError::Bounds);
        }
        if margin.is_nan() || margin < 0.0 {
            return Err(ToleranceError::Margin);
        }
        let v_ok = match sigmoid {
            Sigmoid::Gaussian => 0.0 < value_at_margin && value_at_margin < 1.0,
            Sigmoid::Quadratic => 0.0 <= value_at_margin && value_at_margin < 1.0,
        };
        if !v_ok {
            return Err(ToleranceError::ValueAtMargin);
        }
        Ok(Self { lower, upper, margin, sigmoid, value_at_margin })
    }

    /// The tolerance of `x`: 1 in `[lower, upper]`; with a margin of 0, 0 outside; else the
    /// sigmoid of `d = (lower − x) / margin` below, `(x − upper) / margin` above. A NaN `x`
    /// gives NaN, as in dm_control.
    pub fn eval(&self, x: f64) -> f64 {
        let in_bounds = self.lower <= x && x <= self.upper;
        if self.margin == 0.0 {
            return if in_bounds { 1.0 } else { 0.0 };
        }
        if in_bounds {
            return 1.0;
        }
        let d = if x < self.lower { self.lower - x } else { x - self.upper } / self.margin;
        let v = self.value_at_margin;
        match self.sigmoid {
            Sigmoid::Gaussian => {
                let scale = (-2.0 * v.ln()).sqrt();
                let s = d * scale;
                (-0.5 * (s * s)).exp()
            }
            Sigmoid::Quadratic => {
                let scale = (1.0 - v).sqrt();
                let s = d * scale;
                if s.abs() < 1.0 { 1.0 - s * s } else { 0.0 }
            }
        }
    }
}
