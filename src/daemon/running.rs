//! The survey in progress: start the next queued job when the link is up, carry the survey's
//! outputs to the port, the logs, the raw files and the journal, and answer its waiters at the
//! end.

use tokio::time::Instant;
use tracing::{info, warn};

use super::attempts::{Output, SolveFn, Survey, Target};
use super::events;
use super::jobs::Job;
use super::progress;
use super::raw::RawRecorder;
use super::service::Service;
use super::static_recording::StaticRecording;
use crate::control::{Reply, ReplyBody};
use crate::journal::{Record, Status};
use crate::protocol::Command;
use crate::sequencer::{Action, Sequencer, static_plan};
use crate::solver::Capture;

/// A job being surveyed.
pub(super) struct Running {
    pub(super) job: Job,
    pub(super) survey: Survey,
    /// The raw sample file of the attempt in progress, if raw recording is on (always, for a
    /// static recording).
    pub(super) raw: Option<RawRecorder>,
    /// The static recording's progress, when the job is one (`ctl record-static`).
    pub(super) static_recording: Option<StaticRecording>,
    pub(super) started: Instant,
    pub(super) attempt_started: Instant,
    /// The record of the survey's latest attempt (the `survey --wait` answer).
    pub(super) last_record: Option<Record>,
    /// The sonde the attempt in progress runs on (its record names it even when the link
    /// is gone by the time it is journaled).
    pub(super) identity: Option<crate::protocol::Identity>,
}

impl Service {
    /// Starts the next queued survey if none is running and the sonde is up (applying a
    /// reloaded configuration first).
    pub(super) async fn start_next_survey(&mut self) {
        if self.stopping {
            return;
        }
        if let Some(running) = &mut self.running {
            // A survey whose attempt the link lost tries again once the link is back.
            if running.survey.awaiting_link() && self.connection.monitor.ready_for_survey() {
                info!(survey_id = %running.job.id, "link back: trying the survey again");
                running.survey.resume(self.origin.elapsed());
                let commands = self.drain_survey();
                self.send_all(commands).await;
            }
            return;
        }
        if let Some(settings) = self.pending_settings.take() {
            self.apply_settings(settings);
        }
        if !self.link_ready() {
            return;
        }
        let Some(job) = self.jobs.pop_front() else { return };
        let solver_config = self.settings.solver.clone();
        let use_angles = self.settings.use_measured_board_angles;
        let target_sigma = job.target_sigma_heading_deg.or(self.settings.target_sigma_heading_deg);
        // The paper's survey keeps the paper's solver (S against χ²(9)); anything else, and
        // any survey to a target (its captures span several cycles), the general one.
        let model = (!self.settings.papers_survey || target_sigma.is_some())
            .then_some(self.settings.survey_model);
        let solve: SolveFn = Box::new(move |capture: &Capture| {
            let mut capture = capture.clone();
            if !use_angles {
                capture.positions.iter_mut().for_each(|p| p.board_angle_rad = None);
            }
            match &model {
                Some(model) => crate::solver::solve_with(&capture, &solver_config, model),
                None => crate::solver::solve(&capture, &solver_config),
            }
        });
        let target = target_sigma.map(|sigma_heading_deg| Target {
            sigma_heading_deg,
            max_survey_s: self.settings.max_survey_s,
        });
        if let Some(request) = &job.static_recording {
            let mut survey =
                match static_plan(&self.settings.plan, request.position, request.duration_s) {
                    Ok(plan) => Survey::recording(Sequencer::new(plan)),
                    Err(err) => {
                        // The request was validated; only a config change could get here.
                        warn!(survey_id = %job.id, "static recording refused: {err}");
                        for waiter in job.waiters {
                            let text = format!("static recording refused: {err}");
                            let _ = waiter
                                .send(Reply::error(crate::control::ErrorCode::Internal, text));
                        }
                        return;
                    }
                };
            let path = self.settings.static_samples_path(&job.id, request.position);
            info!(
                survey_id = %job.id,
                position = request.position,
                duration_s = request.duration_s,
                sample_rate_hz = self.settings.plan.sample_rate_hz,
                path = %path.display(),
                "static recording started"
            );
            let recording = StaticRecording::new(request, &path);
            survey.start(self.at());
            self.running = Some(Running {
                job,
                survey,
                raw: None,
                static_recording: Some(recording),
                started: Instant::now(),
                attempt_started: Instant::now(),
                last_record: None,
                identity: None,
            });
            let commands = self.drain_survey();
            self.send_all(commands).await;
            return;
        }
        let sequencer = Sequencer::new(self.settings.plan.clone());
        let mut survey = Survey::new(sequencer, solve, self.settings.max_attempts);
        if self.once {
            // `--once` is for scripts: it ends at the first link loss rather than wait.
            survey = survey.without_link_retries();
        }
        if let Some(target) = target {
            let predict = super::target::predictor(
                self.settings.solver.clone(),
                self.settings.survey_model,
                self.settings.plan.positions.clone(),
                self.settings.plan.settle_s,
            );
            survey = survey.with_target(target, predict);
        }
        info!(
            survey_id = %job.id,
            trigger = job.trigger.as_str(),
            label = job.label.as_deref().unwrap_or(""),
            positions = ?self.settings.plan.positions,
            dwell_s = self.settings.plan.dwell_s,
            settle_s = self.settings.plan.settle_s,
            max_attempts = self.settings.max_attempts,
            estimate_drift = model.is_some_and(|m| m.estimate_drift),
            target_sigma_heading_deg = target_sigma,
            "survey started"
        );
        self.events.publish(&crate::control::Event::SurveyStarted {
            survey_id: job.id.clone(),
            trigger: job.trigger.as_str().to_owned(),
            label: job.label.clone(),
            depth_m: job.depth_m,
            positions: self.settings.plan.positions.len(),
            max_attempts: self.settings.max_attempts,
            settle_s: self.settings.plan.settle_s,
            dwell_s: self.settings.plan.dwell_s,
        });
        survey.start(self.at());
        self.running = Some(Running {
            job,
            survey,
            raw: None,
            static_recording: None,
            started: Instant::now(),
            attempt_started: Instant::now(),
            last_record: None,
            identity: None,
        });
        let commands = self.drain_survey();
        self.send_all(commands).await;
    }

    /// Carries the survey's outputs out; returns the commands to send.
    pub(super) fn drain_survey(&mut self) -> Vec<Command> {
        let mut commands = Vec::new();
        while let Some(output) = self.running.as_mut().and_then(|r| r.survey.poll()) {
            let Some(running) = &mut self.running else { break };
            match output {
                Output::Send(command) => commands.push(command),
                Output::Progress(action) => {
                    progress::log_action(&running.job.id, &action);
                    let plan = &self.settings.plan;
                    let attempt = running.survey.attempt();
                    let (positions, limits) = (plan.positions.len(), &plan.stillness);
                    if let Some(event) =
                        events::of_action(&running.job.id, attempt, positions, limits, &action)
                    {
                        self.events.publish(&event);
                    }
                    if let Action::DwellRejected { .. } = action {
                        self.counters.retries += 1;
                    }
                    if let Action::PositionDone(p) = &action {
                        self.counters.sequence_gaps += p.seq_gaps;
                    }
                }
                Output::AttemptStarted(attempt) => {
                    running.attempt_started = Instant::now();
                    running.identity = self.connection.identity().cloned();
                    let id = running.job.id.clone();
                    let max_attempts = running.survey.max_attempts();
                    self.events.publish(&crate::control::Event::AttemptStarted {
                        survey_id: id.clone(),
                        attempt,
                        max_attempts,
                    });
                    info!(survey_id = %id, attempt, max_attempts, "attempt started");
                    if let Some(recording) = &mut running.static_recording {
                        // The file is the recording: without it there is nothing to do.
                        match RawRecorder::create(recording.progress.path.as_ref()) {
                            Ok(recorder) => {
                                // A name clash gives `<name>~N`: status and the record name
                                // the file actually written.
                                recording.progress.path = recorder.path().display().to_string();
                                running.raw = Some(recorder);
                            }
                            Err(err) => {
                                warn!(survey_id = %id, "{err}; static recording abandoned");
                                running.survey.abort(&err.to_string(), self.origin.elapsed());
                            }
                        }
                    } else if let Some(path) = self.settings.raw_samples_path(&id, attempt) {
                        match RawRecorder::create(&path) {
                            Ok(recorder) => running.raw = Some(recorder),
                            Err(err) => warn!("{err}; this attempt is not recorded raw"),
                        }
                    }
                }
                Output::CycleDone { attempt, cycles, sigma_heading_deg, survey_s, prediction } => {
                    let id = running.job.id.clone();
                    match prediction {
                        Some(p) => info!(
                            survey_id = %id,
                            attempt,
                            cycles,
                            sigma_heading_deg,
                            survey_s,
                            predicted_cycles = p.cycles,
                            predicted_sigma_heading_deg = p.sigma_heading_deg,
                            predicted_remaining_s = (p.survey_s - survey_s).max(0.0),
                            reaches_target = p.reaches_target,
                            "cycle done, target not yet met: remaining time predicted from the attitude"
                        ),
                        None => info!(
                            survey_id = %id,
                            attempt,
                            cycles,
                            sigma_heading_deg,
                            survey_s,
                            "cycle done, target not yet met"
                        ),
                    }
                    self.events.publish(&crate::control::Event::CycleDone {
                        survey_id: id,
                        attempt,
                        cycles,
                        sigma_heading_deg,
                        survey_s,
                        predicted_cycles: prediction.map(|p| p.cycles),
                        predicted_remaining_s: prediction.map(|p| (p.survey_s - survey_s).max(0.0)),
                    });
                }
                Output::Attempt(report) => {
                    let ended = events::of_attempt(&running.job.id, &report);
                    self.journal_attempt(*report);
                    ended.iter().for_each(|event| self.events.publish(event));
                }
                Output::LinkLost(reason) => {
                    // Closed and reopened by the link's shell on its next turn.
                    let at = self.origin.elapsed();
                    self.connection.monitor.lost(at, &reason);
                }
                Output::Finished(status) => self.finish_survey(status),
            }
        }
        if let Some(running) = &self.running
            && let Some(progress) = running.survey.sequencer().progress()
        {
            self.events.progress(&running.job.id, running.survey.attempt(), &progress);
        }
        commands
    }

    fn finish_survey(&mut self, status: Status) {
        let Some(running) = self.running.take() else { return };
        self.counters.surveys += 1;
        let elapsed = running.started.elapsed().as_secs_f64();
        let attempts = running.survey.attempt();
        match (&running.static_recording, status) {
            (Some(recording), _) => {
                let p = &recording.progress;
                info!(
                    survey_id = %running.job.id,
                    status = %status,
                    samples = p.samples,
                    recorded_s = p.recorded_s,
                    seq_gaps = p.seq_gaps,
                    path = %p.path,
                    "static recording ended"
                )
            }
            (None, Status::Accepted) => {
                info!(survey_id = %running.job.id, attempts, wall_s = elapsed, "survey accepted")
            }
            (None, _) => warn!(
                survey_id = %running.job.id,
                attempts,
                wall_s = elapsed,
                %status,
                "survey ended without an accepted result"
            ),
        }
        let error = running.last_record.as_ref().and_then(|r| r.error.clone());
        self.events.publish(&crate::control::Event::SurveyEnded {
            survey_id: running.job.id.clone(),
            status,
            attempts,
            error,
        });
        let record = running.last_record.map(Box::new);
        for waiter in running.job.waiters {
            let _ = waiter.send(Reply::Ok(ReplyBody::Survey {
                survey_id: running.job.id.clone(),
                record: record.clone(),
            }));
        }
        if self.once && self.once_result.is_none() {
            self.once_result = Some(status);
        }
    }
}
