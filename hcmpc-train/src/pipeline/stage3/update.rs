//! Alg. 2, line 26 (eq. 2.14): the TRPO update of μ_φ on one iteration's episodes.
//!
//! * Advantages: discounted returns, rllab's [`LinearFeatureBaseline`] (predicted with the
//!   fit of the previous iteration, then refit on this batch, as rllab does), GAE(γ, λ),
//!   standardized.
//! * Surrogate `L(φ) = mean_n r_n(φ) A_n`, `r_n = π_φ(a_n|o_n) / π_old(a_n|o_n)`, `a_n` the
//!   recorded unclipped Gaussian draw (the density was of that draw; clipping happens after).
//!   π_old is the current π_TRPO at o_n, also for the steps whose draw came from π_primary
//!   (the thesis treats every executed action as π's sample; the filter's selection already
//!   makes the executed distribution differ from π's).
//! * Σ fixed (the thesis' hand-set std, the default): KL(π_old ‖ π_φ)(s) =
//!   Σ_d (μ_d − μ_old,d)² / (2σ_d²), F = Jᵀ Σ⁻¹ J / N ([`crate::learn::nn::fisher_vector_product`]),
//!   ∇L by [`Net::backward`]; both in the network's f32, converted to f64 for
//!   [`natural_step`]. Candidate parameters are rounded to f32 before the surrogate and KL are
//!   evaluated, so the accepted KL is the KL of the parameters that are kept.
//! * Learnable log-std (option `stage3.learn_std`): θ = (φ, log σ) with one state-independent
//!   log σ per action dimension (rllab's `GaussianMLPPolicy` with `adaptive_std = False`). The
//!   Fisher matrix is block-diagonal: the μ block as above, the log σ block 2·I.

use super::collect::Episode;
use crate::learn::nn::{Net, Workspace, fisher_vector_product};
use crate::learn::trpo::baseline::LinearFeatureBaseline;
use crate::learn::trpo::cg::CgConfig;
use crate::learn::trpo::gae::{discounted_returns, gae, standardize};
use crate::learn::trpo::{LineSearch, StepOutcome, TrustRegion, natural_step};

/// Settings of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The KL bound δ_TRPO, the conjugate gradient and the line search.
    pub trust_region: TrustRegion,
    /// Discount γ.
    pub gamma: f64,
    /// GAE's λ.
    pub lambda: f64,
    /// Learn log σ with φ.
    pub learn_std: bool,
}

impl Settings {
    /// From the configuration's `[stage3]` keys.
    pub fn new(max_kl: f64, gamma: f64, lambda: f64, learn_std: bool, cg_iters: usize, damping: f64) -> Self {
        Self {
            trust_region: TrustRegion {
                max_kl,
                cg: CgConfig { iterations: cg_iters, damping, ..CgConfig::default() },
                line_search: LineSearch { ratio: 0.8, max_backtracks: 15 },
            },
            gamma,
            lambda,
            learn_std,
        }
    }
}

/// A batch flattened for the network: observations feature-major, draws of `A` actions
/// (the arm's 2 by default), advantages.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch<const A: usize = 2> {
    /// Samples in the batch.
    pub n: usize,
    /// `obs[i * n + k]`.
    pub obs: Vec<f32>,
    /// The drawn actions.
    pub actions: Vec<[f64; A]>,
    /// Standardised advantages.
    pub adv: Vec<f64>,
}

/// Advantages of every step (episodes in order), the baseline refit afterwards.
pub fn advantages<const O: usize>(
    episodes: &[Episode<O>],
    baseline: &mut LinearFeatureBaseline,
    gamma: f64,
    lambda: f64,
) -> Vec<f64> {
    let obs: Vec<Vec<Vec<f64>>> = episodes
        .iter()
        .map(|e| e.steps.iter().map(|s| s.obs.iter().map(|&o| o as f64).collect()).collect())
        .collect();
    let rewards: Vec<Vec<f64>> =
        episodes.iter().map(|e| e.steps.iter().map(|s| s.reward).collect()).collect();
    advantages_of(&obs, &rewards, baseline, gamma, lambda)
}

/// [`advantages`] of episodes given as their observations and rewards, step by step.
pub fn advantages_of(
    obs: &[Vec<Vec<f64>>],
    rewards: &[Vec<f64>],
    baseline: &mut LinearFeatureBaseline,
    gamma: f64,
    lambda: f64,
) -> Vec<f64> {
    let mut adv = Vec::new();
    let mut returns = Vec::new();
    for (o, r) in obs.iter().zip(rewards) {
        // Every episode is terminal here: it ran to T or failed (the reset ends it).
        let v = baseline.predict(o);
        adv.extend(gae(r, &v, gamma, lambda, 0.0));
        returns.push(discounted_returns(r, gamma, 0.0));
    }
    baseline.fit(obs, &returns);
    standardize(&mut adv);
    adv
}

/// The batch of `episodes` with advantages.
pub fn batch<const O: usize>(episodes: &[Episode<O>], adv: Vec<f64>) -> Batch {
    let n: usize = episodes.iter().map(|e| e.steps.len()).sum();
    assert_eq!(adv.len(), n);
    let mut obs = vec![0.0f32; O * n];
    let mut actions = Vec::with_capacity(n);
    for (k, s) in episodes.iter().flat_map(|e| e.steps.iter()).enumerate() {
        for i in 0..O {
            obs[i * n + k] = s.obs[i];
        }
        actions.push([s.raw_action[0] as f64, s.raw_action[1] as f64]);
    }
    Batch { n, obs, actions, adv }
}

/// What an update did.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// What the natural step and its line search did.
    pub outcome: StepOutcome,
    /// Surrogate before and after (0 before, by construction).
    pub surrogate_after: f64,
}

fn means<const A: usize>(net: &Net, x: &[f32], n: usize, ws: &mut Workspace) -> Vec<[f64; A]> {
    net.forward(x, n, ws);
    let y = ws.output();
    (0..n).map(|k| core::array::from_fn(|d| y[d * n + k] as f64)).collect()
}

/// `(L(θ), mean KL(π_old ‖ π_θ))` at means `mu` and log-stds `ls` against the old ones.
fn surrogate_and_kl<const A: usize>(
    b: &Batch<A>,
    old: &[[f64; A]],
    old_ls: [f64; A],
    mu: &[[f64; A]],
    ls: [f64; A],
) -> (f64, f64) {
    let var_o: [f64; A] = core::array::from_fn(|d| (2.0 * old_ls[d]).exp());
    let var_n: [f64; A] = core::array::from_fn(|d| (2.0 * ls[d]).exp());
    let (mut l, mut kl) = (0.0, 0.0);
    for k in 0..b.n {
        let a = b.actions[k];
        let mut dlogp = 0.0;
        for d in 0..A {
            dlogp += (a[d] - old[k][d]).powi(2) / (2.0 * var_o[d])
                - (a[d] - mu[k][d]).powi(2) / (2.0 * var_n[d])
                + old_ls[d]
                - ls[d];
            kl += ls[d] - old_ls[d] + (var_o[d] + (mu[k][d] - old[k][d]).powi(2)) / (2.0 * var_n[d]) - 0.5;
        }
        l += dlogp.exp() * b.adv[k];
    }
    let n = b.n.max(1) as f64;
    (l / n, kl / n)
}

/// One TRPO step of `net` (and of `log_std` when [`Settings::learn_std`]) on the batch; they
/// hold the new parameters afterwards (the old ones when no step was accepted).
pub fn trpo_step<const A: usize>(
    net: &mut Net,
    log_std: &mut [f64; A],
    b: &Batch<A>,
    s: &Settings,
) -> Report {
    let n = b.n;
    let np = net.len();
    let ls0 = *log_std;
    let var: [f64; A] = core::array::from_fn(|d| (2.0 * ls0[d]).exp());
    let mut ws = Workspace::default();
    let old = means(net, &b.obs, n, &mut ws);
    // ∇L at θ_old: r = 1, dL/dμ = A (a − μ) / (σ² N), dL/dlog σ = A ((a − μ)²/σ² − 1) / N.
    let mut dy = vec![0.0f32; A * n];
    let mut g_ls = [0.0f64; A];
    for k in 0..n {
        for d in 0..A {
            let e = b.actions[k][d] - old[k][d];
            dy[d * n + k] = (b.adv[k] * e / (var[d] * n as f64)) as f32;
            g_ls[d] += b.adv[k] * (e * e / var[d] - 1.0) / n as f64;
        }
    }
    let mut g32 = vec![0.0f32; np];
    net.backward(&mut ws, &dy, &mut g32);
    let mut grad: Vec<f64> = g32.iter().map(|&g| g as f64).collect();
    let mut params: Vec<f64> = net.params.iter().map(|&p| p as f64).collect();
    if s.learn_std {
        grad.extend(g_ls);
        params.extend(ls0);
    }
    let std32: [f32; A] = core::array::from_fn(|d| ls0[d].exp() as f32);
    let fvp_net = net.clone();
    let mut fvp_ws = ws;
    let fvp = |v: &[f64]| -> Vec<f64> {
        let v32: Vec<f32> = v[..np].iter().map(|&x| x as f32).collect();
        let mut out: Vec<f64> =
            fisher_vector_product(&fvp_net, &mut fvp_ws, &std32, &v32).iter().map(|&x| x as f64).collect();
        // The log σ block of the Fisher matrix: 2·I.
        out.extend(v[np..].iter().map(|x| 2.0 * x));
        out
    };
    let split =
        |th: &[f64]| -> [f64; A] { if s.learn_std { core::array::from_fn(|d| th[np + d]) } else { ls0 } };
    let mut probe = net.clone();
    let mut probe_ws = Workspace::default();
    let evaluate = |th: &[f64]| -> (f64, f64) {
        for (p, t) in probe.params.iter_mut().zip(th) {
            *p = *t as f32;
        }
        let mu = means(&probe, &b.obs, n, &mut probe_ws);
        surrogate_and_kl(b, &old, ls0, &mu, split(th))
    };
    let outcome = natural_step(&params, &grad, fvp, evaluate, &s.trust_region);
    for (p, t) in net.params.iter_mut().zip(&outcome.params) {
        *p = *t as f32;
    }
    *log_std = split(&outcome.params);
    let mu = means(net, &b.obs, n, &mut Workspace::default());
    let (surrogate_after, _) = surrogate_and_kl(b, &old, ls0, &mu, *log_std);
    Report { outcome, surrogate_after }
}

/// Mean KL(π_a ‖ π_b) over the batch's observations, each policy a mean network and log σ
/// (for tests and metrics).
pub fn mean_kl<const A: usize>(a: (&Net, [f64; A]), b: (&Net, [f64; A]), batch: &Batch<A>) -> f64 {
    let mut ws = Workspace::default();
    let ma = means(a.0, &batch.obs, batch.n, &mut ws);
    let mb = means(b.0, &batch.obs, batch.n, &mut ws);
    surrogate_and_kl(batch, &ma, a.1, &mb, b.1).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use hcmpc_core::mlp::Activation;
    use hcmpc_core::rng::{ControlRng, SeedableRng, uniform01};

    fn ln2(std: [f64; 2]) -> [f64; 2] {
        [std[0].ln(), std[1].ln()]
    }

    fn net(seed: u64) -> Net {
        let mut n = Net::new(&[5, 8, 8, 2], Activation::Tanh, Activation::Tanh);
        n.init(&mut ControlRng::seed_from_u64(seed), 1.0);
        n
    }

    fn toy_batch(net: &Net, n: usize, std: [f64; 2], seed: u64) -> Batch {
        let mut rng = ControlRng::seed_from_u64(seed);
        let mut u = || uniform01(&mut rng) as f64 * 2.0 - 1.0;
        let obs: Vec<f32> = (0..5 * n).map(|_| u() as f32).collect();
        let mut ws = Workspace::default();
        let mu = means::<2>(net, &obs, n, &mut ws);
        // Advantage: +1 for draws with a positive first component (the optimum moves μ₀ up).
        let mut actions = Vec::new();
        let mut adv = Vec::new();
        for m in &mu {
            let a = [m[0] + std[0] * u() * 1.5, m[1] + std[1] * u() * 1.5];
            adv.push(if a[0] > m[0] { 1.0 } else { -1.0 });
            actions.push(a);
        }
        Batch { n, obs, actions, adv }
    }

    /// F v against central finite differences of ∇ of the mean KL (the KL's Hessian at φ_old
    /// is F): ∇KL(φ_old + εv) / ε with ∇KL by backward.
    #[test]
    fn fisher_vector_product_matches_finite_differences_of_the_kl() {
        let n0 = net(1);
        let std = [0.7, 1.3];
        let b = toy_batch(&n0, 64, std, 2);
        let mut rng = ControlRng::seed_from_u64(3);
        let v: Vec<f32> = (0..n0.len()).map(|_| uniform01(&mut rng) * 2.0 - 1.0).collect();
        let mut ws = Workspace::default();
        let old = means::<2>(&n0, &b.obs, b.n, &mut ws);
        let fv = fisher_vector_product(&n0, &mut ws, &[std[0] as f32, std[1] as f32], &v);
        // KL(φ) in f64 by perturbing parameters; directional second derivative vᵀ F v.
        let kl_at = |eps: f64| {
            let mut p = n0.clone();
            for (x, d) in p.params.iter_mut().zip(&v) {
                *x += (eps * *d as f64) as f32;
            }
            let mu = means::<2>(&p, &b.obs, b.n, &mut Workspace::default());
            surrogate_and_kl(&b, &old, ln2(std), &mu, ln2(std)).1
        };
        let eps = 1e-2;
        let fd = (kl_at(eps) + kl_at(-eps) - 2.0 * kl_at(0.0)) / (eps * eps);
        let vfv: f64 = v.iter().zip(&fv).map(|(a, b)| *a as f64 * *b as f64).sum();
        assert!((fd - vfv).abs() < 0.03 * vfv.abs(), "finite differences {fd} vs vᵀFv {vfv}");
    }

    #[test]
    fn accepted_steps_respect_the_kl_bound_and_improve_the_surrogate() {
        let std = [0.5, 0.5];
        for learn_std in [false, true] {
            for (seed, max_kl) in [(4u64, 0.001), (5, 0.01), (6, 0.05)] {
                let mut n = net(seed);
                let before = n.clone();
                let mut ls = ln2(std);
                let b = toy_batch(&n, 200, std, seed + 10);
                let s = Settings::new(max_kl, 0.99, 0.97, learn_std, 10, 1e-3);
                let r = trpo_step(&mut n, &mut ls, &b, &s);
                assert!(r.outcome.accepted, "kl {max_kl}: no step accepted");
                assert!(r.outcome.kl <= max_kl, "kl {} > {max_kl}", r.outcome.kl);
                let kl = mean_kl((&before, ln2(std)), (&n, ls), &b);
                assert!(kl <= max_kl && kl > 0.0, "measured kl {kl} vs bound {max_kl}");
                assert!((kl - r.outcome.kl).abs() < 1e-12);
                assert!(r.surrogate_after > 0.0, "surrogate {}", r.surrogate_after);
                assert_eq!(ls != ln2(std), learn_std, "log σ moves only when learned: {ls:?}");
            }
        }
    }

    /// The log σ block of the Fisher matrix (2·I) against finite differences of the KL.
    #[test]
    fn log_std_curvature_is_two() {
        let n0 = net(7);
        let b = toy_batch(&n0, 16, [0.8, 0.8], 8);
        let mu = means::<2>(&n0, &b.obs, b.n, &mut Workspace::default());
        let ls = ln2([0.8, 1.1]);
        let eps = 1e-3;
        let kl = |d: f64| surrogate_and_kl(&b, &mu, ls, &mu, [ls[0] + d, ls[1]]).1;
        let fd = (kl(eps) + kl(-eps) - 2.0 * kl(0.0)) / (eps * eps);
        assert!((fd - 2.0).abs() < 1e-4, "{fd}");
    }
}
