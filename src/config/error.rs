//! Errors and warnings of loading a config: each names the file, the dotted key and the reason.

use std::fmt;
use std::path::PathBuf;

/// A line and column in a config file, both counted from 1 (columns in characters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// Line number, from 1.
    pub(crate) line: usize,
    /// Column number, from 1.
    pub(crate) column: usize,
}

impl Location {
    /// The line and column of byte `offset` in `text` (an offset past the end is clamped).
    pub(crate) fn of_offset(text: &str, offset: usize) -> Location {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let line_start = before.rfind('\n').map_or(0, |newline| newline + 1);
        Location {
            line: before.matches('\n').count() + 1,
            column: before[line_start..].chars().count() + 1,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// Why a config could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {}: {source}", path.display())]
    Read {
        /// The path given.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The path is a FIFO, a directory, a device...: refused, never read (a FIFO blocks).
    #[error("config file {} is {kind}, not a regular file", path.display())]
    NotAFile {
        /// The path given.
        path: PathBuf,
        /// What is there: "a FIFO", "a directory", ...
        kind: &'static str,
    },
    /// The text is not valid TOML.
    #[error("{origin}:{location}: TOML syntax error: {message}")]
    Syntax {
        /// The file (or other origin) of the text.
        origin: String,
        /// Where the parser stopped.
        location: Location,
        /// What the parser expected.
        message: String,
    },
    /// A key is unknown, has the wrong type, is out of range or contradicts another.
    #[error("{}: {key}: {reason}", at(origin, location))]
    Invalid {
        /// The file, `command line (--flag)` for an override, or another origin.
        origin: String,
        /// Dotted key path, e.g. `site.latitude_deg` or `survey.positions[2]`.
        key: String,
        /// Where in the file, when the value (or the key) is written there.
        location: Option<Location>,
        /// What is wrong, and what would be right.
        reason: String,
    },
}

fn at(origin: &str, location: &Option<Location>) -> String {
    match location {
        Some(location) => format!("{origin}:{location}"),
        None => origin.to_owned(),
    }
}

impl ConfigError {
    /// The dotted key at fault, if the error is about one key.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { key, .. } => Some(key),
            ConfigError::Read { .. }
            | ConfigError::NotAFile { .. }
            | ConfigError::Syntax { .. } => None,
        }
    }
}

/// A value that is accepted but deserves a warning in the log at start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigWarning {
    /// Dotted key path.
    pub key: String,
    /// What the operator should know.
    pub message: String,
}

impl fmt::Display for ConfigWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_map_to_one_based_lines_and_character_columns() {
        let text = "a = 1\n[sé]\nb = 2";
        assert_eq!(Location::of_offset(text, 0), Location { line: 1, column: 1 });
        assert_eq!(Location::of_offset(text, 6), Location { line: 2, column: 1 });
        // 'é' is two bytes but one column: the ']' after it is column 4.
        assert_eq!(Location::of_offset(text, 10), Location { line: 2, column: 4 });
        assert_eq!(Location::of_offset(text, 1000), Location { line: 3, column: 6 });
    }
}
