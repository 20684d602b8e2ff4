//! Output nobody can read (stdout or stderr on `/dev/full`, or a pipe whose reader has gone)
//! never kills the daemon and never panics a printing command.

use std::os::fd::OwnedFd;
use std::process::{Command, Stdio};

use crate::common::BIN;
use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, daemon_config};

fn dev_full() -> Stdio {
    Stdio::from(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
}

/// The write end of a pipe whose read end is already closed: every write gets EPIPE.
fn closed_pipe() -> Stdio {
    let (read, write): (OwnedFd, OwnedFd) = nix::unistd::pipe().unwrap();
    drop(read);
    Stdio::from(write)
}

fn assert_no_panic(what: &str, output: &std::process::Output) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    assert_ne!(output.status.code(), Some(101), "{what}: {stderr}");
    assert!(output.status.code().is_some(), "{what}: killed by a signal: {stderr}");
}

#[test]
fn the_daemon_surveys_with_its_stderr_on_dev_full_or_a_closed_pipe() {
    for (name, stderr) in [("/dev/full", dev_full as fn() -> Stdio), ("closed pipe", closed_pipe)] {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), "", 31);
        let config = dir.path().join("northfinder.toml");
        std::fs::write(&config, daemon_config(dir.path(), &sim.link, FAST_SURVEY)).unwrap();
        let status = Command::new(BIN)
            .args(["run", "--once", "--config"])
            .arg(&config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr())
            .status()
            .unwrap();
        assert_eq!(status.code(), Some(0), "stderr on {name}: {status:?}");
        let journal = std::fs::read_to_string(dir.path().join("journal.jsonl")).unwrap();
        assert!(journal.contains("\"accepted\""), "stderr on {name}: {journal}");
    }
}

#[test]
fn printing_commands_report_an_unwritable_stdout_instead_of_panicking() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 32);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let socket = daemon.socket.to_str().unwrap().to_owned();
    let csv = dir.path().join("capture.csv");
    std::fs::write(&csv, "capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n1,0,0,0,9.8\n")
        .unwrap();
    let csv = csv.to_str().unwrap().to_owned();
    // The site and sensors every solving command is given.
    let site = ["--latitude-deg", "45", "--gyro-sigma-rad-s", "1e-7", "--accel-sigma-m-s2", "1e-4"];
    let solve = [&["solve", "--input", &csv][..], &site].concat();
    let plan = [&["plan"][..], &site].concat();
    let plan_json = [&["plan", "--json"][..], &site].concat();
    let commands: [&[&str]; 6] = [
        &solve,
        &["ctl", "--socket", &socket, "status"],
        &["ctl", "--socket", &socket, "last"],
        &plan,
        &plan_json,
        &["demo", "--dwell-s", "2"],
    ];
    for args in commands {
        // A full disk: a message on stderr naming stdout, and a non-zero exit.
        let output = Command::new(BIN).args(args).stdout(dev_full()).output().unwrap();
        assert_no_panic(&format!("{args:?} > /dev/full"), &output);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(74), "{args:?} > /dev/full: {stderr}");
        assert!(stderr.contains("standard output"), "{args:?} > /dev/full: {stderr}");
        // The reader gone: quietly, as `| head` expects.
        let output = Command::new(BIN).args(args).stdout(closed_pipe()).output().unwrap();
        assert_no_panic(&format!("{args:?} | (closed)"), &output);
        assert_eq!(output.status.code(), Some(141), "{args:?} | (closed)");
        // Both streams gone at once still ends by exit status, not a panic.
        let output =
            Command::new(BIN).args(args).stdout(dev_full()).stderr(dev_full()).status().unwrap();
        assert_eq!(output.code(), Some(74), "{args:?} > /dev/full 2>&1");
    }
}

/// `ctl watch > /dev/full` says so and exits 74 at its first event, as every command does
/// (it exited 0 without a word).
#[test]
fn watch_reports_an_unwritable_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 33);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let socket = daemon.socket.to_str().unwrap().to_owned();
    let mut watch = Command::new(BIN)
        .args(["ctl", "--socket", &socket, "watch"])
        .stdout(dev_full())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let survey = Command::new(BIN).args(["ctl", "--socket", &socket, "survey"]).output();
    assert!(survey.unwrap().status.success());
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(status) = watch.try_wait().unwrap() {
            break status;
        }
        assert!(std::time::Instant::now() < deadline, "ctl watch > /dev/full never ended");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut watch.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(74), "{stderr}");
    assert!(stderr.contains("standard output"), "{stderr}");
}
