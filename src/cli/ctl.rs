//! `northfinder ctl`. STUB laid down with the crate skeleton.

use std::process::ExitCode;

/// Arguments of `northfinder ctl`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `northfinder ctl`.
pub fn run(_args: Args) -> ExitCode {
    eprintln!("northfinder ctl: not implemented yet");
    ExitCode::FAILURE
}
