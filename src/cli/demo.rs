//! `northfinder demo`. STUB laid down with the crate skeleton.

use std::process::ExitCode;

/// Arguments of `northfinder demo`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `northfinder demo`.
pub fn run(_args: Args) -> ExitCode {
    eprintln!("northfinder demo: not implemented yet");
    ExitCode::FAILURE
}
