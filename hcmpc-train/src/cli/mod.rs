//! Command line: one module per subcommand.

mod output;
mod parse;
mod render;
mod simulate;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(name = "hcmpc-train", version, about = "Desktop training for hcmpc: simulator, task, pictures")]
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
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Simulate(a) => simulate::run(a),
        Command::Render(a) => render::run(a),
    }
}
