//! Diagonal Gaussian policy densities: π(a|s) = N(μ(s), diag(σ²)).

/// ln N(a; μ, diag σ²).
pub fn log_prob(a: &[f64], mean: &[f64], log_std: &[f64]) -> f64 {
    let mut lp = 0.0;
    for ((a, m), ls) in a.iter().zip(mean).zip(log_std) {
        let z = (a - m) / ls.exp();
        lp += -0.5 * z * z - ls - 0.5 * (2.0 * std::f64::consts::PI).ln();
    }
    lp
}

/// KL(N(μ₀, σ₀²) ‖ N(μ₁, σ₁²)) summed over dimensions.
pub fn kl(mean0: &[f64], log_std0: &[f64], mean1: &[f64], log_std1: &[f64]) -> f64 {
    let mut k = 0.0;
    for i in 0..mean0.len() {
        let (s0, s1) = (log_std0[i].exp(), log_std1[i].exp());
        k += log_std1[i] - log_std0[i] + (s0 * s0 + (mean0[i] - mean1[i]).powi(2)) / (2.0 * s1 * s1) - 0.5;
    }
    k
}

/// Entropy of N(·, diag σ²).
pub fn entropy(log_std: &[f64]) -> f64 {
    log_std.iter().map(|ls| ls + 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_is_zero_on_itself_and_matches_the_closed_form() {
        let (m, ls) = ([0.3, -1.0], [0.2f64.ln(), 1.3f64.ln()]);
        assert!(kl(&m, &ls, &m, &ls).abs() < 1e-15);
        // Same σ: KL = |Δμ|² / (2σ²).
        let m1 = [0.5, -1.0];
        assert!((kl(&m, &ls, &m1, &ls) - 0.04 / (2.0 * 0.04)).abs() < 1e-12);
        assert!(kl(&m, &ls, &m1, &[0.0, 0.0]) > 0.0);
    }

    #[test]
    fn log_prob_integrates_to_one() {
        // 1-D Riemann sum of the density.
        let (m, ls) = ([0.4], [0.7f64.ln()]);
        let mut s = 0.0;
        let h = 1e-3;
        let mut x = -10.0;
        while x < 10.0 {
            s += log_prob(&[x], &m, &ls).exp() * h;
            x += h;
        }
        assert!((s - 1.0).abs() < 1e-6);
        assert!(
            (entropy(&[0.0]) - 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln()).abs() < 1e-15
        );
    }
}
