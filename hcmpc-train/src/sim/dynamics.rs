//! Closed-form equations of motion of the two-link arm:
//! `M(q) q'' = tau - D q' - c(q, q') + f_limit`, armature on the diagonal of `M`.

use super::limit::JointLimit;
use super::params::ArmParams;

/// Joint angles and velocities of the arm, f64 throughout (f32 drifts by 1e-2 rad over 200
/// steps once the joint limit is hit).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmState {
    /// Joint angles (q1 shoulder, q2 elbow), rad.
    pub q: [f64; 2],
    /// Joint velocities, rad/s.
    pub qd: [f64; 2],
}

impl ArmState {
    /// A state from the joint angles (rad) and speeds (rad/s).
    pub fn new(q1: f64, q2: f64, qd1: f64, qd2: f64) -> Self {
        Self { q: [q1, q2], qd: [qd1, qd2] }
    }

    /// The state as `[q1, q2, qd1, qd2]`.
    pub fn to_array(self) -> [f64; 4] {
        [self.q[0], self.q[1], self.qd[0], self.qd[1]]
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// An arm ready to simulate: the parameters plus the lumped inertia constants derived from them.
#[derive(Clone, Debug)]
pub struct Arm {
    params: ArmParams,
    /// `I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2)`
    a: f64,
    /// `m2 l1 lc2`
    b: f64,
    /// `I2 + m2 lc2^2`
    d: f64,
    pub(super) limit: JointLimit,
}

impl Default for Arm {
    fn default() -> Self {
        Self::new(ArmParams::default())
    }
}

impl Arm {
    /// Compiles the parameters. Panics on invalid parameters; use [`Arm::try_new`] for input.
    pub fn new(params: ArmParams) -> Self {
        match Self::try_new(params) {
            Ok(arm) => arm,
            Err(e) => panic!("invalid arm parameters: {e}"),
        }
    }

    /// The arm of `params`, or why they are no arm.
    pub fn try_new(params: ArmParams) -> Result<Self, super::params::ParamError> {
        params.validate()?;
        let p = &params;
        let a = p.i1 + p.m1 * p.lc1 * p.lc1 + p.i2 + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2);
        let b = p.m2 * p.l1 * p.lc2;
        let d = p.i2 + p.m2 * p.lc2 * p.lc2;
        // MuJoCo's dof_invweight0: the diagonal of M^-1 at qpos0 (q = 0).
        let (m11, m12, m22) = (a + 2.0 * b + p.armature[0], d + b, d + p.armature[1]);
        let invweight0 = m11 / (m11 * m22 - m12 * m12);
        let limit = JointLimit::new(p, invweight0);
        Ok(Self { params, a, b, d, limit })
    }

    /// Its parameters.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// Lumped inertia constants `(a, b, d)` of the mass matrix.
    pub fn inertia_constants(&self) -> (f64, f64, f64) {
        (self.a, self.b, self.d)
    }

    /// Motor torque for a control, clamped as MuJoCo's `ctrlrange` does.
    #[inline]
    pub fn torque(&self, action: [f64; 2]) -> [f64; 2] {
        let lim = self.params.ctrl_limit;
        let g = self.params.joint_gears();
        [g[0] * action[0].clamp(-lim, lim), g[1] * action[1].clamp(-lim, lim)]
    }

    /// Mass matrix entries `(M11, M12, M22)` at elbow angle `q2` (M is independent of `q1`).
    #[inline]
    pub fn mass_matrix(&self, q2: f64) -> (f64, f64, f64) {
        let c2 = q2.cos();
        let arm = self.params.armature;
        (self.a + 2.0 * self.b * c2 + arm[0], self.d + self.b * c2, self.d + arm[1])
    }

    /// Kinetic energy `q'^T M q' / 2`, J.
    pub fn kinetic_energy(&self, s: &ArmState) -> f64 {
        let (m11, m12, m22) = self.mass_matrix(s.q[1]);
        let [v1, v2] = s.qd;
        0.5 * (m11 * v1 * v1 + 2.0 * m12 * v1 * v2 + m22 * v2 * v2)
    }

    /// Joint accelerations for torque `tau`, the joint-limit force included.
    #[inline]
    pub fn acceleration(&self, q: [f64; 2], qd: [f64; 2], tau: [f64; 2]) -> [f64; 2] {
        let (s2, c2) = q[1].sin_cos();
        let arm = self.params.armature;
        let damp = self.params.damping;
        let m11 = self.a + 2.0 * self.b * c2 + arm[0];
        let m12 = self.d + self.b * c2;
        let m22 = self.d + arm[1];
        let inv_det = 1.0 / (m11 * m22 - m12 * m12);
        let h = self.b * s2;
        let [v1, v2] = qd;
        // Unconstrained generalized force: tau - D q' - c(q, q').
        let f1 = tau[0] - damp[0] * v1 + h * (2.0 * v1 * v2 + v2 * v2);
        let f2 = tau[1] - damp[1] * v2 - h * v1 * v1;
        let mut acc = [(m22 * f1 - m12 * f2) * inv_det, (m11 * f2 - m12 * f1) * inv_det];
        if let Some((j, f)) = self.limit.force(q[1], v2, acc[1], m11 * inv_det) {
            // acc += M^-1 J^T f, with J^T = (0, j).
            acc[0] -= m12 * inv_det * j * f;
            acc[1] += m11 * inv_det * j * f;
        }
        acc
    }
}
