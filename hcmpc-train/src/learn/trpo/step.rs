//! The TRPO update: natural gradient by CG, step scaled to the KL bound, backtracking line
//! search that accepts only an improving step inside the trust region.

use super::cg::{CgConfig, cg};
use super::dot;

/// Trust-region settings (rllab's defaults but δ_TRPO, which the thesis sets: 0.001-0.05).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrustRegion {
    /// δ_TRPO: bound on the mean KL between the old and the new policy.
    pub max_kl: f64,
    /// Conjugate-gradient settings.
    pub cg: CgConfig,
    /// Backtracking settings.
    pub line_search: LineSearch,
}

/// Backtracking line search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineSearch {
    /// Step shrink factor per try.
    pub ratio: f64,
    /// Tries before giving up (keeping the old parameters).
    pub max_backtracks: usize,
}

impl Default for TrustRegion {
    fn default() -> Self {
        Self {
            max_kl: 0.01,
            cg: CgConfig::default(),
            line_search: LineSearch { ratio: 0.8, max_backtracks: 15 },
        }
    }
}

/// What one update did.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOutcome {
    /// The new parameters (the old ones when no step was accepted).
    pub params: Vec<f64>,
    /// A step was accepted.
    pub accepted: bool,
    /// Mean KL of the accepted step (0 when none).
    pub kl: f64,
    /// Surrogate improvement of the accepted step.
    pub improvement: f64,
    /// Step fractions tried.
    pub backtracks: usize,
    /// CG iterations.
    pub cg_iterations: usize,
}

/// One TRPO update from `params`: `grad` is ∇ of the surrogate (to maximise), `fvp(v)` the
/// Fisher-vector product at `params`, `evaluate(θ)` returns (surrogate, mean KL to the old
/// policy) at θ.
pub fn natural_step<F, E>(
    params: &[f64],
    grad: &[f64],
    fvp: F,
    mut evaluate: E,
    tr: &TrustRegion,
) -> StepOutcome
where
    F: FnMut(&[f64]) -> Vec<f64>,
    E: FnMut(&[f64]) -> (f64, f64),
{
    let mut fvp = fvp;
    let keep = |backtracks, cg_iterations| StepOutcome {
        params: params.to_vec(),
        accepted: false,
        kl: 0.0,
        improvement: 0.0,
        backtracks,
        cg_iterations,
    };
    let sol = cg(&mut fvp, grad, &tr.cg);
    let fs = fvp(&sol.x);
    let shs = 0.5 * dot(&sol.x, &fs);
    if !(shs > 0.0) || !shs.is_finite() {
        return keep(0, sol.iterations);
    }
    // 0.5 (βs)ᵀ F (βs) = δ  ⇒  β = sqrt(δ / shs).
    let beta = (tr.max_kl / shs).sqrt();
    let full: Vec<f64> = sol.x.iter().map(|s| beta * s).collect();
    let (surr0, _) = evaluate(params);
    let mut frac = 1.0;
    for k in 0..tr.line_search.max_backtracks {
        let cand: Vec<f64> = params.iter().zip(&full).map(|(p, s)| p + frac * s).collect();
        let (surr, kl) = evaluate(&cand);
        let improvement = surr - surr0;
        if improvement > 0.0 && kl <= tr.max_kl && kl.is_finite() {
            return StepOutcome {
                params: cand,
                accepted: true,
                kl,
                improvement,
                backtracks: k + 1,
                cg_iterations: sol.iterations,
            };
        }
        frac *= tr.line_search.ratio;
    }
    keep(tr.line_search.max_backtracks, sol.iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::trpo::gaussian::kl;

    /// A linear-Gaussian "policy" μ(s) = θ·s over fixed states with σ = 0.5; the surrogate is a
    /// quadratic with its maximum at θ*; KL is exact, F = Jᵀ Σ⁻¹ J / n.
    #[test]
    fn accepted_steps_improve_and_respect_the_kl_bound() {
        let states: Vec<[f64; 3]> =
            (0..40).map(|i| [(i as f64 * 0.3).sin(), (i as f64 * 0.7).cos(), 1.0]).collect();
        let sigma = 0.5f64;
        let ls = [sigma.ln()];
        let target = [1.0, -2.0, 0.5];
        let mean = |th: &[f64], s: &[f64; 3]| th.iter().zip(s).map(|(a, b)| a * b).sum::<f64>();
        let surrogate = |th: &[f64]| -> f64 {
            -states.iter().map(|s| (mean(th, s) - mean(&target, s)).powi(2)).sum::<f64>()
                / states.len() as f64
        };
        let mut theta = vec![0.0; 3];
        for max_kl in [0.001, 0.01, 0.05] {
            let tr = TrustRegion { max_kl, ..TrustRegion::default() };
            for _ in 0..5 {
                let old = theta.clone();
                let n = states.len() as f64;
                let grad: Vec<f64> = (0..3)
                    .map(|j| {
                        -2.0 * states.iter().map(|s| (mean(&old, s) - mean(&target, s)) * s[j]).sum::<f64>()
                            / n
                    })
                    .collect();
                let fvp = |v: &[f64]| -> Vec<f64> {
                    (0..3)
                        .map(|j| states.iter().map(|s| s[j] * mean(v, s)).sum::<f64>() / (n * sigma * sigma))
                        .collect()
                };
                let old_c = old.clone();
                let evaluate = |th: &[f64]| {
                    let k =
                        states.iter().map(|s| kl(&[mean(&old_c, s)], &ls, &[mean(th, s)], &ls)).sum::<f64>()
                            / n;
                    (surrogate(th), k)
                };
                let out = natural_step(&old, &grad, fvp, evaluate, &tr);
                assert!(out.accepted);
                assert!(out.kl <= max_kl, "kl {} > {max_kl}", out.kl);
                assert!(surrogate(&out.params) > surrogate(&old));
                // The full step lands on the bound: the first try's KL is max_kl (quadratic KL).
                if out.backtracks == 1 {
                    assert!((out.kl - max_kl).abs() < 0.05 * max_kl, "{} vs {max_kl}", out.kl);
                }
                theta = out.params;
            }
        }
        assert!(surrogate(&theta) > -0.5, "made progress: {}", surrogate(&theta));
    }

    #[test]
    fn no_improving_step_keeps_the_parameters() {
        // A gradient that points the wrong way: every candidate makes the surrogate worse.
        let out = natural_step(
            &[1.0, 2.0],
            &[1.0, 0.0],
            |v: &[f64]| v.to_vec(),
            |th: &[f64]| (-(th[0] - 1.0), 0.0),
            &TrustRegion::default(),
        );
        assert!(!out.accepted);
        assert_eq!(out.params, vec![1.0, 2.0]);
    }
}
