//! rllab's `LinearFeatureBaseline`: V(s_t) = w · [o, o², t/100, (t/100)², (t/100)³, 1],
//! fitted by ridge regression on the empirical returns (observations clipped to ±10).

/// Fitted coefficients (empty = not fitted: predicts 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinearFeatureBaseline {
    coeffs: Vec<f64>,
    /// Ridge coefficient; rllab's 1e-5, multiplied by 10 until the solve succeeds.
    pub reg: f64,
}

fn features(obs: &[f64], t: usize, out: &mut Vec<f64>) {
    out.clear();
    out.extend(obs.iter().map(|o| o.clamp(-10.0, 10.0)));
    out.extend(obs.iter().map(|o| o.clamp(-10.0, 10.0).powi(2)));
    let a = t as f64 / 100.0;
    out.extend([a, a * a, a * a * a, 1.0]);
}

/// Solves the SPD system `a x = b` (row-major `n x n`) by Cholesky; `None` if not SPD.
fn cholesky_solve(a: &[f64], b: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            if i == j {
                let d = a[i * n + i] - s;
                if !(d > 0.0) {
                    return None;
                }
                l[i * n + i] = d.sqrt();
            } else {
                l[i * n + j] = (a[i * n + j] - s) / l[j * n + j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (y[i] - (i + 1..n).map(|k| l[k * n + i] * x[k]).sum::<f64>()) / l[i * n + i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

impl LinearFeatureBaseline {
    /// Unfitted, ridge 1e-5.
    pub fn new() -> Self {
        Self { coeffs: Vec::new(), reg: 1e-5 }
    }

    /// Fits to episodes: `obs[e][t]` observations, `returns[e][t]` discounted returns.
    pub fn fit(&mut self, obs: &[Vec<Vec<f64>>], returns: &[Vec<f64>]) {
        let Some(dim) = obs.iter().flatten().next().map(|o| 2 * o.len() + 4) else { return };
        let mut xtx = vec![0.0; dim * dim];
        let mut xty = vec![0.0; dim];
        let mut f = Vec::with_capacity(dim);
        for (ep, rets) in obs.iter().zip(returns) {
            for (t, (o, r)) in ep.iter().zip(rets).enumerate() {
                features(o, t, &mut f);
                for i in 0..dim {
                    xty[i] += f[i] * r;
                    for j in 0..dim {
                        xtx[i * dim + j] += f[i] * f[j];
                    }
                }
            }
        }
        let mut reg = self.reg;
        for _ in 0..8 {
            let mut a = xtx.clone();
            for i in 0..dim {
                a[i * dim + i] += reg;
            }
            if let Some(w) = cholesky_solve(&a, &xty, dim) {
                self.coeffs = w;
                return;
            }
            reg *= 10.0;
        }
    }

    /// The fitted coefficients (empty when unfitted), for checkpoints.
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// A baseline with these coefficients (what [`coeffs`](Self::coeffs) returned).
    pub fn from_coeffs(coeffs: Vec<f64>, reg: f64) -> Self {
        Self { coeffs, reg }
    }

    /// V for every step of one episode.
    pub fn predict(&self, obs: &[Vec<f64>]) -> Vec<f64> {
        let mut f = Vec::new();
        obs.iter()
            .enumerate()
            .map(|(t, o)| {
                features(o, t, &mut f);
                if self.coeffs.len() == f.len() {
                    f.iter().zip(&self.coeffs).map(|(a, b)| a * b).sum()
                } else {
                    0.0
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_target_in_its_feature_span() {
        // Returns that are exactly linear in the features are fitted (up to the ridge).
        let target = |o: &[f64], t: usize| 2.0 * o[0] - 0.5 * o[1] * o[1] + 3.0 * (t as f64 / 100.0) + 1.0;
        let mut obs = Vec::new();
        let mut rets = Vec::new();
        for e in 0..20 {
            let ep: Vec<Vec<f64>> = (0..50)
                .map(|t| vec![((e * 50 + t) as f64 * 0.37).sin(), ((e + t) as f64 * 0.11).cos()])
                .collect();
            rets.push(ep.iter().enumerate().map(|(t, o)| target(o, t)).collect());
            obs.push(ep);
        }
        let mut b = LinearFeatureBaseline::new();
        assert_eq!(b.predict(&obs[0]), vec![0.0; 50], "unfitted predicts 0");
        b.fit(&obs, &rets);
        for (ep, r) in obs.iter().zip(&rets) {
            for (p, r) in b.predict(ep).iter().zip(r) {
                assert!((p - r).abs() < 1e-3, "{p} vs {r}");
            }
        }
    }

    #[test]
    fn survives_degenerate_features() {
        // Constant observations make XᵀX singular; the ridge handles it.
        let obs = vec![vec![vec![1.0, 1.0]; 10]];
        let rets = vec![vec![5.0; 10]];
        let mut b = LinearFeatureBaseline::new();
        b.fit(&obs, &rets);
        assert!(b.predict(&obs[0]).iter().all(|v| (v - 5.0).abs() < 1e-2));
    }
}
