//! Input format of `northfinder solve`: CSV rows of dwell averages grouped into captures.
//!
//! Header (any column order): `capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2` with
//! `capture` and `board_angle_deg` optional. Rows of one capture are contiguous. Without a
//! `capture` column a new capture starts whenever an index already present in the current one
//! appears again, and captures are numbered 1, 2, … Blank lines and lines starting with `#` are
//! skipped. Pure: the caller reads the lines (bounded, `crate::line_reader`); the whole `solve`
//! pipeline on a stream is [`super::stream`].
//!
//! Memory is bounded whatever the input's length: a capture holds at most
//! [`MAX_ROWS_PER_CAPTURE`] rows (more is an error naming the line), and a capture id that
//! reappears after other captures is caught while it is among the last
//! [`MAX_REMEMBERED_CAPTURES`] ids (and [`MAX_REMEMBERED_ID_BYTES`] of id text); an id older
//! than that is not remembered, and its rows are solved as a capture of their own.

use std::collections::{HashMap, VecDeque};

use serde::Serialize;

use super::{Capture, IndexAverage};
pub use crate::line_reader::LineError;

/// Most rows one capture may have: a survey dwells at a handful of positions (the daemon's
/// plans at 3 or 4, a file without a capture column at most 256 distinct indexes), so a longer
/// run of one id is a malformed file, not a capture to hold in memory.
pub const MAX_ROWS_PER_CAPTURE: usize = 1024;

/// How many of the latest capture ids are remembered to catch one that reappears.
pub(crate) const MAX_REMEMBERED_CAPTURES: usize = 16_384;

/// Most bytes of id text remembered (long ids shorten the memory to fewer captures).
pub(crate) const MAX_REMEMBERED_ID_BYTES: usize = 1 << 20;

/// A bad input line: always says which line and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CsvError {
    /// The input has no header line.
    #[error(
        "input is empty: expected a header line `capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2`"
    )]
    Empty,
    /// A line is too long or not text.
    #[error(transparent)]
    Line(#[from] LineError),
    /// The header names a column this format does not have.
    #[error(
        "line {line}: unknown column `{name}` (known: capture, index, gyro_rad_s, accel_x_m_s2, accel_y_m_s2, board_angle_deg)"
    )]
    UnknownColumn {
        /// Line number.
        line: usize,
        /// The column name.
        name: String,
    },
    /// The header names a column twice.
    #[error("line {line}: column `{name}` appears twice")]
    DuplicateColumn {
        /// Line number.
        line: usize,
        /// The column name.
        name: String,
    },
    /// The header lacks a required column.
    #[error("line {line}: header lacks the required column `{name}`")]
    MissingColumn {
        /// Line number.
        line: usize,
        /// The column name.
        name: &'static str,
    },
    /// A row has the wrong number of fields.
    #[error("line {line}: {got} fields, the header has {expected}")]
    FieldCount {
        /// Line number.
        line: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        got: usize,
    },
    /// A field is not a number.
    #[error("line {line}: column `{column}`: `{value}` is not a number")]
    NotANumber {
        /// Line number.
        line: usize,
        /// Column name.
        column: &'static str,
        /// The text (truncated).
        value: String,
    },
    /// A field is NaN or infinite.
    #[error("line {line}: column `{column}`: value must be finite, got `{value}`")]
    NotFinite {
        /// Line number.
        line: usize,
        /// Column name.
        column: &'static str,
        /// The text.
        value: String,
    },
    /// An index is not a calibrated board position.
    #[error("line {line}: index `{value}` out of range: expected an integer 0..={max}")]
    IndexOutOfRange {
        /// Line number.
        line: usize,
        /// The text.
        value: String,
        /// Largest valid index.
        max: usize,
    },
    /// A capture id is empty.
    #[error("line {line}: empty capture id")]
    EmptyCapture {
        /// Line number.
        line: usize,
    },
    /// Rows of one capture are not contiguous.
    #[error(
        "line {line}: capture `{capture}` appeared earlier (from line {first_line}); rows of one capture must be together"
    )]
    CaptureNotContiguous {
        /// Line number.
        line: usize,
        /// The capture id.
        capture: String,
        /// The line its earlier rows started at.
        first_line: usize,
    },
    /// A capture has more rows than [`MAX_ROWS_PER_CAPTURE`].
    #[error(
        "line {line}: capture `{capture}` (from line {first_line}) has more than {max} rows: a capture is one row per dwell position"
    )]
    CaptureTooLong {
        /// Line number of the row past the limit.
        line: usize,
        /// The capture id (its ordinal without a capture column).
        capture: String,
        /// The line its rows started at.
        first_line: usize,
        /// The limit.
        max: usize,
    },
}

/// Column positions of a parsed header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Header {
    capture: Option<usize>,
    index: usize,
    gyro: usize,
    accel_x: usize,
    accel_y: usize,
    board_angle: Option<usize>,
    fields: usize,
}

/// How a capture is named in the output: the CSV's id (a number if it is one) or its ordinal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(untagged)]
pub(crate) enum CaptureId {
    /// A numeric id.
    Number(u64),
    /// Any other id.
    Text(String),
}

impl CaptureId {
    fn parse(text: &str) -> Self {
        // Only canonical decimal numbers become numbers, so the id round-trips exactly.
        match text.parse::<u64>() {
            Ok(n) if n.to_string() == text => CaptureId::Number(n),
            _ => CaptureId::Text(text.to_owned()),
        }
    }
}

impl std::fmt::Display for CaptureId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CaptureId::Number(n) => write!(f, "{n}"),
            CaptureId::Text(t) => write!(f, "{t}"),
        }
    }
}

/// One parsed data row.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Row {
    /// Capture id text, if the file has a capture column.
    pub(crate) capture: Option<String>,
    /// The dwell average.
    pub(crate) average: IndexAverage,
}

/// Whether a line carries nothing (blank or `#` comment).
pub(crate) fn is_skippable(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

fn truncated(text: &str) -> String {
    const MAX: usize = 40;
    match text.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}…", &text[..i]),
        None => text.to_owned(),
    }
}

/// Parses the header line.
pub(crate) fn parse_header(line: &str, line_no: usize) -> Result<Header, CsvError> {
    let mut cols: [Option<usize>; 6] = [None; 6];
    const NAMES: [&str; 6] =
        ["capture", "index", "gyro_rad_s", "accel_x_m_s2", "accel_y_m_s2", "board_angle_deg"];
    let mut fields = 0;
    for (i, raw) in line.split(',').enumerate() {
        fields += 1;
        let name = raw.trim();
        let slot = NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| CsvError::UnknownColumn { line: line_no, name: truncated(name) })?;
        if cols[slot].replace(i).is_some() {
            return Err(CsvError::DuplicateColumn { line: line_no, name: name.to_owned() });
        }
    }
    let required = |slot: usize| {
        cols[slot].ok_or(CsvError::MissingColumn { line: line_no, name: NAMES[slot] })
    };
    Ok(Header {
        capture: cols[0],
        index: required(1)?,
        gyro: required(2)?,
        accel_x: required(3)?,
        accel_y: required(4)?,
        board_angle: cols[5],
        fields,
    })
}

impl Header {
    #[cfg(test)]
    /// Whether the file names its captures.
    pub(crate) fn has_capture_column(&self) -> bool {
        self.capture.is_some()
    }
}

fn number(text: &str, column: &'static str, line: usize) -> Result<f64, CsvError> {
    let v: f64 =
        text.parse().map_err(|_| CsvError::NotANumber { line, column, value: truncated(text) })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CsvError::NotFinite { line, column, value: truncated(text) })
    }
}

/// Parses a data row; `index_count` is the number of calibrated index positions (an index at or
/// beyond it is accepted only with a measured `board_angle_deg`).
pub(crate) fn parse_row(
    header: &Header,
    line: &str,
    line_no: usize,
    index_count: usize,
) -> Result<Row, CsvError> {
    let mut fields: [&str; 6] = [""; 6];
    let mut got = 0;
    for (i, f) in line.split(',').enumerate() {
        if i < fields.len() {
            fields[i] = f.trim();
        }
        got += 1;
    }
    if got != header.fields {
        return Err(CsvError::FieldCount { line: line_no, expected: header.fields, got });
    }
    let board_angle_rad = match header.board_angle {
        Some(c) if !fields[c].is_empty() => {
            Some(number(fields[c], "board_angle_deg", line_no)?.to_radians())
        }
        _ => None,
    };
    let index_text = fields[header.index];
    let max = if board_angle_rad.is_some() {
        usize::from(u8::MAX)
    } else {
        index_count.saturating_sub(1)
    };
    let out_of_range =
        || CsvError::IndexOutOfRange { line: line_no, value: truncated(index_text), max };
    let index: u8 = index_text.parse().map_err(|_| out_of_range())?;
    if usize::from(index) > max || (board_angle_rad.is_none() && index_count == 0) {
        return Err(out_of_range());
    }
    let capture = match header.capture {
        Some(c) if fields[c].is_empty() => return Err(CsvError::EmptyCapture { line: line_no }),
        Some(c) => Some(fields[c].to_owned()),
        None => None,
    };
    Ok(Row {
        capture,
        average: IndexAverage {
            index,
            board_angle_rad,
            gyro_rad_s: number(fields[header.gyro], "gyro_rad_s", line_no)?,
            accel_x_m_s2: number(fields[header.accel_x], "accel_x_m_s2", line_no)?,
            accel_y_m_s2: number(fields[header.accel_y], "accel_y_m_s2", line_no)?,
            timing: None,
        },
    })
}

/// A complete capture read from the file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ParsedCapture {
    pub(crate) id: CaptureId,
    /// Line number of its first row.
    pub(crate) first_line: usize,
    /// The dwells.
    pub(crate) capture: Capture,
}

/// Groups rows into captures (rows of one capture contiguous), in bounded memory.
#[derive(Debug, Default)]
pub(crate) struct Assembler {
    current: Option<(String, ParsedCapture)>,
    recent: RecentIds,
    ordinal: u64,
}

/// The latest capture ids and the line each started at, oldest forgotten first, within
/// [`MAX_REMEMBERED_CAPTURES`] ids and [`MAX_REMEMBERED_ID_BYTES`] of text.
#[derive(Debug, Default)]
struct RecentIds {
    first_lines: HashMap<Box<str>, usize>,
    order: VecDeque<Box<str>>,
    bytes: usize,
}

impl RecentIds {
    /// Remembers `id` starting at `line`; the line it started at before, if remembered.
    fn insert(&mut self, id: &str, line: usize) -> Option<usize> {
        if let Some(&first) = self.first_lines.get(id) {
            return Some(first);
        }
        self.bytes += id.len();
        self.first_lines.insert(id.into(), line);
        self.order.push_back(id.into());
        while self.order.len() > MAX_REMEMBERED_CAPTURES || self.bytes > MAX_REMEMBERED_ID_BYTES {
            let Some(oldest) = self.order.pop_front() else { break };
            self.bytes -= oldest.len();
            self.first_lines.remove(&oldest);
        }
        None
    }
}

impl Assembler {
    /// Adds a row; returns the previous capture when this row starts a new one.
    pub(crate) fn push(
        &mut self,
        row: Row,
        line_no: usize,
    ) -> Result<Option<ParsedCapture>, CsvError> {
        let starts_new = match (&self.current, &row.capture) {
            (None, _) => true,
            (Some((key, _)), Some(id)) => key != id,
            (Some((_, pc)), None) => {
                pc.capture.positions.iter().any(|p| p.index == row.average.index)
            }
        };
        if !starts_new {
            if let Some((_, pc)) = self.current.as_mut() {
                if pc.capture.positions.len() >= MAX_ROWS_PER_CAPTURE {
                    return Err(CsvError::CaptureTooLong {
                        line: line_no,
                        capture: truncated(&pc.id.to_string()),
                        first_line: pc.first_line,
                        max: MAX_ROWS_PER_CAPTURE,
                    });
                }
                pc.capture.positions.push(row.average);
            }
            return Ok(None);
        }
        self.ordinal += 1;
        let (key, id) = match row.capture {
            Some(text) => {
                if let Some(first_line) = self.recent.insert(&text, line_no) {
                    return Err(CsvError::CaptureNotContiguous {
                        line: line_no,
                        capture: truncated(&text),
                        first_line,
                    });
                }
                let id = CaptureId::parse(&text);
                (text, id)
            }
            None => (String::new(), CaptureId::Number(self.ordinal)),
        };
        let next = ParsedCapture {
            id,
            first_line: line_no,
            capture: Capture { positions: vec![row.average] },
        };
        Ok(self.current.replace((key, next)).map(|(_, pc)| pc))
    }

    /// The last capture, at end of input.
    pub(crate) fn finish(&mut self) -> Option<ParsedCapture> {
        self.current.take().map(|(_, pc)| pc)
    }
}

/// Calibrated index positions (0..`index_count`) a capture has no dwell at.
pub(crate) fn missing_indexes(capture: &Capture, index_count: usize) -> Vec<usize> {
    (0..index_count)
        .filter(|&n| !capture.positions.iter().any(|p| usize::from(p.index) == n))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_in_any_order_with_optional_columns() {
        let h = parse_header("index, accel_y_m_s2,gyro_rad_s,accel_x_m_s2", 1).unwrap();
        assert!(!h.has_capture_column());
        let r = parse_row(&h, "2,0.5,1e-5,-0.25", 2, 4).unwrap();
        assert_eq!(r.average.index, 2);
        assert_eq!(r.average.accel_y_m_s2, 0.5);
        assert_eq!(r.average.gyro_rad_s, 1e-5);
        assert_eq!(r.average.accel_x_m_s2, -0.25);
    }

    #[test]
    fn header_errors_name_the_problem() {
        assert!(matches!(
            parse_header("capture,index,gyro,accel_x_m_s2,accel_y_m_s2", 3),
            Err(CsvError::UnknownColumn { line: 3, .. })
        ));
        assert!(matches!(
            parse_header("index,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2", 1),
            Err(CsvError::DuplicateColumn { .. })
        ));
        assert!(matches!(
            parse_header("index,gyro_rad_s,accel_x_m_s2", 1),
            Err(CsvError::MissingColumn { name: "accel_y_m_s2", .. })
        ));
    }

    #[test]
    fn row_errors_name_line_and_column() {
        let h = parse_header("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2", 1).unwrap();
        let e = parse_row(&h, "1,0,abc,0,0", 7, 4).unwrap_err();
        assert_eq!(e.to_string(), "line 7: column `gyro_rad_s`: `abc` is not a number");
        assert!(matches!(parse_row(&h, "1,0,NaN,0,0", 2, 4), Err(CsvError::NotFinite { .. })));
        assert!(matches!(parse_row(&h, "1,0,inf,0,0", 2, 4), Err(CsvError::NotFinite { .. })));
        assert!(matches!(parse_row(&h, "1,4,0,0,0", 2, 4), Err(CsvError::IndexOutOfRange { .. })));
        assert!(matches!(parse_row(&h, "1,-1,0,0,0", 2, 4), Err(CsvError::IndexOutOfRange { .. })));
        assert!(matches!(parse_row(&h, "1,0,0,0", 2, 4), Err(CsvError::FieldCount { .. })));
        assert!(matches!(parse_row(&h, ",0,0,0,0", 2, 4), Err(CsvError::EmptyCapture { .. })));
    }

    #[test]
    fn captures_group_by_id_or_by_repeated_index() {
        let h = parse_header("index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2", 1).unwrap();
        let mut a = Assembler::default();
        let mut done = Vec::new();
        for (i, line) in
            ["0,0,0,0", "1,0,0,0", "2,0,0,0", "3,0,0,0", "0,0,0,0", "1,0,0,0"].iter().enumerate()
        {
            if let Some(c) = a.push(parse_row(&h, line, i + 2, 4).unwrap(), i + 2).unwrap() {
                done.push(c);
            }
        }
        done.extend(a.finish());
        assert_eq!(done.len(), 2);
        assert_eq!(done[0].id, CaptureId::Number(1));
        assert_eq!(done[1].capture.positions.len(), 2);
        assert_eq!(missing_indexes(&done[1].capture, 4), vec![2, 3]);

        let h = parse_header("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2", 1).unwrap();
        let mut a = Assembler::default();
        assert!(a.push(parse_row(&h, "a,0,0,0,0", 2, 4).unwrap(), 2).unwrap().is_none());
        assert!(a.push(parse_row(&h, "b,0,0,0,0", 3, 4).unwrap(), 3).unwrap().is_some());
        let e = a.push(parse_row(&h, "a,1,0,0,0", 4, 4).unwrap(), 4).unwrap_err();
        assert!(matches!(e, CsvError::CaptureNotContiguous { line: 4, first_line: 2, .. }));
    }

    #[test]
    fn a_capture_longer_than_the_bound_is_an_error_naming_its_line() {
        let h = parse_header("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2", 1).unwrap();
        let mut a = Assembler::default();
        for line in 2..2 + MAX_ROWS_PER_CAPTURE {
            assert!(a.push(parse_row(&h, "c7,0,0,0,0", line, 4).unwrap(), line).unwrap().is_none());
        }
        let line = 2 + MAX_ROWS_PER_CAPTURE;
        let e = a.push(parse_row(&h, "c7,0,0,0,0", line, 4).unwrap(), line).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "line {line}: capture `c7` (from line 2) has more than {MAX_ROWS_PER_CAPTURE} rows: a capture is one row per dwell position"
            )
        );
    }

    #[test]
    fn reappearing_ids_are_caught_within_the_remembered_window_in_bounded_memory() {
        let h = parse_header("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2", 1).unwrap();
        let mut a = Assembler::default();
        let total = 3 * MAX_REMEMBERED_CAPTURES;
        for n in 0..total {
            let line = n + 2;
            a.push(parse_row(&h, &format!("{n},0,0,0,0"), line, 4).unwrap(), line).unwrap();
            assert!(a.recent.order.len() <= MAX_REMEMBERED_CAPTURES);
            assert_eq!(a.recent.order.len(), a.recent.first_lines.len());
        }
        // The oldest remembered id is caught, with the line it started at.
        let oldest = total - MAX_REMEMBERED_CAPTURES;
        let row = parse_row(&h, &format!("{oldest},0,0,0,0"), total + 2, 4).unwrap();
        let e = a.push(row, total + 2).unwrap_err();
        assert!(
            matches!(e, CsvError::CaptureNotContiguous { first_line, .. } if first_line == oldest + 2),
            "{e:?}"
        );
        // Long ids: the text budget holds, fewer of them are remembered.
        let mut a = Assembler::default();
        let long = "x".repeat(3000);
        for n in 0..1000 {
            let line = n + 2;
            a.push(parse_row(&h, &format!("{long}{n},0,0,0,0"), line, 4).unwrap(), line).unwrap();
        }
        assert!(a.recent.bytes <= MAX_REMEMBERED_ID_BYTES);
        assert!(a.recent.order.len() < 1000 && a.recent.order.len() > 300);
    }
}
