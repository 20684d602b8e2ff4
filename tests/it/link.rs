//! The link to the sonde end to end: the daemon and the simulator as child processes, the
//! simulator's faults making the link fail. A silence abort drops the link and the survey is
//! tried again, an unsupported protocol version is refused, a sonde reset mid-survey aborts the
//! attempt, an idle sonde that stops answering is found by the probe, and a simulator killed
//! mid-survey and restarted gives an aborted then an accepted survey.

use nix::sys::signal::Signal;
use northfinder::control::DaemonState;
use northfinder::control::events::LinkState;
use serde_json::Value;

use crate::common::daemon::{
    Daemon, FAST_SURVEY, Sim, TEN_X, daemon_config, queue_survey, records_of, wait_mid_survey,
};
use crate::common::wait_for;

/// A survey that hears nothing for the silence timeout has lost the link. Before the
/// fix the port stayed open, the next commands went into the silence and were lost (the
/// survey after it failed with "motor did not lock", blaming the motor), and nothing was
/// tried again: `survey --wait` got the aborted attempt.
#[test]
fn a_silence_abort_drops_the_link_reconnects_and_the_survey_is_tried_again() {
    let dir = tempfile::tempdir().unwrap();
    // Silent from 6 s of device time (inside the survey) for 40 s: 4 s of wall time, well past
    // the 1 s silence timeout, and several identify timeouts long.
    let faults = "[faults.silence]\nenabled = true\nstart_s = 6.0\nduration_s = 40.0\n";
    let sim = Sim::start_at(dir.path(), TEN_X, faults, 4);
    let mut daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let (survey_id, last) = daemon.survey_wait("into the silence");
    let log = daemon.log_text();
    // The waiting client sees the final outcome: the attempt tried again once the sonde talks.
    assert_eq!(last["status"], "accepted", "{last}\n{log}");
    let journal = daemon.journal_records();
    let records = records_of(&journal, &survey_id);
    let first = records[0];
    assert_eq!((first["attempt"].as_u64(), first["status"].as_str()), (Some(1), Some("aborted")));
    let error = first["error"].as_str().unwrap();
    assert!(error.starts_with("link lost: no "), "the cause names the silence: {error}");
    assert!(error.contains("from the sonde for 1.0 s"), "{error}");
    assert!(!error.contains("motor"), "the motor is not blamed: {error}");
    assert!(records.iter().all(|r| r["status"] != "failed"), "{records:?}");
    // Attempts numbered on; the lost one does not count against max_attempts (3).
    let numbers: Vec<u64> = records.iter().map(|r| r["attempt"].as_u64().unwrap()).collect();
    assert_eq!(numbers, (1..=records.len() as u64).collect::<Vec<_>>());
    assert_eq!(records.last().unwrap()["max_attempts"], 4, "{last}");
    // The link was dropped and identified again, within the bounded retries (2).
    assert!(records.len() <= 3, "{records:?}");
    assert!(log.contains("link to the sonde lost"), "{log}");
    assert!(log.contains("link back: trying the survey again"), "{log}");
    let status = daemon.status();
    assert!(status.connected && status.counters.reconnects >= 1, "{status:?}");
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0));
}

/// A sonde speaking a protocol version this daemon does not know is refused, with a
/// log line and the reason in `status`, and never surveyed. Before the fix it was identified
/// and the survey ran (and was accepted).
#[test]
fn a_sonde_with_an_unsupported_protocol_version_is_refused_and_never_surveyed() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "[identity]\nprotocol_version = 2\n", 7);
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let survey_id = queue_survey(&daemon, "must not run");
    let status = wait_for("the refusal in status", || {
        let status = daemon.status();
        status
            .link
            .reason
            .as_deref()
            .is_some_and(|r| r.contains("protocol version 2"))
            .then_some(status)
    });
    let reason = status.link.reason.as_deref().unwrap();
    assert!(reason.contains("this daemon speaks version 1"), "{reason}");
    assert_eq!(status.link.state, LinkState::Down);
    assert!(!status.connected && status.device.is_none(), "{status:?}");
    assert_eq!(status.state, DaemonState::Connecting);
    // The daemon keeps trying (a swapped sonde is picked up) and refuses each time.
    wait_for("a second refusal", || {
        (daemon.log_text().matches("sonde refused").count() >= 2).then_some(())
    });
    let status = daemon.status();
    assert_eq!((status.queued, status.survey_id), (1, None), "never surveyed");
    assert!(records_of(&daemon.journal_records(), &survey_id).is_empty());
    let log = daemon.log_text();
    let line = log.lines().find(|l| l.contains("sonde refused")).unwrap();
    assert!(line.contains("ERROR") && line.contains("protocol version 2"), "{line}");
    assert!(!log.contains("sonde identified"), "{log}");
}

/// An identity nobody asked for mid-survey is a sonde reset. The attempt is void
/// (journaled `aborted`, cause "sonde reset"), the sonde identified again, and the next
/// record carries its new identity. Before the fix the identity was ignored: the attempt
/// ended on silence (the reset stopped the stream) and every record kept the old firmware.
#[test]
fn a_sonde_reset_mid_survey_aborts_the_attempt_and_the_next_carries_the_new_identity() {
    let dir = tempfile::tempdir().unwrap();
    // The third index command (index 2 of the first attempt) resets it, with new firmware.
    let faults = "[faults.reset]\nenabled = true\nafter_index_commands = 2\nfirmware = \"9.9.9\"\n";
    let sim = Sim::start(dir.path(), faults, 8);
    let mut daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    // `start` returns once the socket answers; the identification may still be on the line
    // (a loaded machine), so wait for it rather than race it.
    let before = wait_for("the sonde identified", || daemon.status().device.map(|d| d.firmware));
    assert_eq!(before, env!("CARGO_PKG_VERSION"));
    let (survey_id, last) = daemon.survey_wait("through a reset");
    let journal = daemon.journal_records();
    let records = records_of(&journal, &survey_id);
    let firmware = |r: &Value| r["device"]["firmware"].as_str().map(str::to_owned);
    let first = records[0];
    assert_eq!(first["status"], "aborted", "{first}");
    let error = first["error"].as_str().unwrap();
    assert!(error.contains("sonde reset"), "{error}");
    assert_eq!(first["positions"].as_array().unwrap().len(), 2, "reset at the third index");
    assert_eq!(firmware(first).as_deref(), Some(env!("CARGO_PKG_VERSION")), "{first}");
    assert_eq!(last["status"], "accepted", "{last}\n{}", daemon.log_text());
    assert_eq!(last["attempt"], 2);
    assert_eq!(firmware(&last).as_deref(), Some("9.9.9"), "{last}");
    assert_eq!(daemon.status().device.map(|d| d.firmware).as_deref(), Some("9.9.9"));
    assert!(daemon.log_text().contains("sonde reset: identifying it again"));
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0));
}

/// The idle-link probe: between surveys a sonde that stops answering is found by the status
/// poll (before the fix only the next survey found it), shown in `status` as down with since
/// when and why, logged at warn, and reconnected once it answers again.
#[test]
fn an_idle_sonde_that_stops_answering_is_found_by_the_probe_and_reconnected() {
    let dir = tempfile::tempdir().unwrap();
    // Silent from 20 s to 60 s of device time: 2 s to 6 s of wall time after the start.
    let faults = "[faults.silence]\nenabled = true\nstart_s = 20.0\nduration_s = 40.0\n";
    let sim = Sim::start_at(dir.path(), TEN_X, faults, 9);
    let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY)
        .replace("reply_timeout_s = 1.0\n", "reply_timeout_s = 1.0\nidle_probe_interval_s = 0.5\n");
    let daemon = Daemon::start(dir.path(), &config);
    wait_for("the sonde identified", || daemon.status().connected.then_some(()));
    let up_since = daemon.status().link.since_utc;
    let status = wait_for("the probe to find the silent link", || {
        let status = daemon.status();
        (!status.connected).then_some(status)
    });
    assert_eq!(status.link.state, LinkState::Down);
    let reason = status.link.reason.as_deref().unwrap_or_default();
    assert!(reason.contains("did not answer a status poll within 1.0 s"), "{status:?}");
    let utc = |text: &str| {
        let format = time::format_description::well_known::Rfc3339;
        time::OffsetDateTime::parse(text, &format).unwrap()
    };
    assert!(utc(&status.link.since_utc) > utc(&up_since), "{status:?} vs {up_since}");
    let log = daemon.log_text();
    let line = log.lines().find(|l| l.contains("link to the sonde lost")).unwrap_or_default();
    assert!(line.contains("WARN") && line.contains("status poll"), "{log}");
    assert_eq!(daemon.journal_records().len(), 0, "found without a survey");
    // Once the sonde talks again the daemon reconnects by itself.
    wait_for("the reconnect", || daemon.status().connected.then_some(()));
    let status = daemon.status();
    assert!(status.counters.reconnects >= 1 && status.link.reason.is_none(), "{status:?}");
}

#[test]
fn simulator_killed_mid_survey_and_restarted_gives_aborted_then_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let mut sim = Sim::start_at(dir.path(), TEN_X, "", 3);
    let mut daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
    let pid = daemon.pid();
    let survey_id = queue_survey(&daemon, "pulled cable");
    assert_eq!(wait_mid_survey(&daemon), survey_id);
    sim.kill();
    let journal = wait_for("the interrupted survey's record", || {
        let journal = daemon.journal_records();
        (!records_of(&journal, &survey_id).is_empty()).then_some(journal)
    });
    // Its last attempt (an earlier one may have been rejected on S) is the aborted one.
    let aborted = *records_of(&journal, &survey_id).last().unwrap();
    assert_eq!(aborted["status"], "aborted", "{aborted}");
    assert!(aborted["error"].is_string());
    let status = daemon.status();
    assert!(!status.connected, "{status:?}");
    // While the sonde is away, the daemon waits with backoff instead of spinning.
    assert!(daemon.alive());
    sim.restart();
    wait_for("the daemon to reconnect", || daemon.status().connected.then_some(()));
    let (_, record) = daemon.survey_wait("after re-plug");
    assert_eq!(record["status"], "accepted", "{record}\n{}", daemon.log_text());
    assert_eq!(daemon.pid(), pid, "no restart of the daemon");
    assert!(daemon.alive());
    assert!(daemon.status().counters.reconnects >= 1);
    daemon.signal(Signal::SIGTERM);
    assert_eq!(daemon.wait_exit(), Some(0));
}
