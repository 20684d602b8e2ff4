//! `northfinder run`. STUB laid down with the crate skeleton.

use std::process::ExitCode;

/// Arguments of `northfinder run`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `northfinder run`.
pub fn run(_args: Args) -> ExitCode {
    eprintln!("northfinder run: not implemented yet");
    ExitCode::FAILURE
}
