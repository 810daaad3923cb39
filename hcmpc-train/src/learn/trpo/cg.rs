//! Conjugate gradient for `F x = g` with F symmetric positive (semi-)definite, given only
//! products `F v` (Fisher-vector products never form F).

use super::dot;

/// Settings; rllab/TRPO use 10 iterations and a residual tolerance of 1e-10.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CgConfig {
    /// Maximum iterations.
    pub iterations: usize,
    /// Stop when the squared residual falls below this.
    pub residual_tol: f64,
    /// Added as `damping · v` to every product (keeps a near-singular F solvable).
    pub damping: f64,
}

impl Default for CgConfig {
    fn default() -> Self {
        Self { iterations: 10, residual_tol: 1e-10, damping: 1e-3 }
    }
}

/// Result of a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct CgResult {
    /// Approximate solution.
    pub x: Vec<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Final squared residual |g − (F + damping I) x|².
    pub residual: f64,
}

/// Solves `(F + damping I) x = g` where `fvp(v)` returns `F v`.
pub fn cg<F: FnMut(&[f64]) -> Vec<f64>>(mut fvp: F, g: &[f64], cfg: &CgConfig) -> CgResult {
    let n = g.len();
    let mut x = vec![0.0; n];
    let mut r = g.to_vec();
    let mut p = g.to_vec();
    let mut rr = dot(&r, &r);
    let mut it = 0;
    while it < cfg.iterations && rr > cfg.residual_tol {
        let mut ap = fvp(&p);
        for (a, pi) in ap.iter_mut().zip(&p) {
            *a += cfg.damping * pi;
        }
        let pap = dot(&p, &ap);
        if !(pap > 0.0) {
            break; // direction of non-positive curvature: F is not positive definite here
        }
        let alpha = rr / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        let rr_new = dot(&r, &r);
        let beta = rr_new / rr;
        for i in 0..n {
            p[i] = r[i] + beta * p[i];
        }
        rr = rr_new;
        it += 1;
    }
    CgResult { x, iterations: it, residual: rr }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dense Cholesky solve, the reference.
    fn solve(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut l = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..=i {
                let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
                l[i][j] = if i == j { (a[i][i] - s).sqrt() } else { (a[i][j] - s) / l[j][j] };
            }
        }
        let mut y = vec![0.0; n];
        for i in 0..n {
            y[i] = (b[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            x[i] = (y[i] - (i + 1..n).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
        }
        x
    }

    #[test]
    fn matches_a_direct_solve() {
        // A = Jᵀ J + 0.1 I, the shape of a Fisher matrix.
        let n = 12;
        let j: Vec<Vec<f64>> =
            (0..20).map(|r| (0..n).map(|c| ((r * 7 + c * 3) % 11) as f64 / 11.0 - 0.4).collect()).collect();
        let a: Vec<Vec<f64>> = (0..n)
            .map(|p| {
                (0..n)
                    .map(|q| (0..20).map(|r| j[r][p] * j[r][q]).sum::<f64>() + if p == q { 0.1 } else { 0.0 })
                    .collect()
            })
            .collect();
        let g: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let fvp = |v: &[f64]| (0..n).map(|p| (0..n).map(|q| a[p][q] * v[q]).sum()).collect::<Vec<f64>>();
        let cfg = CgConfig { iterations: 100, residual_tol: 1e-20, damping: 0.0 };
        let r = cg(fvp, &g, &cfg);
        let x = solve(&a, &g);
        for (u, v) in r.x.iter().zip(&x) {
            assert!((u - v).abs() < 1e-8, "{u} vs {v}");
        }
        assert!(r.iterations <= 2 * n, "CG converges in about n steps: {}", r.iterations);
        // Ten iterations (TRPO's default) already get close on this 12-dim problem.
        let r10 = cg(fvp, &g, &CgConfig { iterations: 10, residual_tol: 1e-20, damping: 0.0 });
        assert!(r10.residual < 1e-6 * dot(&g, &g), "{}", r10.residual);
    }

    #[test]
    fn damping_is_added() {
        let fvp = |v: &[f64]| v.iter().map(|x| 2.0 * x).collect::<Vec<f64>>();
        let r = cg(fvp, &[3.0, -6.0], &CgConfig { iterations: 10, residual_tol: 1e-30, damping: 1.0 });
        assert!((r.x[0] - 1.0).abs() < 1e-12 && (r.x[1] + 2.0).abs() < 1e-12);
    }
}
