//! The `shadow-volume` command-line tool: inspect meshes, bake volumes, verify them against
//! ray-traced truth, and run the demo.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(error) => {
            eprintln!("shadow-volume: {error}");
            ExitCode::from(2)
        }
    }
}
