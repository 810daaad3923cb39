//! Discounted returns and generalized advantage estimation (Schulman et al. 2016) over one
//! episode. An episode that ran out of time is truncated (its tail value is bootstrapped by
//! the caller with `last_value`), a failed one (learning from failure) is terminal: its
//! failure cost already is the rest of the episode.

/// Σ_k γ^k r_{t+k} for every t, bootstrapped with `last_value` after the last reward.
pub fn discounted_returns(rewards: &[f64], gamma: f64, last_value: f64) -> Vec<f64> {
    let mut out = vec![0.0; rewards.len()];
    let mut acc = last_value;
    for (o, r) in out.iter_mut().zip(rewards).rev() {
        acc = r + gamma * acc;
        *o = acc;
    }
    out
}

/// GAE(γ, λ): A_t = Σ_k (γλ)^k δ_{t+k}, δ_t = r_t + γ V_{t+1} − V_t, with V after the last
/// step = `last_value` (0 for a terminal episode).
pub fn gae(rewards: &[f64], values: &[f64], gamma: f64, lambda: f64, last_value: f64) -> Vec<f64> {
    let n = rewards.len().min(values.len());
    let mut adv = vec![0.0; n];
    let mut acc = 0.0;
    for t in (0..n).rev() {
        let next = if t + 1 < n { values[t + 1] } else { last_value };
        let delta = rewards[t] + gamma * next - values[t];
        acc = delta + gamma * lambda * acc;
        adv[t] = acc;
    }
    adv
}

/// Shifts and scales advantages to mean 0, std 1 (TRPO's usual centring).
pub fn standardize(adv: &mut [f64]) {
    let n = adv.len() as f64;
    if adv.is_empty() {
        return;
    }
    let mean = adv.iter().sum::<f64>() / n;
    let var = adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n;
    let sd = var.sqrt() + 1e-8;
    adv.iter_mut().for_each(|a| *a = (*a - mean) / sd);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_by_brute_force() {
        let r = [1.0, -2.0, 0.5, 3.0];
        let g = 0.9;
        let out = discounted_returns(&r, g, 10.0);
        for t in 0..4 {
            let mut want = 0.0;
            for (k, rk) in r[t..].iter().enumerate() {
                want += g.powi(k as i32) * rk;
            }
            want += g.powi((4 - t) as i32) * 10.0;
            assert!((out[t] - want).abs() < 1e-12);
        }
    }

    #[test]
    fn gae_limits() {
        let r = [1.0, 0.0, -1.0, 2.0, 0.5];
        let v = [0.3, -0.2, 0.8, 0.1, 0.0];
        let g = 0.99;
        // λ = 1: A_t = discounted return − V_t.
        let a1 = gae(&r, &v, g, 1.0, 0.7);
        let ret = discounted_returns(&r, g, 0.7);
        for t in 0..5 {
            assert!((a1[t] - (ret[t] - v[t])).abs() < 1e-12);
        }
        // λ = 0: A_t = one-step TD error.
        let a0 = gae(&r, &v, g, 0.0, 0.7);
        for t in 0..5 {
            let next = if t < 4 { v[t + 1] } else { 0.7 };
            assert!((a0[t] - (r[t] + g * next - v[t])).abs() < 1e-12);
        }
        let mut s = a1.clone();
        standardize(&mut s);
        let m: f64 = s.iter().sum::<f64>() / 5.0;
        assert!(m.abs() < 1e-12);
    }
}
