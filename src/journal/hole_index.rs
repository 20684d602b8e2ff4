//! The journal's hole index: the hole book as of a known end of the journal, in a file beside it
//! (`<journal>.holes.json`), so a start reads the index and the few journal lines written after
//! it instead of the whole journal: start-up time and memory do not grow with the journal.
//!
//! A cache only, never the record: the journal alone still rebuilds every hole. The index names
//! the journal length it describes and a digest of the journal's bytes just before that end; an
//! index that is missing, unreadable, of another version, or that does not match the journal
//! (shorter, other bytes, more than [`MAX_UNINDEXED_BYTES`] written after it) is set aside and
//! the book rebuilt from the whole journal, once, and the index written again.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::{FileExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::hole_book::HoleBook;
use super::{JOURNAL_FILE_MODE, JournalError};

/// Version of the index file's layout; another version is rebuilt, not read.
const INDEX_VERSION: u32 = 1;

/// Journal bytes, ending where the index's description ends, whose digest ties the index to
/// its journal (a few records' worth: a journal replaced or rewritten differs in them).
const WINDOW_BYTES: u64 = 4096;

/// Most journal bytes written after the index's end that a start reads forward (a crash between
/// a record and its index update leaves one line; a failing index write leaves more). Beyond
/// this the book is rebuilt from the whole journal.
pub(crate) const MAX_UNINDEXED_BYTES: u64 = super::read::TAIL_SEARCH_BYTES;

/// Largest index file read (a book of tens of thousands of holes); a larger one is not ours.
const MAX_INDEX_BYTES: u64 = 64 << 20;

/// The index file: the book and the journal end it describes.
#[derive(Debug, Serialize, Deserialize)]
struct IndexFile {
    index_version: u32,
    /// Length of the journal the book describes, bytes.
    journal_bytes: u64,
    /// SHA-256 (hex) of the journal's last `min(WINDOW_BYTES, journal_bytes)` bytes before
    /// `journal_bytes`.
    window_sha256: String,
    book: HoleBook,
}

/// Why the index could not be used (the book is then rebuilt from the whole journal).
#[derive(Debug, thiserror::Error)]
pub(crate) enum IndexUnusable {
    /// No index file (a new journal, or one written before the index existed).
    #[error("there is no hole index {}", .0.display())]
    Missing(PathBuf),
    /// The index path is a directory, a FIFO, a device...
    #[error("the hole index {} is not a regular file", .0.display())]
    NotAFile(PathBuf),
    /// Too large to be an index.
    #[error("the hole index {} is {bytes} bytes, more than {MAX_INDEX_BYTES}", path.display())]
    TooLarge {
        /// The index.
        path: PathBuf,
        /// Its size.
        bytes: u64,
    },
    /// It could not be read.
    #[error("the hole index {} cannot be read: {source}", path.display())]
    Unreadable {
        /// The index.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// It is not an index.
    #[error("the hole index {} is not one: {source}", path.display())]
    Malformed {
        /// The index.
        path: PathBuf,
        /// Where the JSON went wrong.
        source: serde_json::Error,
    },
    /// Another layout.
    #[error("the hole index is version {found}, this daemon reads {INDEX_VERSION}")]
    Version {
        /// Its version.
        found: u32,
    },
    /// The journal is shorter than the index says: truncated or replaced.
    #[error("the journal is {journal_bytes} bytes, shorter than the {indexed} its index describes")]
    JournalShorter {
        /// The journal's length now.
        journal_bytes: u64,
        /// The length the index describes.
        indexed: u64,
    },
    /// The journal's bytes before the index's end are not those the index was written after.
    #[error("the journal's bytes before {indexed} differ from those its index was written after")]
    OtherJournal {
        /// The length the index describes.
        indexed: u64,
    },
    /// More than [`MAX_UNINDEXED_BYTES`] were written after the index's end.
    #[error(
        "{bytes} journal bytes follow the end its index describes (at most {MAX_UNINDEXED_BYTES} are read forward)"
    )]
    FarBehind {
        /// Bytes after the index's end.
        bytes: u64,
    },
    /// The journal could not be read.
    #[error(transparent)]
    Journal(#[from] JournalError),
}

/// Why the index could not be written (the journal is unaffected; the next start rebuilds).
#[derive(Debug, thiserror::Error)]
#[error("hole index {}: cannot write: {source}", path.display())]
pub(crate) struct IndexWriteError {
    path: PathBuf,
    source: std::io::Error,
}

/// Where a loaded book came from.
#[derive(Debug)]
pub(crate) enum BookSource {
    /// The index, and the journal lines after its end.
    Index {
        /// Journal lines read after the index's end (runs and surveys).
        later_lines: usize,
    },
    /// The whole journal, because the index could not be used.
    Rebuilt(IndexUnusable),
}

/// A book loaded for a start.
#[derive(Debug)]
pub(crate) struct LoadedBook {
    /// The holes and the open run.
    pub(crate) book: HoleBook,
    /// From the index or rebuilt.
    pub(crate) source: BookSource,
    /// Journal bytes read to load it (the index file's not counted).
    pub(crate) journal_bytes_read: u64,
    /// Journal lines that are no record, among those read (line number, reason); numbered from
    /// the index's end when loaded from it.
    pub(crate) skipped: Vec<(usize, String)>,
}

/// The index file of the journal at `journal`: its name with `.holes.json` added.
pub(crate) fn index_path(journal: &Path) -> PathBuf {
    let mut name = journal.as_os_str().to_owned();
    name.push(".holes.json");
    PathBuf::from(name)
}

/// The hole book of the journal at `journal`: from its index and the lines after it, or, if
/// the index is unusable, from the whole journal. Only a journal that cannot be read is an
/// error.
pub(crate) fn load(journal: &Path) -> Result<LoadedBook, JournalError> {
    match from_index(journal) {
        Ok(loaded) => Ok(loaded),
        Err(IndexUnusable::Journal(err)) => Err(err),
        Err(why) => {
            let read = super::read_journal(journal)?;
            let journal_bytes_read = std::fs::metadata(journal).map_or(0, |m| m.len());
            Ok(LoadedBook {
                book: HoleBook::from_journal(&read),
                source: BookSource::Rebuilt(why),
                journal_bytes_read,
                skipped: read.skipped,
            })
        }
    }
}

fn from_index(journal: &Path) -> Result<LoadedBook, IndexUnusable> {
    let path = index_path(journal);
    let index = read_index(&path)?;
    if index.index_version != INDEX_VERSION {
        return Err(IndexUnusable::Version { found: index.index_version });
    }
    let read_error = |source| JournalError::Read { path: journal.to_owned(), source };
    let file = File::open(journal).map_err(read_error)?;
    let journal_bytes = file.metadata().map_err(read_error)?.len();
    if journal_bytes < index.journal_bytes {
        return Err(IndexUnusable::JournalShorter { journal_bytes, indexed: index.journal_bytes });
    }
    let (window, mut bytes_read) = window_digest(&file, index.journal_bytes).map_err(read_error)?;
    if window != index.window_sha256 {
        return Err(IndexUnusable::OtherJournal { indexed: index.journal_bytes });
    }
    let later = journal_bytes - index.journal_bytes;
    let read = super::read_journal_from(journal, index.journal_bytes, MAX_UNINDEXED_BYTES)?
        .ok_or(IndexUnusable::FarBehind { bytes: later })?;
    bytes_read += later;
    let mut book = index.book;
    book.extend(&read);
    Ok(LoadedBook {
        book,
        source: BookSource::Index { later_lines: read.records.len() + read.runs.len() },
        journal_bytes_read: bytes_read,
        skipped: read.skipped,
    })
}

/// Reads the index at `path` without opening anything but a regular file of a sane size.
fn read_index(path: &Path) -> Result<IndexFile, IndexUnusable> {
    let unreadable = |source| IndexUnusable::Unreadable { path: path.to_owned(), source };
    let metadata = match std::fs::symlink_metadata(path) {
        Ok(metadata) => metadata,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => {
            return Err(IndexUnusable::Missing(path.to_owned()));
        }
        Err(err) => return Err(unreadable(err)),
    };
    if !metadata.is_file() {
        return Err(IndexUnusable::NotAFile(path.to_owned()));
    }
    if metadata.len() > MAX_INDEX_BYTES {
        return Err(IndexUnusable::TooLarge { path: path.to_owned(), bytes: metadata.len() });
    }
    let mut text = Vec::new();
    OpenOptions::new()
        .read(true)
        // Swapped for a FIFO since the check: fail instead of blocking.
        .custom_flags(nix::libc::O_NONBLOCK | nix::libc::O_NOFOLLOW)
        .open(path)
        .and_then(|file| file.take(MAX_INDEX_BYTES).read_to_end(&mut text))
        .map_err(unreadable)?;
    serde_json::from_slice(&text)
        .map_err(|source| IndexUnusable::Malformed { path: path.to_owned(), source })
}

/// The digest of the journal's window ending at `end`, and the bytes read for it.
fn window_digest(journal: &File, end: u64) -> std::io::Result<(String, u64)> {
    let start = end.saturating_sub(WINDOW_BYTES);
    let mut window = vec![0u8; (end - start) as usize];
    journal.read_exact_at(&mut window, start)?;
    let hex = Sha256::digest(&window).iter().map(|b| format!("{b:02x}")).collect();
    Ok((hex, end - start))
}

/// Writes the index of the journal at `journal` describing it as it is now, holding `book`:
/// to a temporary file, synced, then renamed over the old index, so a crash leaves the old
/// index or the new one, never a torn one. Call only when `book` is what the journal holds.
pub(crate) fn save(journal: &Path, book: &HoleBook) -> Result<(), IndexWriteError> {
    let path = index_path(journal);
    let write_error = |source| IndexWriteError { path: path.clone(), source };
    let file = File::open(journal).map_err(write_error)?;
    let journal_bytes = file.metadata().map_err(write_error)?.len();
    let (window_sha256, _) = window_digest(&file, journal_bytes).map_err(write_error)?;
    let index = IndexFile {
        index_version: INDEX_VERSION,
        journal_bytes,
        window_sha256,
        book: book.clone(),
    };
    let mut text = serde_json::to_vec(&index).map_err(|e| write_error(e.into()))?;
    text.push(b'\n');
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(".tmp");
    let temporary = PathBuf::from(temporary);
    let mut out = create_temporary(&temporary).map_err(write_error)?;
    out.write_all(&text).and_then(|()| out.sync_all()).map_err(write_error)?;
    std::fs::rename(&temporary, &path).map_err(write_error)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        // The rename must survive a power cut too (best effort: a lost rename leaves the
        // previous index, which the next start reads forward from).
        let _ = File::open(dir).and_then(|d| d.sync_all());
    }
    Ok(())
}

/// Creates the index's temporary file afresh. Whatever is left there (a crash's torn file, a
/// FIFO, a link) is unlinked, never opened: opening a FIFO fails or blocks, a link leads
/// elsewhere. Exclusive creation then makes the file ours; a second loss of the race fails.
fn create_temporary(temporary: &Path) -> std::io::Result<File> {
    let create = || {
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(JOURNAL_FILE_MODE)
            // O_EXCL already refuses anything there, a link included; these say so twice.
            .custom_flags(nix::libc::O_NOFOLLOW | nix::libc::O_NONBLOCK)
            .open(temporary)
    };
    match create() {
        Err(err) if err.kind() == std::io::ErrorKind::AlreadyExists => {
            std::fs::remove_file(temporary)?;
            create()
        }
        created => created,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hole::RunDirection;
    use crate::hole::hole_file::parse_hole_file;
    use crate::journal::{Journal, RECORD_VERSION, Record, RunEvent, RunRecord, Status};

    /// A run record of run `run_id` of hole `id` (defined by a hole file), stamped as the
    /// daemon stamps it (`ctl run start`, `ctl run end`).
    fn run_record(event: RunEvent, id: &str, run_id: &str, direction: RunDirection) -> RunRecord {
        RunRecord {
            record_version: RECORD_VERSION,
            run_event: event,
            time_utc: "2026-12-16T00:00:00Z".into(),
            hole_id: id.into(),
            run_id: run_id.into(),
            direction,
            hole: parse_hole_file(&format!("id = \"{id}\"\n"), "h.toml").unwrap(),
            config_digest: "c".into(),
            calibration_digest: "k".into(),
            device: None,
            qc: None,
            stations: None,
        }
    }

    /// The start record of a first run of hole `id` (defined by a hole file).
    fn run_start(id: &str, direction: RunDirection) -> RunRecord {
        run_record(RunEvent::Start, id, "1", direction)
    }

    /// An accepted station of `run` at `depth_m`.
    fn station(run: &RunRecord, n: usize, depth_m: f64) -> Record {
        let mut record = Record::for_test(&format!("20261216T000000Z-{n:04}"), Status::Accepted);
        record.depth_m = Some(depth_m);
        record.station = Some(crate::journal::StationRun {
            hole_id: run.hole_id.clone(),
            run_id: run.run_id.clone(),
            direction: run.direction,
            repeat: false,
            stillness_limit: None,
        });
        record
    }

    /// A journal holding a run of hole A with stations at `depths_m`, after `padding` bytes of
    /// earlier history (sparse: zeros, one over-long line the reader skips).
    fn journal_with_run(dir: &Path, padding: u64, depths_m: &[f64]) -> (PathBuf, RunRecord) {
        let path = dir.join("journal.jsonl");
        if padding > 0 {
            let file = File::create(&path).unwrap();
            file.set_len(padding).unwrap();
            file.write_all_at(b"\n", padding).unwrap();
        }
        let journal = Journal::open(&path).unwrap();
        let run = run_start("A", RunDirection::In);
        journal.append_run(&run).unwrap();
        for (n, &depth_m) in depths_m.iter().enumerate() {
            journal.append(&station(&run, n + 1, depth_m)).unwrap();
        }
        (path, run)
    }

    fn whole(path: &Path) -> HoleBook {
        HoleBook::from_journal(&crate::journal::read_journal(path).unwrap())
    }

    #[test]
    fn the_index_holds_the_book_and_only_later_lines_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let (path, run) = journal_with_run(dir.path(), 0, &[10.0, 20.0]);
        let missing = load(&path).unwrap();
        assert!(matches!(missing.source, BookSource::Rebuilt(IndexUnusable::Missing(_))));
        save(&path, &missing.book).unwrap();
        let indexed = load(&path).unwrap();
        assert!(matches!(indexed.source, BookSource::Index { later_lines: 0 }), "{indexed:?}");
        assert_eq!(indexed.book, whole(&path));
        assert_eq!(indexed.book.open().unwrap().depths_m, [10.0, 20.0]);
        // A station journaled but not indexed (a crash between the two): read forward.
        Journal::open(&path).unwrap().append(&station(&run, 3, 30.0)).unwrap();
        let later = load(&path).unwrap();
        assert!(matches!(later.source, BookSource::Index { later_lines: 1 }), "{later:?}");
        assert_eq!(later.book, whole(&path));
        assert_eq!(later.book.open().unwrap().depths_m, [10.0, 20.0, 30.0]);
        let journal_bytes = std::fs::metadata(&path).unwrap().len();
        let last_line = station(&run, 3, 30.0).to_line().unwrap().len() as u64;
        assert_eq!(
            later.journal_bytes_read,
            WINDOW_BYTES.min(journal_bytes - last_line) + last_line
        );
        // Written whole or not at all, as private as the journal.
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(index_path(&path)).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, JOURNAL_FILE_MODE);
        let names: Vec<_> =
            std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "journal and index only, no temporary left: {names:?}");
    }

    /// A temporary left where the index is written (a crash, or a FIFO or link put there) is
    /// replaced, never opened: a FIFO made every rewrite fail, on every record, for good.
    #[test]
    fn a_stale_temporary_of_any_kind_does_not_stop_the_index_being_written() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = journal_with_run(dir.path(), 0, &[10.0]);
        let mut temporary = index_path(&path).into_os_string();
        temporary.push(".tmp");
        let temporary = PathBuf::from(temporary);
        let target = dir.path().join("elsewhere");
        std::fs::write(&target, "precious").unwrap();
        for kind in ["a FIFO", "a torn file", "a symlink"] {
            match kind {
                "a FIFO" => nix::unistd::mkfifo(&temporary, nix::sys::stat::Mode::S_IRWXU).unwrap(),
                "a torn file" => std::fs::write(&temporary, "{\"index_ver").unwrap(),
                _ => std::os::unix::fs::symlink(&target, &temporary).unwrap(),
            }
            save(&path, &whole(&path)).unwrap_or_else(|e| panic!("{kind}: {e}"));
            let indexed = load(&path).unwrap();
            assert!(matches!(indexed.source, BookSource::Index { later_lines: 0 }), "{kind}");
            assert_eq!(indexed.book.open().unwrap().depths_m, [10.0], "{kind}");
            assert!(std::fs::symlink_metadata(&temporary).is_err(), "{kind}: temporary left");
            std::fs::remove_file(index_path(&path)).unwrap();
        }
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "precious", "the link's target");
    }

    /// A journal of a gibibyte (sparse) starts as one of a kilobyte: the index and its window.
    #[test]
    fn a_big_journal_costs_the_same_bounded_read() {
        let dir = tempfile::tempdir().unwrap();
        let padding = 1 << 30;
        let (path, run) = journal_with_run(dir.path(), padding, &[5.0]);
        let mut book = HoleBook::default();
        book.apply(&run);
        book.station_accepted(&station(&run, 1, 5.0).station.unwrap(), 5.0);
        save(&path, &book).unwrap();
        let loaded = load(&path).unwrap();
        assert!(matches!(loaded.source, BookSource::Index { later_lines: 0 }), "{loaded:?}");
        assert_eq!(loaded.book, book);
        assert_eq!(loaded.journal_bytes_read, WINDOW_BYTES);
        assert!(std::fs::metadata(&path).unwrap().len() > padding);
    }

    /// Every way an index can fail its journal gives the whole journal's book, and says why.
    #[test]
    fn an_index_that_does_not_fit_its_journal_is_set_aside_and_the_journal_read_whole() {
        let dir = tempfile::tempdir().unwrap();
        let (path, run) = journal_with_run(dir.path(), 0, &[10.0, 20.0]);
        let index = index_path(&path);
        let good_book = whole(&path);
        let rebuilt = |why: &dyn Fn(&IndexUnusable) -> bool| {
            let loaded = load(&path).unwrap();
            match &loaded.source {
                BookSource::Rebuilt(reason) => assert!(why(reason), "{reason}"),
                other => panic!("used the index: {other:?}"),
            }
            assert_eq!(loaded.book, whole(&path));
            assert_eq!(loaded.journal_bytes_read, std::fs::metadata(&path).unwrap().len());
        };

        std::fs::write(&index, "{\"index_version\":1,").unwrap();
        rebuilt(&|r| matches!(r, IndexUnusable::Malformed { .. }));
        save(&path, &good_book).unwrap();
        let text = std::fs::read_to_string(&index).unwrap();
        std::fs::write(&index, text.replace("\"index_version\":1", "\"index_version\":2")).unwrap();
        rebuilt(&|r| matches!(r, IndexUnusable::Version { found: 2 }));
        std::fs::remove_file(&index).unwrap();
        std::fs::create_dir(&index).unwrap();
        rebuilt(&|r| matches!(r, IndexUnusable::NotAFile(_)));
        std::fs::remove_dir(&index).unwrap();

        // The journal truncated after the index was written.
        save(&path, &good_book).unwrap();
        let length = std::fs::metadata(&path).unwrap().len();
        let full = std::fs::read(&path).unwrap();
        File::options().write(true).open(&path).unwrap().set_len(length - 10).unwrap();
        rebuilt(&|r| matches!(r, IndexUnusable::JournalShorter { .. }));
        // Another journal of the same length (a station's depth edited in place).
        let edited = String::from_utf8(full.clone())
            .unwrap()
            .replace("\"depth_m\":20.0", "\"depth_m\":21.0");
        assert_eq!(edited.len(), full.len());
        std::fs::write(&path, &full).unwrap();
        save(&path, &good_book).unwrap();
        std::fs::write(&path, edited).unwrap();
        rebuilt(&|r| matches!(r, IndexUnusable::OtherJournal { .. }));
        // More written after the index than a start reads forward.
        std::fs::write(&path, &full).unwrap();
        save(&path, &good_book).unwrap();
        let journal = Journal::open(&path).unwrap();
        let mut n = 10;
        while std::fs::metadata(&path).unwrap().len() - length <= MAX_UNINDEXED_BYTES {
            let mut record = station(&run, n, n as f64);
            record.label = Some("x".repeat(64 * 1024));
            journal.append(&record).unwrap();
            n += 1;
        }
        rebuilt(&|r| matches!(r, IndexUnusable::FarBehind { .. }));
    }

    /// The book in the index is what the rest of the daemon reads: a run's end closes it, the
    /// next run of the hole counts on.
    #[test]
    fn runs_ended_and_started_after_the_index_are_taken_in() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = journal_with_run(dir.path(), 0, &[10.0]);
        save(&path, &whole(&path)).unwrap();
        let book = load(&path).unwrap().book;
        let journal = Journal::open(&path).unwrap();
        let open = book.open().unwrap();
        let mut end = run_record(RunEvent::End, "A", &open.run_id, open.direction);
        end.stations = Some(open.depths_m.len() as u64);
        journal.append_run(&end).unwrap();
        // The hole's next run, numbered as `ctl run start` numbers it.
        let next = (book.known("A").unwrap().runs + 1).to_string();
        let second = run_record(RunEvent::Start, "A", &next, RunDirection::Out);
        journal.append_run(&second).unwrap();
        let loaded = load(&path).unwrap();
        assert!(matches!(loaded.source, BookSource::Index { later_lines: 2 }), "{loaded:?}");
        let open = loaded.book.open().unwrap();
        assert_eq!(
            (open.run_id.as_str(), open.direction, open.depths_m.len()),
            ("2", RunDirection::Out, 0)
        );
        assert_eq!(loaded.book, whole(&path));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Whatever bytes the index file holds (it is a file anyone with the journal's rights
        /// can write), the start gets the journal's own book, never a panic.
        #[test]
        fn any_index_bytes_give_the_journals_book(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..512), valid_prefix in proptest::bool::ANY) {
            let dir = tempfile::tempdir().unwrap();
            let (path, _) = journal_with_run(dir.path(), 0, &[10.0, 20.0]);
            let mut text = Vec::new();
            if valid_prefix {
                save(&path, &whole(&path)).unwrap();
                text = std::fs::read(index_path(&path)).unwrap();
                text.truncate(text.len() / 2);
            }
            text.extend_from_slice(&bytes);
            std::fs::write(index_path(&path), &text).unwrap();
            let loaded = load(&path).unwrap();
            proptest::prop_assert_eq!(loaded.book, whole(&path));
        }
    }
}
