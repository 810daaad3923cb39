//! The joint-2 limit as MuJoCo's soft constraint model defines it (one active row at a time).
//!
//! Without it, trajectories under random actions part from MuJoCo's within 200 steps: every
//! seed tried hits `|q2| = 3`.

use super::params::ArmParams;

/// MuJoCo's `mjMINVAL`, the floor of the constraint regulariser.
const MIN_VAL: f64 = 1e-15;
/// MuJoCo's bounds on the impedance.
const MIN_IMP: f64 = 1e-4;
const MAX_IMP: f64 = 0.9999;

#[derive(Clone, Debug)]
pub(crate) struct JointLimit {
    range: f64,
    /// Stiffness `1 / (dmax tc dampratio)^2`.
    k: f64,
    /// Damping `2 / (dmax tc)`.
    b: f64,
    dmin: f64,
    dmax: f64,
    width: f64,
    mid: f64,
    power: f64,
    /// `dof_invweight0` of joint 2: MuJoCo's diagonal approximation for the regulariser.
    invweight0: f64,
}

impl JointLimit {
    pub(crate) fn new(p: &ArmParams, invweight0: f64) -> Self {
        let [dmin, dmax, width, mid, power] = p.solimp;
        let dmin = dmin.clamp(MIN_IMP, MAX_IMP);
        let dmax = dmax.clamp(MIN_IMP, MAX_IMP);
        // MuJoCo's "refsafe": the time constant is never below two integrator steps.
        let tc = p.solref[0].max(2.0 * p.timestep);
        let dr = p.solref[1];
        Self {
            range: p.q2_limit,
            k: 1.0 / (dmax * tc * dr * dmax * tc * dr),
            b: 2.0 / (dmax * tc),
            dmin,
            dmax,
            width,
            mid: mid.clamp(MIN_IMP, MAX_IMP),
            power: power.max(1.0),
            invweight0,
        }
    }

    /// Impedance `d(r)` for a violation of depth `|r|`.
    fn impedance(&self, r: f64) -> f64 {
        let x = (r.abs() / self.width).min(1.0);
        let y = if x >= 1.0 {
            1.0
        } else if x <= self.mid {
            x.powf(self.power) / self.mid.powf(self.power - 1.0)
        } else {
            1.0 - (1.0 - x).powf(self.power) / (1.0 - self.mid).powf(self.power - 1.0)
        };
        (self.dmin + y * (self.dmax - self.dmin)).clamp(MIN_IMP, MAX_IMP)
    }

    /// Constraint force on joint 2 given its angle, velocity, unconstrained acceleration
    /// `acc0` and `A = (M^-1)_22`. Returns `(J, f)` when the limit is active, so that the
    /// generalized force is `(0, J f)`.
    #[inline]
    pub(crate) fn force(&self, q2: f64, v2: f64, acc0: f64, a: f64) -> Option<(f64, f64)> {
        let (r, j) = if q2 < -self.range {
            (q2 + self.range, 1.0)
        } else if q2 > self.range {
            (self.range - q2, -1.0)
        } else {
            return None;
        };
        let imp = self.impedance(r);
        let aref = -self.b * j * v2 - self.k * imp * r;
        let reg = ((1.0 - imp) / imp * self.invweight0).max(MIN_VAL);
        let f = ((aref - j * acc0) / (a + reg)).max(0.0);
        Some((j, f))
    }
}

#[cfg(test)]
impl JointLimit {
    pub(crate) fn invweight0_for_test(&self) -> f64 {
        self.invweight0
    }
}
