//! The `journal` command lists, filters and shows what the daemon recorded (judged against the
//! journal the daemon wrote).

use std::process::Command;

use serde_json::Value;

use crate::common::BIN;
use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, daemon_config};

#[test]
fn the_journal_command_lists_filters_and_shows_what_the_daemon_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 14);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let (first_id, first) = daemon.survey_wait("stand 12");
    let (second_id, _) = daemon.survey_wait("stand 13");
    let journal = daemon.journal.to_str().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(BIN).args(["journal", "--journal", journal]).args(args).output();
        let out = out.unwrap();
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let table = run(&[]);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 3, "{table}");
    assert!(lines[0].contains("azim °") && lines[0].contains("S / thr"));
    // The list shows the hole's azimuth (the default up-hole mounting: the tool's + 180°).
    let tool_azimuth = first["azimuth_deg"].as_f64().unwrap();
    let azimuth = format!("{:.3}", (tool_azimuth + 180.0).rem_euclid(360.0));
    assert_eq!(azimuth, format!("{:.3}", first["hole_azimuth_deg"].as_f64().unwrap()));
    assert!(lines[1].contains(&first_id) && lines[1].contains(&azimuth), "{table}");
    assert!(lines[1].contains("stand 12") && lines[1].contains("accepted"));
    // --label, --last, --status, time bounds.
    let only = run(&["list", "--label", "STAND 13"]);
    assert!(only.contains(&second_id) && !only.contains(&first_id), "{only}");
    let last = run(&["--last", "1"]);
    assert!(last.contains(&second_id) && !last.contains(&first_id), "{last}");
    assert_eq!(run(&["--status", "rejected"]), "");
    assert_eq!(run(&["--until", "2000-01-01T00:00:00Z"]), "");
    assert_eq!(run(&["--hole", "H-1"]), "", "these surveys were taken outside any run");
    // --json prints the records exactly as stored.
    let json = run(&["--json", "--last", "1"]);
    let stored: Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!(stored["survey_id"], second_id.as_str());
    // show: the survey in full.
    let shown = run(&["show", &first_id]);
    assert!(shown.contains(&format!("survey {first_id} attempt 1 of 3: ACCEPTED")), "{shown}");
    assert!(shown.contains("azimuth") && shown.contains(&azimuth) && shown.contains("S = "));
    // ... and the tool's own, under its heading, after the hole's.
    let tool_azimuth = format!("{tool_azimuth:.3}");
    let tool_at = shown.find("tool axis (the sonde's +z").expect(&shown);
    assert!(shown[tool_at..].contains(&tool_azimuth) && shown.find(&azimuth) < Some(tool_at));
    assert_eq!(shown.lines().filter(|l| l.trim_start().starts_with(char::is_numeric)).count(), 4);
    let out = Command::new(BIN).args(["journal", "--journal", journal, "show", "nope"]).output();
    assert_eq!(out.unwrap().status.code(), Some(1));
    let out = Command::new(BIN).args(["journal", "--journal", "/nonexistent/j.jsonl"]).output();
    assert_eq!(out.unwrap().status.code(), Some(2));
}
