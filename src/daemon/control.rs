//! Answering control requests: queue a survey (or refuse when the queue is full), report the
//! status and the last record, cancel.

use tokio::time::Instant;
use tracing::{debug, info, warn};

use super::ControlEnvelope;
use super::hole_run::RunStamp;
use super::jobs::{MAX_QUEUED_SURVEYS, Trigger};
use super::link_monitor::LinkPhase;
use super::reload::Reloaded;
use super::service::Service;
use crate::control::events::LinkState;
use crate::control::{
    DaemonState, LinkStatus, OpenRunStatus, Reply, ReplyBody, Request, ResultSummary, StatusReport,
};
use crate::sequencer::Phase;

impl Service {
    /// Answers one request (a `survey --wait` is answered when the survey ends).
    pub(super) async fn on_control(&mut self, envelope: ControlEnvelope) {
        let ControlEnvelope { request, reply } = envelope;
        debug!(command = request.command_name(), "control request");
        match request {
            Request::Survey(_) if self.jobs.len() >= MAX_QUEUED_SURVEYS => {
                // Many clients are welcome, an unbounded backlog is not: a script stuck in a
                // loop must not queue a week of surveys or grow the daemon without limit.
                warn!(queued = self.jobs.len(), "survey refused: the queue is full");
                let text = format!(
                    "survey queue full: {} surveys are already queued; wait for them or `cancel`",
                    self.jobs.len()
                );
                let _ = reply.send(Reply::error(crate::control::ErrorCode::QueueFull, text));
            }
            Request::Survey(survey) => {
                let pending = self.pending_station_depths();
                let station = match self.sink.holes().check_station(
                    survey.depth_m,
                    survey.repeat,
                    &pending,
                    self.settings.same_depth_m,
                ) {
                    Ok(station) => station,
                    Err(refusal) => {
                        warn!("station refused: {refusal}");
                        let _ = reply.send(Reply::error(refusal.code(), refusal.to_string()));
                        return;
                    }
                };
                let wait = survey.wait;
                let ahead = self.jobs.len() + usize::from(self.running.is_some());
                let id = self.jobs.push(survey, Trigger::Control);
                info!(survey_id = %id, ahead, "survey requested over the control socket");
                if let Some(job) = self.jobs.back_mut() {
                    job.station = station;
                }
                if wait {
                    if let Some(job) = self.jobs.back_mut() {
                        job.waiters.push(reply);
                    }
                } else {
                    let _ = reply.send(Reply::Ok(ReplyBody::Queued { survey_id: id, ahead }));
                }
            }
            Request::RecordStatic(_) if self.jobs.len() >= MAX_QUEUED_SURVEYS => {
                let text = format!("queue full: {} surveys are already queued", self.jobs.len());
                let _ = reply.send(Reply::error(crate::control::ErrorCode::QueueFull, text));
            }
            Request::RecordStatic(recording) => {
                let wait = recording.wait;
                let ahead = self.jobs.len() + usize::from(self.running.is_some());
                let (position, duration_s) = (recording.position, recording.duration_s);
                let id = self.jobs.push_static(recording);
                info!(survey_id = %id, ahead, position, duration_s, "static recording requested");
                if wait {
                    if let Some(job) = self.jobs.back_mut() {
                        job.waiters.push(reply);
                    }
                } else {
                    let _ = reply.send(Reply::Ok(ReplyBody::Queued { survey_id: id, ahead }));
                }
            }
            Request::Status => {
                let _ = reply.send(Reply::Ok(ReplyBody::Status(Box::new(self.status()))));
            }
            Request::Last => {
                let record = self.sink.last_record().cloned().map(Box::new);
                let _ = reply.send(Reply::Ok(ReplyBody::Last { record }));
            }
            Request::Cancel => {
                let mut ids = Vec::new();
                if let Some(running) = &mut self.running {
                    ids.push(running.job.id.clone());
                    let at = Instant::now().duration_since(self.origin);
                    running.survey.abort("cancelled by the operator", at);
                }
                let dropped: Vec<_> = self.jobs.drain().collect();
                for job in dropped {
                    let text = format!("survey {} cancelled before it started", job.id);
                    self.publish_not_started(&job.id, &text);
                    for waiter in job.waiters {
                        let _ = waiter
                            .send(Reply::error(crate::control::ErrorCode::Cancelled, text.clone()));
                    }
                    ids.push(job.id);
                }
                info!(survey_ids = ?ids, "cancel requested");
                let _ = reply.send(Reply::Ok(ReplyBody::Cancelled { survey_ids: ids }));
                let commands = self.drain_survey();
                self.send_all(commands).await;
            }
            Request::Reload => {
                let answer = match self.reload("control reload") {
                    Reloaded::Taken { config_digest, deferred } => {
                        Reply::Ok(ReplyBody::Reloaded { config_digest, deferred })
                    }
                    Reloaded::NoConfigFile => Reply::error(
                        crate::control::ErrorCode::NoConfigFile,
                        "no config file to reload: the daemon was started without --config",
                    ),
                    Reloaded::Refused(err) => Reply::Refused {
                        error: format!("new configuration refused, the old one stays: {err}"),
                        refusal: err.refusal(),
                    },
                };
                let _ = reply.send(answer);
            }
            Request::RunStart(start) => {
                let time_utc = crate::journal::format_utc(time::OffsetDateTime::now_utc());
                let answer = match self.sink.holes().start(&start, &self.run_stamp(&time_utc)) {
                    Err(refusal) => Reply::error(refusal.code(), refusal.to_string()),
                    Ok(record) => self.journal_run(&record),
                };
                let _ = reply.send(answer);
            }
            Request::RunEnd => {
                let pending = self.pending_station_depths().len();
                let time_utc = crate::journal::format_utc(time::OffsetDateTime::now_utc());
                let answer = match self.sink.holes().end(pending, &self.run_stamp(&time_utc)) {
                    Err(refusal) => Reply::error(refusal.code(), refusal.to_string()),
                    Ok(record) => self.journal_run(&record),
                };
                let _ = reply.send(answer);
            }
            // The server serves `watch` itself; one reaching the loop is answered, not lost.
            Request::Watch => {
                let text = "watch is served by the control socket itself";
                let _ = reply.send(Reply::error(crate::control::ErrorCode::Internal, text));
            }
        }
    }

    /// Depths of the open run's stations queued or running (they count as taken).
    fn pending_station_depths(&self) -> Vec<f64> {
        let Some(open) = self.sink.holes().open() else { return Vec::new() };
        let ours = |job: &&super::jobs::Job| {
            job.station
                .as_ref()
                .is_some_and(|s| s.hole_id == open.hole.id && s.run_id == open.run_id)
        };
        let running = self.running.as_ref().map(|r| &r.job);
        running.into_iter().chain(self.jobs.iter()).filter(ours).filter_map(|j| j.depth_m).collect()
    }

    fn run_stamp<'a>(&'a self, time_utc: &'a str) -> RunStamp<'a> {
        RunStamp {
            time_utc,
            config_digest: &self.settings.config_digest,
            calibration_digest: &self.settings.calibration_digest,
            device: self.connection.identity(),
            qc: Some(&self.settings.qc),
        }
    }

    /// Journals a run record (once durable, the sink takes it into the book).
    fn journal_run(&mut self, record: &crate::journal::RunRecord) -> Reply {
        match self.sink.append_run(record) {
            Ok(_) => {
                info!(
                    hole_id = %record.hole_id,
                    run_id = %record.run_id,
                    event = ?record.run_event,
                    "run journaled"
                );
                Reply::Ok(ReplyBody::Run { record: Box::new(record.clone()) })
            }
            Err(text) => Reply::error(crate::control::ErrorCode::JournalWrite, text),
        }
    }

    /// Tells watchers that a queued survey ended without starting (cancel, shutdown).
    pub(super) fn publish_not_started(&self, survey_id: &str, why: &str) {
        self.events.publish(&crate::control::Event::SurveyEnded {
            survey_id: survey_id.to_owned(),
            status: crate::journal::Status::Aborted,
            attempts: 0,
            error: Some(why.to_owned()),
        });
    }

    fn link_status(&self) -> LinkStatus {
        let (phase, since) = self.link_phase();
        let ago = self.at().saturating_sub(since);
        let since_utc = time::OffsetDateTime::now_utc()
            - time::Duration::try_from(ago).unwrap_or(time::Duration::ZERO);
        LinkStatus {
            state: if phase == LinkPhase::Up { LinkState::Up } else { LinkState::Down },
            since_utc: crate::journal::format_utc(since_utc),
            reason: self.connection.monitor.reason().map(str::to_owned),
        }
    }

    fn status(&self) -> StatusReport {
        let phase = self.running.as_ref().map_or(Phase::Idle, |r| r.survey.sequencer().phase());
        let (board_position, board_locked) = match phase {
            Phase::Idle => (None, false),
            Phase::Moving { index, .. } => (Some(index), false),
            Phase::Settling { index, .. } | Phase::Dwelling { index, .. } => (Some(index), true),
        };
        let state = if self.stopping {
            DaemonState::Stopping
        } else if self.running.as_ref().is_some_and(|r| !r.survey.awaiting_link()) {
            DaemonState::Surveying
        } else if self.connection.is_up() {
            DaemonState::Idle
        } else {
            DaemonState::Connecting
        };
        StatusReport {
            state,
            survey_id: self.running.as_ref().map(|r| r.job.id.clone()),
            queued: self.jobs.len(),
            board_position,
            board_locked,
            connected: self.connection.is_up(),
            link: self.link_status(),
            device_path: self.settings.port.path.display().to_string(),
            device: self.connection.identity().cloned(),
            counters: self.counters,
            journal: self.sink.health().clone(),
            last_result: self.sink.last_record().map(ResultSummary::from_record),
            uptime_s: self.origin.elapsed().as_secs_f64(),
            static_recording: self
                .running
                .as_ref()
                .and_then(|r| r.static_recording.as_ref())
                .map(|recording| recording.progress.clone()),
            open_run: self.sink.holes().open().map(|open| OpenRunStatus {
                hole_id: open.hole.id.clone(),
                run_id: open.run_id.clone(),
                direction: open.direction,
                stations: open.depths_m.len(),
                last_depth_m: open.depths_m.last().copied(),
            }),
        }
    }
}
