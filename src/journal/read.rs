//! Reading a journal back: every good record, and a report of each line that is not one
//! (a torn last line after a power cut, or corruption), never failing on content; or, for the
//! daemon's start, only the newest record, read backwards from the end within a fixed bound
//! ([`read_last_record`]), so a start costs the same for a journal of any size.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::os::unix::fs::FileExt;
use std::path::Path;

use super::{JournalError, Record, RunRecord};

/// Longest line read as a record; a longer one is corrupt (real records are a few kB).
pub(crate) const MAX_RECORD_LINE_BYTES: usize = 1 << 20;

/// What [`read_journal`] found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JournalRead {
    /// Every line that is a valid record, in file order.
    pub records: Vec<Record>,
    /// Every line that is a run's start or end record, in file order.
    pub(crate) runs: Vec<RunRecord>,
    /// Lines that are not (1-based line number, reason). Blank lines are not reported.
    pub skipped: Vec<(usize, String)>,
    /// Where each of `records` lies in the file, in the same order.
    pub(crate) record_spans: Vec<LineSpan>,
    /// Where each of `runs` lies in the file, in the same order.
    pub(crate) run_spans: Vec<LineSpan>,
    /// The file offset just after the last line read: where a read of what follows starts.
    pub(crate) end: u64,
}

/// Where a journal line lies in its file: its first byte and its length, newline included
/// (what the hole index digests to know a line it summarises unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LineSpan {
    /// Offset of its first byte in the file.
    pub(crate) offset: u64,
    /// Its length, bytes.
    pub(crate) bytes: u64,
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
    read_lines(BufReader::new(open_regular(path)?), 0, path)
}

/// The highest survey counter (`<stamp>-<counter>`) of any line of the journal at `path`, 0 if
/// none: the whole journal read line by line in bounded memory, only each line's `survey_id`
/// parsed. For a start that has neither an id reservation nor a record in the journal's tail.
pub(crate) fn max_survey_serial(path: &Path) -> Result<u64, JournalError> {
    #[derive(serde::Deserialize)]
    struct SurveyId {
        survey_id: Option<String>,
    }
    let read_error = |source| JournalError::Read { path: path.to_owned(), source };
    let mut reader = BufReader::new(open_regular(path)?);
    let mut line = Vec::new();
    let mut max = 0;
    loop {
        line.clear();
        let limit = (MAX_RECORD_LINE_BYTES + 1) as u64;
        let n = Read::take(&mut reader, limit).read_until(b'\n', &mut line).map_err(read_error)?;
        if n == 0 {
            return Ok(max);
        }
        if line.last() != Some(&b'\n') && line.len() > MAX_RECORD_LINE_BYTES {
            skip_rest_of_line(&mut reader).map_err(read_error)?;
            continue;
        }
        if let Ok(SurveyId { survey_id: Some(id) }) = serde_json::from_slice(&line)
            && let Some(serial) = super::ids::serial_of(&id)
        {
            max = max.max(serial);
        }
    }
}

/// Reads the records of the journal at `path` from byte `from` (the start of a line) to its
/// end, if that is at most `max_bytes`: `Ok(None)` if there is more (nothing is read then).
/// Line numbers in [`JournalRead::skipped`] count from `from`.
pub(crate) fn read_journal_from(
    path: &Path,
    from: u64,
    max_bytes: u64,
) -> Result<Option<JournalRead>, JournalError> {
    use std::io::{Seek, SeekFrom};
    let read_error = |source| JournalError::Read { path: path.to_owned(), source };
    let mut file = open_regular(path)?;
    let length = file.metadata().map_err(read_error)?.len();
    let rest = length.saturating_sub(from);
    if rest > max_bytes {
        return Ok(None);
    }
    file.seek(SeekFrom::Start(from)).map_err(read_error)?;
    read_lines(BufReader::new(file.take(rest)), from, path).map(Some)
}

/// What `path` is if it exists and is no regular file ("a FIFO", "a directory", ...),
/// symlinks followed: a FIFO blocks an open for ever, a device like /dev/full never ends a read.
pub(crate) fn not_a_regular_file(path: &Path) -> Option<&'static str> {
    crate::file_kind::file_kind(path).filter(|kind| *kind != "a regular file")
}

/// Opens the journal at `path` for reading, refusing what is no regular file; non-blocking, so
/// a FIFO put there after the check fails instead of hanging the open.
fn open_regular(path: &Path) -> Result<File, JournalError> {
    use std::os::unix::fs::OpenOptionsExt;
    let not_a_file = |kind| JournalError::NotAFile { path: path.to_owned(), kind };
    if let Some(kind) = not_a_regular_file(path) {
        return Err(not_a_file(kind));
    }
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::libc::O_NONBLOCK)
        .open(path)
        .map_err(|source| JournalError::Read { path: path.to_owned(), source })?;
    match file.metadata() {
        Ok(metadata) if !metadata.is_file() => Err(not_a_file("something else")),
        _ => Ok(file),
    }
}

/// Every record of `reader`'s lines, which start at byte `from` of the file (`path` names it in
/// errors).
fn read_lines(
    mut reader: impl BufRead,
    from: u64,
    path: &Path,
) -> Result<JournalRead, JournalError> {
    let read_error = |source| JournalError::Read { path: path.to_owned(), source };
    let mut result = JournalRead { end: from, ..JournalRead::default() };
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
        let span = LineSpan { offset: result.end, bytes: n as u64 };
        result.end += n as u64;
        let complete = line.last() == Some(&b'\n');
        if !complete && line.len() > MAX_RECORD_LINE_BYTES {
            result.skipped.push((line_no, format!("longer than {MAX_RECORD_LINE_BYTES} bytes")));
            result.end += skip_rest_of_line(&mut reader).map_err(read_error)?;
            continue;
        }
        if let Some(reason) = parse_line(&line, complete, span, &mut result) {
            result.skipped.push((line_no, reason));
        }
    }
    Ok(result)
}

/// Most bytes [`read_last_record`] reads back from the end of a journal looking for its newest
/// record: four of the longest lines a record may have, so a torn or corrupt tail of up to three
/// such lines still leaves the newest good record found.
pub const TAIL_SEARCH_BYTES: u64 = 4 * MAX_RECORD_LINE_BYTES as u64;

/// Bytes read backwards at a time by [`read_last_record`] (a real record is a few kB, so one
/// read usually finds it).
const TAIL_CHUNK_BYTES: u64 = 64 * 1024;

/// What [`read_last_record`] found in the journal's tail.
#[derive(Debug, Clone, PartialEq)]
pub struct TailRead {
    /// The newest valid record, if one lies within [`TAIL_SEARCH_BYTES`] of the end.
    pub last: Option<Record>,
    /// Lines after it that are not records (byte offset of the line in the file, reason),
    /// newest first. Blank lines are not reported.
    pub skipped: Vec<(u64, String)>,
    /// Bytes read from the file (at most [`TAIL_SEARCH_BYTES`]).
    pub bytes_read: u64,
    /// The search stopped at [`TAIL_SEARCH_BYTES`] before the start of the file without
    /// finding a record (an older record may exist further back).
    pub gave_up: bool,
}

/// Reads the newest record of the journal at `path` backwards from its end, reading at most
/// [`TAIL_SEARCH_BYTES`]: memory and time do not depend on the journal's size. Lines after the
/// newest record that are not records are reported in [`TailRead::skipped`]; only a failure to
/// open or read the file is an error.
pub fn read_last_record(path: &Path) -> Result<TailRead, JournalError> {
    let read_error = |source| JournalError::Read { path: path.to_owned(), source };
    let file = open_regular(path)?;
    let length = file.metadata().map_err(read_error)?.len();
    let mut tail = TailRead { last: None, skipped: Vec::new(), bytes_read: 0, gave_up: false };
    // Bytes [cursor, ..) are examined, except `carry`: the start of the line that begins
    // before `cursor` (its first bytes not read yet), and whether it ended with a newline.
    let mut cursor = length;
    let mut carry: Vec<u8> = Vec::new();
    let mut carry_complete = false;
    // The line being carried was already found too long: drop its earlier bytes too.
    let mut carry_overlong = false;
    while cursor > 0 {
        if tail.bytes_read >= TAIL_SEARCH_BYTES {
            tail.gave_up = true;
            return Ok(tail);
        }
        let n = TAIL_CHUNK_BYTES.min(cursor).min(TAIL_SEARCH_BYTES - tail.bytes_read);
        let start = cursor - n;
        let mut chunk = vec![0u8; n as usize];
        file.read_exact_at(&mut chunk, start).map_err(read_error)?;
        tail.bytes_read += n;
        cursor = start;
        let newlines: Vec<usize> =
            chunk.iter().enumerate().filter(|(_, b)| **b == b'\n').map(|(i, _)| i).collect();
        let Some(&first_newline) = newlines.first() else {
            // Still inside the carried line.
            if !carry_overlong {
                chunk.extend_from_slice(&carry);
                carry = chunk;
                if carry.len() > MAX_RECORD_LINE_BYTES {
                    let reason = format!("longer than {MAX_RECORD_LINE_BYTES} bytes");
                    tail.skipped.push((cursor, reason));
                    carry = Vec::new();
                    carry_overlong = true;
                }
            }
            continue;
        };
        // The lines starting in this chunk, newest first: line k runs from just after newline
        // k to newline k + 1, the newest one on into the carried bytes.
        for k in (0..newlines.len()).rev() {
            let line_start = newlines[k] + 1;
            let offset = start + line_start as u64;
            let found = match newlines.get(k + 1) {
                Some(&end) => examine(&chunk[line_start..end], true, offset, &mut tail),
                None if carry_overlong => {
                    // The start of the over-long line, already reported.
                    carry_overlong = false;
                    None
                }
                None => {
                    let mut line = chunk[line_start..].to_vec();
                    line.extend_from_slice(&carry);
                    examine(&line, carry_complete, offset, &mut tail)
                }
            };
            if found.is_some() {
                tail.last = found;
                return Ok(tail);
            }
        }
        carry = chunk[..first_newline].to_vec();
        carry_complete = true;
    }
    // The file's first line.
    if !carry_overlong {
        if let Some(found) = examine(&carry, carry_complete, 0, &mut tail) {
            tail.last = Some(found);
        }
    }
    Ok(tail)
}

/// One line of the tail: the record it holds, or its skip reason noted in `tail`.
fn examine(line: &[u8], complete: bool, offset: u64, tail: &mut TailRead) -> Option<Record> {
    let mut read = JournalRead::default();
    if line.len() > MAX_RECORD_LINE_BYTES {
        tail.skipped.push((offset, format!("longer than {MAX_RECORD_LINE_BYTES} bytes")));
        return None;
    }
    // A run record is a good line but not a survey record: passed over, not reported.
    let span = LineSpan { offset, bytes: line.len() as u64 };
    match parse_line(line, complete, span, &mut read) {
        Some(reason) => {
            tail.skipped.push((offset, reason));
            None
        }
        None => read.records.pop(),
    }
}

/// Parses one line, which lies at `span`, into `read`; returns why it was skipped, if it was.
fn parse_line(
    line: &[u8],
    complete: bool,
    span: LineSpan,
    read: &mut JournalRead,
) -> Option<String> {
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
        read.run_spans.push(span);
        return None;
    }
    match serde_json::from_str::<Record>(text) {
        Ok(record) => {
            read.records.push(record);
            read.record_spans.push(span);
            None
        }
        Err(error) if !complete => {
            Some(format!("incomplete last line (torn write, e.g. power cut): {error}"))
        }
        Err(error) => Some(format!("not a journal record: {error}")),
    }
}

fn skip_rest_of_line(reader: &mut impl BufRead) -> std::io::Result<u64> {
    let mut skipped = 0;
    loop {
        let buffer = reader.fill_buf()?;
        if buffer.is_empty() {
            return Ok(skipped);
        }
        match buffer.iter().position(|b| *b == b'\n') {
            Some(at) => {
                reader.consume(at + 1);
                return Ok(skipped + at as u64 + 1);
            }
            None => {
                let n = buffer.len();
                reader.consume(n);
                skipped += n as u64;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::journal::Status;
    use std::io::Write;

    /// A small record whose survey id carries `n`; `label_bytes` pads it to a chosen length.
    fn record(n: usize, label_bytes: usize) -> Record {
        let mut record = Record::for_test(&format!("20261214T011530Z-{n:04}"), Status::Failed);
        record.label = Some("x".repeat(label_bytes));
        record
    }

    fn line(record: &Record) -> Vec<u8> {
        let mut line = record.to_line().unwrap().into_bytes();
        if line.last() != Some(&b'\n') {
            line.push(b'\n');
        }
        line
    }

    fn write(path: &Path, bytes: &[u8]) {
        std::fs::write(path, bytes).unwrap();
    }

    /// Each record's span is where its line lies, over-long and torn lines skipped between, and
    /// a read from a line's start gives the same spans.
    #[test]
    fn spans_locate_each_record_line_in_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("j.jsonl");
        let mut bytes = line(&record(1, 10));
        bytes.extend(vec![b'y'; MAX_RECORD_LINE_BYTES + 5]);
        bytes.push(b'\n');
        let second_at = bytes.len();
        bytes.extend(line(&record(2, 3000)));
        bytes.extend(b"{\"torn");
        write(&path, &bytes);
        let read = read_journal(&path).unwrap();
        assert_eq!(read.records.len(), 2);
        assert_eq!(read.skipped.len(), 2);
        assert_eq!(read.end, bytes.len() as u64);
        for (record, span) in read.records.iter().zip(&read.record_spans) {
            let at = &bytes[span.offset as usize..(span.offset + span.bytes) as usize];
            assert_eq!(at, line(record).as_slice());
        }
        let later = read_journal_from(&path, second_at as u64, u64::MAX).unwrap().unwrap();
        assert_eq!(later.record_spans, read.record_spans[1..]);
        assert_eq!(later.end, read.end);
    }

    #[test]
    fn the_tail_finds_what_the_full_reader_finds_last() {
        // Records of mixed lengths, so lines straddle the 64 KiB chunks at every offset, and
        // each truncation of the file (a torn tail at any byte) compared with the full reader.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let mut bytes = Vec::new();
        let mut ends = Vec::new();
        for n in 0..60 {
            bytes.extend(line(&record(n, (n * 7919) % 9000)));
            ends.push(bytes.len());
        }
        let cuts =
            ends.iter().flat_map(|&e| [e - 1, e, e + 1, e + 40]).filter(|&c| c <= bytes.len());
        for cut in cuts.chain([0, 1, 65_536, 65_537, 131_071]) {
            let cut = cut.min(bytes.len());
            write(&path, &bytes[..cut]);
            let full = read_journal(&path).unwrap();
            let tail = read_last_record(&path).unwrap();
            assert_eq!(tail.last.as_ref(), full.last(), "cut at {cut}");
            assert!(!tail.gave_up);
            // The only bad line there can be is the torn last one.
            assert_eq!(tail.skipped.len(), full.skipped.len(), "cut at {cut}: {:?}", tail.skipped);
            if let (Some((offset, reason)), Some((_, full_reason))) =
                (tail.skipped.first(), full.skipped.first())
            {
                assert_eq!(reason, full_reason);
                assert_eq!(
                    *offset as usize,
                    ends.iter().rev().find(|&&e| e < cut).map_or(0, |&e| e)
                );
            }
        }
    }

    #[test]
    fn corrupt_and_over_long_lines_after_the_newest_record_are_skipped_and_reported() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let mut bytes = line(&record(1, 10));
        bytes.extend(line(&record(2, 10)));
        let newest_end = bytes.len() as u64;
        bytes.extend(vec![b'y'; 3 * MAX_RECORD_LINE_BYTES / 2]);
        bytes.extend(b"\n\n{\"not\": \"a record\"}\n\xff\xfe\n");
        bytes.extend(b"{\"survey_id\": \"torn");
        write(&path, &bytes);
        let tail = read_last_record(&path).unwrap();
        assert_eq!(tail.last, Some(record(2, 10)));
        let reasons: Vec<&str> = tail.skipped.iter().map(|(_, r)| r.as_str()).collect();
        assert_eq!(reasons.len(), 4, "{reasons:?}");
        assert!(reasons[0].starts_with("incomplete last line"), "{reasons:?}");
        assert!(reasons[1].starts_with("not UTF-8"), "{reasons:?}");
        assert!(reasons[2].starts_with("not a journal record"), "{reasons:?}");
        assert_eq!(reasons[3], format!("longer than {MAX_RECORD_LINE_BYTES} bytes"));
        // Reported where the over-long line starts (or, found from its end, at or before it).
        assert!(tail.skipped[3].0 >= newest_end);
        assert!(tail.bytes_read < bytes.len() as u64 + 1);
    }

    #[test]
    fn a_huge_journal_costs_a_bounded_read() {
        // 1 GiB, sparse: a record at the very start, zeros, one record at the end. The tail
        // reader reads one chunk; with no record at the end it gives up at the bound.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let size = 1u64 << 30;
        let newest = line(&record(7, 100));
        {
            let mut file = File::create(&path).unwrap();
            file.write_all(&line(&record(1, 100))).unwrap();
            file.set_len(size - newest.len() as u64 - 1).unwrap();
            file.write_all_at(b"\n", size - newest.len() as u64 - 1).unwrap();
            file.write_all_at(&newest, size - newest.len() as u64).unwrap();
        }
        let tail = read_last_record(&path).unwrap();
        assert_eq!(tail.last, Some(record(7, 100)));
        assert_eq!(tail.bytes_read, TAIL_CHUNK_BYTES);
        assert!(tail.skipped.is_empty(), "{:?}", tail.skipped);

        let file = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        file.write_all_at(&vec![0u8; newest.len()], size - newest.len() as u64).unwrap();
        let tail = read_last_record(&path).unwrap();
        assert_eq!(tail.last, None);
        assert!(tail.gave_up);
        assert_eq!(tail.bytes_read, TAIL_SEARCH_BYTES);
    }

    #[test]
    fn an_empty_journal_has_no_newest_record() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        write(&path, b"");
        let tail = read_last_record(&path).unwrap();
        assert_eq!((tail.last, tail.bytes_read, tail.gave_up), (None, 0, false));
        write(&path, b"\n\n");
        assert_eq!(read_last_record(&path).unwrap().last, None);
        assert!(read_last_record(&dir.path().join("missing")).is_err());
    }
}
