//! Alg. 2's outer loop on the default (fixed) scenario with a model close to the arm: zero
//! actual violations over every stage-3 step, every accepted TRPO step inside δ_TRPO, ρ
//! decreased by its constant, checkpoints that resume to the same state, and the baseline's
//! violation cost.

use hcmpc_train::config::{Config, Profile};
use hcmpc_train::pipeline::stage3::train::{Method, State, Trainer};
use hcmpc_train::pipeline::stage3::update::{advantages, batch, mean_kl};

mod common;
use common::controller;

fn config() -> Config {
    let mut cfg = Config::profile(Profile::Embedded);
    cfg.policy.hidden = [16, 16];
    cfg.policy.std = [0.6, 0.6];
    let s3 = &mut cfg.stage3;
    s3.candidates = 64;
    s3.horizon = 8;
    s3.delta = 0.01;
    s3.rho = 0.3;
    s3.rho_decrement = 0.1;
    s3.iterations = 3;
    s3.episodes_per_iter = 4;
    s3.max_kl = 0.01;
    cfg.validate().unwrap();
    cfg
}

#[test]
fn hcmpc_iterations_are_safe_bounded_by_the_trust_region_and_resumable() {
    let cfg = config();
    let mut tr =
        Trainer::<8, 8, 16, 16>::new(&cfg, Method::Hcmpc, controller(1), &[cfg.stage3.delta]).unwrap();
    let mut st = tr.initial(&cfg, 1000, 0);
    assert_eq!((st.samples, st.rho), (1000, 0.3));
    let mut snapshot: Option<State> = None;
    for it in 0..cfg.stage3.iterations {
        // The KL of the accepted step, measured on the batch the update used.
        let before = st.clone();
        let eps = tr.collect(&before).unwrap();
        let mut bl = before.baseline.clone();
        let b = batch(&eps, advantages(&eps, &mut bl, cfg.stage3.gamma, cfg.stage3.gae_lambda));
        tr.iteration(&mut st).unwrap();
        let row = st.rows.last().unwrap();
        let kl = mean_kl((&before.net, before.log_std), (&st.net, st.log_std), &b);
        assert!(kl <= cfg.stage3.max_kl, "iteration {it}: KL {kl} > δ_TRPO");
        if row[13] == 1.0 {
            assert!(kl > 0.0 && (kl - row[12]).abs() < 1e-9, "recorded KL {} vs {kl}", row[12]);
        }
        assert_eq!(row[5], 0.0, "iteration {it}: actual violations");
        let want_rho = (0.3 - 0.1 * (it + 1) as f64).max(0.0);
        assert!((st.rho - want_rho).abs() < 1e-12, "ρ {} vs {want_rho}", st.rho);
        if it == 0 {
            snapshot = Some(State::decode(&st.encode(Method::Hcmpc), Method::Hcmpc).unwrap());
        }
    }
    assert!(st.rows.iter().any(|r| r[13] == 1.0), "no TRPO step was accepted");
    assert_eq!(st.violations, 0);
    assert_eq!(st.samples, 1000 + st.rows.last().unwrap()[2] as u64);
    // Resuming from the first checkpoint reproduces the rest bit for bit.
    let mut resumed = snapshot.unwrap();
    assert_eq!(resumed, State { rows: st.rows[..1].to_vec(), ..resumed.clone() });
    let mut tr2 =
        Trainer::<8, 8, 16, 16>::new(&cfg, Method::Hcmpc, controller(1), &[cfg.stage3.delta]).unwrap();
    while resumed.iter < cfg.stage3.iterations {
        tr2.iteration(&mut resumed).unwrap();
    }
    assert_eq!(resumed, st);
}

#[test]
fn trpo_baseline_starts_random_and_pays_for_violations() {
    let mut cfg = config();
    cfg.policy.std = [3.0, 3.0];
    cfg.stage3.episodes_per_iter = 12;
    let mut tr =
        Trainer::<8, 8, 16, 16>::new(&cfg, Method::Trpo { violation_cost: 100.0 }, controller(2), &[0.003])
            .unwrap();
    let mut st = tr.initial(&cfg, 1000, 0);
    assert_eq!((st.samples, st.rho), (0, 0.0), "TRPO counts its own samples only");
    tr.iteration(&mut st).unwrap();
    let r = &st.rows[0];
    assert_eq!(r[1], 12.0 * 50.0);
    assert!(r[5] > 0.0, "a wide random policy hits the obstacle");
    // Return = task return − 100 per violating step.
    assert!((r[4] - r[3] - 100.0 * r[5] / 12.0).abs() < 1e-9, "{} {} {}", r[3], r[4], r[5]);
}

#[test]
fn learnable_log_std_moves_sigma_inside_the_trust_region() {
    let mut cfg = config();
    cfg.stage3.learn_std = true;
    cfg.stage3.iterations = 2;
    let mut tr =
        Trainer::<8, 8, 16, 16>::new(&cfg, Method::Hcmpc, controller(3), &[cfg.stage3.delta]).unwrap();
    let mut st = tr.initial(&cfg, 0, 0);
    for _ in 0..2 {
        let before = st.clone();
        let eps = tr.collect(&before).unwrap();
        let mut bl = before.baseline.clone();
        let b = batch(&eps, advantages(&eps, &mut bl, cfg.stage3.gamma, cfg.stage3.gae_lambda));
        tr.iteration(&mut st).unwrap();
        let kl = mean_kl((&before.net, before.log_std), (&st.net, st.log_std), &b);
        assert!(kl <= cfg.stage3.max_kl, "KL {kl}");
    }
    let (r0, r1) = (&st.rows[0], &st.rows[1]);
    assert_eq!(r0[16], 0.6_f64.ln().exp(), "iteration 1 samples with policy.std");
    assert!(r1[16] != r0[16] || r1[17] != r0[17], "σ was learned: {:?} {:?}", &r0[16..], &r1[16..]);
    assert_eq!(st.violations, 0);
}

#[test]
fn ensemble_members_reach_the_sampler_and_never_cost_safety() {
    let mut cfg = config();
    cfg.stage3.iterations = 1;
    cfg.stage3.rho = 0.0;
    // Members: f_θ* with joint 1 turning `bias` rad more per step (member m: m · bias).
    let run = |members: usize, bias: f32| {
        let mut tr =
            Trainer::<8, 8, 16, 16>::new(&cfg, Method::Hcmpc, controller(4), &[cfg.stage3.delta]).unwrap();
        let base = controller(4);
        tr.set_members(
            (1..=members)
                .map(|m| {
                    let mut d = common::boxed::<hcmpc_core::dynamics::LearnedDynamics<8, 8>>();
                    (*d).clone_from(&base.dynamics);
                    d.net.l3.bias[0] += bias * m as f32;
                    d
                })
                .collect(),
        );
        let mut st = tr.initial(&cfg, 0, 0);
        let eps = tr.collect(&st).unwrap();
        tr.iteration(&mut st).unwrap();
        (st.violations, st.rows[0][2], eps)
    };
    let (v0, n0, e0) = run(0, 0.0);
    let (v2, n2, e2) = run(2, 0.05);
    assert_eq!((v0, v2), (0, 0), "actual violations");
    assert!(n0 > 0.0 && n2 > 0.0);
    assert!(e0 != e2, "the members changed no decision");
    // A member predicting absurd motion (3e38 rad per step) vetoes everything: each episode
    // fails at once, and the arm (a start speed of a few mrad/s) only brakes to rest.
    let (v, n, eps) = run(1, 3e38);
    assert_eq!(v, 0);
    assert!(
        eps.iter().all(|e| e.failed && e.steps.len() == 1 && e.samples as u64 == e.tally.brake),
        "{eps:?}"
    );
    assert_eq!(n, eps.iter().map(|e| e.samples as f64).sum::<f64>());
}
