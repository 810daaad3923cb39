//! `hcmpc-train simulate`: the arm's trajectory under an action sequence, as CSV.

use super::{output, parse};
use anyhow::bail;
use hcmpc_train::sim::Arm;
use hcmpc_train::sim::trajectory;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Start state `q1,q2,qd1,qd2` (rad, rad/s). Default: the first row of a trajectory-format
    /// action file.
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
    /// Actions: CSV rows `a1,a2`, or a trajectory `t,q1,q2,qd1,qd2,a1,a2` (its last row's
    /// action is not applied).
    #[arg(long)]
    actions: PathBuf,
    /// Write the CSV here instead of standard output.
    #[arg(long, short)]
    out: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let file = parse::action_file(&args.actions)?;
    let start = match (&args.start, file.start()) {
        (Some(s), _) => parse::start(s)?,
        (None, Some(s)) => s,
        (None, None) => bail!(
            "no start state: give --start q1,q2,qd1,qd2 or an action file in the {} format",
            trajectory::HEADER
        ),
    };
    let rows = trajectory::simulate(&Arm::default(), start, &file.actions());
    let csv = trajectory::to_csv(&rows);
    match &args.out {
        Some(path) => output::write_text(path, &csv),
        None => {
            let mut out = std::io::stdout().lock();
            out.write_all(csv.as_bytes())?;
            Ok(out.flush()?)
        }
    }
}
