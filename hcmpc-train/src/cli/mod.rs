//! Command line: one module per subcommand.

mod evaluate;
mod experiment;
mod output;
mod parse;
mod render;
mod simulate;
mod train;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "hcmpc-train",
    version,
    about = "Desktop training for hcmpc: simulator, task, model-based RL, imitation, export, HCMPC with TRPO, thesis experiments"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate the arm from a start state under an action sequence; prints CSV
    /// `t,q1,q2,qd1,qd2,a1,a2`.
    Simulate(simulate::Args),
    /// Draw a scenario and a trajectory to PNG and/or SVG.
    Render(render::Args),
    /// Run every training stage into `runs/<name>/` (resumes an interrupted run): stage 1
    /// (model-based RL), stage 2 (imitation), export, stage 3 (HCMPC), report. With
    /// `--system`: Alg. 1 on a MuJoCo system (feature `mujoco`, docs/systems.md).
    Pipeline(train::PipelineArgs),
    /// Stage 1 only: learn the dynamics model with MPC data aggregation (Alg. 1).
    Model(train::Args),
    /// Stage 2 only, on a run whose stage 1 is complete: imitate the MPC (eq. 2.8).
    Imitate(train::Args),
    /// Export the trained controller of a complete run: core weight blob and Rust source.
    Export(train::Args),
    /// Stage 3 only, on a run whose stages 1-2 are complete: HCMPC with TRPO (Alg. 2).
    #[command(alias = "stage3")]
    Hcmpc(train::Args),
    /// The baseline of fig. 3.9-3.10 alone: TRPO from a random initialisation with a cost per
    /// violating step, on the run's task and seed (needs no stage 1 or 2).
    Baseline(train::BaselineArgs),
    /// A thesis experiment (fig. 3.2-3.10) over trials in parallel: per-trial CSV, mean/std
    /// CSV, plots with std bands, a report of the thesis' claims beside the measurements.
    Experiment(experiment::Args),
    /// Aggregate the trials of an experiment on disk (after `experiment NAME --trial I` runs).
    Merge(experiment::Args),
    /// Closed-loop episodes of a trained run's controllers, no learning, on the nominal or a
    /// mismatched arm (`--plant`): a table, `evaluation/<label>.csv` and `.json`.
    Evaluate(evaluate::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<std::process::ExitCode> {
    use hcmpc_train::pipeline::Stages;
    let ok = |r: anyhow::Result<()>| r.map(|()| std::process::ExitCode::SUCCESS);
    match cli.command {
        Command::Simulate(a) => ok(simulate::run(a)),
        Command::Render(a) => ok(render::run(a)),
        Command::Pipeline(a) => train::pipeline(a),
        Command::Model(a) => train::run(a, Stages::Model),
        Command::Imitate(a) => train::run(a, Stages::Imitate),
        Command::Export(a) => train::run(a, Stages::Export),
        Command::Hcmpc(a) => train::run(a, Stages::Hcmpc),
        Command::Baseline(a) => train::baseline(a),
        Command::Experiment(a) => ok(experiment::run(a)),
        Command::Merge(a) => ok(experiment::merge(a)),
        Command::Evaluate(a) => ok(evaluate::run(a)),
    }
}
