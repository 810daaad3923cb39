//! What an Alg. 1 run shows: the return against the env samples, and `report.md`.

use super::Options;
use super::alg1::COLUMNS;
use crate::report::plot::{self, Series};
use std::fmt::Write;

fn col(name: &str) -> usize {
    COLUMNS.iter().position(|c| *c == name).unwrap_or(0)
}

/// `plots/alg1_return.png`: MPC's and π_RAND's mean return per iteration against the env
/// samples so far; f_θ's one-step error beside it.
pub fn plot(path: &std::path::Path, o: &Options, rows: &[Vec<f64>]) -> anyhow::Result<()> {
    let pts = |c: &str| rows.iter().map(|r| (r[col("samples")], r[col(c)])).collect::<Vec<_>>();
    let ret = vec![
        Series::line("MPC (mean)", plot::BLUE, pts("mpc_return_mean")).markers(),
        Series::line("π_RAND (mean)", plot::GREY, pts("random_return_mean")).dashed(),
    ];
    let err = vec![
        Series::line("held out", plot::ORANGE, pts("one_step_rmse_val")).markers(),
        Series::line("MPC episodes", plot::RED, pts("one_step_rmse_mpc")).markers(),
    ];
    let title = format!("{} ({}, seed {})", o.system.name(), o.profile_name.name(), o.seed);
    plot::lines(
        path,
        (1200, 450),
        2,
        &[
            (format!("{title}: return"), "env samples", "episode return", ret),
            ("f_θ one-step error".into(), "env samples", "RMS of ŝ − s", err),
        ],
    )
}

/// Nearest-rank percentile of sorted data.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

/// `report.md`: the profile, the per-iteration table, the cart's travel, the wall times.
pub fn markdown(o: &Options, rows: &[Vec<f64>], episodes: &[[f64; 10]], timing: &[[f64; 3]]) -> String {
    let mut s = String::new();
    let _ =
        writeln!(s, "# Alg. 1 on {} (profile {}, seed {})\n", o.system.name(), o.profile_name.name(), o.seed);
    let _ = writeln!(s, "![return](plots/alg1_return.png)\n");
    let _ = writeln!(s, "Profile (`alg1.toml`):\n\n```toml\n{}```\n", o.profile.to_toml());
    let _ = writeln!(
        s,
        "| iter | samples | val loss | 1-step RMS (held out / MPC) | MPC return | MPC steps | π_RAND return | π_RAND steps | max \\|x\\| (mean / max) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let v = |c: &str| r[col(c)];
        let _ = writeln!(
            s,
            "| {} | {} | {:.4} | {:.4} / {:.4} | {:.2} ± {:.2} | {:.0} | {:.2} ± {:.2} | {:.0} | {:.2} / {:.2} |",
            v("iter"),
            v("samples"),
            v("val_loss"),
            v("one_step_rmse_val"),
            v("one_step_rmse_mpc"),
            v("mpc_return_mean"),
            v("mpc_return_std"),
            v("mpc_steps_mean"),
            v("random_return_mean"),
            v("random_return_std"),
            v("random_steps_mean"),
            v("mpc_max_abs_x_mean"),
            v("mpc_max_abs_x_max"),
        );
    }
    let mut xs: Vec<f64> =
        episodes.iter().filter(|e| e[1] == 1.0 && e[5].is_finite()).map(|e| e[5]).collect();
    if !xs.is_empty() {
        xs.sort_by(f64::total_cmp);
        let _ = writeln!(
            s,
            "\nThe cart's largest |x| per MPC episode, over all {} of them (nearest rank), m: p10 {:.3}, p30 {:.3}, p50 {:.3}, p70 {:.3}, p90 {:.3}, max {:.3}. A rail of half length below p70 is left by at least 30 % of them.",
            xs.len(),
            percentile(&xs, 0.1),
            percentile(&xs, 0.3),
            percentile(&xs, 0.5),
            percentile(&xs, 0.7),
            percentile(&xs, 0.9),
            percentile(&xs, 1.0),
        );
    }
    let total: f64 = timing.iter().map(|t| t[1]).sum();
    let _ = writeln!(
        s,
        "\nWall time (this machine; `timing.csv`): {total:.1} s over {} iterations;",
        timing.len()
    );
    for t in timing {
        let _ = writeln!(s, "iteration {}: {:.1} s, {:.0} µs per MPC step;", t[0], t[1], t[2]);
    }
    s
}
