//! Time stepping as MuJoCo's `mjINT_RK4` does it: the classic four stages on (q, q'), every
//! force, the limits' included, evaluated afresh at each stage; `frame_skip` steps per env step.

use super::description::MAX_LINKS;
use super::dynamics::{Chain, ChainError, ChainState};
use super::linalg::Vector;

impl Chain {
    /// One RK4 step of `timestep` under constant torque `tau` on fixed vectors.
    pub(crate) fn rk4_of(&self, q: &mut Vector, v: &mut Vector, tau: &Vector) -> Result<(), ChainError> {
        let (n, h) = (self.n, self.description().timestep);
        let add = |x: &Vector, k: &Vector, c: f64| {
            let mut y = [0.0; MAX_LINKS];
            for i in 0..n {
                y[i] = x[i] + c * k[i];
            }
            y
        };
        let (q1, v1) = (*q, *v);
        let a1 = self.acceleration_of(&q1, &v1, tau)?;
        let (q2, v2) = (add(&q1, &v1, 0.5 * h), add(&v1, &a1, 0.5 * h));
        let a2 = self.acceleration_of(&q2, &v2, tau)?;
        let (q3, v3) = (add(&q1, &v2, 0.5 * h), add(&v1, &a2, 0.5 * h));
        let a3 = self.acceleration_of(&q3, &v3, tau)?;
        let (q4, v4) = (add(&q1, &v3, h), add(&v1, &a3, h));
        let a4 = self.acceleration_of(&q4, &v4, tau)?;
        let w = h / 6.0;
        for i in 0..n {
            q[i] = q1[i] + w * (v1[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
            v[i] = v1[i] + w * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]);
        }
        if q[..n].iter().chain(&v[..n]).all(|x| x.is_finite()) { Ok(()) } else { Err(ChainError::Singular) }
    }

    /// One integrator step under torques `tau`.
    pub fn rk4_step(&self, s: &mut ChainState, tau: &[f64]) -> Result<(), ChainError> {
        let (mut q, mut v, tau) =
            (self.vector("q", &s.q)?, self.vector("qd", &s.qd)?, self.vector("tau", tau)?);
        self.rk4_of(&mut q, &mut v, &tau)?;
        s.q.copy_from_slice(&q[..self.n]);
        s.qd.copy_from_slice(&v[..self.n]);
        Ok(())
    }

    /// One environment step: `frame_skip` RK4 steps holding `action` (clamped to each
    /// joint's control range). On an error the state is left as it was.
    pub fn step(&self, s: &mut ChainState, action: &[f64]) -> Result<(), ChainError> {
        let (mut q, mut v) = (self.vector("q", &s.q)?, self.vector("qd", &s.qd)?);
        let tau = self.torque_of(&self.vector("action", action)?);
        for _ in 0..self.description().frame_skip {
            self.rk4_of(&mut q, &mut v, &tau)?;
        }
        s.q.copy_from_slice(&q[..self.n]);
        s.qd.copy_from_slice(&v[..self.n]);
        Ok(())
    }
}
