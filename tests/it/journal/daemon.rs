//! The daemon's journal in use: a failing journal reported on status while the daemon carries
//! on, a journal path that is not a regular file refused, survey ids unique across restarts, and
//! a restart reading the hole index and the tail instead of the whole journal, and seeing a
//! station edited in place far before its end.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use nix::sys::signal::Signal;
use northfinder::control::{ErrorCode, Reply, Request, SurveyRequest};
use serde_json::Value;

use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, ctl_ok, ctl_refused, daemon_config};
use crate::common::{BIN, wait_for};

/// Journal write failures, as with a full disk: the daemon is restarted on an existing
/// journal under a file-size limit 10 bytes above that journal's size (`prlimit`, which
/// binds root too, unlike permissions; `ulimit -f` semantics: SIGXFSZ left at its default,
/// which kills a process that does not ignore it), so the first append is torn after 10
/// bytes and every later one fails. The daemon cuts the torn bytes back, tells the survey's
/// client it is not journaled, reports it on `status`, refuses further surveys while the record
/// waits, keeps answering, loses nothing already written, and at its stop logs the record it
/// could not write.
#[test]
fn a_failing_journal_is_reported_on_status_and_the_daemon_carries_on() {
    use std::os::unix::process::CommandExt;
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("skipped: prlimit (util-linux) not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 9);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    let mut daemon = Daemon::start(dir.path(), &config);
    let (_, first) = daemon.survey_wait("before the disk fills");
    assert_eq!(first["status"], "accepted");
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0));
    let written = std::fs::read(&daemon.journal).unwrap();

    let mut command = Command::new("prlimit");
    command
        .arg(format!("--fsize={0}:{0}", written.len() + 10))
        .arg("--")
        .arg(BIN)
        .args(["run", "--config"])
        .arg(&daemon.config)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        // A pipe: the log is not subject to the file-size limit.
        .stderr(Stdio::piped());
    // SAFETY: only an async-signal-safe sigaction between fork and exec. SIGXFSZ at its
    // default, as a shell's `ulimit -f` leaves it (the test harness might not): the daemon
    // must ignore it itself to get EFBIG instead of being killed (exit 153).
    unsafe {
        command.pre_exec(|| {
            nix::sys::signal::signal(Signal::SIGXFSZ, nix::sys::signal::SigHandler::SigDfl)
                .map(|_| ())
                .map_err(std::io::Error::from)
        });
    }
    let mut child = command.spawn().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let log_copy = daemon.log.clone();
    let copier = std::thread::spawn(move || {
        let mut file = std::fs::File::create(log_copy).unwrap();
        let _ = std::io::copy(&mut stderr, &mut file);
    });
    daemon.adopt(child);
    // The survey runs; its record is torn at the limit, cut back, kept: not accepted.
    let request = |wait| {
        Request::Survey(SurveyRequest {
            wait,
            label: Some("disk full".into()),
            ..Default::default()
        })
    };
    let second = daemon.ask(request(true));
    assert_eq!(second.error_code(), Some(ErrorCode::NotJournaled), "{second:?}");
    assert!(
        matches!(&second, Reply::Error { error, .. } if error.contains("not journaled")),
        "{second:?}"
    );
    let status = daemon.status();
    assert!(!status.journal.ok, "{:?}", status.journal);
    assert!(status.journal.write_errors >= 1);
    assert!(status.journal.pending_records >= 1, "{:?}", status.journal);
    assert!(status.journal.last_error.is_some());
    // The log goes through a pipe and the copying thread: wait for it rather than race.
    wait_for("the journal failure in the log", || {
        daemon.log_text().contains("journal write failed").then_some(())
    });
    // Still answering; no survey is taken while a record waits for the journal.
    let third = daemon.ask(request(false));
    assert_eq!(third.error_code(), Some(ErrorCode::JournalWrite), "{third:?}");
    assert!(daemon.alive());
    let now = std::fs::read(&daemon.journal).unwrap();
    assert_eq!(now, written, "nothing written is lost, the torn 10 bytes were cut back");
    // (The first survey may have taken more than one attempt: all of them are kept.)
    let before: Vec<Value> = String::from_utf8(written)
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect();
    assert_eq!(before.last(), Some(&first));
    assert_eq!(daemon.journal_records(), before);
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0));
    assert!(!daemon.socket.exists(), "no stale control socket");
    copier.join().unwrap();
    // The record the journal never took is in the log, whole.
    assert!(daemon.log_text().contains("record never journaled"), "{}", daemon.log_text());
}

/// A journal path that is not a regular file (a FIFO, which blocks an open for ever; a device
/// like /dev/full, whose read never ends; a directory) is refused with a clear error and exit
/// 2: at the daemon's start, and by the offline readers `journal` and `hole --journal` (which
/// before ran until killed: the FIFO blocked, /dev/full spun at 100 % CPU).
#[test]
fn a_journal_that_is_not_a_regular_file_is_refused_by_the_daemon_and_the_readers() {
    use crate::common::daemon::{FAST_SURVEY, daemon_config};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    let config = dir.path().join("northfinder.toml");
    std::fs::write(&config, daemon_config(dir.path(), &dir.path().join("no-sonde"), FAST_SURVEY))
        .unwrap();
    let config = config.to_str().unwrap();
    let commands: [&[&str]; 3] = [
        &["run", "--once", "--config", config, "--journal"],
        &["journal", "--journal"],
        &["hole", "--hole", "H", "--journal"],
    ];
    for (journal, kind) in [
        (fifo.as_path(), "a FIFO"),
        (Path::new("/dev/full"), "a character device"),
        (dir.path(), "a directory"),
    ] {
        for args in commands {
            let child = Command::new(BIN)
                .args(args)
                .arg(journal)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            let output =
                crate::common::output_within(child, &format!("{args:?} {journal:?}: did not exit"));
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(2), "{args:?} {journal:?}: {stderr}");
            assert!(
                stderr.contains(kind) && stderr.contains("not a regular file"),
                "{args:?} {journal:?}: {stderr}"
            );
        }
    }
}

/// Quick restarts on one journal never reuse a survey id, and a raw file already on disk is
/// never overwritten; raw files get the journal's mode (0640).
#[test]
fn survey_ids_are_unique_across_restarts_and_raw_files_are_never_overwritten() {
    use crate::common::daemon::{FAST_SURVEY, Sim, daemon_config};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 41);
    let raw = dir.path().join("raw");
    let config = dir.path().join("northfinder.toml");
    let text = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    std::fs::write(
        &config,
        format!("{text}\n[raw]\nenabled = true\ndirectory = \"{}\"\n", raw.display()),
    )
    .unwrap();
    // Three `--once` runs, each well under a second: often within one UTC second.
    for _ in 0..3 {
        // The simulator re-publishes its link on a fresh pty after each client leaves.
        std::thread::sleep(Duration::from_millis(100));
        crate::common::wait_for("the simulator's link", || sim.link.exists().then_some(()));
        let status = Command::new(BIN)
            .args(["run", "--once", "--config"])
            .arg(&config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .unwrap();
        // Accepted or not (a re-measure under load is not what this test is about).
        assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    }
    let journal: Vec<Value> = std::fs::read_to_string(dir.path().join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect();
    let mut keys: Vec<(String, u64)> = journal
        .iter()
        .map(|r| (r["survey_id"].as_str().unwrap().to_owned(), r["attempt"].as_u64().unwrap()))
        .collect();
    let count = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), count, "a (survey_id, attempt) repeats: {keys:?}");
    assert!(count >= 3, "three runs, at least three records: {keys:?}");
    // Each record's capture file holds that record's own data (not a later run's).
    for record in &journal {
        let Some(capture) = record["raw_capture_path"].as_str().filter(|p| !p.is_empty()) else {
            continue; // an attempt without a complete capture
        };
        let text = std::fs::read_to_string(capture).unwrap();
        let gyro = record["positions"][0]["gyro_mean_rad_s"].as_f64().unwrap();
        assert!(text.contains(&format!("{gyro:?}")), "{capture} is not {record}");
        let mode = std::fs::metadata(capture).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640, "{capture}");
    }
}

/// Bytes the process `pid` has read so far, by the kernel's count (`rchar` of /proc/PID/io:
/// every read and pread, files, pty and sockets alike).
fn bytes_read_by(pid: nix::unistd::Pid) -> u64 {
    let io = std::fs::read_to_string(format!("/proc/{pid}/io"))
        .unwrap_or_else(|e| panic!("/proc/{pid}/io: {e}: the read cannot be measured"));
    io.lines()
        .find_map(|line| line.strip_prefix("rchar: "))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no rchar in /proc/{pid}/io: {io}"))
}

/// A restart costs a bounded read whatever the journal's size. Behind a gibibyte of
/// history (sparse: one over-long line the reader skips) a run is opened and two stations
/// taken; after a crash the daemon reads its hole index and the journal's tail, not the
/// gibibyte (measured by the kernel), and still has the run, its stations and their order.
/// Without the index (deleted) it reads the whole journal once and has the same run.
#[test]
fn a_restart_reads_the_hole_index_and_the_tail_not_the_whole_journal() {
    const GIB: u64 = 1 << 30;
    let dir = tempfile::tempdir().unwrap();
    let journal = dir.path().join("journal.jsonl");
    let history = std::fs::File::create(&journal).unwrap();
    history.set_len(GIB).unwrap();
    std::os::unix::fs::FileExt::write_all_at(&history, b"\n", GIB).unwrap();
    drop(history);
    let sim = Sim::start(dir.path(), "[attitude]\npitch_deg = 20.0\nyaw_deg = -200.0\n", 11);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    let hole_file = dir.path().join("bh.toml");
    std::fs::write(&hole_file, "id = \"BH-4\"\n").unwrap();

    // No index yet: the first start reads the whole journal, once, and writes one.
    let mut daemon = Daemon::start(dir.path(), &config);
    let s = daemon.socket.clone();
    assert!(bytes_read_by(daemon.pid()) > GIB, "the first start reads the whole journal");
    assert!(daemon.log_text().contains("rebuilt from the whole journal"), "{}", daemon.log_text());
    ctl_ok(&s, &["run", "start", "--hole", "BH-4", "--hole-file", hole_file.to_str().unwrap()]);
    for depth in ["100", "150"] {
        let station = ctl_ok(&s, &["survey", "--wait", "--depth-m", depth]);
        assert_eq!(station["record"]["status"], "accepted", "{station}");
    }
    let open_run = |daemon: &Daemon| daemon.status().open_run.expect("the run is open");
    let before = open_run(&daemon);
    assert_eq!((before.hole_id.as_str(), before.run_id.as_str()), ("BH-4", "1"));
    assert_eq!((before.stations, before.last_depth_m), (2, Some(150.0)));

    // A crash: the restarted daemon reads the index and the tail only.
    drop(daemon);
    daemon = Daemon::start(dir.path(), &config);
    let read = bytes_read_by(daemon.pid());
    eprintln!("a restart on a {GIB}-byte journal read {read} bytes in all (rchar)");
    assert!(read < 64 << 20, "a restart read {read} bytes of a {GIB}-byte journal");
    assert!(
        daemon.log_text().contains("read from the journal's hole index"),
        "{}",
        daemon.log_text()
    );
    assert_eq!(open_run(&daemon), before);
    ctl_refused(&s, &["survey", "--depth-m", "120"], 1, "goes backwards");
    ctl_refused(&s, &["survey", "--depth-m", "150.01"], 1, "add --repeat");
    ctl_refused(&s, &["run", "start", "--hole", "BH-4"], 1, "still open");

    // The index lost: rebuilt from the journal alone, the same run.
    drop(daemon);
    std::fs::remove_file(dir.path().join("journal.jsonl.holes.json")).unwrap();
    daemon = Daemon::start(dir.path(), &config);
    assert!(daemon.log_text().contains("there is no hole index"), "{}", daemon.log_text());
    assert_eq!(open_run(&daemon), before);
    ctl_ok(&s, &["run", "end"]);
    assert_eq!(daemon.status().open_run, None);
}

/// A station's record edited in place far before the journal's end (its depth from 10 to 90 m,
/// the same length, more than the 4 KiB the index digests at its end): the restarted daemon
/// sees the edit, because the index checks every line it summarises, and rebuilds the run from
/// the journal, saying why; a repeat at 10 m is then refused and one at 90 m taken.
#[test]
fn a_station_edited_in_place_far_before_the_end_is_seen_by_the_next_start() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "[attitude]\npitch_deg = 20.0\nyaw_deg = -200.0\n", 12);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    let hole_file = dir.path().join("bh.toml");
    std::fs::write(&hole_file, "id = \"BH-5\"\n").unwrap();
    let mut daemon = Daemon::start(dir.path(), &config);
    let s = daemon.socket.clone();
    ctl_ok(&s, &["run", "start", "--hole", "BH-5", "--hole-file", hole_file.to_str().unwrap()]);
    for depth in ["10", "20", "30"] {
        let station = ctl_ok(&s, &["survey", "--wait", "--depth-m", depth]);
        assert_eq!(station["record"]["status"], "accepted", "{station}");
    }
    let journal = daemon.journal.clone();
    drop(daemon);

    let text = std::fs::read_to_string(&journal).unwrap();
    let at = text.find("\"depth_m\":10.0").expect("the 10 m station");
    let line_end = at + text[at..].find('\n').unwrap();
    assert!(text.len() - line_end > 4096, "the 10 m station lies in the journal's last 4 KiB");
    let line_bytes: Vec<usize> = text.lines().map(str::len).collect();
    eprintln!("journal of {} bytes, lines of {line_bytes:?} bytes", text.len());
    let edited = text.replacen("\"depth_m\":10.0", "\"depth_m\":90.0", 1);
    assert_eq!(edited.len(), text.len());
    std::fs::write(&journal, edited).unwrap();

    daemon = Daemon::start(dir.path(), &config);
    ctl_refused(&s, &["survey", "--repeat", "--depth-m", "10"], 1, "no earlier station");
    let log = daemon.log_text();
    assert!(log.contains("rebuilt from the whole journal"), "{log}");
    assert!(log.contains("edited in place"), "{log}");
    let repeat = ctl_ok(&s, &["survey", "--wait", "--repeat", "--depth-m", "90"]);
    assert_eq!(repeat["record"]["status"], "accepted", "{repeat}");
    let open = daemon.status().open_run.expect("the run is open");
    assert_eq!((open.stations, open.last_depth_m), (4, Some(90.0)));
}
