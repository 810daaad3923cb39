//! What a run shows a person: CSV metrics, PNG plots and `report.md`, all regenerated from
//! the checkpoints (so they are reproducible bit for bit, and a resumed run writes the same).
//!
//! Plots carry axis labels and legends in DejaVu Sans Mono (embedded from Debian's
//! fonts-dejavu-core, Bitstream Vera licence, `assets/DejaVu-LICENSE.txt`).

use crate::config::Config;
use crate::run::{RunDir, write_atomic};
use crate::shapes::OBS;
use crate::stage1::{self, ERROR_COLUMNS, ITER_COLUMNS};
use crate::stage2::{self, Eval, ROUND_COLUMNS};
use anyhow::{Context, anyhow};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

pub(crate) fn font() -> anyhow::Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok =
        *ONCE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(anyhow!("the embedded plot font is invalid")) }
}

/// A CSV table: header and rows of numbers in shortest round-trip form.
pub fn csv(header: &[&str], rows: impl IntoIterator<Item = Vec<f64>>) -> String {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}

/// One curve.
pub struct Series {
    pub name: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
    pub markers: bool,
}

impl Series {
    pub fn line(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self { name: name.into(), color, points, dashed: false, markers: false }
    }
    fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
    fn markers(mut self) -> Self {
        self.markers = true;
        self
    }
}

const BLUE: RGBColor = RGBColor(30, 90, 210);
const ORANGE: RGBColor = RGBColor(235, 120, 20);
const GREEN: RGBColor = RGBColor(40, 150, 60);
const GREY: RGBColor = RGBColor(130, 130, 130);
const RED: RGBColor = RGBColor(200, 40, 40);

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let pts = series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = |a: f64, b: f64| if b - a < 1e-12 { (a - 0.5, b + 0.5) } else { (a, b + 1e-9 * (b - a)) };
    let (x0, x1) = pad(x0, x1);
    let (y0, y1) = pad(y0, y1);
    let m = 0.05 * (y1 - y0);
    ((x0, x1), (y0 - m, y1 + m))
}

fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let ((x0, x1), (y0, y1)) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    for s in series {
        let pts: Vec<(f64, f64)> =
            s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        let style = s.color.stroke_width(2);
        let anno = if s.dashed {
            chart.draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style)).map_err(|e| e.to_string())?
        } else {
            chart.draw_series(LineSeries::new(pts.clone(), style)).map_err(|e| e.to_string())?
        };
        let c = s.color;
        anno.label(s.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        if s.markers {
            chart
                .draw_series(pts.iter().map(|&(x, y)| Circle::new((x, y), 3, s.color.filled())))
                .map_err(|e| e.to_string())?;
        }
    }
    // The legend goes where the curves are not: the emptier band of the plot (top, middle or
    // bottom), on the side the curves leave free (left when they rise).
    let ends: Vec<(f64, f64)> =
        series.iter().filter_map(|s| Some((s.points.first()?.1, s.points.last()?.1))).collect();
    let rising = ends.iter().map(|(a, b)| b - a).filter(|d| d.is_finite()).sum::<f64>() > 0.0;
    let band = |lo: f64, hi: f64| {
        series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(_, y)| *y >= y0 + lo * (y1 - y0) && *y <= y0 + hi * (y1 - y0))
            .count()
    };
    let (top, mid, bottom) = (band(0.6, 1.0), band(0.3, 0.7), band(0.0, 0.4));
    let position = if top <= mid.min(bottom) {
        if rising { SeriesLabelPosition::UpperLeft } else { SeriesLabelPosition::UpperRight }
    } else if bottom <= mid {
        if rising { SeriesLabelPosition::LowerRight } else { SeriesLabelPosition::LowerLeft }
    } else if rising {
        SeriesLabelPosition::MiddleLeft
    } else {
        SeriesLabelPosition::MiddleRight
    };
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .label_font(("sans-serif", 13))
        .position(position)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws panels (title, x label, y label, series) in a grid of `cols` columns into a PNG,
/// atomically.
pub fn plot(
    path: &Path,
    size: (u32, u32),
    cols: usize,
    panels: &[(String, &str, &str, Vec<Series>)],
) -> anyhow::Result<()> {
    font()?;
    let name = path.file_name().and_then(|n| n.to_str()).context("plot path")?;
    let tmp = path.with_file_name(format!(".{name}.{}.tmp.png", std::process::id()));
    let res = (|| -> Result<(), String> {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let rows = panels.len().div_ceil(cols).max(1);
        let areas = root.split_evenly((rows, cols));
        for (area, (title, xl, yl, series)) in areas.iter().zip(panels) {
            draw_chart(area, title, xl, yl, series)?;
        }
        root.present().map_err(|e| e.to_string())
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(anyhow!("cannot draw {}: {e}", path.display()));
    }
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

fn pts(rows: &[Vec<f64>], x: usize, y: usize) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r[x], r[y])).collect()
}

/// Writes every CSV, plot and `report.md` the checkpoints allow.
pub fn write(
    dir: &RunDir,
    cfg: &Config,
    s1: &stage1::State,
    s2: Option<&stage2::State>,
    eval: Option<&Eval>,
    export: Option<&ExportInfo>,
    safety: &[crate::accounting::Line],
) -> anyhow::Result<()> {
    write_atomic(&dir.path("metrics/violations.csv"), crate::accounting::csv(safety).as_bytes())?;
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
    plot(&dir.path("plots/losses.png"), (1000, 420 * loss_panels.len() as u32), 1, &loss_panels)?;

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
    plot(&dir.path("plots/model_error.png"), (1000, 840), 2, &panels)?;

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
        plot(&dir.path("plots/open_loop.png"), (1000, 800), 2, &panels)?;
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
    plot(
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
    write_atomic(&dir.path("report.md"), markdown(cfg, s1, s2, eval, export, safety).as_bytes())?;
    Ok(())
}

/// What the export wrote.
#[derive(Clone, Debug)]
pub struct ExportInfo {
    pub blob_len: usize,
    pub payload_crc: u32,
    pub controller_type: String,
}

fn markdown(
    cfg: &Config,
    s1: &stage1::State,
    s2: Option<&stage2::State>,
    eval: Option<&Eval>,
    export: Option<&ExportInfo>,
    safety: &[crate::accounting::Line],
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
    m.push_str(&crate::accounting::markdown(safety));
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
