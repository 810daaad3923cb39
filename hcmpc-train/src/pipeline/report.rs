//! What a run shows a person: CSV metrics, PNG plots ([`crate::report::plot`]) and `report.md`, all
//! regenerated from the checkpoints (so they are reproducible bit for bit, and a resumed run
//! writes the same).

use crate::config::Config;
use crate::deploy::export::ExportInfo;
use crate::pipeline::stage1::{self, ERROR_COLUMNS, ITER_COLUMNS};
use crate::pipeline::stage2::{self, Eval, ROUND_COLUMNS};
use crate::report::plot::{self, BLUE, GREEN, GREY, ORANGE, RED, Series};
use crate::report::table::csv;
use crate::run::{RunDir, write_atomic};
use crate::shapes::OBS;
use plotters::style::RGBColor;
use std::fmt::Write as _;

/// The final model's one-step error ε ([`stage1::one_step_error_json`]).
pub const ONE_STEP_ERROR: &str = "metrics/one_step_error.json";

fn pts(rows: &[Vec<f64>], x: usize, y: usize) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r[x], r[y])).collect()
}

/// Writes every CSV, plot and `report.md` the checkpoints allow; `eps` is the final model's
/// one-step error and its JSON ([`stage1::one_step_error_json`]).
#[allow(clippy::too_many_arguments)]
pub fn write(
    dir: &RunDir,
    cfg: &Config,
    s1: &stage1::State,
    eps: &(stage1::OneStepError, String),
    s2: Option<&stage2::State>,
    eval: Option<&Eval>,
    export: Option<&ExportInfo>,
    safety: &[crate::report::accounting::Line],
) -> anyhow::Result<()> {
    write_atomic(&dir.path("metrics/violations.csv"), crate::report::accounting::csv(safety).as_bytes())?;
    // Stage 1 tables.
    write_atomic(&dir.path("metrics/stage1.csv"), csv(&ITER_COLUMNS, s1.rows.clone()).as_bytes())?;
    write_atomic(
        &dir.path("metrics/stage1_epochs.csv"),
        csv(&["iter", "epoch", "train_loss", "val_loss"], s1.epochs.iter().map(|r| r.to_vec())).as_bytes(),
    )?;
    write_atomic(
        &dir.path("metrics/model_error.csv"),
        csv(&ERROR_COLUMNS, s1.errors.iter().map(|r| r.to_vec())).as_bytes(),
    )?;
    write_atomic(
        &dir.path("metrics/model_error_mpc.csv"),
        csv(&ERROR_COLUMNS, s1.errors_mpc.iter().map(|r| r.to_vec())).as_bytes(),
    )?;
    write_atomic(&dir.path(ONE_STEP_ERROR), eps.1.as_bytes())?;

    // Loss per epoch over all iterations (log10).
    let epoch_x: Vec<f64> = (1..=s1.epochs.len()).map(|k| k as f64).collect();
    let log = |v: f64| v.max(1e-12).log10();
    let train: Vec<(f64, f64)> = s1.epochs.iter().zip(&epoch_x).map(|(r, x)| (*x, log(r[2]))).collect();
    let val: Vec<(f64, f64)> = s1.epochs.iter().zip(&epoch_x).map(|(r, x)| (*x, log(r[3]))).collect();
    let mut loss_panels = vec![(
        "Stage 1: dynamics loss (eq. 2.4, normalized)".to_string(),
        "epoch (all iterations)",
        "log10 loss",
        vec![Series::line("train", BLUE, train), Series::line("validation", ORANGE, val)],
    )];
    if let Some(s2) = s2 {
        let x: Vec<f64> = (1..=s2.epochs.len()).map(|k| k as f64).collect();
        let tr = s2.epochs.iter().zip(&x).map(|(r, x)| (*x, log(r[2]))).collect();
        let va = s2.epochs.iter().zip(&x).map(|(r, x)| (*x, log(r[3]))).collect();
        loss_panels.push((
            "Stage 2: behaviour cloning loss (eq. 2.8)".to_string(),
            "epoch (all rounds)",
            "log10 loss",
            vec![Series::line("train", BLUE, tr), Series::line("validation", ORANGE, va)],
        ));
    }
    plot::lines(&dir.path("plots/losses.png"), (1000, 420 * loss_panels.len() as u32), 1, &loss_panels)?;

    // Open-loop error per horizon step, every iteration (fingertip mm), on held-out random
    // trajectories and on each iteration's fresh MPC episodes.
    let h = cfg.stage1.eval.horizon;
    let n_it = s1.iter.max(1);
    let mut panels = Vec::new();
    for (table, on) in [(&s1.errors, "held-out random data"), (&s1.errors_mpc, "fresh MPC episodes")] {
        let mut tip = Vec::new();
        let mut joint = Vec::new();
        for it in 1..=s1.iter {
            let rows: Vec<&[f64; 8]> = table.iter().filter(|r| r[0] as usize == it).collect();
            let shade = (200.0 * (1.0 - it as f64 / n_it as f64)) as u8;
            let color = RGBColor(shade, shade, 255);
            let name = format!("iter {it} mean");
            tip.push(Series::line(&name, color, rows.iter().map(|r| (r[1], r[2] * 1e3)).collect()));
            joint.push(Series::line(&name, color, rows.iter().map(|r| (r[1], r[5])).collect()));
            if it == s1.iter {
                let name = format!("iter {it} p95");
                tip.push(
                    Series::line(&name, RED, rows.iter().map(|r| (r[1], r[3] * 1e3)).collect()).dashed(),
                );
                joint.push(Series::line(&name, RED, rows.iter().map(|r| (r[1], r[6])).collect()).dashed());
            }
        }
        panels.push((format!("Open-loop fingertip error, {on}"), "horizon step", "error [mm]", tip));
        panels.push((format!("Open-loop joint error, {on}"), "horizon step", "|q_hat - q| [rad]", joint));
    }
    plot::lines(&dir.path("plots/model_error.png"), (1000, 840), 2, &panels)?;

    // Predicted vs true open-loop trajectories of the final model.
    let per = (h + 1) * 4;
    let mut panels = Vec::new();
    for (k, ex) in s1.open_loop.chunks(per).enumerate().take(stage1::EXAMPLES) {
        let at = |c: usize| ex.chunks(4).enumerate().map(|(t, v)| (t as f64, v[c])).collect::<Vec<_>>();
        panels.push((
            format!("Held-out segment {}", k + 1),
            "step",
            "angle [rad]",
            vec![
                Series::line("q1 true", BLUE, at(0)),
                Series::line("q1 model", BLUE, at(2)).dashed().markers(),
                Series::line("q2 true", ORANGE, at(1)),
                Series::line("q2 model", ORANGE, at(3)).dashed().markers(),
            ],
        ));
    }
    if !panels.is_empty() {
        plot::lines(&dir.path("plots/open_loop.png"), (1000, 800), 2, &panels)?;
    }

    // Returns.
    let mut ret = vec![
        Series::line("MPC (stage 1 episodes)", BLUE, pts(&s1.rows, 0, 8)).markers(),
        Series::line("random policy, same scenarios", GREY, pts(&s1.rows, 0, 10)).markers(),
    ];
    let x_end = (s1.iter as f64).max(1.0);
    if let Some(ev) = eval {
        let m = ev.means();
        let flat = |v: f64| vec![(1.0, v), (x_end, v)];
        ret.push(Series::line("evaluation: MPC", BLUE, flat(m[0])).dashed());
        ret.push(Series::line("evaluation: imitation", GREEN, flat(m[1])).dashed());
        ret.push(Series::line("evaluation: random", GREY, flat(m[2])).dashed());
    }
    plot::lines(
        &dir.path("plots/returns.png"),
        (1000, 450),
        1,
        &[("Episode return (task reward, 50 steps)".to_string(), "stage-1 iteration", "return", ret)],
    )?;

    if let Some(s2) = s2 {
        write_atomic(&dir.path("metrics/stage2.csv"), csv(&ROUND_COLUMNS, s2.rows.clone()).as_bytes())?;
        write_atomic(
            &dir.path("metrics/stage2_epochs.csv"),
            csv(&["round", "epoch", "train_loss", "val_loss"], s2.epochs.iter().map(|r| r.to_vec()))
                .as_bytes(),
        )?;
    }
    if let Some(ev) = eval {
        write_atomic(
            &dir.path("metrics/returns.csv"),
            csv(
                &[
                    "episode",
                    "mpc_return",
                    "imitation_return",
                    "random_return",
                    "mpc_final_dist",
                    "imitation_final_dist",
                    "random_final_dist",
                    "mpc_violation_steps",
                    "imitation_violation_steps",
                    "random_violation_steps",
                ],
                ev.rows
                    .iter()
                    .enumerate()
                    .map(|(i, r)| std::iter::once(i as f64).chain(r.iter().copied()).collect()),
            )
            .as_bytes(),
        )?;
    }
    write_atomic(&dir.path("report.md"), markdown(cfg, s1, &eps.0, s2, eval, export, safety).as_bytes())?;
    Ok(())
}

fn markdown(
    cfg: &Config,
    s1: &stage1::State,
    eps: &stage1::OneStepError,
    s2: Option<&stage2::State>,
    eval: Option<&Eval>,
    export: Option<&ExportInfo>,
    safety: &[crate::report::accounting::Line],
) -> String {
    let mut m = String::new();
    let [h1, h2] = cfg.dynamics.hidden;
    let [p1, p2] = cfg.policy.hidden;
    let _ = writeln!(m, "# hcmpc-train run report\n");
    let _ = writeln!(
        m,
        "Profile `{}`, seed {}; dynamics 8→{h1}→{h2}→4 ({:?}), policy {OBS}→{p1}→{p2}→2 ({:?}/{:?}). \
         Resolved configuration: [config.toml](config.toml). Wall times: [timing.csv](timing.csv) \
         (the only file of a run that is not reproducible bit for bit).\n",
        cfg.profile.name(),
        cfg.seed,
        cfg.dynamics.activation,
        cfg.policy.activation,
        cfg.policy.output_activation
    );
    m.push_str(&crate::report::accounting::markdown(safety));
    m.push('\n');
    let s = &cfg.stage1;
    let _ = writeln!(
        m,
        "## Stage 1: model-based RL (Alg. 1)\n\nD_RAND: {} random rollouts x {} steps{}; {} iterations of \
         {} MPC episodes ({}, K = {}, H = {}). Metrics: [metrics/stage1.csv](metrics/stage1.csv), \
         per epoch [metrics/stage1_epochs.csv](metrics/stage1_epochs.csv).\n",
        s.rand_rollouts,
        s.rand_steps,
        if s.safe { " through the model-free shield" } else { " (unshielded, the thesis)" },
        s.maxiter,
        s.episodes_per_iter,
        if s.safe { "safe MPC in the deployed mode" } else { "RandomShooting, the thesis" },
        s.mpc.candidates,
        s.mpc.horizon
    );
    let _ = writeln!(
        m,
        "| iter | train samples | train loss | val loss | tip err 1-step [mm] | tip err {h}-step mean / p95 [mm] | MPC return | random return | MPC final dist [mm] |",
        h = s.eval.horizon
    );
    let _ = writeln!(m, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &s1.rows {
        let _ = writeln!(
            m,
            "| {} | {} | {:.5} | {:.5} | {:.2} | {:.1} / {:.1} | {:.2} ± {:.2} | {:.2} | {:.1} |",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4] * 1e3,
            r[5] * 1e3,
            r[6] * 1e3,
            r[8],
            r[9],
            r[10],
            r[11] * 1e3
        );
    }
    for (table, on, file) in [
        (&s1.errors, "held-out random trajectories", "metrics/model_error.csv"),
        (
            &s1.errors_mpc,
            "its own fresh MPC episodes (on-policy, not trained on)",
            "metrics/model_error_mpc.csv",
        ),
    ] {
        let _ = writeln!(m, "\nOpen-loop error of the final model on {on} ([{file}]({file})):\n");
        let _ = writeln!(
            m,
            "| step | tip mean [mm] | tip p95 | tip p99 | joint mean [rad] | joint p95 | joint p99 |"
        );
        let _ = writeln!(m, "|---:|---:|---:|---:|---:|---:|---:|");
        for r in table.iter().filter(|r| r[0] as usize == s1.iter) {
            let _ = writeln!(
                m,
                "| {} | {:.2} | {:.2} | {:.2} | {:.4} | {:.4} | {:.4} |",
                r[1],
                r[2] * 1e3,
                r[3] * 1e3,
                r[4] * 1e3,
                r[5],
                r[6],
                r[7]
            );
        }
    }
    let _ = writeln!(
        m,
        "\nOne-step error ε of the final model (f_θ*, as exported) on {} held-out transitions (stage 1's \
         validation split and its last iteration's MPC episodes, none trained on; [{ONE_STEP_ERROR}]({ONE_STEP_ERROR})): \
         |Δq| max {:.5} rad (p99 {:.5}), |Δq̇| max {:.4} rad/s (p99 {:.4}), the larger joint's.",
        eps.transitions,
        eps.eps_q(),
        eps.p99_q(),
        eps.eps_qd(),
        eps.p99_qd()
    );
    let _ = writeln!(
        m,
        "\n![losses](plots/losses.png)\n\n![model error](plots/model_error.png)\n\n![open loop](plots/open_loop.png)\n"
    );
    if let Some(s2) = s2 {
        let c = &cfg.stage2;
        let _ = writeln!(
            m,
            "## Stage 2: imitation (eq. 2.8)\n\nD*: {} MPC trajectories, {} DAgger round(s) of {} episodes. \
             [metrics/stage2.csv](metrics/stage2.csv).\n",
            c.expert_trajectories, c.dagger_iterations, c.dagger_episodes
        );
        let _ =
            writeln!(m, "| round | pairs | train loss | val loss | policy return | policy final dist [mm] |");
        let _ = writeln!(m, "|---:|---:|---:|---:|---:|---:|");
        for r in &s2.rows {
            let _ = writeln!(
                m,
                "| {} | {} | {:.5} | {:.5} | {:.2} | {:.1} |",
                r[0],
                r[1],
                r[2],
                r[3],
                r[4],
                r[5] * 1e3
            );
        }
    }
    if let Some(ev) = eval {
        let a = ev.means();
        let _ = writeln!(
            m,
            "\n### Returns on the same {} scenarios ([metrics/returns.csv](metrics/returns.csv))\n\n\
             | policy | mean return | mean final distance [mm] | steps in an obstacle |\n|---|---:|---:|---:|\n\
             | expert (stage 2) | {:.2} | {:.1} | {} |\n| imitation μ_φ, filtered | {:.2} | {:.1} | {} |\n| random{} | {:.2} | {:.1} | {} |\n\n\
             The imitation policy runs through the filter (the deployed mode with f_θ*); every episode counts in \
             the safety table above.\n",
            ev.rows.len(),
            a[0],
            a[3] * 1e3,
            ev.rows.iter().map(|r| r[6]).sum::<f64>(),
            a[1],
            a[4] * 1e3,
            ev.rows.iter().map(|r| r[7]).sum::<f64>(),
            if cfg.stage1.safe { ", shielded" } else { "" },
            a[2],
            a[5] * 1e3,
            ev.rows.iter().map(|r| r[8]).sum::<f64>(),
        );
    }
    let _ = writeln!(m, "![returns](plots/returns.png)\n");
    if let Some(e) = export {
        let _ = writeln!(
            m,
            "## Export\n\n`{}`: [export/controller.blob](export/controller.blob) ({} bytes, payload CRC-32 \
             {:08x}, `hcmpc_core::blob`) and [export/controller.rs](export/controller.rs) (Rust statics).\n",
            e.controller_type, e.blob_len, e.payload_crc
        );
    }
    m
}
