//! The `northfinder` binary: parses the command line and hands over to `northfinder::cli`.

use std::process::ExitCode;

fn main() -> ExitCode {
    northfinder::cli::main()
}
