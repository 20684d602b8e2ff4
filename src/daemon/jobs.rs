//! The survey queue and what fills it: `--once`, the start and interval triggers, SIGUSR1 and
//! control requests, each job with its survey id and the clients waiting for its end.

use std::collections::VecDeque;
use std::fmt;
use std::time::Duration;

use serde::Serialize;
use tokio::sync::oneshot;
use tokio::time::Instant;

use crate::control::{Reply, StaticRequest, SurveyRequest};

/// Surveys that may wait in the queue behind the running one; more are refused.
pub const MAX_QUEUED_SURVEYS: usize = 16;

/// What asked for a survey (logged with `survey started`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Trigger {
    /// `run --once`.
    Once,
    /// `trigger.at_start`.
    Start,
    /// `trigger.interval_s`.
    Interval,
    /// SIGUSR1 (`trigger.on_sigusr1`).
    Sigusr1,
    /// A `survey` request on the control socket.
    Control,
}

impl Trigger {
    /// The name logged, as serde spells it.
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Trigger::Once => "once",
            Trigger::Start => "start",
            Trigger::Interval => "interval",
            Trigger::Sigusr1 => "sigusr1",
            Trigger::Control => "control",
        }
    }
}

impl fmt::Display for Trigger {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One requested survey.
pub(super) struct Job {
    pub(super) id: String,
    pub(super) trigger: Trigger,
    pub(super) label: Option<String>,
    pub(super) depth_m: Option<f64>,
    /// This station's target heading sigma (`ctl survey --target-sigma-heading-deg`), over the
    /// config's.
    pub(super) target_sigma_heading_deg: Option<f64>,
    /// `survey --wait` clients, answered with the final record.
    pub(super) waiters: Vec<oneshot::Sender<Reply>>,
    /// A static recording (`record_static`) instead of a survey.
    pub(super) static_recording: Option<StaticRequest>,
    /// The station's place in the open run, checked when it was queued.
    pub(super) station: Option<crate::journal::StationRun>,
}

/// Surveys waiting to start, the survey id counter and the interval trigger's next time.
pub(super) struct JobQueue {
    jobs: VecDeque<Job>,
    serial: u64,
    next_interval: Option<Instant>,
}

impl JobQueue {
    /// Empty, with the first interval trigger one `interval` after `now`; survey ids count on
    /// from `last_serial` (the journal's newest), so they stay unique across restarts.
    pub(super) fn new(interval: Option<Duration>, now: Instant, last_serial: u64) -> Self {
        Self {
            jobs: VecDeque::new(),
            serial: last_serial,
            next_interval: interval.map(|every| now + every),
        }
    }

    /// Queues a survey; returns its id.
    pub(super) fn push(&mut self, request: SurveyRequest, trigger: Trigger) -> String {
        let id = self.new_survey_id();
        self.jobs.push_back(Job {
            id: id.clone(),
            trigger,
            label: request.label,
            depth_m: request.depth_m,
            target_sigma_heading_deg: request.target_sigma_heading_deg,
            waiters: Vec::new(),
            static_recording: None,
            station: None,
        });
        id
    }

    /// Queues a static recording (it takes a survey id and waits in line like a survey).
    pub(super) fn push_static(&mut self, request: StaticRequest) -> String {
        let id = self.new_survey_id();
        self.jobs.push_back(Job {
            id: id.clone(),
            trigger: Trigger::Control,
            label: None,
            depth_m: None,
            target_sigma_heading_deg: None,
            waiters: Vec::new(),
            static_recording: Some(request),
            station: None,
        });
        id
    }

    fn new_survey_id(&mut self) -> String {
        self.serial += 1;
        let stamp = time::OffsetDateTime::now_utc();
        let format =
            time::macros::format_description!("[year][month][day]T[hour][minute][second]Z");
        let stamp = stamp.format(&format).unwrap_or_else(|_| "unknown".into());
        format!("{stamp}-{:04}", self.serial)
    }

    pub(super) fn len(&self) -> usize {
        self.jobs.len()
    }

    pub(super) fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }

    pub(super) fn pop_front(&mut self) -> Option<Job> {
        self.jobs.pop_front()
    }

    /// The job queued last (a `survey --wait` client waits on it).
    pub(super) fn back_mut(&mut self) -> Option<&mut Job> {
        self.jobs.back_mut()
    }

    /// The queued jobs, first to last.
    pub(super) fn iter(&self) -> impl Iterator<Item = &Job> {
        self.jobs.iter()
    }

    /// Takes every queued job out.
    pub(super) fn drain(&mut self) -> std::collections::vec_deque::Drain<'_, Job> {
        self.jobs.drain(..)
    }

    /// When the interval trigger fires next, if it is on.
    pub(super) fn next_interval(&self) -> Option<Instant> {
        self.next_interval
    }

    /// Whether the interval trigger is due at `now`; if so the next one is set `every` later.
    pub(super) fn interval_due(&mut self, now: Instant, every: Duration) -> bool {
        match self.next_interval {
            Some(t) if now >= t => {
                self.next_interval = Some(now + every);
                true
            }
            _ => false,
        }
    }

    /// A new interval (reload): the next trigger one `interval` from now.
    pub(super) fn set_interval(&mut self, interval: Option<Duration>) {
        self.next_interval = interval.map(|every| Instant::now() + every);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trigger_names_are_serdes() {
        for trigger in
            [Trigger::Once, Trigger::Start, Trigger::Interval, Trigger::Sigusr1, Trigger::Control]
        {
            let json = serde_json::to_value(trigger).unwrap();
            assert_eq!(json.as_str(), Some(trigger.as_str()));
            assert_eq!(trigger.to_string(), trigger.as_str());
        }
    }
}
