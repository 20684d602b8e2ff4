//! What the operator sees: progress events over `watch`, `ctl watch`, `ctl reload`, the live
//! `ctl survey --wait` on a real terminal (tmux), `northfinder journal`, and refusals that say
//! what to do. Judged against the journal the daemon wrote (the record is the truth the
//! events and tables must agree with) and against the simulator.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use northfinder::control::client;
use northfinder::control::events::{Event, PositionPhase};
use northfinder::journal::Status;
use serde_json::Value;

use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, ctl, daemon_config, queue_survey};
use crate::common::{BIN, HANG_S, wait_for};

/// Events of `survey_id` from `watch` until it ends.
fn events_until_end(watch: &mut client::Watch, survey_id: &str) -> Vec<Event> {
    let mut events = Vec::new();
    loop {
        let line = watch.next_line().unwrap().expect("the daemon closed the stream");
        let Some(event) = line.event else { panic!("unknown event {}", line.raw) };
        if event.survey_id() != Some(survey_id) {
            continue;
        }
        let ended = matches!(event, Event::SurveyEnded { .. });
        events.push(event);
        if ended {
            return events;
        }
    }
}

#[test]
fn watch_streams_every_step_of_a_survey_and_agrees_with_the_journal() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 11);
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

#[test]
fn a_queued_survey_cancelled_before_it_starts_ends_for_its_watchers() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start_at(dir.path(), "1.0", "", 12);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let mut watch = client::watch(&daemon.socket, Some(Duration::from_secs(HANG_S))).unwrap();
    let _running = queue_survey(&daemon, "first");
    let queued = queue_survey(&daemon, "second");
    assert!(ctl(&daemon.socket, &["cancel"]).status.success());
    let events = events_until_end(&mut watch, &queued);
    assert_eq!(events.len(), 1, "{events:?}");
    let Event::SurveyEnded { status, attempts, error, .. } = &events[0] else { unreachable!() };
    assert_eq!((*status, *attempts), (Status::Aborted, 0));
    assert!(error.as_deref().unwrap().contains("cancelled before it started"));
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
    let azimuth = format!("{:.3}", first["azimuth_deg"].as_f64().unwrap());
    assert!(lines[1].contains(&first_id) && lines[1].contains(&azimuth), "{table}");
    assert!(lines[1].contains("stand 12") && lines[1].contains("accepted"));
    // --label, --last, --status, time bounds.
    let only = run(&["list", "--label", "STAND 13"]);
    assert!(only.contains(&second_id) && !only.contains(&first_id), "{only}");
    let last = run(&["--last", "1"]);
    assert!(last.contains(&second_id) && !last.contains(&first_id), "{last}");
    assert_eq!(run(&["--status", "rejected"]), "");
    assert_eq!(run(&["--until", "2000-01-01T00:00:00Z"]), "");
    assert_eq!(run(&["--hole", "H-1"]), "", "no record carries a hole_id yet");
    // --json prints the records exactly as stored.
    let json = run(&["--json", "--last", "1"]);
    let stored: Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!(stored["survey_id"], second_id.as_str());
    // show: the survey in full.
    let shown = run(&["show", &first_id]);
    assert!(shown.contains(&format!("survey {first_id} attempt 1 of 3: ACCEPTED")), "{shown}");
    assert!(shown.contains("azimuth") && shown.contains(&azimuth) && shown.contains("S = "));
    assert_eq!(shown.lines().filter(|l| l.trim_start().starts_with(char::is_numeric)).count(), 4);
    let out = Command::new(BIN).args(["journal", "--journal", journal, "show", "nope"]).output();
    assert_eq!(out.unwrap().status.code(), Some(1));
    let out = Command::new(BIN).args(["journal", "--journal", "/nonexistent/j.jsonl"]).output();
    assert_eq!(out.unwrap().status.code(), Some(2));
}

/// Runs `tmux` with `args`; its stdout.
fn tmux(socket: &Path, args: &[&str]) -> String {
    let out = Command::new("tmux").arg("-S").arg(socket).args(args).output().unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn ctl_survey_wait_on_a_terminal_shows_live_progress_and_a_summary() {
    if Command::new("tmux").arg("-V").output().is_err() {
        eprintln!("skipped: tmux is not installed (.ci/run installs it with apt-get)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // Device time at 2× real time: a survey of ~8 s, long enough to be seen in progress.
    let sim = Sim::start_at(dir.path(), "2.0", "", 15);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let tmux_socket = dir.path().join("tmux.sock");
    let command = format!(
        "{BIN} ctl --socket {} survey --wait --label 'stand 12' --depth-m 1234.5; echo EXIT=$?; sleep 60",
        daemon.socket.display()
    );
    tmux(&tmux_socket, &["new-session", "-d", "-x", "160", "-y", "50", "-s", "nf", &command]);
    let capture = || tmux(&tmux_socket, &["capture-pane", "-p", "-t", "nf"]);
    let during = wait_for("progress on the terminal", || {
        let screen = capture();
        (screen.contains("dwelling") && screen.contains("s left")).then_some(screen)
    });
    let after = wait_for("the summary", || {
        let screen = capture();
        screen.contains("EXIT=").then_some(screen)
    });
    let _ = tmux(&tmux_socket, &["kill-server"]);
    std::fs::write(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("target/ctl-survey-wait.txt"),
        format!("--- during ---\n{during}\n--- after ---\n{after}"),
    )
    .unwrap();
    assert!(during.contains("attempt 1 of 3"), "{during}");
    assert!(during.contains("[#") || during.contains("[."), "no progress bar: {during}");
    let journal = daemon.journal_records();
    let record = journal.last().unwrap();
    let id = record["survey_id"].as_str().unwrap();
    assert!(
        after.contains(&format!(
            "survey {id} started (control, label \"stand 12\", depth 1234.5 m)"
        )),
        "{after}"
    );
    for position in 1..=4 {
        assert!(
            after.contains(&format!("position {position} of 4 (index {}) done", position - 1)),
            "{after}"
        );
    }
    let azimuth = format!("{:.3}°", record["azimuth_deg"].as_f64().unwrap());
    let sigma = format!("{:.3}°", record["sigma_azimuth_deg"].as_f64().unwrap());
    let summary_line = after.lines().find(|l| l.starts_with("azimuth")).expect(&after);
    assert!(summary_line.contains(&azimuth) && summary_line.contains(&sigma), "{summary_line}");
    assert!(
        after.contains("tool axis") && after.contains("inclination") && after.contains("toolface")
    );
    assert!(after.contains(&format!("survey {id}: ACCEPTED after 1 attempt(s)")), "{after}");
    assert!(after.contains("EXIT=0"), "{after}");
}

/// Whether this process may switch to the unprivileged `nobody` (it is root).
fn can_drop_to_nobody() -> bool {
    nix::unistd::geteuid().is_root() && Command::new("setpriv").arg("--version").output().is_ok()
}

fn as_nobody(args: &[&str]) -> std::process::Output {
    Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", BIN])
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn refusals_say_what_to_do_socket_group_device_and_latitude() {
    let dir = tempfile::tempdir().unwrap();
    // Missing latitude: the key to set and where.
    let no_latitude = dir.path().join("no-latitude.toml");
    std::fs::write(&no_latitude, "[site]\nheight_m = 10.0\n").unwrap();
    let out = Command::new(BIN).arg("run").arg("--config").arg(&no_latitude).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("site.latitude_deg") && stderr.contains("set it in [site]"),
        "{stderr}"
    );

    if !can_drop_to_nobody() {
        eprintln!("skipped: the permission checks need root (to run ctl as nobody) and setpriv");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    // The control socket: mode 0660, group root (the daemon's); nobody is not in it.
    let sim = Sim::start(dir.path(), "", 16);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let socket = daemon.socket.to_str().unwrap();
    let out = as_nobody(&["ctl", "--socket", socket, "status"]);
    assert_eq!(out.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Never "join group root": run as root, or give the socket the package's group.
    assert!(
        stderr.contains("the control socket belongs to group root (gid 0): run ctl as root")
            && stderr.contains("northfinder group")
            && !stderr.contains("usermod"),
        "{stderr}"
    );

    // The device: a node nobody may open. The daemon (as nobody) names the group and the rule.
    let open = dir.path().join("open");
    std::fs::create_dir(&open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
    let device = dir.path().join("ttyFAKE");
    std::fs::write(&device, "").unwrap();
    std::fs::set_permissions(&device, std::fs::Permissions::from_mode(0o600)).unwrap();
    let config = open.join("nobody.toml");
    std::fs::write(
        &config,
        format!(
            "[serial]\ndevice = \"{}\"\n[site]\nlatitude_deg = 60.5\n[journal]\npath = \"{}\"\n\
             [control]\nenabled = false\n",
            device.display(),
            open.join("journal.jsonl").display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&config, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = as_nobody(&["run", "--once", "--config", config.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("permission denied"), "{stderr}");
    assert!(stderr.contains("belongs to group root"), "{stderr}");
    assert!(stderr.contains("usermod -aG root nobody"), "{stderr}");
    assert!(stderr.contains("99-northfinder.rules"), "{stderr}");
}
