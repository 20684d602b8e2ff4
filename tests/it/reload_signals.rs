//! Reloads and signals on the running daemon: SIGHUP and `ctl reload` take a good config and keep
//! the old one on a bad one, SIGTERM mid-survey or during a stalled journal open stops it cleanly,
//! and sd_notify's ready, watchdog and stopping reach the service manager.

use std::os::fd::AsRawFd;
use std::process::{Command, Stdio};
use std::time::Duration;

use nix::sys::signal::Signal;
use northfinder::control::{DaemonState, ErrorCode, Reply, ReplyBody, Request, client};
use northfinder::journal::{Record, Status};
use serde_json::Value;

use crate::common::daemon::{
    Daemon, FAST_SURVEY, Sim, TEN_X, ctl, daemon_config, queue_survey, records_of, wait_mid_survey,
};
use crate::common::{BIN, HANG_S, wait_for};

#[test]
fn sighup_applies_a_good_config_and_keeps_the_old_one_on_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 5);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    let mut daemon = Daemon::start(dir.path(), &config);
    let (_, first) = daemon.survey_wait("before reload");
    assert_eq!(first["status"], "accepted", "{first}");

    // A good new config: a longer dwell, so a different digest.
    std::fs::write(&daemon.config, config.replace("dwell_s = 2.0", "dwell_s = 3.0")).unwrap();
    daemon.signal(Signal::SIGHUP);
    wait_for("the reload to be logged", || {
        daemon.log_text().contains("configuration reloaded").then_some(())
    });
    let (_, second) = daemon.survey_wait("after a good reload");
    assert_eq!(second["status"], "accepted", "{second}");
    assert_ne!(second["config_digest"], first["config_digest"], "the new config is in force");

    // A bad one: refused, logged with the key, the running config kept.
    std::fs::write(&daemon.config, config.replace("dwell_s = 2.0", "dwell_s = -3.0")).unwrap();
    daemon.signal(Signal::SIGHUP);
    wait_for("the refusal to be logged", || {
        daemon.log_text().contains("new configuration refused").then_some(())
    });
    let log = daemon.log_text();
    assert!(log.contains("dwell_s"), "the refusal names the key:\n{log}");
    assert!(daemon.alive());
    let (_, third) = daemon.survey_wait("after a bad reload");
    assert_eq!(third["status"], "accepted", "{third}");
    assert_eq!(third["config_digest"], second["config_digest"], "the old config stays");
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0));
}

#[test]
fn reload_over_the_socket_takes_a_good_config_and_refuses_a_bad_one_keeping_the_old() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 13);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    let daemon = Daemon::start(dir.path(), &config);
    let (_, first) = daemon.survey_wait("before");
    let old_digest = first["config_digest"].as_str().unwrap().to_owned();

    // A good change: a longer dwell. `ctl reload` exits 0 and names the new digest.
    let good = config.replace("dwell_s = 2.0", "dwell_s = 2.5");
    assert_ne!(good, config);
    std::fs::write(&daemon.config, &good).unwrap();
    let out = ctl(&daemon.socket, &["--compact", "reload"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reply: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((reply["ok"].as_bool(), reply["reply"].as_str()), (Some(true), Some("reloaded")));
    let new_digest = reply["config_digest"].as_str().unwrap().to_owned();
    assert_ne!(new_digest, old_digest);
    let (_, second) = daemon.survey_wait("after good reload");
    assert_eq!(second["config_digest"], new_digest.as_str());
    assert!(second["positions"][0]["device_span_s"].as_f64().unwrap() > 2.2);

    // A bad one: a latitude out of range on line 10. Exit 1, the refusal by file, key, line.
    let bad = good.replace("latitude_deg = 60.5", "latitude_deg = 123.0");
    let line = bad.lines().position(|l| l.starts_with("latitude_deg")).unwrap() + 1;
    std::fs::write(&daemon.config, &bad).unwrap();
    let out = ctl(&daemon.socket, &["--compact", "reload"]);
    assert_eq!(out.status.code(), Some(1));
    let reply: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(reply["ok"], false);
    let refusal = &reply["refusal"];
    assert_eq!(refusal["key"], "site.latitude_deg");
    assert_eq!(refusal["line"].as_u64(), Some(line as u64));
    assert_eq!(refusal["file"].as_str(), daemon.config.to_str());
    assert!(refusal["reason"].as_str().unwrap().contains("123"), "{refusal}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("site.latitude_deg") && stderr.contains("refused"), "{stderr}");
    // The good config stays in force.
    let (_, third) = daemon.survey_wait("after bad reload");
    assert_eq!(third["config_digest"], new_digest.as_str());
    assert_eq!(third["status"], "accepted");
}

#[test]
fn sigterm_mid_survey_records_it_aborted_and_exits_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start_at(dir.path(), TEN_X, "", 6);
    let mut daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    // A client waiting on the survey, and one queued behind it.
    let socket = daemon.socket.clone();
    let waiter = std::thread::spawn(move || {
        let request = Request::Survey(northfinder::control::SurveyRequest {
            wait: true,
            ..Default::default()
        });
        client::request(&socket, &request, Some(Duration::from_secs(HANG_S)))
    });
    let survey_id = wait_mid_survey(&daemon);
    let queued_id = queue_survey(&daemon, "never started");
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0), "{}", daemon.log_text());
    let journal = daemon.journal_records();
    let last = *records_of(&journal, &survey_id).last().unwrap();
    assert_eq!(last["status"], "aborted", "{last}");
    assert!(last["error"].as_str().unwrap().contains("shutting down"));
    assert!(records_of(&journal, &queued_id).is_empty(), "a survey never started has no record");
    // The waiting client is answered (its record, or the shutdown), never left hanging.
    match waiter.join().unwrap() {
        Ok(client::Exchange { reply: Reply::Ok(ReplyBody::Survey { record, .. }), .. }) => {
            assert_eq!(record.map(|r| r.status), Some(Status::Aborted))
        }
        Ok(client::Exchange {
            reply: Reply::Error { code: ErrorCode::ShuttingDown, error },
            ..
        }) => assert!(!error.is_empty()),
        Ok(other) => panic!("{other:?}"),
        Err(client::ClientError::NoReply { .. }) => {
            panic!("the waiting client got no answer before the daemon exited")
        }
        Err(other) => panic!("{other}"),
    }
    assert!(!daemon.socket.exists(), "socket removed on exit");
    assert!(!daemon.log_text().contains("panicked"));
}

fn record(survey_id: &str) -> Record {
    let mut record = Record::for_test(survey_id, Status::Failed);
    record.label = Some("the newest".into());
    record
}

/// A journal that stalls the daemon's start (another process's lease holds its `open` for
/// `lease-break-time`, as a hung network filesystem would) does not keep SIGTERM from stopping
/// the daemon.
#[test]
fn sigterm_stops_a_daemon_whose_journal_open_is_stalled() {
    let lease_break_s: u64 =
        std::fs::read_to_string("/proc/sys/fs/lease-break-time").unwrap().trim().parse().unwrap();
    assert!(
        lease_break_s > 2 * crate::common::HANG_S,
        "the stall must outlast the test's bound: lease-break-time is {lease_break_s} s"
    );
    let dir = tempfile::tempdir().unwrap();
    let config_path = dir.path().join("northfinder.toml");
    std::fs::write(
        &config_path,
        daemon_config(dir.path(), &dir.path().join("no-sonde"), FAST_SURVEY),
    )
    .unwrap();
    let journal = dir.path().join("journal.jsonl");
    let content = format!("{}\n", record("20261214T011530Z-0007").to_line().unwrap());
    std::fs::write(&journal, &content).unwrap();
    // A read lease: another process's open for writing waits until we let go (or for
    // lease-break-time). The break notice (SIGIO) is ignored: the test only holds on.
    // SAFETY: installs SIG_IGN, no handler code runs.
    unsafe {
        nix::sys::signal::signal(
            nix::sys::signal::Signal::SIGIO,
            nix::sys::signal::SigHandler::SigIgn,
        )
    }
    .unwrap();
    let leased = std::fs::File::open(&journal).unwrap();
    // SAFETY: fcntl on a descriptor we own, integer arguments only.
    let set =
        unsafe { nix::libc::fcntl(leased.as_raw_fd(), nix::libc::F_SETLEASE, nix::libc::F_RDLCK) };
    assert_eq!(set, 0, "F_SETLEASE: {}", std::io::Error::last_os_error());
    let child = Command::new(BIN)
        .args(["run", "--config"])
        .arg(&config_path)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The lease is being broken (F_GETLEASE says what we must downgrade to): the daemon
    // is inside its open of the journal.
    wait_for("the daemon to block opening the journal", || {
        // SAFETY: as above.
        let lease = unsafe { nix::libc::fcntl(leased.as_raw_fd(), nix::libc::F_GETLEASE) };
        (lease == nix::libc::F_UNLCK).then_some(())
    });
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let output = crate::common::output_within(
        child,
        "SIGTERM did not stop a daemon whose journal open is stalled",
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("stopped while opening the journal"), "{stderr}");
    drop(leased);
    assert_eq!(std::fs::read_to_string(&journal).unwrap(), content, "journal untouched");
}

/// What the unit's `Type=notify` and `WatchdogSec=` rely on, checked without systemd: the
/// daemon tells NOTIFY_SOCKET `READY=1` once the journal is open and the control socket
/// bound, feeds the watchdog at least every half period while idle and while surveying,
/// and says `STOPPING=1` on SIGTERM.
#[test]
fn sd_notify_ready_watchdog_and_stopping_reach_the_service_manager() {
    use std::os::unix::net::UnixDatagram;
    let dir = tempfile::tempdir().unwrap();
    let notify_path = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&notify_path).unwrap();
    manager.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
    let next_message = || {
        let mut buffer = [0u8; 4096];
        let n = manager.recv(&mut buffer).expect("a notification in time");
        String::from_utf8_lossy(&buffer[..n]).into_owned()
    };
    // 5x: a survey lasts about 3.6 s of wall time, long enough to see pings within it.
    let sim = Sim::start_at(dir.path(), "5.0", "", 8);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    // Half a second: the daemon must ping every 0.25 s.
    let mut daemon = Daemon::start_with_env(
        dir.path(),
        &config,
        &[
            ("NOTIFY_SOCKET", notify_path.as_os_str()),
            ("WATCHDOG_USEC", std::ffi::OsStr::new("500000")),
        ],
    );
    let first = next_message();
    assert!(first.lines().any(|l| l == "READY=1"), "first notification: {first:?}");
    assert!(daemon.journal.exists(), "READY only once the journal is open");
    // Idle: pings keep coming.
    for _ in 0..3 {
        let message = next_message();
        assert!(message.lines().any(|l| l == "WATCHDOG=1"), "{message:?}");
    }
    // Surveying: the loop is busy with samples and still feeds the watchdog.
    let survey_id = queue_survey(&daemon, "watchdog");
    wait_mid_survey(&daemon);
    for _ in 0..3 {
        let message = next_message();
        assert!(message.lines().any(|l| l == "WATCHDOG=1"), "{message:?}");
    }
    assert_eq!(daemon.status().state, DaemonState::Surveying, "pinged while surveying");
    daemon.signal(Signal::SIGTERM);
    let stopping = wait_for("STOPPING=1", || {
        let message = next_message();
        message.lines().any(|l| l == "STOPPING=1").then_some(message)
    });
    assert!(!stopping.is_empty());
    assert_eq!(daemon.wait_exit(), Some(0));
    let journal = daemon.journal_records();
    assert_eq!(records_of(&journal, &survey_id).last().unwrap()["status"], "aborted");
}

/// Makes `path` a FIFO (whatever was there goes).
fn make_fifo(path: &std::path::Path) {
    let _ = std::fs::remove_file(path);
    nix::unistd::mkfifo(path, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
}

/// `ctl --compact reload`: its exit code and the reply it printed.
fn ctl_reload(daemon: &Daemon) -> (Option<i32>, Value, String) {
    let out = ctl(&daemon.socket, &["--compact", "reload"]);
    let reply = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)));
    (out.status.code(), reply, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// A config path that has become a FIFO is refused by SIGHUP and by `ctl reload` without the
/// daemon ever waiting on it: `status` answers at once, the old config stays in force, SIGTERM
/// stops it. (Its one thread blocked in `openat` until something wrote to the FIFO.)
#[test]
fn a_config_that_is_a_fifo_is_refused_on_reload_and_never_freezes_the_daemon() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 17);
    let mut daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let (_, first) = daemon.survey_wait("before");
    make_fifo(&daemon.config);
    daemon.signal(Signal::SIGHUP);
    wait_for("the refusal to be logged", || {
        daemon.log_text().contains("new configuration refused").then_some(())
    });
    let log = daemon.log_text();
    assert!(log.contains("a FIFO, not a regular file"), "{log}");
    let bound = Some(Duration::from_secs(5));
    let status = client::request(&daemon.socket, &Request::Status, bound);
    assert!(matches!(status, Ok(client::Exchange { reply: Reply::Ok(_), .. })), "{status:?}");

    // `ctl reload`: an error reply by file and reason, exit 1.
    let (code, reply, stderr) = ctl_reload(&daemon);
    assert_eq!(code, Some(1), "{reply} {stderr}");
    assert_eq!(
        (reply["ok"].as_bool(), reply["code"].as_str()),
        (Some(false), Some("config_refused"))
    );
    assert_eq!(reply["refusal"]["file"].as_str(), daemon.config.to_str(), "{reply}");
    assert!(reply["refusal"]["reason"].as_str().unwrap().contains("a FIFO"), "{reply}");
    assert!(stderr.contains("a FIFO") && stderr.contains("old one stays"), "{stderr}");

    let (_, second) = daemon.survey_wait("after");
    assert_eq!(second["status"], "accepted", "{second}");
    assert_eq!(second["config_digest"], first["config_digest"], "the old config stays");
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0), "{}", daemon.log_text());
}

/// A reload is all or nothing: to a journal path that cannot be used (a FIFO, a directory that
/// cannot be made) it is refused with the reason, `ctl reload` exits 1, and nothing changes:
/// the next record carries the old config's digest and lands in the old journal. The same
/// while a survey runs (the reload waiting for it): refused at once, never "reloaded". A good
/// reload deferred so takes effect, with its new journal, once the survey ends.
#[test]
fn a_reload_to_an_unusable_journal_is_refused_whole_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start_at(dir.path(), TEN_X, "", 19);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    let daemon = Daemon::start(dir.path(), &config);
    let (_, first) = daemon.survey_wait("before");
    let old_digest = first["config_digest"].as_str().unwrap().to_owned();
    let old_journal = daemon.journal.to_str().unwrap();
    // Another dwell, so another digest, and another journal path.
    let with_journal =
        |path: &str| config.replace("dwell_s = 2.0", "dwell_s = 2.5").replace(old_journal, path);

    let fifo = dir.path().join("fifo.jsonl");
    make_fifo(&fifo);
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "").unwrap();
    let under_a_file = blocker.join("sub").join("journal.jsonl");
    for (path, says) in [(&fifo, "a FIFO"), (&under_a_file, "cannot create")] {
        std::fs::write(&daemon.config, with_journal(path.to_str().unwrap())).unwrap();
        let (code, reply, stderr) = ctl_reload(&daemon);
        assert_eq!(code, Some(1), "{path:?}: {reply} {stderr}");
        assert_eq!(reply["code"], "config_refused", "{path:?}: {reply}");
        assert_eq!(reply["refusal"]["key"], "journal.path", "{path:?}: {reply}");
        assert!(reply["refusal"]["reason"].as_str().unwrap().contains(says), "{path:?}: {reply}");
        assert!(stderr.contains("old one stays"), "{path:?}: {stderr}");
        let log = daemon.log_text();
        assert!(log.contains("new configuration refused, keeping the old one"), "{log}");
        let (survey_id, record) = daemon.survey_wait("after a refused reload");
        assert_eq!(record["config_digest"], old_digest.as_str(), "{path:?}: the old config");
        let journal = daemon.journal_records();
        assert!(!records_of(&journal, &survey_id).is_empty(), "{path:?}: in the old journal");
    }
    assert!(!blocker.join("sub").exists());

    // While a survey runs: the refusal is the same, at once.
    let running = queue_survey(&daemon, "running");
    wait_mid_survey(&daemon);
    std::fs::write(&daemon.config, with_journal(fifo.to_str().unwrap())).unwrap();
    let (code, reply, _) = ctl_reload(&daemon);
    assert_eq!((code, reply["code"].as_str()), (Some(1), Some("config_refused")), "{reply}");
    // A good one is deferred, then in force with its journal once the survey has ended.
    let new_journal = dir.path().join("new").join("journal.jsonl");
    std::fs::write(&daemon.config, with_journal(new_journal.to_str().unwrap())).unwrap();
    let (code, reply, stderr) = ctl_reload(&daemon);
    assert_eq!(code, Some(0), "{reply} {stderr}");
    assert_eq!(
        (reply["reply"].as_str(), reply["deferred"].as_bool()),
        (Some("reloaded"), Some(true))
    );
    let new_digest = reply["config_digest"].as_str().unwrap().to_owned();
    assert_ne!(new_digest, old_digest);
    let (survey_id, record) = daemon.survey_wait("after the deferred reload");
    assert_eq!(record["config_digest"], new_digest.as_str());
    let journal = daemon.journal_records();
    let ran = records_of(&journal, &running);
    assert!(ran.iter().all(|r| r["config_digest"] == old_digest.as_str()), "{ran:?}");
    assert!(records_of(&journal, &survey_id).is_empty(), "not in the old journal");
    let new_records = std::fs::read_to_string(&new_journal).unwrap();
    assert!(new_records.contains(&survey_id), "in the new journal: {new_records}");
}
