//! `northfinder plan`. STUB laid down with the crate skeleton.

use std::process::ExitCode;

/// Arguments of `northfinder plan`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `northfinder plan`.
pub fn run(_args: Args) -> ExitCode {
    eprintln!("northfinder plan: not implemented yet");
    ExitCode::FAILURE
}
