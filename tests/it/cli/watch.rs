//! What the operator watches: `watch` streams every step of a survey and agrees with the journal,
//! and the live `ctl survey --wait` on a real terminal (tmux) shows progress and a summary.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use northfinder::control::client;
use northfinder::control::events::{Event, PositionPhase};
use northfinder::journal::Status;
use serde_json::Value;

use crate::common::daemon::{
    Daemon, FAST_SURVEY, Sim, TEN_X, daemon_config, events_until_end, queue_survey,
};
use crate::common::{BIN, HANG_S, wait_for};

#[test]
fn watch_streams_every_step_of_a_survey_and_agrees_with_the_journal() {
    let dir = tempfile::tempdir().unwrap();
    // Paced at 10×: at full speed a survey's ~350 events come within milliseconds, and a test
    // thread on a loaded machine can fall the hub's 256 events behind and lose some (the
    // daemon is right to drop them for a slow watcher; this test is about their order).
    let sim = Sim::start_at(dir.path(), TEN_X, "", 11);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let mut watch = client::watch(&daemon.socket, Some(Duration::from_secs(HANG_S))).unwrap();
    // A second subscriber through the binary, into a pipe: JSON lines.
    let mut piped = Command::new(BIN)
        .args(["ctl", "--socket"])
        .arg(&daemon.socket)
        .arg("watch")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut piped_lines = BufReader::new(piped.stdout.take().unwrap()).lines();
    // `ctl watch` subscribes before it prints anything; give it a moment to connect, checked
    // below: it must see the survey's start.
    std::thread::sleep(Duration::from_millis(300));
    let id = queue_survey(&daemon, "stand 12");
    let events = events_until_end(&mut watch, &id);

    let Event::SurveyStarted { trigger, label, positions, dwell_s, settle_s, .. } = &events[0]
    else {
        panic!("first event {:?}", events[0])
    };
    assert_eq!((trigger.as_str(), label.as_deref(), *positions), ("control", Some("stand 12"), 4));
    assert_eq!((*settle_s, *dwell_s), (1.0, 2.0));
    assert!(matches!(events[1], Event::AttemptStarted { attempt: 1, max_attempts: 3, .. }));
    // Every position goes moving → settling → dwelling, in order, then is done.
    for position in 1..=4usize {
        let phases: Vec<PositionPhase> = events
            .iter()
            .filter_map(|e| match e {
                Event::Position { position: p, phase, .. } if *p == position => Some(*phase),
                _ => None,
            })
            .collect();
        let first = |phase| phases.iter().position(|p| *p == phase).unwrap();
        assert!(
            first(PositionPhase::Moving) < first(PositionPhase::Settling)
                && first(PositionPhase::Settling) < first(PositionPhase::Dwelling),
            "position {position}: {phases:?}"
        );
    }
    for event in &events {
        if let Event::Position {
            phase: PositionPhase::Dwelling,
            elapsed_s,
            total_s,
            remaining_s,
            ..
        } = event
        {
            assert_eq!(*total_s, 2.0);
            assert!((0.0..=2.0).contains(elapsed_s), "{event:?}");
            assert!((elapsed_s + remaining_s - total_s).abs() < 1e-9, "{event:?}");
        }
    }
    // The record is the truth the events must agree with.
    let journal = daemon.journal_records();
    let record = journal.iter().rfind(|r| r["survey_id"] == id.as_str()).unwrap();
    let done: Vec<&Event> =
        events.iter().filter(|e| matches!(e, Event::PositionDone { .. })).collect();
    assert_eq!(done.len(), 4);
    for (event, stored) in done.iter().zip(record["positions"].as_array().unwrap()) {
        let Event::PositionDone { samples, gyro_mean_rad_s, stillness_ratio, .. } = event else {
            unreachable!()
        };
        assert_eq!(Some(*samples), stored["samples"].as_u64());
        assert_eq!(Some(*gyro_mean_rad_s), stored["gyro_mean_rad_s"].as_f64());
        // Passed the stillness check: the scatter is within the configured factor (3 by
        // default) of a still sonde's.
        assert!(*stillness_ratio > 0.0 && *stillness_ratio <= 3.0, "{stillness_ratio}");
    }
    let Some(Event::Solution { azimuth_deg, inclination_deg, s, s_threshold, accepted, .. }) =
        events.iter().find(|e| matches!(e, Event::Solution { .. }))
    else {
        panic!("no solution event: {events:?}")
    };
    assert_eq!(Some(*azimuth_deg), record["azimuth_deg"].as_f64());
    assert_eq!(Some(*inclination_deg), record["inclination_deg"].as_f64());
    assert_eq!(
        (Some(*s), Some(*s_threshold)),
        (record["s"].as_f64(), record["s_threshold"].as_f64())
    );
    assert!(*accepted);
    assert!(matches!(
        events.last(),
        Some(Event::SurveyEnded { status: Status::Accepted, attempts: 1, .. })
    ));

    // The piped `ctl watch` printed the same events as JSON lines.
    let mut seen_start = false;
    for line in piped_lines.by_ref() {
        let value: Value = serde_json::from_str(&line.unwrap()).unwrap();
        if value["survey_id"] != id.as_str() {
            continue;
        }
        seen_start |= value["event"] == "survey_started";
        if value["event"] == "survey_ended" {
            assert_eq!(value["status"], "accepted");
            break;
        }
    }
    assert!(seen_start, "ctl watch missed the survey's start");
    let _ = piped.kill();
    let _ = piped.wait();
}

/// Runs `tmux` with `args`; its stdout.
fn tmux(socket: &Path, args: &[&str]) -> String {
    let out = Command::new("tmux").arg("-S").arg(socket).args(args).output().unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A station surveyed on a real terminal (tmux): `run start`, `survey --wait` (progress of
/// each position and of the whole station, then a summary led by the hole's angles, with the
/// hole, run and depth), `last`, `status` (socket from $NORTHFINDER_SOCKET), `run end` (socket
/// from `--config`) and `cancel` print human lines; Ctrl-C during a `survey --wait` says the
/// survey goes on, and it does.
#[test]
fn ctl_on_a_terminal_shows_live_progress_a_hole_summary_and_human_replies() {
    if Command::new("tmux").arg("-V").output().is_err() {
        eprintln!("skipped: tmux is not installed (.ci/run installs it with apt-get)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // Device time at 2× real time: a survey of ~8 s, long enough to be seen in progress.
    let sim = Sim::start_at(dir.path(), "2.0", "", 15);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let hole_file = dir.path().join("hole.toml");
    std::fs::write(&hole_file, "id = \"H-1\"\n").unwrap();
    let tmux_socket = dir.path().join("tmux.sock");
    let (s, config) = (daemon.socket.display(), daemon.config.display());
    let command = format!(
        "{BIN} ctl --socket {s} run start --hole H-1 --hole-file {}; \
         {BIN} ctl --socket {s} survey --wait --label 'stand 12' --depth-m 1234.5; echo EXIT=$?; \
         {BIN} ctl --socket {s} last; echo LAST=$?; \
         NORTHFINDER_SOCKET={s} {BIN} ctl status; echo STATUS=$?; \
         {BIN} ctl --config {config} run end; echo END=$?; \
         {BIN} ctl --socket {s} cancel; echo DONE=$?; sleep 60",
        hole_file.display()
    );
    tmux(&tmux_socket, &["new-session", "-d", "-x", "200", "-y", "50", "-s", "nf", &command]);
    let capture = |target: &str| {
        tmux(&tmux_socket, &["capture-pane", "-p", "-J", "-S", "-300", "-t", target])
    };
    let during = wait_for("progress on the terminal", || {
        let screen = capture("nf");
        (screen.contains("dwelling") && screen.contains("s left")).then_some(screen)
    });
    let after = wait_for("the summary", || {
        let screen = capture("nf");
        screen.contains("DONE=").then_some(screen)
    });
    std::fs::write(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("target/ctl-survey-wait.txt"),
        format!("--- during ---\n{during}\n--- after ---\n{after}"),
    )
    .unwrap();
    assert!(during.contains("attempt 1 of 3"), "{during}");
    assert!(during.contains("[#") || during.contains("[."), "no progress bar: {during}");
    assert!(during.contains("| station "), "no station progress: {during}");
    let journal = daemon.journal_records();
    let record = journal.iter().rfind(|r| r["survey_id"].is_string()).unwrap();
    let id = record["survey_id"].as_str().unwrap();
    assert!(after.contains("run 1 of hole H-1 started (in-run)"), "{after}");
    assert!(
        after.contains(&format!(
            "survey {id} started (control, label \"stand 12\", hole H-1, run 1, depth 1234.5 m)"
        )),
        "{after}"
    );
    for position in 1..=4 {
        assert!(
            after.contains(&format!("position {position} of 4 (index {}) done", position - 1)),
            "{after}"
        );
    }
    // The summary (and `ctl last`, which shows the same) leads with the hole's angles: the
    // record's tool angles turned by the up-hole rule (the default mounting), computed here.
    let tool = |k: &str| record[k].as_f64().unwrap();
    let hole_i = format!("{:.3}°", tool("inclination_deg"));
    let hole_a = format!("{:.3}°", (tool("azimuth_deg") + 180.0).rem_euclid(360.0));
    let dip = format!("{:.3}°", tool("inclination_deg") - 90.0);
    let sigma = format!("{:.3}°", record["sigma_azimuth_deg"].as_f64().unwrap());
    let summaries: Vec<&str> = after.split("hole (up-hole mounting)").skip(1).collect();
    assert_eq!(summaries.len(), 2, "the summary and `ctl last`: {after}");
    for summary in summaries {
        let line = |name: &str| summary.lines().find(|l| l.starts_with(name)).expect(summary);
        assert!(line("inclination").contains(&hole_i), "{summary}");
        assert!(line("azimuth").contains(&hole_a) && line("azimuth").contains(&sigma), "{summary}");
        assert!(line("dip").contains(&dip), "{summary}");
        assert!(line("tool axis (the sonde's +z, not the hole)").contains("azimuth"), "{summary}");
    }
    assert!(after.contains("station: hole H-1, run 1, depth 1234.5 m"), "{after}");
    assert!(after.contains(&format!("survey {id}: ACCEPTED after 1 attempt(s)")), "{after}");
    assert!(after.contains("EXIT=0") && after.contains("LAST=0"), "{after}");
    assert!(
        after.contains("daemon: idle")
            && after.contains("open run: hole H-1, run 1 (in), 1 station(s)"),
        "{after}"
    );
    assert!(after.contains("STATUS=0"), "$NORTHFINDER_SOCKET: {after}");
    assert!(
        after.contains("run 1 of hole H-1 ended") && after.contains("1 accepted station(s)"),
        "{after}"
    );
    assert!(after.contains("END=0"), "--config: {after}");
    assert!(after.contains("nothing to cancel") && after.contains("DONE=0"), "{after}");
    assert!(!after.contains("\"reply\""), "JSON on a terminal: {after}");
    let _ = tmux(&tmux_socket, &["kill-session", "-t", "nf"]);

    // Ctrl-C while following: the survey goes on in the daemon, and the terminal says so.
    let command = format!("{BIN} ctl --socket {s} survey --wait; echo EXIT=$?; sleep 60");
    tmux(&tmux_socket, &["new-session", "-d", "-x", "200", "-y", "50", "-s", "cc", &command]);
    wait_for("a dwell", || capture("cc").contains("dwelling").then_some(()));
    let _ = tmux(&tmux_socket, &["send-keys", "-t", "cc", "C-c"]);
    let screen = wait_for("the interrupt", || {
        let screen = capture("cc");
        screen.contains("EXIT=").then_some(screen)
    });
    let _ = tmux(&tmux_socket, &["kill-server"]);
    assert!(screen.contains("goes on in the daemon"), "{screen}");
    assert!(
        screen.contains("northfinder ctl cancel` stops it") && screen.contains("EXIT=130"),
        "{screen}"
    );
    let interrupted = wait_for("the interrupted survey's record", || {
        daemon.journal_records().into_iter().rfind(|r| {
            r["survey_id"].is_string() && r["survey_id"] != id && r["status"].is_string()
        })
    });
    assert_eq!(interrupted["status"], "accepted", "{interrupted}");
}
