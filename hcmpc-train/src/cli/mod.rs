//! Command line: one module per subcommand.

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
    about = "Desktop training for hcmpc: simulator, task, model-based RL, imitation, export"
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
    /// (model-based RL), stage 2 (imitation), export, report.
    Pipeline(train::Args),
    /// Stage 1 only: learn the dynamics model with MPC data aggregation (Alg. 1).
    Model(train::Args),
    /// Stage 2 only, on a run whose stage 1 is complete: imitate the MPC (eq. 2.8).
    Imitate(train::Args),
    /// Export the trained controller of a complete run: core weight blob and Rust source.
    Export(train::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<std::process::ExitCode> {
    use hcmpc_train::pipeline::Stages;
    let ok = |r: anyhow::Result<()>| r.map(|()| std::process::ExitCode::SUCCESS);
    match cli.command {
        Command::Simulate(a) => ok(simulate::run(a)),
        Command::Render(a) => ok(render::run(a)),
        Command::Pipeline(a) => train::run(a, Stages::All),
        Command::Model(a) => train::run(a, Stages::Model),
        Command::Imitate(a) => train::run(a, Stages::Imitate),
        Command::Export(a) => train::run(a, Stages::Export),
    }
}
