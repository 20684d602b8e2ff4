//! Survey ids are unique for the life of a journal whatever the crash timing: a daemon killed
//! (SIGKILL) mid-survey and restarted at once never hands the killed survey's id out again, with
//! raw recording on (no raw file of the killed survey gets a `~1` twin) and off; a journal whose
//! last 4 MiB hold no survey record continues its counter instead of starting again at 1.

use std::io::Write;

use std::time::{Duration, Instant};

use northfinder::control::DaemonState;

use crate::common::HANG_S;
use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, TEN_X, daemon_config, queue_survey};

/// The survey in progress once past its first position (the test's failure names `what` and
/// shows the daemon's log).
fn mid_survey(daemon: &Daemon, what: &str) -> String {
    let start = Instant::now();
    loop {
        let status = daemon.status();
        if status.state == DaemonState::Surveying && status.board_position.unwrap_or(0) >= 1 {
            return status.survey_id.unwrap();
        }
        let log = daemon.log_text();
        assert!(start.elapsed() < Duration::from_secs(HANG_S), "{what}: {status:?}\n{log}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The counter of a survey id (`<stamp>-<counter>`).
fn serial(survey_id: &str) -> u64 {
    survey_id.rsplit_once('-').and_then(|(_, n)| n.parse().ok()).unwrap_or_else(|| {
        panic!("no counter in survey id {survey_id:?}");
    })
}

#[test]
fn a_survey_id_is_never_reused_after_a_kill_mid_survey_raw_recording_on_or_off() {
    for raw in [true, false] {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = Sim::start_at(dir.path(), TEN_X, "", 29);
        let raw_dir = dir.path().join("raw");
        let mut config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
        if raw {
            config += &format!("\n[raw]\nenabled = true\ndirectory = \"{}\"\n", raw_dir.display());
        }
        let mut ids = Vec::new();
        for kill in 0..3 {
            let daemon = Daemon::start(dir.path(), &config);
            ids.push(queue_survey(&daemon, "killed"));
            let what = format!("raw {raw}, before kill {kill}");
            assert_eq!(mid_survey(&daemon, &what), *ids.last().unwrap());
            // SIGKILL mid-survey, nothing journaled for it; the next start follows at once, on
            // a sonde at rest (one still turning would refuse the next survey's first index).
            drop(daemon);
            sim.kill();
            sim.restart();
        }
        let daemon = Daemon::start(dir.path(), &config);
        ids.push(queue_survey(&daemon, "after the kills"));
        drop(daemon);
        let serials: Vec<u64> = ids.iter().map(|id| serial(id)).collect();
        assert!(
            serials.windows(2).all(|w| w[0] < w[1]),
            "raw {raw}: an id handed out again: {ids:?}"
        );
        if raw {
            let twins: Vec<_> = std::fs::read_dir(&raw_dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|name| name.contains('~'))
                .collect();
            assert!(twins.is_empty(), "raw files of one id twice: {twins:?}");
        }
    }
}

#[test]
fn a_journal_whose_last_4_mib_hold_no_survey_record_continues_its_counter() {
    let dir = tempfile::tempdir().unwrap();
    let journal = dir.path().join("journal.jsonl");
    let fixture = include_str!("../../fixtures/journal-v1.jsonl");
    let record = fixture.lines().next().unwrap().replace("Z-0001\"", "Z-0042\"");
    assert!(record.contains("Z-0042\""), "the fixture's first record has no id to change");
    let mut file = std::fs::File::create(&journal).unwrap();
    writeln!(file, "{record}").unwrap();
    // 5 MiB of history that holds no survey record (one over-long line the reader skips).
    file.write_all(&vec![b'x'; 5 << 20]).unwrap();
    writeln!(file).unwrap();
    drop(file);
    // No sonde is needed to be handed an id: the survey waits in the queue.
    let config = daemon_config(dir.path(), &dir.path().join("no-sonde"), FAST_SURVEY);
    let daemon = Daemon::start(dir.path(), &config);
    let id = queue_survey(&daemon, "after the history");
    assert!(serial(&id) > 42, "the counter started again: {id}");
    drop(daemon);
    // And across a restart.
    let daemon = Daemon::start(dir.path(), &config);
    let next = queue_survey(&daemon, "after a restart");
    assert!(serial(&next) > serial(&id), "{id} then {next}");
}
