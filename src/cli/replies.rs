//! `ctl`'s replies as a few human lines, for a terminal (`status`, `last`, `run start`, `run
//! end`, `cancel`); a pipe or `--json` gets the reply JSON as always. Pure text building.

use super::live::Summary;
use crate::control::{DaemonState, StatusReport};
use crate::journal::{Record, RunEvent, RunRecord};

/// `ctl status`: what the daemon is doing, the link and sonde, the open run, the journal.
pub(crate) fn status(report: &StatusReport) -> String {
    let mut out = String::new();
    let state = match report.state {
        DaemonState::Connecting => "connecting to the sonde".to_owned(),
        DaemonState::Idle => "idle".to_owned(),
        DaemonState::Surveying => format!(
            "surveying {}{}",
            report.survey_id.as_deref().unwrap_or("?"),
            report.board_position.map_or_else(String::new, |p| format!(
                " (board at index {p}{})",
                if report.board_locked { ", locked" } else { ", moving" }
            ))
        ),
        DaemonState::Stopping => "stopping".to_owned(),
    };
    let queued =
        if report.queued > 0 { format!(", {} queued", report.queued) } else { String::new() };
    out.push_str(&format!("daemon: {state}{queued}, up {:.0} s\n", report.uptime_s));
    let sonde = match &report.device {
        Some(d) => format!("{} serial {} firmware {}", d.model, d.serial, d.firmware),
        None => "not identified".to_owned(),
    };
    let link = if report.connected {
        format!("up since {}", report.link.since_utc)
    } else {
        format!(
            "DOWN since {}: {}",
            report.link.since_utc,
            report.link.reason.as_deref().unwrap_or("not connected yet")
        )
    };
    out.push_str(&format!("sonde: {sonde} on {}, link {link}\n", report.device_path));
    match &report.open_run {
        Some(run) => out.push_str(&format!(
            "open run: hole {}, run {} ({}), {} station(s){}\n",
            run.hole_id,
            run.run_id,
            run.direction,
            run.stations,
            run.last_depth_m.map_or_else(String::new, |d| format!(", the last at {d} m"))
        )),
        None => out.push_str("open run: none (`ctl run start --hole ID` opens one)\n"),
    }
    let journal = &report.journal;
    let health = if journal.ok {
        "ok".to_owned()
    } else {
        format!("WRITE FAILING: {}", journal.last_error.as_deref().unwrap_or("unknown error"))
    };
    out.push_str(&format!(
        "journal: {} ({health}, {} record(s) written)\n",
        journal.path, journal.records_written
    ));
    if let Some(last) = &report.last_result {
        out.push_str(&format!(
            "last survey: {} {} (`ctl last` shows its station)\n",
            last.survey_id.as_deref().unwrap_or("?"),
            last.status.map_or_else(|| "without a status".to_owned(), |s| s.to_string())
        ));
    }
    out
}

/// `ctl last`: the newest record as `survey --wait`'s summary shows a survey.
pub(crate) fn last(record: Option<&Record>) -> String {
    match record {
        None => "the journal has no survey yet\n".to_owned(),
        Some(record) => format!(
            "survey {} attempt {} ({}){}",
            record.survey_id,
            record.attempt,
            record.time_utc,
            Summary::from_record(record).render()
        ),
    }
}

/// `ctl run start` / `ctl run end`: the run record, and what to do next.
pub(crate) fn run(record: &RunRecord) -> String {
    let (hole, run) = (&record.hole_id, &record.run_id);
    match record.run_event {
        RunEvent::Start => format!(
            "run {run} of hole {hole} started ({}-run) at {}\nnext: northfinder ctl survey \
             --wait --depth-m D for each station (--repeat for a repeat), then northfinder ctl \
             run end\n",
            record.direction, record.time_utc
        ),
        RunEvent::End => format!(
            "run {run} of hole {hole} ended at {}: {} accepted station(s)\nnext: northfinder \
             hole --journal JOURNAL --hole {hole} (the hole from the journal)\n",
            record.time_utc,
            record.stations.map_or_else(|| "?".to_owned(), |n| n.to_string())
        ),
    }
}

/// `ctl cancel`: what was cancelled.
pub(crate) fn cancelled(survey_ids: &[String]) -> String {
    match survey_ids {
        [] => "nothing to cancel: no survey running or queued\n".to_owned(),
        ids => format!(
            "cancelled {} survey(s): {} (one running is journaled as aborted)\n",
            ids.len(),
            ids.join(", ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancel_names_what_went_and_nothing_says_so() {
        assert_eq!(cancelled(&[]), "nothing to cancel: no survey running or queued\n");
        let text = cancelled(&["a".into(), "b".into(), "c".into()]);
        assert!(text.starts_with("cancelled 3 survey(s): a, b, c"), "{text}");
    }
}
