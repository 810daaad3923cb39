//! The variants of each experiment: the stage-3 settings (method, Σ, δ or its per-step
//! calibration, δ_TRPO, iterations, ensemble) of each curve of the thesis' figures.

use super::Experiment;
use crate::config::Config;
use crate::pipeline::stage3::train::Method;

/// One curve of an experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    /// File-safe name.
    pub name: String,
    /// Legend label.
    pub label: String,
    /// HCMPC or the TRPO baseline.
    pub method: Method,
    /// Σ's std (both dimensions).
    pub std: f64,
    /// δ, m.
    pub delta: f64,
    /// δ_TRPO.
    pub max_kl: f64,
    /// Stage-3 iterations.
    pub iterations: usize,
    /// E: dynamics models of the safety check (`stage3.ensemble`).
    pub ensemble: usize,
    /// δ per horizon step from this percentile of stage 1's error (`stage3.delta_per_step`)
    /// instead of `delta`.
    pub per_step: Option<crate::config::DeltaCalibration>,
}

/// Iteration counts an experiment runs with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lengths {
    /// HCMPC iterations.
    pub hcmpc: usize,
    /// TRPO-baseline iterations (it starts from scratch, so it gets more).
    pub trpo: usize,
    /// Evaluation episodes per controller and arm (`plant-mismatch`) or per controller and
    /// scenario (`vs-safe-mpc`).
    pub episodes: usize,
}

/// The variants of experiment `exp` on top of `cfg` (none for `plant-mismatch` and
/// `vs-safe-mpc`, which are no sets of stage-3 variants).
pub fn variants(exp: Experiment, cfg: &Config, len: Lengths) -> Vec<Variant> {
    let s3 = &cfg.stage3;
    let h = |std: f64, delta: f64, max_kl: f64| Variant {
        name: format!("hcmpc_std{std}_delta{delta}_kl{max_kl}_it{}", len.hcmpc),
        label: format!("std {std}, δ {delta}, δ_TRPO {max_kl}"),
        method: Method::Hcmpc,
        std,
        delta,
        max_kl,
        iterations: len.hcmpc,
        ensemble: 1,
        per_step: None,
    };
    let relabel = |mut v: Variant, label: String| {
        v.label = label;
        v
    };
    match exp {
        // Fig. 3.2 and 3.7: δ = 0.003, δ_TRPO = 0.001.
        Experiment::Std | Experiment::Failure => {
            [0.5, 1.3, 1.7, 3.0].iter().map(|&s| relabel(h(s, 0.003, 0.001), format!("std {s}"))).collect()
        }
        // Fig. 3.3-3.4: std 1.3 with and without the layer.
        Experiment::BoundaryLayer => vec![
            relabel(h(1.3, 0.003, 0.001), "δ = 0.003".into()),
            relabel(h(1.3, 0.0, 0.001), "δ = 0 (no layer)".into()),
        ],
        // Fig. 3.5-3.6.
        Experiment::StdVsDelta => {
            let mut v = Vec::new();
            for s in [1.3, 1.7, 3.0] {
                for d in [0.003, 0.006, 0.015] {
                    v.push(relabel(h(s, d, 0.001), format!("std {s}, δ {d}")));
                }
            }
            v
        }
        // Fig. 3.8: std 1.3.
        Experiment::StepSize => {
            [0.05, 0.01].iter().map(|&k| relabel(h(1.3, 0.003, k), format!("δ_TRPO {k}"))).collect()
        }
        // Fig. 3.9-3.10: the configuration's HCMPC against TRPO with violation cost 20 / 100.
        Experiment::VsTrpo => {
            let std = cfg.policy.std[0];
            let mut v = vec![relabel(h(std, s3.delta, s3.max_kl), "HCMPC".into())];
            for cost in [20.0, 100.0] {
                v.push(Variant {
                    name: format!("trpo_cost{cost}_std{std}_kl{}_it{}", s3.max_kl, len.trpo),
                    label: format!("TRPO, violation cost {cost}"),
                    method: Method::Trpo { violation_cost: cost },
                    std,
                    delta: s3.delta,
                    max_kl: s3.max_kl,
                    iterations: len.trpo,
                    ensemble: 1,
                    per_step: None,
                });
            }
            v
        }
        // Beyond the thesis: what covers model error, δ, an ensemble (its future work), or a
        // calibrated per-step δ; at the configuration's std and δ_TRPO.
        Experiment::ModelUncertainty => {
            let (std, d, kl) = (cfg.policy.std[0], s3.delta, s3.max_kl);
            let ens = |mut v: Variant, e: usize| {
                v.name = format!("{}_ens{e}", v.name);
                v.ensemble = e;
                v
            };
            use crate::config::DeltaCalibration as C;
            let step = |c: C, tag: &str| {
                let mut v = h(std, d, kl);
                v.name = format!("{}_{tag}step", v.name);
                v.per_step = Some(c);
                relabel(v, format!("one model, per-step δ (stage-1 {tag})"))
            };
            vec![
                relabel(h(std, d, kl), format!("one model, δ {d}")),
                relabel(h(std, 0.0, kl), "one model, δ 0".into()),
                relabel(ens(h(std, 0.0, kl), 3), "ensemble of 3, δ 0".into()),
                relabel(ens(h(std, d, kl), 3), format!("ensemble of 3, δ {d}")),
                step(C::P95, "p95"),
                step(C::P99, "p99"),
            ]
        }
        // Not sets of stage-3 variants: [`super::mismatch`] and [`super::vs_safe_mpc`] run them.
        Experiment::PlantMismatch | Experiment::VsSafeMpc => Vec::new(),
    }
}

pub(super) fn variant_config(cfg: &Config, v: &Variant) -> Config {
    let mut c = cfg.clone();
    c.policy.std = [v.std, v.std];
    c.stage3.delta = v.delta;
    c.stage3.max_kl = v.max_kl;
    c.stage3.iterations = v.iterations;
    // A variant is defined by these keys, whatever the configuration says of them.
    c.stage3.ensemble = v.ensemble;
    (c.stage3.delta_calibration, c.stage3.delta_per_step) = match v.per_step {
        Some(p) => (p, true),
        None => (crate::config::DeltaCalibration::Off, false),
    };
    c
}
