//! Equations of motion of the planar chain, `M(q) q'' = tau - D q' - c(q, q') + J^T f`: the
//! mass matrix by the composite-rigid-body algorithm, the Coriolis and centrifugal forces by
//! recursive Newton-Euler, armature on the diagonal, and the joint limits' constraint forces
//! (`limit.rs`).

use super::description::{ArmDescription, DescriptionError, MAX_LINKS};
use super::limit::LimitModel;
use super::linalg::{Cholesky, Matrix, Vector};

/// Joint angles (rad) and velocities (rad/s) of an N-link arm, f64.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChainState {
    /// Joint angles, from the base out, rad.
    pub q: Vec<f64>,
    /// Joint velocities, rad/s.
    pub qd: Vec<f64>,
}

impl ChainState {
    /// A state from its angles and velocities.
    pub fn new(q: Vec<f64>, qd: Vec<f64>) -> Self {
        Self { q, qd }
    }

    /// `n` joints at rest at zero.
    pub fn zero(n: usize) -> Self {
        Self { q: vec![0.0; n], qd: vec![0.0; n] }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(&self.qd).all(|v| v.is_finite())
    }
}

/// Why the chain refuses a description, a state or an action.
#[derive(Clone, Debug, PartialEq)]
pub enum ChainError {
    /// The description is invalid.
    Description(DescriptionError),
    /// A vector of the wrong length for the arm.
    Length {
        /// Which input (`q`, `qd`, `action`, `tau`).
        what: &'static str,
        /// The arm's number of joints.
        expected: usize,
        /// The input's length.
        got: usize,
    },
    /// The mass matrix is not positive definite in floating point (inertias too small or
    /// too large to represent), or a state not finite.
    Singular,
}

impl std::fmt::Display for ChainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Description(e) => e.fmt(f),
            Self::Length { what, expected, got } => {
                write!(f, "{what} has {got} entries, the arm {expected} joints")
            }
            Self::Singular => write!(f, "mass matrix not positive definite (or a state not finite)"),
        }
    }
}

impl std::error::Error for ChainError {}

impl From<DescriptionError> for ChainError {
    fn from(e: DescriptionError) -> Self {
        Self::Description(e)
    }
}

/// A validated description compiled for simulation.
#[derive(Clone, Debug)]
pub struct Chain {
    desc: ArmDescription,
    pub(crate) n: usize,
    pub(crate) length: Vector,
    pub(crate) com: Vector,
    mass: Vector,
    inertia: Vector,
    damping: Vector,
    armature: Vector,
    gear: Vector,
    ctrl_range: [[f64; 2]; MAX_LINKS],
    pub(crate) limits: [Option<LimitModel>; MAX_LINKS],
    /// MuJoCo's `dof_invweight0`.
    pub(crate) invweight0: Vector,
}

impl Chain {
    /// Validates and compiles `desc`.
    pub fn new(desc: ArmDescription) -> Result<Self, ChainError> {
        desc.validate()?;
        let n = desc.len();
        let mut c = Self {
            n,
            length: [0.0; MAX_LINKS],
            com: [0.0; MAX_LINKS],
            mass: [0.0; MAX_LINKS],
            inertia: [0.0; MAX_LINKS],
            damping: [0.0; MAX_LINKS],
            armature: [0.0; MAX_LINKS],
            gear: [0.0; MAX_LINKS],
            ctrl_range: [[0.0; 2]; MAX_LINKS],
            limits: [None; MAX_LINKS],
            invweight0: [0.0; MAX_LINKS],
            desc,
        };
        for (i, (l, j)) in c.desc.links.iter().zip(&c.desc.joints).enumerate() {
            c.length[i] = l.length;
            c.com[i] = l.com;
            c.mass[i] = l.mass;
            c.inertia[i] = l.inertia;
            c.damping[i] = j.damping;
            c.armature[i] = j.armature;
            c.gear[i] = j.gear;
            c.ctrl_range[i] = j.ctrl_range;
        }
        // MuJoCo's dof_invweight0: the diagonal of M^-1 at qpos0 (every angle 0), the scale
        // of each limit's regulariser.
        let chol = Cholesky::factor(&c.mass_matrix_at(&[0.0; MAX_LINKS]), n).ok_or(ChainError::Singular)?;
        for i in 0..n {
            let invweight0 = chol.inverse_column(i)[i];
            c.invweight0[i] = invweight0;
            c.limits[i] = c.desc.joints[i]
                .limit
                .soft(c.desc.timestep)
                .map(|s| LimitModel::new(&s, c.desc.timestep, invweight0));
        }
        Ok(c)
    }

    /// Its description.
    pub fn description(&self) -> &ArmDescription {
        &self.desc
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Never true: an arm has at least one joint.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `x` as a fixed vector, if it has one entry per joint.
    pub(crate) fn vector(&self, what: &'static str, x: &[f64]) -> Result<Vector, ChainError> {
        if x.len() != self.n {
            return Err(ChainError::Length { what, expected: self.n, got: x.len() });
        }
        let mut v = [0.0; MAX_LINKS];
        v[..self.n].copy_from_slice(x);
        Ok(v)
    }

    /// Motor torques for a control, each clamped to its joint's control range.
    pub fn torque(&self, action: &[f64]) -> Result<Vec<f64>, ChainError> {
        let a = self.vector("action", action)?;
        Ok(self.torque_of(&a)[..self.n].to_vec())
    }

    pub(crate) fn torque_of(&self, a: &Vector) -> Vector {
        let mut tau = [0.0; MAX_LINKS];
        for i in 0..self.n {
            let [lo, hi] = self.ctrl_range[i];
            tau[i] = self.gear[i] * a[i].clamp(lo, hi);
        }
        tau
    }

    /// Composite-rigid-body algorithm in the plane. With the composite of links k..n (mass
    /// `Mk`, centre of mass `Ck`, inertia `Ik` about it), a unit rate of joint k gives it the
    /// angular momentum about joint j (j <= k) `Ik + Mk (Ck - pj).(Ck - pk)`: that is `M_jk`.
    pub(crate) fn mass_matrix_at(&self, q: &Vector) -> Matrix {
        let n = self.n;
        let f = self.frames(q);
        let mut m = [[0.0; MAX_LINKS]; MAX_LINKS];
        let (mut mass, mut centre, mut inertia) = (0.0, [0.0; 2], 0.0);
        for k in (0..n).rev() {
            let (mk, ck) = (self.mass[k], f.c[k]);
            let total = mass + mk;
            let new_centre =
                [(mass * centre[0] + mk * ck[0]) / total, (mass * centre[1] + mk * ck[1]) / total];
            let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            inertia += mass * d2(centre, new_centre) + self.inertia[k] + mk * d2(ck, new_centre);
            (mass, centre) = (total, new_centre);
            let pk = f.p[k];
            let rk = [centre[0] - pk[0], centre[1] - pk[1]];
            for j in 0..=k {
                let pj = f.p[j];
                let v = inertia + mass * ((centre[0] - pj[0]) * rk[0] + (centre[1] - pj[1]) * rk[1]);
                m[j][k] = v;
                m[k][j] = v;
            }
            m[k][k] += self.armature[k];
        }
        m
    }

    /// Coriolis and centrifugal forces `c(q, q')` by recursive Newton-Euler at `q'' = 0`:
    /// outward, the links' angular rates and the accelerations of their centres of mass;
    /// inward, the force and the moment about each joint that the links beyond it need.
    pub(crate) fn bias_at(&self, q: &Vector, qd: &Vector) -> Vector {
        let n = self.n;
        let f = self.frames(q);
        let mut acc_c = [[0.0; 2]; MAX_LINKS];
        let (mut w, mut acc_p) = (0.0, [0.0; 2]);
        for i in 0..n {
            w += qd[i];
            let w2 = w * w;
            let (p, c, next) = (f.p[i], f.c[i], f.p[i + 1]);
            acc_c[i] = [acc_p[0] - w2 * (c[0] - p[0]), acc_p[1] - w2 * (c[1] - p[1])];
            acc_p = [acc_p[0] - w2 * (next[0] - p[0]), acc_p[1] - w2 * (next[1] - p[1])];
        }
        let cross = |r: [f64; 2], v: [f64; 2]| r[0] * v[1] - r[1] * v[0];
        let mut bias = [0.0; MAX_LINKS];
        let (mut force, mut moment) = ([0.0; 2], 0.0);
        for i in (0..n).rev() {
            let (p, c, next) = (f.p[i], f.c[i], f.p[i + 1]);
            let fi = [self.mass[i] * acc_c[i][0], self.mass[i] * acc_c[i][1]];
            moment = moment
                + cross([next[0] - p[0], next[1] - p[1]], force)
                + cross([c[0] - p[0], c[1] - p[1]], fi);
            force = [force[0] + fi[0], force[1] + fi[1]];
            bias[i] = moment;
        }
        bias
    }

    /// Joint accelerations under torque `tau`, the joint limits' constraint forces included.
    pub(crate) fn acceleration_of(
        &self,
        q: &Vector,
        qd: &Vector,
        tau: &Vector,
    ) -> Result<Vector, ChainError> {
        let n = self.n;
        let chol = Cholesky::factor(&self.mass_matrix_at(q), n).ok_or(ChainError::Singular)?;
        let c = self.bias_at(q, qd);
        let mut force = [0.0; MAX_LINKS];
        for i in 0..n {
            force[i] = tau[i] - self.damping[i] * qd[i] - c[i];
        }
        let acc0 = chol.solve(&force);
        Ok(self.constrain(&chol, q, qd, acc0))
    }

    /// The mass matrix at `q`, armature included (row-major, n x n).
    pub fn mass_matrix(&self, q: &[f64]) -> Result<Vec<Vec<f64>>, ChainError> {
        let m = self.mass_matrix_at(&self.vector("q", q)?);
        Ok(m[..self.n].iter().map(|r| r[..self.n].to_vec()).collect())
    }

    /// Coriolis and centrifugal forces `c(q, q')`, N m.
    pub fn bias(&self, s: &ChainState) -> Result<Vec<f64>, ChainError> {
        let (q, qd) = (self.vector("q", &s.q)?, self.vector("qd", &s.qd)?);
        Ok(self.bias_at(&q, &qd)[..self.n].to_vec())
    }

    /// Joint accelerations of `s` under torques `tau` (limits included), rad/s^2.
    pub fn acceleration(&self, s: &ChainState, tau: &[f64]) -> Result<Vec<f64>, ChainError> {
        let (q, qd, tau) = (self.vector("q", &s.q)?, self.vector("qd", &s.qd)?, self.vector("tau", tau)?);
        Ok(self.acceleration_of(&q, &qd, &tau)?[..self.n].to_vec())
    }

    /// Kinetic energy `q'^T M q' / 2` (armature included), J.
    pub fn kinetic_energy(&self, s: &ChainState) -> Result<f64, ChainError> {
        let (q, qd) = (self.vector("q", &s.q)?, self.vector("qd", &s.qd)?);
        let m = self.mass_matrix_at(&q);
        let mut e = 0.0;
        for i in 0..self.n {
            for j in 0..self.n {
                e += qd[i] * m[i][j] * qd[j];
            }
        }
        Ok(0.5 * e)
    }
}
