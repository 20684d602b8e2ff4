//! The whole `solve` pipeline on a stream: the captures CSV ([`super::csv`]) read line by
//! line in bounded memory, each capture solved as it completes, one JSON line per capture out
//! (a solution, or an `error` line for a capture that cannot be solved).

use std::io::{self, BufRead, Write};

use super::csv::{Assembler, CaptureId, CsvError, Header, ParsedCapture, is_skippable};
use super::csv::{missing_indexes, parse_header, parse_row};
use super::{SolverConfig, solve};
use crate::line_reader::{LineReader, ReadLineError};

/// Counts of one run of [`solve_stream`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    /// Captures read.
    pub(crate) captures: usize,
    /// Captures solved (a JSON solution line written).
    pub solved: usize,
    /// Of those, captures with S above the threshold (`accepted: false`).
    pub(crate) rejected: usize,
    /// Captures that could not be solved (an `error` line written).
    pub failed: usize,
}

/// Why a run of [`solve_stream`] stopped early.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// The input is malformed.
    #[error("{0}")]
    Csv(#[from] CsvError),
    /// Reading the input failed.
    #[error("{0}")]
    Input(io::Error),
    /// Writing the output (stdout) failed.
    #[error("cannot write to standard output: {0}")]
    Output(io::Error),
}

fn write_error_line(out: &mut impl Write, id: &CaptureId, message: &str) -> io::Result<()> {
    #[derive(serde::Serialize)]
    struct ErrorLine<'a> {
        capture: &'a CaptureId,
        error: &'a str,
    }
    serde_json::to_writer(&mut *out, &ErrorLine { capture: id, error: message })?;
    out.write_all(b"\n")
}

fn emit(
    parsed: &ParsedCapture,
    config: &SolverConfig,
    out: &mut impl Write,
    diagnostics: &mut impl Write,
    scratch: &mut Vec<u8>,
    summary: &mut Summary,
) -> io::Result<()> {
    summary.captures += 1;
    let missing = missing_indexes(&parsed.capture, config.calibration.index_angles_rad.len());
    let result = if missing.is_empty() {
        solve(&parsed.capture, config).map_err(|e| e.to_string())
    } else {
        Err(format!("missing index position(s) {missing:?}"))
    };
    match result {
        Ok(solution) => {
            summary.solved += 1;
            if !solution.accepted {
                summary.rejected += 1;
            }
            // {"capture":ID, + the solution's own fields: cheaper than serde's flatten.
            scratch.clear();
            serde_json::to_writer(&mut *scratch, &solution)?;
            out.write_all(b"{\"capture\":")?;
            serde_json::to_writer(&mut *out, &parsed.id)?;
            out.write_all(b",")?;
            out.write_all(&scratch[1..])?;
            out.write_all(b"\n")
        }
        Err(message) => {
            summary.failed += 1;
            // A full or closed stderr must not stop the solutions going to stdout.
            let _ = writeln!(
                diagnostics,
                "northfinder solve: capture {} (line {}): {message}",
                parsed.id, parsed.first_line
            );
            write_error_line(out, &parsed.id, &message)
        }
    }
}

/// The whole `solve` pipeline on a stream: parse, solve, write one JSON line per capture to
/// `out`, a message per failed capture to `diagnostics`. Stops at the first malformed line
/// (after writing every capture completed before it).
pub fn solve_stream(
    input: impl BufRead,
    out: &mut impl Write,
    diagnostics: &mut impl Write,
    config: &SolverConfig,
) -> Result<Summary, StreamError> {
    let mut summary = Summary::default();
    let mut lines = LineReader::new(input);
    let mut scratch = Vec::with_capacity(4096);
    let mut header: Option<Header> = None;
    let mut assembler = Assembler::default();
    let index_count = config.calibration.index_angles_rad.len();
    let result = loop {
        let (line_no, text) = match lines.next_line() {
            Ok(Some(line)) => line,
            Ok(None) => break Ok(()),
            Err(ReadLineError::Line(e)) => break Err(CsvError::from(e).into()),
            Err(ReadLineError::Io(e)) => break Err(StreamError::Input(e)),
        };
        if is_skippable(text) {
            continue;
        }
        let Some(h) = &header else {
            match parse_header(text, line_no) {
                Ok(h) => header = Some(h),
                Err(e) => break Err(e.into()),
            }
            continue;
        };
        let row = match parse_row(h, text, line_no, index_count) {
            Ok(r) => r,
            Err(e) => break Err(e.into()),
        };
        match assembler.push(row, line_no) {
            Ok(Some(done)) => emit(&done, config, out, diagnostics, &mut scratch, &mut summary)
                .map_err(StreamError::Output)?,
            Ok(None) => {}
            Err(e) => break Err(e.into()),
        }
    };
    // Captures completed before a malformed line are still written; the partial one is not.
    if result.is_ok() {
        if header.is_none() {
            out.flush().map_err(StreamError::Output)?;
            return Err(CsvError::Empty.into());
        }
        if let Some(last) = assembler.finish() {
            emit(&last, config, out, diagnostics, &mut scratch, &mut summary)
                .map_err(StreamError::Output)?;
        }
    }
    out.flush().map_err(StreamError::Output)?;
    result.map(|()| summary)
}
