//! The `shadow-volume` command-line tool: inspect meshes, bake volumes, verify them against
//! ray-traced truth, and run the demo.

#[macro_use]
mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    let code = match cli::run(args) {
        Ok(code) => code,
        Err(error) => {
            errln!("shadow-volume: {error}");
            ExitCode::from(2)
        }
    };
    match cli::stdout_failure() {
        Some(message) => {
            errln!("shadow-volume: {message}");
            ExitCode::from(2)
        }
        None => code,
    }
}
