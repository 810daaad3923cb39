//! δ, the boundary layer, and how finely a motion is swept.

use super::*;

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
    /// Also try the bound of second order (see [`SweepConfig::ROUND`]) on a motion piece or
    /// a stop-box cell the Lipschitz bound leaves open, for scenes of at most
    /// [`MAX_JET_OBSTACLES`] obstacles: near the layer it certifies with a few checks what
    /// bisection needs dozens for (with a budget of only a few checks it may certify less:
    /// a motion's first try costs two), so decisions differ from the first-order filter's.
    /// Off in [`DEFAULT`](Self::DEFAULT) and [`DEPLOYED`](Self::DEPLOYED).
    pub second_order: bool,
}

impl SweepConfig {
    /// 1 mm resolution, at most 256 extra checks per trajectory.
    pub const DEFAULT: Self = Self { tolerance: 1e-3, max_checks: 256, second_order: false };
    /// The deployed mode's (`Supervisor`): 1 mm, at most 32 extra checks per trajectory, so
    /// that a step's filter work stays within the period however close the candidates run
    /// to the layer: a budget of 64 candidates then costs at most 2 048 checks, about 1.2 M
    /// instructions on the Cortex-M7. (With 256, a policy whose samples all skirt the layer
    /// took 13.5 M instructions in one step, with 64 9.8 M, against the 9.6 M of 50 Hz.) A
    /// trajectory out of checks is refused: the bound costs candidates, never safety.
    pub const DEPLOYED: Self = Self { tolerance: 1e-3, max_checks: 32, second_order: false };
    /// [`DEPLOYED`](Self::DEPLOYED) with the bound of second order: for a whole round of
    /// many candidates under a step-wide check budget, where each check must settle more.
    /// Each configuration it evaluates (a distance and its gradient per link and obstacle)
    /// counts as one check.
    pub const ROUND: Self = Self { second_order: true, ..Self::DEPLOYED };
}
