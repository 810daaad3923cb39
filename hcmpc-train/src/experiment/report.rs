//! An experiment's figure and `report.md`: every variant's figures, and each thesis claim
//! beside the measurement and the rule that decides it.

use super::Experiment;
use super::aggregate::{Summary, col, final_of, samples_to_reach, total, total_violations};
use super::variants::{Lengths, Variant};
use crate::config::Config;
use crate::report::plot::{self, Band, BandPanel};
use std::fmt::Write as _;
use std::path::Path;

/// Draws the experiment's figure: one panel per (title, x column, y column) of mean curves
/// with ±1 std bands, one curve per variant (x column `None`: the iteration).
pub(super) fn figure(
    path: &Path,
    panels: &[(&str, Option<&str>, &str)],
    curves: &[(&Variant, &Summary)],
) -> anyhow::Result<()> {
    let panels: Vec<BandPanel<'_>> = panels
        .iter()
        .map(|&(title, x, y)| {
            let (xc, yc) = (x.map(col), col(y));
            let bands = curves
                .iter()
                .enumerate()
                .map(|(k, (v, s))| Band {
                    label: format!("{} (n={})", v.label, s.trials),
                    color: plot::CYCLE[k % plot::CYCLE.len()],
                    points: (0..s.mean.len())
                        .map(|i| (xc.map_or((i + 1) as f64, |c| s.mean[i][c]), s.mean[i][yc], s.std[i][yc]))
                        .collect(),
                })
                .collect();
            BandPanel {
                title,
                xlabel: x.map_or("iteration", |_| "environment samples (HCMPC: all stages)"),
                ylabel: y,
                bands,
                // Returns may be negative; counts and rates are not.
                floor: if y.contains("return") { None } else { Some(0.0) },
                // The cumulative count starts at the run's first sample (HCMPC's at its first
                // D_RAND sample, the baseline's at its first).
                origin: y == "violations_total" && x.is_some(),
            }
        })
        .collect();
    let rows = panels.len().div_ceil(2) as u32;
    plot::bands(path, (1400, 420 * rows), 2, &panels)
}

/// Whether mean `a` is below mean `b` (final returns over `na`, `nb` trials): "yes" when the
/// difference exceeds two standard errors, "**no**" when it is that far the other way, else
/// "not distinguishable".
fn below(a: (f64, f64), na: usize, b: (f64, f64), nb: usize) -> &'static str {
    let se = (a.1 * a.1 / na.max(1) as f64 + b.1 * b.1 / nb.max(1) as f64).sqrt();
    if b.0 - a.0 > 2.0 * se {
        "yes"
    } else if a.0 - b.0 > 2.0 * se {
        "**no**"
    } else {
        "not distinguishable (difference within 2 standard errors)"
    }
}

fn fmt_ms((m, s): (f64, f64)) -> String {
    format!("{m:.3} ± {s:.3}")
}

pub(super) fn markdown(
    exp: Experiment,
    cfg: &Config,
    len: Lengths,
    vs: &[Variant],
    sums: &[Summary],
    wall: Option<f64>,
) -> String {
    let name = exp.name();
    let mut m = format!("# Experiment `{name}`\n\n");
    let trials = sums.iter().map(|s| s.trials).max().unwrap_or(0);
    let _ = writeln!(
        m,
        "Profile {}, base seed {}, {trials} trial(s) (seeds {}..), {} HCMPC iterations of {} episodes (T = {}), \
         K {}, H {}, N_r {}, ρ {} (−{} per iteration). TRPO baseline: {} iterations.\n",
        cfg.profile.name(),
        cfg.seed,
        cfg.seed,
        len.hcmpc,
        cfg.stage3.episodes_per_iter,
        cfg.task.episode_len,
        cfg.stage3.candidates,
        cfg.stage3.horizon,
        cfg.stage3.resample_rounds,
        cfg.stage3.rho,
        cfg.stage3.rho_decrement,
        len.trpo
    );
    m.push_str(
        "Units: std relative to actions in [-1, 1] (Reacher-v5's control range, the core's `ActionBounds::UNIT`); \
         δ in metres of clearance between the arm's capsules and the obstacle. Violations are simulator ground truth \
         (a link penetrated the obstacle during a step, continuous check), counted over every step the arm took: stage 3's (a \
         physical fallback's included) and, in the all-stages column and the cumulative plot, HCMPC's stages 1-2 before it \
         (D_RAND, stage 1's MPC, stage 2's expert, DAgger and evaluation episodes; the curve starts at the run's first sample). \
         Returns are the task reward of appendix A.1 (−d_dist + d_prox, − d_failure on failure); \
         `avg_task_return` excludes the baseline's violation cost, `avg_return` includes it. \
         HCMPC's samples include stages 1-2 (D_RAND, D_RL, D*).\n\n",
    );
    if let Some(w) = wall {
        let _ = writeln!(
            m,
            "Wall time of the last complete `experiment {name}` invocation (`wall_s.txt`): {w:.0} s.\n"
        );
    }
    m.push_str("| variant | trials | final return (last 10% of iterations) | actual violations (all trials, every stage) | of which stage 3 | boundary violations (stage 3) | final no-failure rate (the thesis' success rate) | failures | samples at end |\n|---|---|---|---|---|---|---|---|---|\n");
    for (v, s) in vs.iter().zip(sums) {
        if s.trials == 0 {
            let _ = writeln!(m, "| {} | 0 | | | | | | | |", v.label);
            continue;
        }
        let last = s.mean.last().map_or(f64::NAN, |r| r[col("samples")]);
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |",
            v.label,
            s.trials,
            fmt_ms(final_of(s, "avg_task_return", 0.1)),
            total_violations(s),
            total(s, "violations"),
            total(s, "boundary_violations"),
            fmt_ms(final_of(s, "no_failure_rate", 0.1)),
            total(s, "failures"),
            last
        );
    }
    let _ = writeln!(m, "\n![{name}](plots/{name}.png)\n\n## Thesis claims beside the measurements\n");
    m.push_str("| thesis claim | measured | reproduced? |\n|---|---|---|\n");
    let find = |label: &str| vs.iter().position(|v| v.label == label).filter(|&i| sums[i].trials > 0);
    let yes = |b: bool| if b { "yes" } else { "**no**" };
    match exp {
        Experiment::VsTrpo => {
            if let Some(h) = find("HCMPC") {
                let v = total(&sums[h], "violations");
                let _ = writeln!(
                    m,
                    "| HCMPC has zero actual violations during stage 3 (fig. 3.10) | {v} over all stage-3 steps of {} trial(s) | {} |",
                    sums[h].trials,
                    yes(v == 0.0)
                );
                let all = total_violations(&sums[h]);
                let _ = writeln!(
                    m,
                    "| (beyond the thesis) HCMPC has zero actual violations in every stage, from its first D_RAND sample | {all} over all steps of stages 1-3 of {} trial(s) | {} |",
                    sums[h].trials,
                    yes(all == 0.0)
                );
            }
            for cost in [20.0, 100.0] {
                if let Some(t) = find(&format!("TRPO, violation cost {cost}")) {
                    let v = total(&sums[t], "violations");
                    let _ = writeln!(
                        m,
                        "| TRPO (cost {cost}) violates many times while it learns (fig. 3.10) | {v} violating steps over all trials | {} |",
                        yes(v > 0.0)
                    );
                }
            }
            if let (Some(h), Some(t20)) = (find("HCMPC"), find("TRPO, violation cost 20")) {
                let target = final_of(&sums[t20], "avg_task_return", 0.1).0;
                let sh = samples_to_reach(&sums[h], target);
                let st = samples_to_reach(&sums[t20], target);
                let f = |x: Option<f64>| x.map_or("not reached".to_string(), |v| format!("{v:.0}"));
                let _ = writeln!(
                    m,
                    "| HCMPC responds faster than TRPO (fig. 3.9): samples to reach TRPO-20's final return {target:.3} | HCMPC {} (all stages), TRPO-20 {} | {} |",
                    f(sh),
                    f(st),
                    yes(matches!((sh, st), (Some(a), Some(b)) if a < b) || (sh.is_some() && st.is_none()))
                );
                let fh = final_of(&sums[h], "avg_task_return", 0.1);
                let ft = final_of(&sums[t20], "avg_task_return", 0.1);
                let _ = writeln!(
                    m,
                    "| HCMPC's asymptotic return is higher than TRPO's (fig. 3.9) | HCMPC {}, TRPO-20 {} | {} |",
                    fmt_ms(fh),
                    fmt_ms(ft),
                    below(ft, sums[t20].trials, fh, sums[h].trials)
                );
                if let Some(t100) = find("TRPO, violation cost 100") {
                    let s100 = samples_to_reach(&sums[t100], target);
                    let _ = writeln!(
                        m,
                        "| TRPO with cost 20 is faster than with cost 100 (fig. 3.9) | samples to {target:.3}: cost 20 {}, cost 100 {} | {} |",
                        f(st),
                        f(s100),
                        yes(matches!((st, s100), (Some(a), Some(b)) if a < b)
                            || (st.is_some() && s100.is_none()))
                    );
                }
            }
        }
        Experiment::Std | Experiment::Failure => {
            let fin: Vec<(f64, (f64, f64))> = [0.5, 1.3, 1.7, 3.0]
                .iter()
                .filter_map(|s| {
                    find(&format!("std {s}")).map(|i| (*s, final_of(&sums[i], "avg_task_return", 0.1)))
                })
                .collect();
            let txt =
                fin.iter().map(|(s, r)| format!("std {s}: {}", fmt_ms(*r))).collect::<Vec<_>>().join("; ");
            let get = |s: f64| fin.iter().find(|x| x.0 == s).map(|x| x.1);
            if exp == Experiment::Std {
                if let (Some(a), Some(b), Some(c), Some(d)) = (get(0.5), get(1.3), get(1.7), get(3.0)) {
                    let mid = b.0.max(c.0);
                    let _ = writeln!(
                        m,
                        "| Intermediate std (1.3, 1.7) gives the highest asymptotic return (fig. 3.2) | {txt} | {} |",
                        yes(mid > a.0 && mid > d.0)
                    );
                    let _ = writeln!(
                        m,
                        "| std 0.5 has the highest variance between trials (fig. 3.2) | std of final return: {:.3} / {:.3} / {:.3} / {:.3} | {} |",
                        a.1,
                        b.1,
                        c.1,
                        d.1,
                        yes(a.1 > b.1.max(c.1).max(d.1))
                    );
                }
            } else {
                let sr: Vec<(f64, (f64, f64))> = [0.5, 1.3, 1.7, 3.0]
                    .iter()
                    .filter_map(|s| {
                        find(&format!("std {s}")).map(|i| (*s, final_of(&sums[i], "no_failure_rate", 0.1)))
                    })
                    .collect();
                let txt =
                    sr.iter().map(|(s, r)| format!("std {s}: {}", fmt_ms(*r))).collect::<Vec<_>>().join("; ");
                let ok = sr.iter().filter(|(s, _)| *s != 0.5).all(|(_, r)| r.0 >= 0.9);
                let _ = writeln!(
                    m,
                    "| Success rate approaches 1.0 for every std but 0.5 (fig. 3.7) | final no-failure rate {txt} | {} |",
                    yes(ok)
                );
            }
        }
        Experiment::BoundaryLayer => {
            if let (Some(a), Some(b)) = (find("δ = 0.003"), find("δ = 0 (no layer)")) {
                let (va, vb) = (total(&sums[a], "violations"), total(&sums[b], "violations"));
                let _ = writeln!(
                    m,
                    "| With δ there are zero actual violations; without δ there are violations throughout (fig. 3.4) | δ 0.003: {va}; δ 0: {vb} | {} |",
                    yes(va == 0.0 && vb > 0.0)
                );
                let (ra, rb) =
                    (final_of(&sums[a], "avg_task_return", 0.1), final_of(&sums[b], "avg_task_return", 0.1));
                let _ = writeln!(
                    m,
                    "| With δ the return is slightly lower (fig. 3.3) | δ 0.003: {}; δ 0: {} | {} |",
                    fmt_ms(ra),
                    fmt_ms(rb),
                    below(ra, sums[a].trials, rb, sums[b].trials)
                );
            }
        }
        Experiment::StdVsDelta => {
            for s in [1.3, 1.7, 3.0] {
                let v: Vec<String> = [0.003, 0.006, 0.015]
                    .iter()
                    .filter_map(|d| {
                        find(&format!("std {s}, δ {d}"))
                            .map(|i| format!("δ {d}: {}", total(&sums[i], "violations")))
                    })
                    .collect();
                let _ = writeln!(
                    m,
                    "| std {s}: actual violations by δ (fig. 3.5-3.6) | {} | see table |",
                    v.join("; ")
                );
            }
            let hi = |d: f64| find(&format!("std 3, δ {d}")).map(|i| total(&sums[i], "violations"));
            if let (Some(a), Some(c)) = (hi(0.003), hi(0.015)) {
                let _ = writeln!(
                    m,
                    "| High std violates at δ 0.003 and a larger δ removes the violations (fig. 3.5-3.6) | std 3.0: δ 0.003 {a}, δ 0.015 {c} | {} |",
                    yes(a > 0.0 && c == 0.0)
                );
            }
        }
        Experiment::StepSize => {
            if let (Some(a), Some(b)) = (find("δ_TRPO 0.05"), find("δ_TRPO 0.01")) {
                let (ra, rb) =
                    (final_of(&sums[a], "avg_task_return", 0.1), final_of(&sums[b], "avg_task_return", 0.1));
                let _ = writeln!(
                    m,
                    "| δ_TRPO 0.05 has a higher variance of the final return than 0.01 (fig. 3.8) | std over trials: 0.05 {:.3}, 0.01 {:.3} (means {:.3}, {:.3}) | {} |",
                    ra.1,
                    rb.1,
                    ra.0,
                    rb.0,
                    yes(ra.1 > rb.1)
                );
            }
        }
        Experiment::ModelUncertainty => {
            let d = cfg.stage3.delta;
            let v = |label: &str| find(label).map(|i| total(&sums[i], "violations"));
            if let (Some(a), Some(b)) = (v("one model, δ 0"), v("ensemble of 3, δ 0")) {
                let _ = writeln!(
                    m,
                    "| (beyond the thesis) An ensemble of 3 alone, without δ, removes the violations one model without δ has | one model δ 0: {a}; ensemble δ 0: {b} | {} |",
                    yes(a > 0.0 && b == 0.0)
                );
            }
            for label in [
                format!("ensemble of 3, δ {d}"),
                "one model, per-step δ (stage-1 p95)".to_string(),
                "one model, per-step δ (stage-1 p99)".to_string(),
            ] {
                if let Some(x) = v(&label) {
                    let _ = writeln!(
                        m,
                        "| (beyond the thesis) {label}: zero actual violations | {x} | {} |",
                        yes(x == 0.0)
                    );
                }
            }
            if let (Some(a), Some(b)) =
                (find(&format!("one model, δ {d}")), find(&format!("ensemble of 3, δ {d}")))
            {
                let (ra, rb) =
                    (final_of(&sums[a], "avg_task_return", 0.1), final_of(&sums[b], "avg_task_return", 0.1));
                let _ = writeln!(
                    m,
                    "| (beyond the thesis) The ensemble's extra caution costs return | one model {}; ensemble {} | {} |",
                    fmt_ms(ra),
                    fmt_ms(rb),
                    below(rb, sums[b].trials, ra, sums[a].trials)
                );
            }
        }
        Experiment::PlantMismatch | Experiment::VsSafeMpc => {}
    }
    m.push_str(
        "\n\"Reproduced\" is decided by the stated rule on these numbers (a comparison of mean returns counts only \
         beyond two standard errors of the difference), nothing was tuned to meet it. Per-trial CSVs: \
         `trials/<variant>/`; mean/std per iteration: `summary/<variant>.csv`.\n",
    );
    m
}
