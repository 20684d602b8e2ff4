//! `northfinder solve`. STUB laid down with the crate skeleton.

use std::process::ExitCode;

/// Arguments of `northfinder solve`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `northfinder solve`.
pub fn run(_args: Args) -> ExitCode {
    eprintln!("northfinder solve: not implemented yet");
    ExitCode::FAILURE
}
