//! Reading a journal back: every good record, and a report of each line that is not one
//! (a torn last line after a power cut, or corruption), never failing on content.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use super::{JournalError, Record, RunRecord};

/// Longest line read as a record; a longer one is corrupt (real records are a few kB).
pub const MAX_RECORD_LINE_BYTES: usize = 1 << 20;

/// What [`read_journal`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct JournalRead {
    /// Every line that is a valid record, in file order.
    pub records: Vec<Record>,
    /// Every line that is a run's start or end record, in file order.
    pub runs: Vec<RunRecord>,
    /// Lines that are not (1-based line number, reason). Blank lines are not reported.
    pub skipped: Vec<(usize, String)>,
}

impl JournalRead {
    /// The newest record, if any.
    pub fn last(&self) -> Option<&Record> {
        self.records.last()
    }
}

/// Reads every record of the journal at `path`, whatever its `record_version`. Only a failure to
/// open or read the file is an error; bad lines are skipped and listed in
/// [`JournalRead::skipped`].
pub fn read_journal(path: &Path) -> Result<JournalRead, JournalError> {
    let read_error = |source| JournalError::Read { path: path.to_owned(), source };
    let mut reader = BufReader::new(File::open(path).map_err(read_error)?);
    let mut result = JournalRead { records: Vec::new(), runs: Vec::new(), skipped: Vec::new() };
    let mut line = Vec::new();
    let mut line_no = 0;
    loop {
        line.clear();
        // Read at most one byte past the limit so a runaway line cannot exhaust memory.
        let limit = (MAX_RECORD_LINE_BYTES + 1) as u64;
        let n = Read::take(&mut reader, limit).read_until(b'\n', &mut line).map_err(read_error)?;
        if n == 0 {
            break;
        }
        line_no += 1;
        let complete = line.last() == Some(&b'\n');
        if !complete && line.len() > MAX_RECORD_LINE_BYTES {
            result.skipped.push((line_no, format!("longer than {MAX_RECORD_LINE_BYTES} bytes")));
            skip_rest_of_line(&mut reader).map_err(read_error)?;
            continue;
        }
        if let Some(reason) = parse_line(&line, complete, &mut result) {
            result.skipped.push((line_no, reason));
        }
    }
    Ok(result)
}

/// Parses one line into `read`; returns why it was skipped, if it was.
fn parse_line(line: &[u8], complete: bool, read: &mut JournalRead) -> Option<String> {
    let text = match std::str::from_utf8(line) {
        Ok(text) => text.trim(),
        Err(error) => return Some(format!("not UTF-8 text ({error})")),
    };
    if text.is_empty() {
        return None;
    }
    // A run line has `run_event`, which no survey record has; only those are tried as one.
    if text.contains("\"run_event\"")
        && let Ok(run) = serde_json::from_str::<RunRecord>(text)
    {
        read.runs.push(run);
        return None;
    }
    match serde_json::from_str::<Record>(text) {
        Ok(record) => {
            read.records.push(record);
            None
        }
        Err(error) if !complete => {
            Some(format!("incomplete last line (torn write, e.g. power cut): {error}"))
        }
        Err(error) => Some(format!("not a journal record: {error}")),
    }
}

fn skip_rest_of_line(reader: &mut impl BufRead) -> std::io::Result<()> {
    loop {
        let buffer = reader.fill_buf()?;
        if buffer.is_empty() {
            return Ok(());
        }
        match buffer.iter().position(|b| *b == b'\n') {
            Some(at) => {
                reader.consume(at + 1);
                return Ok(());
            }
            None => {
                let n = buffer.len();
                reader.consume(n);
            }
        }
    }
}
