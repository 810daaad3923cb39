//! The constraint function G(τ) (eq. 2.12) with the boundary layer δ (2.2.3.3, fig. 2.6),
//! made conservative over the whole motion, not only at the predicted samples.
//!
//! # What is checked
//! The thesis sums g over ŝ_{t+1} … ŝ_{t+H−1}; here **every one of the H predicted states**
//! ŝ_{t+1} … ŝ_{t+H} is checked (the last one too: it is as much a prediction as the others),
//! and so is the motion between consecutive states, starting at the measured s_t.
//!
//! # Guarantee
//! Let c(q) be the arm's signed clearance ([`ArmGeometry::clearance`]). A trajectory is
//! accepted only if
//! 1. every predicted state is finite and has c(ŝ_{t+i}) ≥ δ_i, and
//! 2. along the joint-space straight line from ŝ_{t+i−1} to ŝ_{t+i}, the configuration at
//!    fraction λ has c ≥ (1 − λ)·δ_{i−1} + λ·δ_i (for the first motion, out of the measured
//!    s_t, c ≥ min(δ_1, c(s_t) − tol) and ≥ 0 throughout, so that an arm which model mismatch
//!    pushed into the layer may still leave it),
//!
//! where δ_i is the [`BoundaryLayer`]'s δ for horizon step i (one δ for all, by default: then
//! every requirement above is simply δ),
//! each up to f32 rounding, covered by a slack of [`FP_SLACK`] per metre of the scene's extent
//! (at least [`FP_SLACK`]; see [`SafetyFilter::slack`]). The motion check uses the Lipschitz
//! bound B = |Δq1|(l1+l2) + |Δq2|l2 ([`ArmGeometry::sweep_bound`]): on an interval with
//! endpoint clearances c_a, c_b, every configuration has c ≥ (c_a + c_b − B)/2. An interval
//! whose bound is short of the requirement is bisected (new checked configurations) until it
//! is certified, or until B/2 ≤ `tol` (then it is rejected), or the trajectory's budget of
//! extra checks is spent (rejected). So the filter accepts every trajectory whose swept
//! clearance is ≥ δ + tol and rejects every one whose swept clearance is < δ; in between it
//! may do either (with a per-step layer, the margin for acceptance also includes the change
//! |δ_i − δ_{i−1}| across the last bisected interval). Nothing is ever accepted on a NaN.

use crate::arm::{ArmGeometry, ArmState, Obstacle, min_nan};
use crate::error::ConfigError;

/// Slack (m) per metre of scene extent added to every requirement, to cover f32 rounding of
/// the clearance and of the sweep bound (sums of a few products of the scene's magnitudes).
/// Reacher's scene (extent < 1 m) gets exactly this.
pub const FP_SLACK: f32 = 2e-6;

/// Deepest bisection of one interval (2^12 pieces).
pub const MAX_DEPTH: usize = 12;

/// Most horizon steps a [`BoundaryLayer`] can give their own δ.
pub const MAX_LAYER_STEPS: usize = 32;

/// δ: the extra clearance demanded of predicted states, compensating model mismatch.
///
/// Either one δ for every predicted state (the thesis), or a schedule δ_1 … δ_n, one per
/// horizon step (a model's error grows along the horizon, so a calibrated layer can be thin
/// near and thick far); states beyond the schedule keep its last value. Each predicted state
/// ŝ_{t+i} is held to its own δ_i, and the motion between ŝ_{t+i−1} and ŝ_{t+i} to the layer
/// interpolated linearly between δ_{i−1} and δ_i.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BoundaryLayer {
    delta: [f32; MAX_LAYER_STEPS],
    /// Entries of `delta` in use, 1 ..= MAX_LAYER_STEPS.
    steps: u8,
}

impl BoundaryLayer {
    /// No layer: only actual penetration counts.
    pub const NONE: Self = Self { delta: [0.0; MAX_LAYER_STEPS], steps: 1 };

    /// One δ for the whole horizon. Checked: finite, ≥ 0.
    pub const fn new(delta: f32) -> Result<Self, ConfigError> {
        if delta.is_finite() && delta >= 0.0 {
            let mut d = [0.0; MAX_LAYER_STEPS];
            d[0] = delta;
            Ok(Self { delta: d, steps: 1 })
        } else {
            Err(ConfigError::BoundaryLayer)
        }
    }

    /// δ_i per predicted state ŝ_{t+i}, i = 1 … `deltas.len()`. Checked: 1 to
    /// [`MAX_LAYER_STEPS`] values, each finite ≥ 0.
    pub fn per_step(deltas: &[f32]) -> Result<Self, ConfigError> {
        if deltas.is_empty() || deltas.len() > MAX_LAYER_STEPS {
            return Err(ConfigError::BoundaryLayer);
        }
        let mut d = [0.0; MAX_LAYER_STEPS];
        for (dst, v) in d.iter_mut().zip(deltas) {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(ConfigError::BoundaryLayer);
            }
            *dst = *v;
        }
        Ok(Self { delta: d, steps: deltas.len() as u8 })
    }

    /// δ of predicted state ŝ_{t+1+i} (`i` from 0; past the schedule, its last value).
    #[inline]
    pub fn at(&self, i: usize) -> f32 {
        let last = (self.steps as usize).saturating_sub(1);
        let i = if i < last { i } else { last };
        // Unreachable (the constructors keep `steps` in range); fail closed if it were not.
        self.delta.get(i).copied().unwrap_or(f32::INFINITY)
    }

    /// δ of the first predicted state; the whole layer's δ when it is constant.
    pub fn delta(&self) -> f32 {
        self.at(0)
    }

    /// The schedule δ_1 … δ_n (one value for a constant layer).
    pub fn schedule(&self) -> &[f32] {
        self.delta.get(..self.steps as usize).unwrap_or(&[])
    }

    /// The largest δ over the schedule.
    pub fn max(&self) -> f32 {
        self.schedule().iter().fold(0.0, |m, d| if *d > m { *d } else { m })
    }
}

/// The filter's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SweepConfig {
    /// Resolution of the motion check, m: intervals are not bisected below B/2 ≤ tol.
    pub tolerance: f32,
    /// Extra configurations (bisection midpoints) one trajectory may cost before it is
    /// rejected; bounds the worst case.
    pub max_checks: u32,
}

impl SweepConfig {
    /// 1 mm resolution, at most 256 extra checks per trajectory.
    pub const DEFAULT: Self = Self { tolerance: 1e-3, max_checks: 256 };
}

/// Per-trajectory result of the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Verdict {
    /// G(τ) = 0 and every motion certified.
    pub safe: bool,
    /// Minimum clearance over the predicted states checked (all of them when safe; up to
    /// the first failure otherwise). NaN when a non-finite state was met.
    pub min_clearance: f32,
    /// Bisection midpoints evaluated.
    pub sweep_checks: u32,
}

/// G(τ) over a trajectory with a boundary layer, for a fixed set of obstacles.
#[derive(Clone, Copy, Debug)]
pub struct SafetyFilter<'a> {
    geometry: ArmGeometry,
    obstacles: &'a [Obstacle],
    layer: BoundaryLayer,
    sweep: SweepConfig,
    slack: f32,
}

#[derive(Clone, Copy)]
struct Interval {
    qa: [f32; 2],
    ca: f32,
    /// Requirement at `qa` (the layer is interpolated linearly along a motion).
    ra: f32,
    qb: [f32; 2],
    cb: f32,
    rb: f32,
    depth: u8,
}

impl<'a> SafetyFilter<'a> {
    /// Checked: tolerance finite and > 0.
    pub fn new(
        geometry: ArmGeometry,
        obstacles: &'a [Obstacle],
        layer: BoundaryLayer,
        sweep: SweepConfig,
    ) -> Result<Self, ConfigError> {
        if !(sweep.tolerance.is_finite() && sweep.tolerance > 0.0) {
            return Err(ConfigError::SweepTolerance);
        }
        // Rounding of |p − c| − R − r grows with the magnitudes involved: the arm's reach and
        // the farthest obstacle's centre and radius (the constructors bound them).
        let far = obstacles.iter().fold(0.0f32, |m, o| {
            let c = o.centre();
            let e = libm::fabsf(c[0]) + libm::fabsf(c[1]) + o.radius();
            if e > m { e } else { m }
        });
        let extent = geometry.l1() + geometry.l2() + geometry.radius() + far;
        let slack = FP_SLACK * if extent > 1.0 { extent } else { 1.0 };
        Ok(Self { geometry, obstacles, layer, sweep, slack })
    }

    /// The rounding slack added to every requirement: [`FP_SLACK`] × max(1, extent in m).
    pub fn slack(&self) -> f32 {
        self.slack
    }

    /// The boundary layer.
    pub fn layer(&self) -> &BoundaryLayer {
        &self.layer
    }

    /// δ of the first predicted state (the whole layer's when it is constant).
    pub fn delta(&self) -> f32 {
        self.layer.delta()
    }

    /// Clearance of one configuration.
    #[inline]
    pub fn clearance(&self, q: [f32; 2]) -> f32 {
        self.geometry.clearance(q, self.obstacles)
    }

    /// g(s) = 0 (true) when the single state keeps δ (of the first predicted state).
    pub fn state_is_safe(&self, s: &ArmState) -> bool {
        s.is_finite() && self.clearance(s.q) >= self.layer.delta() + self.slack
    }

    /// G(τ): `start` is the measured s_t, `predicted` yields ŝ_{t+1} … ŝ_{t+H}.
    pub fn check<'s, I>(&self, start: &ArmState, predicted: I) -> Verdict
    where
        I: IntoIterator<Item = &'s ArmState>,
    {
        let mut v = Verdict { safe: false, min_clearance: f32::INFINITY, sweep_checks: 0 };
        if !start.is_finite() {
            v.min_clearance = f32::NAN;
            return v;
        }
        let c0 = self.clearance(start.q);
        let tol = self.sweep.tolerance;
        let d0 = self.layer.at(0);
        let first_req = {
            let r = if c0 - tol < d0 { c0 - tol } else { d0 };
            if r > 0.0 { r } else { 0.0 }
        };
        let (mut qa, mut ca) = (start.q, c0);
        let mut any = false;
        for (i, s) in predicted.into_iter().enumerate() {
            any = true;
            if !s.is_finite() {
                v.min_clearance = f32::NAN;
                return v;
            }
            let delta = self.layer.at(i);
            let cb = self.clearance(s.q);
            v.min_clearance = min_nan(v.min_clearance, cb);
            // Negated comparison: NaN fails.
            if !(cb >= delta + self.slack) {
                return v;
            }
            // The first motion holds one requirement throughout; later ones run from the
            // layer of the state they leave to that of the state they reach.
            let (ra, rb) = if i == 0 { (first_req, first_req) } else { (self.layer.at(i - 1), delta) };
            if !self.certify(qa, ca, ra + self.slack, s.q, cb, rb + self.slack, &mut v.sweep_checks) {
                return v;
            }
            (qa, ca) = (s.q, cb);
        }
        v.safe = any;
        v
    }

    /// Certifies that the straight joint-space motion qa → qb keeps clearance ≥ the
    /// requirement, which runs linearly from `ra` at qa to `rb` at qb (constant when equal):
    /// on an interval, c ≥ (c_a + c_b − B)/2 ≥ max(r_a, r_b) ≥ r suffices, and bisection
    /// halves both B and |r_b − r_a|.
    #[allow(clippy::too_many_arguments)]
    fn certify(
        &self,
        qa: [f32; 2],
        ca: f32,
        ra: f32,
        qb: [f32; 2],
        cb: f32,
        rb: f32,
        checks: &mut u32,
    ) -> bool {
        let mut stack = [Interval { qa, ca, ra, qb, cb, rb, depth: 0 }; MAX_DEPTH + 2];
        let mut n = 1usize;
        while n > 0 {
            n -= 1;
            let Some(&iv) = stack.get(n) else { return false };
            let dq = [iv.qb[0] - iv.qa[0], iv.qb[1] - iv.qa[1]];
            let b = self.geometry.sweep_bound(dq);
            let lower = min_nan(min_nan(iv.ca, iv.cb), 0.5 * (iv.ca + iv.cb - b));
            let req = if iv.ra > iv.rb { iv.ra } else { iv.rb };
            if lower >= req {
                continue;
            }
            // Each end only to its own requirement (a thin layer near, a thick one far).
            if !(lower.is_finite() && iv.ca >= iv.ra && iv.cb >= iv.rb) {
                return false;
            }
            if 0.5 * b <= self.sweep.tolerance
                || iv.depth as usize >= MAX_DEPTH
                || *checks >= self.sweep.max_checks
            {
                return false;
            }
            let qm = [iv.qa[0] + 0.5 * dq[0], iv.qa[1] + 0.5 * dq[1]];
            // Exactly the requirement itself when it is constant (0.5 · (r + r) = r).
            let rm = 0.5 * (iv.ra + iv.rb);
            let cm = self.clearance(qm);
            *checks += 1;
            if !(cm >= rm) {
                return false;
            }
            let d = iv.depth + 1;
            // Depth-first: at most one pending sibling per level, so MAX_DEPTH + 2 slots do.
            match stack.get_mut(n) {
                Some(slot) => {
                    *slot = Interval { qa: qm, ca: cm, ra: rm, qb: iv.qb, cb: iv.cb, rb: iv.rb, depth: d }
                }
                None => return false,
            }
            match stack.get_mut(n + 1) {
                Some(slot) => {
                    *slot = Interval { qa: iv.qa, ca: iv.ca, ra: iv.ra, qb: qm, cb: cm, rb: rm, depth: d }
                }
                None => return false,
            }
            n += 2;
        }
        true
    }
}
