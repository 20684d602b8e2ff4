//! Writing a command's output where the reader may be gone: stdout writes that return their
//! error (a closed pipe, a full disk) instead of panicking like `println!`, and stderr writes
//! that swallow theirs (there is nowhere left to say it).

use std::io::{self, Write};
use std::process::ExitCode;

/// Exit status when stdout could not be written (other than a closed pipe): `EX_IOERR`.
pub(crate) const EXIT_OUTPUT: u8 = 74;
/// Exit status when the reader of stdout went away (EPIPE): what a shell reports for a tool
/// killed by SIGPIPE (128 + 13), the way standard tools end quietly in `... | head`.
pub(crate) const EXIT_BROKEN_PIPE: u8 = 141;

/// Writes one line to stderr; a failure to write it is ignored (stderr is the last resort).
macro_rules! complain {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// Writes one line to stdout, giving a [`StdoutError`] instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*).map_err($crate::cli::output::StdoutError)
    }};
}

pub(crate) use {complain, say};

/// Stdout could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write to standard output: {0}")]
pub(crate) struct StdoutError(pub(crate) io::Error);

impl From<io::Error> for StdoutError {
    fn from(error: io::Error) -> StdoutError {
        StdoutError(error)
    }
}

impl StdoutError {
    /// The exit status for this error, after a message on stderr naming `command` (none for a
    /// closed pipe: the reader left on purpose).
    pub(crate) fn exit(&self, command: &str) -> ExitCode {
        if self.0.kind() == io::ErrorKind::BrokenPipe {
            ExitCode::from(EXIT_BROKEN_PIPE)
        } else {
            complain!("northfinder {command}: {self}");
            ExitCode::from(EXIT_OUTPUT)
        }
    }
}

/// Flushes stdout (`say!` writes through Rust's line buffer, so a last partial line would
/// otherwise be flushed, and its error lost, at exit).
pub(crate) fn flush() -> Result<(), StdoutError> {
    io::stdout().flush().map_err(StdoutError)
}

/// Why a command that prints as it goes stopped before its verdict: its own failure `E`, or
/// stdout (which ends the command with [`StdoutError::exit`], not with `E`'s message).
#[derive(Debug)]
pub(crate) enum Stop<E> {
    /// The command's work failed.
    Failed(E),
    /// Its report could not be printed.
    Output(StdoutError),
}

impl<E> From<StdoutError> for Stop<E> {
    fn from(error: StdoutError) -> Self {
        Stop::Output(error)
    }
}

impl<E> Stop<E> {
    /// The same stop with the failure turned into `F` (a caller's wider error).
    pub(crate) fn map_failed<F>(self, into: impl FnOnce(E) -> F) -> Stop<F> {
        match self {
            Stop::Failed(error) => Stop::Failed(into(error)),
            Stop::Output(error) => Stop::Output(error),
        }
    }
}
