//! The journal on a full filesystem (a 100 KiB tmpfs mounted for the test): a survey whose
//! record the journal could not take is not accepted as far as the operator is concerned, is not
//! a station of the run, holds up nothing already written, and lands in the journal in order
//! once space comes back; a restart then counts the right stations.

use serde_json::Value;

use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, ctl, ctl_ok, ctl_refused, daemon_config};
use crate::common::tmpfs::Tmpfs;
use crate::common::wait_for;

/// Every line of the journal at `path` parsed (a torn or glued line fails the test).
fn journal_lines(path: &std::path::Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.is_empty() || text.ends_with('\n'), "the journal ends in a torn line");
    text.lines()
        .map(|line| serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line:?}")))
        .collect()
}

/// The depths of the survey records in `lines` whose status is accepted, in journal order.
fn accepted_depths(lines: &[Value]) -> Vec<f64> {
    lines
        .iter()
        .filter(|l| l["status"] == "accepted")
        .filter_map(|l| l["depth_m"].as_f64())
        .collect()
}

#[test]
fn a_survey_the_full_disk_did_not_take_is_not_accepted_and_lands_in_order_when_space_returns() {
    let dir = tempfile::tempdir().unwrap();
    let Some(fs) = Tmpfs::mount(&dir.path().join("fs"), "100k") else { return };
    let sim = Sim::start(dir.path(), "", 17);
    let journal = fs.path.join("journal.jsonl");
    let default_journal = dir.path().join("journal.jsonl");
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY)
        .replace(&default_journal.display().to_string(), &journal.display().to_string());
    let mut daemon = Daemon::start(dir.path(), &config);
    daemon.journal = journal.clone();
    let s = daemon.socket.clone();
    let hole_file = dir.path().join("hole.toml");
    std::fs::write(&hole_file, "id = \"FD-1\"\n").unwrap();
    ctl_ok(&s, &["run", "start", "--hole", "FD-1", "--hole-file", hole_file.to_str().unwrap()]);
    let first = ctl_ok(&s, &["survey", "--wait", "--depth-m", "10"]);
    assert_eq!(first["record"]["status"], "accepted", "{first}");
    let written = std::fs::read(&journal).unwrap();

    // The disk fills: the survey ends, its record is not on disk, the operator is told.
    let filler = fs.fill("filler");
    let out = ctl(&s, &["--json", "--compact", "survey", "--wait", "--depth-m", "20"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "a survey not on disk reported done: {stderr}");
    assert!(stderr.contains("not journaled"), "{stderr}");
    let reply: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((&reply["ok"], &reply["code"]), (&false.into(), &"not_journaled".into()), "{reply}");
    let status = ctl_ok(&s, &["status"]);
    assert_eq!(status["journal"]["ok"], false, "{status}");
    let pending = status["journal"]["pending_records"].as_u64().unwrap_or(0);
    assert!(pending >= 1, "{status}");
    assert_eq!(
        status["open_run"]["stations"], 1,
        "the station not on disk is in the run: {status}"
    );
    // Nothing is taken while a record waits: another station, a run end.
    ctl_refused(&s, &["survey", "--depth-m", "30"], 1, "journal");
    ctl_refused(&s, &["run", "end"], 1, "journal");
    let now = std::fs::read(&journal).unwrap();
    assert_eq!(now, written, "the journal changed while full (a torn line?)");

    // Space again: the kept record lands, whole, after the ones before it, and counts.
    std::fs::remove_file(&filler).unwrap();
    let status = wait_for("the pending record written", || {
        let status = ctl_ok(&s, &["status"]);
        (status["journal"]["pending_records"] == 0).then_some(status)
    });
    assert_eq!(status["journal"]["ok"], true, "{status}");
    assert_eq!(status["open_run"]["stations"], 2, "{status}");
    let lines = journal_lines(&journal);
    assert!(lines.len() as u64 >= 2 + pending, "{lines:?}");
    assert_eq!(accepted_depths(&lines), [10.0, 20.0]);
    let third = ctl_ok(&s, &["survey", "--wait", "--depth-m", "30"]);
    assert_eq!(third["record"]["status"], "accepted", "{third}");

    // A restart counts what the journal holds: three stations, in order.
    drop(daemon);
    let daemon = Daemon::start(dir.path(), &config);
    let status = ctl_ok(&daemon.socket, &["status"]);
    assert_eq!(status["open_run"]["stations"], 3, "{status}");
    assert_eq!(status["open_run"]["last_depth_m"], 30.0, "{status}");
    assert_eq!(accepted_depths(&journal_lines(&journal)), [10.0, 20.0, 30.0]);
    drop(daemon);
    drop(fs);
}
