//! `northfinder simulate`. STUB laid down with the crate skeleton.

use std::process::ExitCode;

/// Arguments of `northfinder simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `northfinder simulate`.
pub fn run(_args: Args) -> ExitCode {
    eprintln!("northfinder simulate: not implemented yet");
    ExitCode::FAILURE
}
