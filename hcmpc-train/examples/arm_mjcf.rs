//! Writes an arm description (TOML) as the MJCF model MuJoCo compiles to the same physics:
//! `cargo run -p hcmpc-train --example arm_mjcf -- examples/arms/arm3.toml > examples/arms/arm3.xml`.

use hcmpc_train::chain::{ArmDescription, mjcf};
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let (Some(path), None) = (args.next(), args.next()) else {
        eprintln!("usage: arm_mjcf ARM.toml > ARM.xml");
        return ExitCode::from(2);
    };
    match ArmDescription::load(&path) {
        Ok(desc) => {
            print!("{}", mjcf::to_mjcf(&desc));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}
