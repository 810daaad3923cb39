//! Where a controller fails on the random scenario: the episodes of `evaluate`'s per-episode
//! CSVs (one or more runs, e.g. every trial of `experiment vs-safe-mpc`), their scenarios
//! drawn again from the evaluation's env seeds, binned by how far the arm must turn (the
//! angle between the start fingertip and the goal, seen from the base) and by the goal's
//! distance from the base:
//!
//!     cargo run --release -p hcmpc-train --example scenario_failures -- LABEL RUN [RUN ...]
//!
//! reads `RUN/evaluation/LABEL.csv` of each run and prints one Markdown table per binning:
//! episodes, success rate, episodes ended ≥ 2 cm away, with a contact, mean final distance.

use anyhow::{Context, bail};
use hcmpc_train::deploy::{episodes, play};
use hcmpc_train::run::{self, RunDir};
use hcmpc_train::task::ReachEnv;

struct Ep {
    turn_deg: f64,
    goal_radius: f64,
    success: bool,
    far: bool,
    contact: bool,
    final_mm: f64,
}

fn read(label: &str, root: &str) -> anyhow::Result<Vec<Ep>> {
    let dir = RunDir::new(root);
    let cfg = run::existing(&dir)?;
    let p = dir.path(&format!("evaluation/{label}.csv"));
    let text = std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |c: &str| header.iter().position(|h| *h == c).with_context(|| format!("no column {c}"));
    let (ep, fd, ok, v) =
        (col("episode")?, col("final_distance_m")?, col("success")?, col("actual_violations")?);
    let rows: Vec<Vec<f64>> = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect())
        .collect();
    // The CSV's env_seed column is a float; the seeds themselves come from the same stream.
    let seeds = play::evaluation_seeds(&cfg, rows.len());
    let task = episodes::task_config(&cfg);
    let geo = task.geometry();
    let mut env = ReachEnv::new(task).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut out = Vec::new();
    for r in rows {
        let e = r[ep] as usize;
        if e >= seeds.len() {
            bail!("{}: episode {e} beyond the {} rows", p.display(), seeds.len());
        }
        env.reset(seeds[e]);
        let sc = env.scenario();
        let tip = geo.tip(sc.start.q);
        let (a, b) = (tip[1].atan2(tip[0]), sc.goal[1].atan2(sc.goal[0]));
        let mut turn = (b - a).abs().to_degrees();
        if turn > 180.0 {
            turn = 360.0 - turn;
        }
        out.push(Ep {
            turn_deg: turn,
            goal_radius: sc.goal[0].hypot(sc.goal[1]),
            success: r[ok] > 0.5,
            far: r[fd] >= 0.02,
            contact: r[v] > 0.0,
            final_mm: 1e3 * r[fd],
        });
    }
    Ok(out)
}

fn table(title: &str, eps: &[Ep], bins: &[(f64, f64)], key: impl Fn(&Ep) -> f64, unit: &str) {
    println!("\n| {title} | episodes | success | ended ≥ 2 cm away | with a contact | final distance [mm] |");
    println!("|---|---:|---:|---:|---:|---:|");
    for &(lo, hi) in bins {
        let b: Vec<&Ep> = eps.iter().filter(|e| key(e) >= lo && key(e) < hi).collect();
        if b.is_empty() {
            continue;
        }
        let n = b.len() as f64;
        let share = |f: &dyn Fn(&Ep) -> bool| b.iter().filter(|e| f(e)).count() as f64 / n;
        println!(
            "| {lo}-{hi} {unit} | {} | {:.2} | {:.2} | {:.2} | {:.1} |",
            b.len(),
            share(&|e| e.success),
            share(&|e| e.far),
            share(&|e| e.contact),
            b.iter().map(|e| e.final_mm).sum::<f64>() / n
        );
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        bail!("usage: scenario_failures LABEL RUN [RUN ...]");
    }
    let mut eps = Vec::new();
    for root in &args[1..] {
        eps.extend(read(&args[0], root)?);
    }
    let n = eps.len() as f64;
    println!(
        "{}: {} episodes, success {:.3}, ended ≥ 2 cm away {:.3}, with a contact {:.3}",
        args[0],
        eps.len(),
        eps.iter().filter(|e| e.success).count() as f64 / n,
        eps.iter().filter(|e| e.far).count() as f64 / n,
        eps.iter().filter(|e| e.contact).count() as f64 / n
    );
    let turns = [(0.0, 45.0), (45.0, 90.0), (90.0, 135.0), (135.0, 180.1)];
    table("turn to the goal", &eps, &turns, |e| e.turn_deg, "°");
    let radii = [(0.0, 0.08), (0.08, 0.12), (0.12, 0.16), (0.16, 0.2)];
    table("goal's distance from the base", &eps, &radii, |e| e.goal_radius, "m");
    Ok(())
}
