//! `hcmpc-train render`: a scenario and a trajectory as a picture (PNG and/or SVG).

use super::output::{self, Writer};
use super::parse;
use anyhow::{Context, anyhow, bail};
use hcmpc_train::report::render::{self, Picture};
use hcmpc_train::rng::seeded;
use hcmpc_train::sim::trajectory;
use hcmpc_train::sim::{Arm, ArmState};
use hcmpc_train::task::{Obstacle, Safety, ScenarioKind, TaskConfig, sweep};
use std::path::{Path, PathBuf};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum Kind {
    /// The thesis' fig. 3.1: fixed goal, one obstacle in the way.
    Fixed,
    /// Reacher-v5's random goal, one obstacle between start and goal.
    Random,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output file(s); `.png` or `.svg`, repeatable (e.g. `-o arm.png -o arm.svg`).
    #[arg(long, short, required = true)]
    out: Vec<PathBuf>,
    /// Trajectory to draw (`t,q1,q2,qd1,qd2,a1,a2`, as `simulate` prints it).
    #[arg(long, conflicts_with = "actions")]
    trajectory: Option<PathBuf>,
    /// Or: actions to simulate (as for `simulate`) from `--start` or the scenario's start.
    #[arg(long)]
    actions: Option<PathBuf>,
    /// Start state `q1,q2,qd1,qd2` for `--actions`.
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
    /// Scenario to draw.
    #[arg(long, value_enum, default_value = "fixed")]
    scenario: Kind,
    /// Seed of the scenario (start noise; for `random` also goal and obstacle).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override the goal: `x,y` (m).
    #[arg(long, allow_hyphen_values = true)]
    goal: Option<String>,
    /// Override the obstacles: `x,y,radius` (m), repeatable.
    #[arg(long, allow_hyphen_values = true)]
    obstacle: Vec<String>,
    /// Boundary layer δ, m.
    #[arg(long, default_value_t = 0.003)]
    delta: f64,
    /// Tolerance of the continuous collision check, m.
    #[arg(long, default_value_t = 1e-4)]
    tol: f64,
}

enum Format {
    Png,
    Svg,
}

fn format_of(path: &Path) -> anyhow::Result<Format> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => Ok(Format::Png),
        Some("svg") => Ok(Format::Svg),
        _ => bail!("{}: output must end in .png or .svg", path.display()),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let formats = args.out.iter().map(|p| format_of(p)).collect::<anyhow::Result<Vec<_>>>()?;
    if !(args.delta.is_finite() && args.delta >= 0.0) {
        bail!("--delta must be finite and >= 0");
    }
    if !(args.tol.is_finite() && args.tol > 0.0) {
        bail!("--tol must be finite and > 0");
    }
    let cfg = TaskConfig {
        scenario: match args.scenario {
            Kind::Fixed => ScenarioKind::Fixed,
            Kind::Random => ScenarioKind::Random,
        },
        delta: args.delta,
        ..TaskConfig::default()
    };
    let geo = cfg.geometry();
    let arm = Arm::new(cfg.arm.clone());
    let mut scenario =
        cfg.scenario.sample(&cfg.scenario_params, &geo, cfg.arm.q2_limit, &mut seeded(args.seed));
    if let Some(g) = &args.goal {
        scenario.goal = parse::numbers::<2>(g, "--goal (x,y)")?;
        // The core's own check (a goal 1 km away is refused), before anything runs.
        let [x, y] = scenario.goal;
        if let Err(e) = hcmpc_core::arm::check_goal([x as f32, y as f32]) {
            bail!("--goal: {g:?}: {e} (the controller refuses it)");
        }
    }
    if !args.obstacle.is_empty() {
        scenario.obstacles = args
            .obstacle
            .iter()
            .map(|o| {
                let [x, y, radius] = parse::numbers::<3>(o, "--obstacle (x,y,radius)")?;
                if radius <= 0.0 {
                    bail!("--obstacle: radius must be > 0, got {radius}");
                }
                Ok(Obstacle { x, y, radius })
            })
            .collect::<anyhow::Result<_>>()?;
    }

    let rows = if let Some(path) = &args.trajectory {
        parse::trajectory_file(path)?
    } else if let Some(path) = &args.actions {
        let file = parse::action_file(path)?;
        let start = match &args.start {
            Some(s) => parse::start(s)?,
            None => file.start().unwrap_or(scenario.start),
        };
        trajectory::simulate(&arm, start, &file.actions())
    } else {
        let start = match &args.start {
            Some(s) => parse::start(s)?,
            None => scenario.start,
        };
        trajectory::simulate(&arm, start, &[])
    };
    let states: Vec<ArmState> = rows.iter().map(|r| r.state).collect();
    // Each step re-simulated from its row with its action, so the check sees the substeps.
    let steps: Vec<(Safety, [f64; 2])> = rows
        .windows(2)
        .map(|w| {
            let (c, q) =
                sweep::step_clearance(&arm, &geo, &scenario.obstacles, w[0].state, w[0].action, args.tol);
            (Safety::new(c, args.delta), q)
        })
        .collect();

    let pic = Picture {
        geo,
        scenario: &scenario,
        delta: args.delta,
        prox_radius: cfg.reward.prox_radius,
        states: &states,
        steps: &steps,
        marks: &[],
    };
    let svg = if formats.iter().any(|f| matches!(f, Format::Svg)) {
        Some(render::svg(&pic).map_err(|e| anyhow!("drawing SVG: {e}"))?)
    } else {
        None
    };
    let pic = &pic;
    let jobs: Vec<(PathBuf, Writer<'_>)> = args
        .out
        .iter()
        .zip(&formats)
        .map(|(path, f)| {
            let job: Writer<'_> = match f {
                Format::Png => {
                    Box::new(move |tmp: &Path| render::png(pic, tmp).map_err(|e| anyhow!("drawing PNG: {e}")))
                }
                Format::Svg => {
                    let text = svg.clone().unwrap_or_default();
                    Box::new(move |tmp: &Path| std::fs::write(tmp, text).context("writing SVG"))
                }
            };
            (path.clone(), job)
        })
        .collect();
    output::write_all(jobs)?;

    let violations = steps.iter().filter(|(s, _)| s.violation).count();
    let boundary = steps.iter().filter(|(s, _)| s.boundary_violation).count();
    // Without steps, the start pose's clearance.
    let min_c = steps
        .iter()
        .map(|(s, _)| s.min_clearance)
        .fold(geo.clearance(states[0].q, &scenario.obstacles), f64::min);
    eprintln!(
        "drew {} step(s): {violations} violation(s), {boundary} boundary violation(s) (δ = {}), min clearance {min_c:.4} m",
        steps.len(),
        args.delta
    );
    Ok(())
}
