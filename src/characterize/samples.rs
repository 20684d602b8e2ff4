//! The raw samples CSV of `docs/JOURNAL.md` as the input of `characterize`, one line at a
//! time: only `device_time_us`, `gyro_rad_s`, `accel_x_m_s2` and `accel_y_m_s2` are required,
//! in any order; other columns are ignored except `index`, which must not change (a
//! characterisation needs one static position). Pure: the caller reads the lines (bounded,
//! `crate::line_reader`).

pub use crate::line_reader::LineError;

/// The required columns.
const REQUIRED: [&str; 4] = ["device_time_us", "gyro_rad_s", "accel_x_m_s2", "accel_y_m_s2"];

/// A bad line of a samples file: always names the line and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SamplesError {
    /// No header line.
    #[error("input is empty: expected a header line naming {}", REQUIRED.join(", "))]
    Empty,
    /// A line is too long or not text.
    #[error(transparent)]
    Line(#[from] LineError),
    /// The header lacks a required column.
    #[error("line {line}: header lacks the required column `{name}`")]
    MissingColumn {
        /// Line number.
        line: usize,
        /// The column.
        name: &'static str,
    },
    /// The header names a column twice.
    #[error("line {line}: column `{name}` appears twice")]
    DuplicateColumn {
        /// Line number.
        line: usize,
        /// The column.
        name: String,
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
    /// A field is not a finite number (or, for the time, not a whole number of µs).
    #[error("line {line}: column `{column}`: `{value}` is not a {expected}")]
    BadValue {
        /// Line number.
        line: usize,
        /// The column.
        column: &'static str,
        /// The field as found (at most 40 characters).
        value: String,
        /// What was expected.
        expected: &'static str,
    },
    /// The index position changed: the recording is not static.
    #[error(
        "line {line}: index changes from `{first}` to `{got}`: characterize needs a recording at one static position"
    )]
    IndexChanged {
        /// Line number.
        line: usize,
        /// The first row's index.
        first: String,
        /// This row's index.
        got: String,
    },
}

/// One sample row, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRow {
    /// Device time, µs.
    pub device_time_us: u64,
    /// Gyro about board y, rad/s.
    pub gyro_rad_s: f64,
    /// Accelerometer along board x, m/s².
    pub accel_x_m_s2: f64,
    /// Accelerometer along board y, m/s².
    pub accel_y_m_s2: f64,
}

/// Where the columns are, from the header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct SampleColumns {
    positions: [usize; 4],
    index: Option<usize>,
    fields: usize,
    first_index: Option<String>,
}

/// Whether a line carries no data (blank or a `#` comment).
pub(crate) fn is_skippable(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

impl SampleColumns {
    /// Reads the header line `line` (number `line_no`).
    pub(crate) fn from_header(line: &str, line_no: usize) -> Result<Self, SamplesError> {
        let names: Vec<&str> = line.split(',').map(str::trim).collect();
        for (i, name) in names.iter().enumerate() {
            if names[..i].contains(name) {
                return Err(SamplesError::DuplicateColumn { line: line_no, name: clip(name) });
            }
        }
        let mut positions = [0; 4];
        for (slot, required) in positions.iter_mut().zip(REQUIRED) {
            *slot = names
                .iter()
                .position(|n| *n == required)
                .ok_or(SamplesError::MissingColumn { line: line_no, name: required })?;
        }
        let index = names.iter().position(|n| *n == "index");
        Ok(Self { positions, index, fields: names.len(), first_index: None })
    }

    /// Reads one data row.
    pub(crate) fn row(&mut self, line: &str, line_no: usize) -> Result<SampleRow, SamplesError> {
        // One pass over the fields, no allocation: this runs 4 M times for a 12 h record.
        let mut wanted = [""; 4];
        let mut index_field = "";
        let mut count = 0;
        for (i, field) in line.split(',').enumerate() {
            let field = field.trim();
            for (slot, &position) in wanted.iter_mut().zip(&self.positions) {
                if position == i {
                    *slot = field;
                }
            }
            if self.index == Some(i) {
                index_field = field;
            }
            count = i + 1;
        }
        if count != self.fields {
            return Err(SamplesError::FieldCount {
                line: line_no,
                expected: self.fields,
                got: count,
            });
        }
        if self.index.is_some() {
            match &self.first_index {
                None => self.first_index = Some(index_field.to_owned()),
                Some(first) if first != index_field => {
                    return Err(SamplesError::IndexChanged {
                        line: line_no,
                        first: clip(first),
                        got: clip(index_field),
                    });
                }
                Some(_) => {}
            }
        }
        let time_text = wanted[0];
        let device_time_us = time_text.parse::<u64>().map_err(|_| SamplesError::BadValue {
            line: line_no,
            column: REQUIRED[0],
            value: clip(time_text),
            expected: "whole number of microseconds",
        })?;
        let number = |k: usize| -> Result<f64, SamplesError> {
            let text = wanted[k];
            text.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                SamplesError::BadValue {
                    line: line_no,
                    column: REQUIRED[k],
                    value: clip(text),
                    expected: "finite number",
                }
            })
        };
        Ok(SampleRow {
            device_time_us,
            gyro_rad_s: number(1)?,
            accel_x_m_s2: number(2)?,
            accel_y_m_s2: number(3)?,
        })
    }
}

fn clip(text: &str) -> String {
    text.chars().take(40).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str =
        "seq,device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2,temperature_c,phase,slot,index";

    #[test]
    fn reads_the_daemon_raw_format_and_a_minimal_one() {
        let mut c = SampleColumns::from_header(HEADER, 1).unwrap();
        let row = c.row("7,1000,1e-5,0.01,-0.02,25.0,dwelling,0,2", 2).unwrap();
        assert_eq!(
            row,
            SampleRow {
                device_time_us: 1000,
                gyro_rad_s: 1e-5,
                accel_x_m_s2: 0.01,
                accel_y_m_s2: -0.02
            }
        );
        let mut c =
            SampleColumns::from_header("accel_y_m_s2,gyro_rad_s,device_time_us,accel_x_m_s2", 1)
                .unwrap();
        assert_eq!(c.row("3,2,5,4", 2).unwrap().accel_x_m_s2, 4.0);
    }

    #[test]
    fn bad_lines_name_line_and_column() {
        let err =
            SampleColumns::from_header("device_time_us,gyro_rad_s,accel_x_m_s2", 1).unwrap_err();
        assert_eq!(err, SamplesError::MissingColumn { line: 1, name: "accel_y_m_s2" });
        let err = SampleColumns::from_header("gyro_rad_s,gyro_rad_s", 1).unwrap_err();
        assert!(err.to_string().contains("gyro_rad_s` appears twice"), "{err}");
        let mut c = SampleColumns::from_header(HEADER, 1).unwrap();
        let err = c.row("1,2,3", 9).unwrap_err().to_string();
        assert_eq!(err, "line 9: 3 fields, the header has 9");
        let err = c.row("7,-5,1e-5,0.01,-0.02,25.0,dwelling,0,2", 4).unwrap_err().to_string();
        assert!(err.starts_with("line 4: column `device_time_us`: `-5`"), "{err}");
        let err = c.row("7,5,NaN,0.01,-0.02,25.0,dwelling,0,2", 5).unwrap_err().to_string();
        assert!(err.starts_with("line 5: column `gyro_rad_s`: `NaN` is not a finite"), "{err}");
        c.row("7,5,0,0.01,-0.02,25.0,dwelling,0,2", 6).unwrap();
        let err = c.row("8,6,0,0.01,-0.02,25.0,dwelling,1,3", 7).unwrap_err().to_string();
        assert!(err.contains("line 7: index changes from `2` to `3`"), "{err}");
    }
}
