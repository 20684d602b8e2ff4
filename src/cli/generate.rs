//! `northfinder generate-man DIR` and `northfinder generate-completions DIR` (hidden): write the
//! man pages and the shell completions from the command-line definition itself, so they cannot
//! drift from it. The packaging script (`pkg/build-deb`) runs them before `cargo deb`.

use super::output::complain;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::CommandFactory;
use clap_complete::Shell;

/// Arguments of the hidden generators.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// The directory to write into (created if missing).
    #[arg(value_name = "DIR")]
    pub(crate) dir: PathBuf,
}

/// Writes `northfinder.1` and one page per subcommand (`northfinder-run.1`, ...) into the dir.
pub(crate) fn man(args: Args) -> ExitCode {
    report(
        std::fs::create_dir_all(&args.dir)
            .and_then(|()| clap_mangen::generate_to(super::Cli::command(), &args.dir)),
        "man pages",
        &args.dir,
    )
}

/// Writes the bash, zsh and fish completions into the dir, under the names those shells'
/// vendor directories expect (`northfinder`, `_northfinder`, `northfinder.fish`).
pub(crate) fn completions(args: Args) -> ExitCode {
    let written = std::fs::create_dir_all(&args.dir).and_then(|()| {
        let mut cmd = super::Cli::command();
        for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
            let path = clap_complete::generate_to(shell, &mut cmd, "northfinder", &args.dir)?;
            if shell == Shell::Bash {
                // clap_complete names it `northfinder.bash`; bash-completion looks up the
                // command's own name.
                std::fs::rename(&path, args.dir.join("northfinder"))?;
            }
        }
        Ok(())
    });
    report(written, "shell completions", &args.dir)
}

fn report(result: std::io::Result<()>, what: &str, dir: &std::path::Path) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            complain!("northfinder: cannot write the {what} into {}: {e}", dir.display());
            ExitCode::FAILURE
        }
    }
}
