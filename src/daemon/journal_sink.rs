//! Appending journal records: one JSON line per attempt, fsynced before it counts as written.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde_json::Value;

/// Why the journal could not be opened or written.
#[derive(Debug, thiserror::Error)]
#[error("journal {path}: {action}: {source}")]
pub struct JournalSinkError {
    /// The journal file.
    pub path: PathBuf,
    /// What was being done.
    pub action: &'static str,
    /// The cause.
    pub source: io::Error,
}

/// The open journal file.
#[derive(Debug)]
pub struct JournalSink {
    path: PathBuf,
    file: File,
}

impl JournalSink {
    /// Opens (creating it and its directory if needed) the journal for appending.
    pub fn open(path: &Path) -> Result<Self, JournalSinkError> {
        let err = |action| move |source| JournalSinkError { path: path.to_owned(), action, source };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(err("create its directory"))?;
        }
        let file = OpenOptions::new().create(true).append(true).open(path).map_err(err("open"))?;
        Ok(Self { path: path.to_owned(), file })
    }

    /// The newest complete record, if any (a torn last line is skipped).
    pub fn last_record(&self) -> Option<Value> {
        let file = File::open(&self.path).ok()?;
        BufReader::new(file)
            .lines()
            .map_while(Result::ok)
            .filter_map(|line| serde_json::from_str::<Value>(&line).ok())
            .last()
    }

    /// Appends one record as a line and syncs it to disk.
    pub fn append(&mut self, record: &Value) -> Result<(), JournalSinkError> {
        let mut line = record.to_string();
        line.push('\n');
        let err = |action| {
            let path = self.path.clone();
            move |source| JournalSinkError { path, action, source }
        };
        self.file.write_all(line.as_bytes()).map_err(err("write"))?;
        self.file.sync_data().map_err(err("sync"))
    }
}
