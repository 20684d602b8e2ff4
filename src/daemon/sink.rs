//! The journal sink: each attempt's record and each run record appended and fsynced, the
//! journal's health (`ok` describes the last write), its newest record for `status`/`last`, and
//! the holes its records make (with their index beside it).

use std::path::{Path, PathBuf};

use tracing::{error, info, warn};

use super::DaemonError;
use crate::control::JournalHealth;
use crate::journal::hole_book::HoleBook;
use crate::journal::hole_index::{self, BookSource, Sources};
use crate::journal::{self, Journal, Record, RunRecord};

/// A run record that could not be made durable: the run did not start or end.
#[derive(Debug, thiserror::Error)]
#[error("the run record could not be journaled, nothing changed: {0}")]
pub(super) struct RunNotJournaled(#[source] pub(super) journal::JournalError);

/// The open journal, its health, its newest record and its holes.
pub(super) struct JournalSink {
    journal: Journal,
    /// Where it is (its hole index lies beside it).
    path: PathBuf,
    health: JournalHealth,
    /// The newest record, read back at start and replaced by each append.
    last_record: Option<Record>,
    /// The holes and the open run, as the journal's records make them.
    holes: HoleBook,
    /// The journal lines `holes` was made from, which its index names.
    sources: Sources,
    /// The book is what this journal's records make: not defaulted after a read error, no
    /// accepted station lost to a failed write, no switch to another journal by a reload. Only
    /// then may the index claim to describe the journal; otherwise the next start reads it.
    book_is_journals: bool,
    /// The index on disk was read and no journal line follows its end: the start need not
    /// rewrite it.
    index_current: bool,
}

fn fresh_health(path: &Path) -> JournalHealth {
    JournalHealth {
        path: path.display().to_string(),
        ok: true,
        records_written: 0,
        write_errors: 0,
        last_error: None,
    }
}

/// Refuses a journal path that exists and is not a regular file (symlinks followed), before
/// anything opens it.
fn refuse_non_regular(path: &Path) -> Result<(), DaemonError> {
    match journal::not_a_regular_file(path) {
        Some(kind) => Err(journal::JournalError::NotAFile { path: path.to_owned(), kind }.into()),
        None => Ok(()),
    }
}

impl JournalSink {
    /// Opens (or creates) the journal at `path`, reads its newest record back from its end and
    /// its holes and open run from its hole index (`super::hole_index`) and the lines after it,
    /// so a start reads a bounded tail of a journal of any size; only without a usable index is
    /// the whole journal read, once. A journal that cannot be read back still opens (with a
    /// warning), one that cannot be opened not.
    pub(super) fn open(path: &Path) -> Result<Self, DaemonError> {
        refuse_non_regular(path)?;
        let journal = Journal::open(path)?;
        let last_record = match journal::read_last_record(path) {
            Ok(tail) => {
                for (offset, reason) in &tail.skipped {
                    warn!(journal = %path.display(), offset, "journal line skipped: {reason}");
                }
                if tail.gave_up {
                    warn!(
                        journal = %path.display(),
                        bytes = tail.bytes_read,
                        "no survey record in the journal's last bytes: `last` starts empty"
                    );
                }
                tail.last
            }
            Err(err) => {
                warn!("{err}");
                None
            }
        };
        let mut book_is_journals = true;
        let mut index_current = false;
        let (holes, sources) = match hole_index::load(path) {
            Ok(loaded) => {
                for (line, reason) in &loaded.skipped {
                    warn!(journal = %path.display(), line, "journal line skipped: {reason}");
                }
                match &loaded.source {
                    BookSource::Index { checked_lines, later_lines } => {
                        index_current = *later_lines == 0 && loaded.skipped.is_empty();
                        info!(
                            journal = %path.display(),
                            bytes_read = loaded.journal_bytes_read,
                            checked_lines,
                            later_lines,
                            "holes and open run read from the journal's hole index"
                        );
                    }
                    BookSource::Rebuilt(why) => info!(
                        journal = %path.display(),
                        bytes_read = loaded.journal_bytes_read,
                        "holes and open run rebuilt from the whole journal: {why}"
                    ),
                }
                (loaded.book, loaded.sources)
            }
            Err(err) => {
                warn!("{err}: the holes and any open run are unknown until a restart reads it");
                book_is_journals = false;
                (HoleBook::default(), Sources::default())
            }
        };
        if let Some(open) = holes.open() {
            info!(
                hole_id = %open.hole.id,
                run_id = %open.run_id,
                stations = open.depths_m.len(),
                "run left open in the journal: still open"
            );
        }
        let path = path.to_owned();
        Ok(Self {
            journal,
            health: fresh_health(&path),
            path,
            last_record,
            holes,
            sources,
            book_is_journals,
            index_current,
        })
    }

    /// The holes the journal defines and the open run.
    pub(super) fn holes(&self) -> &HoleBook {
        &self.holes
    }

    /// After the start, by the loop (not the journal-open thread, which a stop abandons
    /// mid-write): rewrites the hole index unless the one read is already current.
    pub(super) fn refresh_index_after_start(&mut self) {
        if !self.index_current {
            self.save_index();
        }
    }

    /// Rewrites the hole index so it describes the journal as it now ends (after each durable
    /// record). A failure costs the next start a longer read, nothing else.
    fn save_index(&mut self) {
        if !self.book_is_journals {
            return;
        }
        if let Err(err) = hole_index::save(&self.path, &self.holes, &mut self.sources) {
            warn!("{err}; the next start reads the journal from the index's end or whole");
        }
    }

    /// Appends and fsyncs a run record and takes it into the holes; unlike a survey's, a run
    /// that is not durable does not happen (nothing changes on `Err`).
    pub(super) fn append_run(&mut self, record: &RunRecord) -> Result<(), RunNotJournaled> {
        match self.journal.append_run(record) {
            Ok(()) => {
                self.health.ok = true;
                self.health.records_written += 1;
                self.holes.apply(record);
                self.save_index();
                Ok(())
            }
            Err(err) => {
                error!(hole_id = %record.hole_id, run_id = %record.run_id, "journal write failed: {err}");
                self.health.ok = false;
                self.health.write_errors += 1;
                self.health.last_error = Some(err.to_string());
                Err(RunNotJournaled(err))
            }
        }
    }

    /// Switches to `journal` (a reload, which opened it), keeping the newest record.
    pub(super) fn switch_to(&mut self, journal: Journal) {
        if self.path != journal.path() {
            // The holes in memory are the old journal's: the new one's index must not claim
            // them (its next start reads it).
            self.book_is_journals = false;
        }
        self.path = journal.path().to_owned();
        self.health = fresh_health(&self.path);
        self.journal = journal;
    }

    pub(super) fn health(&self) -> &JournalHealth {
        &self.health
    }

    pub(super) fn last_record(&self) -> Option<&Record> {
        self.last_record.as_ref()
    }

    /// The survey counter of the newest record's `survey_id` (`<stamp>-<counter>`), so a
    /// restarted daemon continues it instead of reusing ids; 0 if there is none.
    pub(super) fn last_survey_serial(&self) -> u64 {
        self.last_record
            .as_ref()
            .and_then(|record| record.survey_id.rsplit_once('-')?.1.parse().ok())
            .unwrap_or(0)
    }

    /// Appends and fsyncs the record of an attempt of survey `survey_id`; a failed write is logged and counted, and the record is
    /// still the newest one in memory (an accepted station of the open run counts in memory
    /// too, as the operator was told it was taken).
    pub(super) fn append_attempt(&mut self, survey_id: &str, record: Record) {
        let station =
            matches!(record.status, journal::Status::Accepted) && record.station.is_some();
        if let (true, Some(station), Some(depth_m)) = (station, &record.station, record.depth_m) {
            self.holes.station_accepted(station, depth_m);
        }
        match self.journal.append(&record) {
            Ok(()) => {
                // Only a durable record moves the index: it must describe the journal.
                self.save_index();
                // `ok` describes the last write (the `status` contract): a disk that recovers
                // shows healthy again, with the old error still in `last_error`.
                if !self.health.ok {
                    info!(survey_id = %survey_id, "journal writable again");
                }
                self.health.ok = true;
                self.health.records_written += 1;
            }
            Err(err) => {
                error!(survey_id = %survey_id, "journal write failed, record kept in memory only: {err}");
                if station && self.book_is_journals {
                    // The run counts the station, the journal does not have it.
                    warn!(survey_id = %survey_id, "hole index no longer updated: the next start rebuilds the holes from the journal");
                    self.book_is_journals = false;
                }
                self.health.ok = false;
                self.health.write_errors += 1;
                self.health.last_error = Some(err.to_string());
            }
        }
        self.last_record = Some(record);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{HoleFileText, RunStartRequest};
    use crate::daemon::hole_run::RunStamp;

    /// The index follows every durable record of its journal, and is left alone once the book
    /// in memory is not that journal's (a reload to another journal).
    #[test]
    fn the_index_follows_the_journal_and_never_claims_another_journals_holes() {
        let dir = tempfile::tempdir().unwrap();
        let first = dir.path().join("a.jsonl");
        let mut sink = JournalSink::open(&first).unwrap();
        let request = RunStartRequest {
            hole_id: "A".into(),
            direction: crate::hole::RunDirection::In,
            hole_file: Some(HoleFileText { name: "h.toml".into(), text: "id = \"A\"\n".into() }),
        };
        let stamp = RunStamp {
            time_utc: "2026-12-16T00:00:00Z",
            config_digest: "c",
            calibration_digest: "k",
            device: None,
            qc: None,
        };
        let start = sink.holes().start(&request, &stamp).unwrap();
        sink.append_run(&start).unwrap();
        let reread = hole_index::load(&first).unwrap();
        assert!(
            matches!(reread.source, BookSource::Index { checked_lines: 1, later_lines: 0 }),
            "{reread:?}"
        );
        assert_eq!(&reread.book, sink.holes());

        let second = dir.path().join("b.jsonl");
        sink.switch_to(Journal::open(&second).unwrap());
        sink.append_attempt("s-1", Record::for_test("s-1", journal::Status::Failed));
        assert!(!hole_index::index_path(&second).exists(), "an index claiming a's holes for b");
        let fresh = JournalSink::open(&second).unwrap();
        assert!(fresh.holes().open().is_none(), "b's own book: no run");
    }
}
