//! Joint limits as MuJoCo's soft constraints, any number active at once.
//!
//! Each joint whose angle is past a bound is one constraint row (`J = +e_j` below the lower
//! bound, `-e_j` above the upper), with MuJoCo's impedance, reference acceleration and
//! regulariser `R` (scaled by the joint's `dof_invweight0`). MuJoCo's solvers (Newton, the
//! default; PGS; CG) minimise the same convex cost, whose optimum is the solution of the
//! linear complementarity problem
//!
//! ```text
//! (A + R) f = a_ref - J a0 + w,   f >= 0, w >= 0, f.w = 0,   A = J M^-1 J^T,
//! ```
//!
//! with `a0` the unconstrained acceleration; the acceleration is then `a0 + M^-1 J^T f`.
//! `A + R` is symmetric positive definite, so the solution is unique; it is found exactly
//! (up to rounding) by principal pivoting (Murty's least-index rule), where MuJoCo iterates
//! to its tolerance. One active row reduces to `f = max(0, (a_ref - J a0) / (A + R))`, what
//! `sim/limit.rs` computes for Reacher's elbow.

use super::description::{MAX_LINKS, SoftLimit};
use super::dynamics::Chain;
use super::linalg::{Cholesky, Matrix, Vector};

/// MuJoCo's `mjMINVAL`, the floor of the regulariser.
const MIN_VAL: f64 = 1e-15;
/// MuJoCo's bounds on the impedance.
const MIN_IMP: f64 = 1e-4;
const MAX_IMP: f64 = 0.9999;

#[derive(Clone, Copy, Debug)]
pub(crate) struct LimitModel {
    lo: f64,
    hi: f64,
    /// Stiffness `1 / (dmax tc dampratio)^2`.
    k: f64,
    /// Damping `2 / (dmax tc)`.
    b: f64,
    dmin: f64,
    dmax: f64,
    width: f64,
    mid: f64,
    power: f64,
    /// MuJoCo's `dof_invweight0` of the joint.
    invweight0: f64,
}

/// One active limit: joint, sign of `J`, reference acceleration, regulariser.
#[derive(Clone, Copy, Default)]
struct Row {
    joint: usize,
    sign: f64,
    aref: f64,
    reg: f64,
}

impl LimitModel {
    pub(crate) fn new(s: &SoftLimit, timestep: f64, invweight0: f64) -> Self {
        let [dmin, dmax, width, mid, power] = s.solimp;
        let dmin = dmin.clamp(MIN_IMP, MAX_IMP);
        let dmax = dmax.clamp(MIN_IMP, MAX_IMP);
        // MuJoCo's "refsafe": the time constant is never below two integrator steps.
        let tc = s.solref[0].max(2.0 * timestep);
        let dr = s.solref[1];
        Self {
            lo: s.range[0],
            hi: s.range[1],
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

    /// `[lower, upper]`, rad.
    pub(crate) fn range(&self) -> [f64; 2] {
        [self.lo, self.hi]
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

    /// The row of joint `joint` at angle `q`, velocity `v`, if a bound is passed (MuJoCo
    /// instantiates a limit row when its distance is below the margin, 0).
    fn row(&self, joint: usize, q: f64, v: f64) -> Option<Row> {
        let (r, sign) = if q < self.lo {
            (q - self.lo, 1.0)
        } else if q > self.hi {
            (self.hi - q, -1.0)
        } else {
            return None;
        };
        let imp = self.impedance(r);
        let aref = -self.b * sign * v - self.k * imp * r;
        let reg = ((1.0 - imp) / imp * self.invweight0).max(MIN_VAL);
        Some(Row { joint, sign, aref, reg })
    }
}

impl Chain {
    /// The acceleration `acc0` (unconstrained, `chol` the mass matrix's factor) with the
    /// active limits' forces added.
    pub(crate) fn constrain(&self, chol: &Cholesky, q: &Vector, qd: &Vector, acc0: Vector) -> Vector {
        let mut rows = [Row::default(); MAX_LINKS];
        let mut k = 0;
        for j in 0..self.n {
            if let Some(row) = self.limits[j].as_ref().and_then(|l| l.row(j, q[j], qd[j])) {
                rows[k] = row;
                k += 1;
            }
        }
        if k == 0 {
            return acc0;
        }
        // Columns of M^-1 J^T, the Delassus matrix A + R and the right-hand side.
        let mut cols = [[0.0; MAX_LINKS]; MAX_LINKS];
        for (col, r) in cols.iter_mut().zip(&rows[..k]) {
            *col = chol.inverse_column(r.joint);
            col.iter_mut().for_each(|x| *x *= r.sign);
        }
        let mut h = [[0.0; MAX_LINKS]; MAX_LINKS];
        let mut rhs = [0.0; MAX_LINKS];
        for (a, ra) in rows[..k].iter().enumerate() {
            for (b, col) in cols[..k].iter().enumerate() {
                h[a][b] = ra.sign * col[ra.joint];
            }
            h[a][a] += ra.reg;
            rhs[a] = ra.aref - ra.sign * acc0[ra.joint];
        }
        let f = solve_lcp(&h, &rhs, k);
        let mut acc = acc0;
        for (col, fa) in cols[..k].iter().zip(&f[..k]) {
            for i in 0..self.n {
                acc[i] += col[i] * fa;
            }
        }
        acc
    }
}

/// The solution `f` of `H f = b + w, f >= 0, w >= 0, f.w = 0` for a symmetric positive
/// definite `H` (k x k), by principal pivoting with Murty's least-index rule, which ends for
/// every P-matrix: solve the rows of the guessed active set as equalities, then move the
/// first row that breaks a sign condition across.
pub(crate) fn solve_lcp(h: &Matrix, b: &Vector, k: usize) -> Vector {
    let scale = b[..k].iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let tol = 1e-13 * scale;
    let mut active = [false; MAX_LINKS];
    for i in 0..k {
        active[i] = b[i] > 0.0;
    }
    let mut f = [0.0; MAX_LINKS];
    // Murty's rule needs at most 2^k pivots.
    for _ in 0..=(1usize << k) {
        f = solve_active(h, b, k, &active);
        let broken = (0..k).find(|&i| {
            if active[i] { f[i] < -tol } else { (0..k).map(|j| h[i][j] * f[j]).sum::<f64>() - b[i] < -tol }
        });
        match broken {
            Some(i) => active[i] = !active[i],
            None => break,
        }
    }
    f.iter_mut().for_each(|x| *x = x.max(0.0));
    f
}

/// `f` with `H_SS f_S = b_S` on the active set `S` and 0 elsewhere.
fn solve_active(h: &Matrix, b: &Vector, k: usize, active: &[bool; MAX_LINKS]) -> Vector {
    let mut idx = [0usize; MAX_LINKS];
    let mut m = 0;
    for i in 0..k {
        if active[i] {
            idx[m] = i;
            m += 1;
        }
    }
    let mut sub = [[0.0; MAX_LINKS]; MAX_LINKS];
    let mut rhs = [0.0; MAX_LINKS];
    for a in 0..m {
        for c in 0..m {
            sub[a][c] = h[idx[a]][idx[c]];
        }
        rhs[a] = b[idx[a]];
    }
    let mut f = [0.0; MAX_LINKS];
    // Principal blocks of a positive definite H are positive definite.
    if let Some(chol) = Cholesky::factor(&sub, m) {
        let x = chol.solve(&rhs);
        for a in 0..m {
            f[idx[a]] = x[a];
        }
    }
    f
}

#[cfg(test)]
impl LimitModel {
    pub(crate) fn invweight0_for_test(&self) -> f64 {
        self.invweight0
    }

    /// `(joint, sign of J, aref, R)` of the active row.
    pub(crate) fn row_for_test(&self, joint: usize, q: f64, v: f64) -> Option<(usize, f64, f64, f64)> {
        self.row(joint, q, v).map(|r| (r.joint, r.sign, r.aref, r.reg))
    }
}
