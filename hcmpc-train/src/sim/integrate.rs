//! Time stepping: classic RK4 as MuJoCo's `mjINT_RK4` does it, `frame_skip` steps per env step.
//! Every force, the joint-limit force included, is evaluated afresh at each of the 4 stages.

use super::dynamics::{Arm, ArmState};

impl Arm {
    /// One integrator step of length `timestep` under constant torque `tau`.
    #[inline]
    pub fn rk4_step(&self, s: &mut ArmState, tau: [f64; 2]) {
        let h = self.params().timestep;
        let (q, v) = (s.q, s.qd);
        let add = |x: [f64; 2], k: [f64; 2], c: f64| [x[0] + c * k[0], x[1] + c * k[1]];

        let a1 = self.acceleration(q, v, tau);
        let (q2, v2) = (add(q, v, 0.5 * h), add(v, a1, 0.5 * h));
        let a2 = self.acceleration(q2, v2, tau);
        let (q3, v3) = (add(q, v2, 0.5 * h), add(v, a2, 0.5 * h));
        let a3 = self.acceleration(q3, v3, tau);
        let (q4, v4) = (add(q, v3, h), add(v, a3, h));
        let a4 = self.acceleration(q4, v4, tau);

        let w = h / 6.0;
        for i in 0..2 {
            s.q[i] = q[i] + w * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
            s.qd[i] = v[i] + w * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]);
        }
    }

    /// One environment step (`frame_skip` RK4 steps) holding `action` (clamped to the control
    /// range) — what gymnasium's `env.step` does to the arm.
    #[inline]
    pub fn step(&self, s: &mut ArmState, action: [f64; 2]) {
        let tau = self.torque(action);
        for _ in 0..self.params().frame_skip {
            self.rk4_step(s, tau);
        }
    }

    /// Like [`Arm::step`] but also records the state after each RK4 step in `substeps`
    /// (which is cleared first), so the motion within the step can be checked.
    pub fn step_recording(&self, s: &mut ArmState, action: [f64; 2], substeps: &mut Vec<ArmState>) {
        let tau = self.torque(action);
        substeps.clear();
        for _ in 0..self.params().frame_skip {
            self.rk4_step(s, tau);
            substeps.push(*s);
        }
    }
}
