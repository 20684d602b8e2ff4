//! One survey's attempts: capture passes through the sequencer, solve each, re-capture while S
//! exceeds the threshold, and report every attempt. Pure: no IO, no clock (like the sequencer).
//!
//! Surveying to a target heading sigma ([`Target`]), an attempt is one or more cycles of the
//! position sequence: after each the capture of all its cycles so far is solved, and another
//! cycle follows while the solved heading sigma is above the target and one more cycle fits
//! the survey-time cap (device time, first dwell start to last dwell end). After the first
//! cycle the attitude is known, and the cycles still needed are predicted from it.

use std::collections::VecDeque;
use std::time::Duration;

use crate::journal::Status;
use crate::protocol::Command;
use crate::sequencer::{Action, Event, PositionStats, Sequencer};
use crate::solver::{Capture, Solution, SolveError};

/// Everything known about one finished attempt.
#[derive(Debug, Clone, PartialEq)]
pub struct AttemptReport {
    /// Attempt number, from 1.
    pub attempt: u32,
    /// How it ended.
    pub status: Status,
    /// What went wrong, if anything (for `rejected`: S against the threshold).
    pub error: Option<String>,
    /// Positions finished.
    pub positions: Vec<PositionStats>,
    /// The capture, if the pass completed.
    pub capture: Option<Capture>,
    /// The solution, if the capture was solved.
    pub solution: Option<Solution>,
    /// Whether another attempt follows this one.
    pub retrying: bool,
    /// The cycles of the position sequence in `capture`, and the target they were run to.
    pub cycles: CycleOutcome,
}

/// How many cycles an attempt ran and whether they met the survey's target.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleOutcome {
    /// Complete cycles of the position sequence in the capture (0: none completed).
    pub cycles: u32,
    /// The target heading sigma in force, degrees, when surveying to one.
    pub target_sigma_heading_deg: Option<f64>,
    /// With a target: whether the solved heading sigma met it.
    pub target_met: Option<bool>,
    /// Device time from the capture's first dwell start to its last dwell end, s.
    pub survey_s: Option<f64>,
}

/// Survey to a target heading sigma: cycles until met or the time cap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Target {
    /// The 1-sigma heading to reach, degrees.
    pub(crate) sigma_heading_deg: f64,
    /// No cycle is begun that is expected to end later than this after the first dwell's
    /// start (device time), s.
    pub(crate) max_survey_s: f64,
}

/// The predicted remainder of a survey to a target, from its first cycle's solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CyclePrediction {
    /// Cycles in all that reach the target (at most the cap allows).
    pub(crate) cycles: u32,
    /// Their predicted heading sigma, degrees.
    pub(crate) sigma_heading_deg: f64,
    /// Predicted survey time of those cycles, s.
    pub(crate) survey_s: f64,
    /// Whether the target is reached within the cap.
    pub(crate) reaches_target: bool,
}

/// Predicts the cycles a survey to `target` needs, from the first cycle's solution and capture.
pub(crate) type PredictFn =
    Box<dyn FnMut(&Solution, &Capture, &Target) -> Option<CyclePrediction> + Send>;

/// What the survey wants done or reported.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Output {
    /// Write this command to the sonde.
    Send(Command),
    /// A sequencer report, for the logs (never `Send` or a terminal action).
    Progress(Action),
    /// An attempt started (its number).
    AttemptStarted(u32),
    /// A cycle of a survey to a target ended short of it and another follows.
    CycleDone {
        /// The attempt.
        attempt: u32,
        /// Cycles completed.
        cycles: u32,
        /// The solved heading sigma of those cycles, degrees.
        sigma_heading_deg: f64,
        /// Survey time so far, s (device time).
        survey_s: f64,
        /// After the first cycle: the prediction of the rest.
        prediction: Option<CyclePrediction>,
    },
    /// An attempt ended: journal it.
    Attempt(Box<AttemptReport>),
    /// The sequencer heard nothing for the silence timeout: close the port and reconnect
    /// (after the attempt's report, so its record still names the sonde).
    LinkLost(String),
    /// The survey is over; its last attempt ended with this status.
    Finished(Status),
}

/// Attempts of one survey aborted by a link loss (silence, EOF or I/O error, a sonde reset)
/// that are tried again once the link is back (`docs/DAEMON.md`); they do not count against
/// `max_attempts`, and a third loss ends the survey `aborted`.
pub(crate) const LINK_LOSS_RETRIES: u32 = 2;

/// A solver: the capture in, a solution or an error out.
pub(crate) type SolveFn = Box<dyn FnMut(&Capture) -> Result<Solution, SolveError> + Send>;

/// One survey, from its first attempt to its verdict.
pub(crate) struct Survey {
    sequencer: Sequencer,
    solve: SolveFn,
    max_attempts: u32,
    attempt: u32,
    running: bool,
    /// Attempts aborted by a link loss may still be tried again this many times.
    link_retries_left: u32,
    /// Attempts aborted by a link loss so far (each adds one to the attempts allowed).
    link_losses: u32,
    /// An attempt was aborted by a link loss and is tried again at [`Survey::resume`].
    awaiting_link: bool,
    /// A static recording: a completed pass is the result (`accepted`), never solved.
    record_only: bool,
    /// Survey to a target, with the prediction of the cycles needed.
    target: Option<(Target, PredictFn)>,
    /// The cycles of the attempt in progress.
    cycles: Cycles,
    outputs: VecDeque<Output>,
}

/// What the completed cycles of the attempt in progress hold.
#[derive(Debug, Clone, Default)]
struct Cycles {
    done: u32,
    capture: Capture,
    positions: Vec<PositionStats>,
    /// The solution of the completed cycles (accepted, short of the target).
    solution: Option<Solution>,
}

impl std::fmt::Debug for Survey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Survey")
            .field("attempt", &self.attempt)
            .field("max_attempts", &self.max_attempts)
            .field("phase", &self.sequencer.phase())
            .finish()
    }
}

impl Survey {
    /// A survey of up to `max_attempts` capture passes with `sequencer`, solved by `solve`.
    /// Nothing happens before [`start`](Self::start).
    pub(crate) fn new(sequencer: Sequencer, solve: SolveFn, max_attempts: u32) -> Self {
        Self {
            sequencer,
            solve,
            max_attempts: max_attempts.max(1),
            attempt: 0,
            running: false,
            link_retries_left: LINK_LOSS_RETRIES,
            link_losses: 0,
            awaiting_link: false,
            record_only: false,
            target: None,
            cycles: Cycles::default(),
            outputs: VecDeque::new(),
        }
    }

    /// Surveys to `target`: cycles of the sequence until the solved heading sigma meets it or
    /// the time cap stops them; `predict` foretells the cycles needed after the first.
    pub(crate) fn with_target(mut self, target: Target, predict: PredictFn) -> Self {
        self.target = Some((target, predict));
        self
    }

    /// A static recording of one attempt with `sequencer` (on a
    /// [`crate::sequencer::static_plan`]): a completed pass ends `accepted` with its one-position
    /// capture and no solution; nothing is solved.
    pub(crate) fn recording(sequencer: Sequencer) -> Self {
        let unused: SolveFn = Box::new(|_| {
            Err(SolveError::InvalidInput { reason: "a static recording is not solved".into() })
        });
        // Never retried after a link loss either: the file is the recording, and a second
        // one would be a different recording.
        Self { record_only: true, link_retries_left: 0, ..Self::new(sequencer, unused, 1) }
    }

    /// No attempt is tried again after a link loss (`run --once` gives up at the first).
    #[must_use]
    pub(crate) fn without_link_retries(self) -> Self {
        Self { link_retries_left: 0, ..self }
    }

    /// Starts the first attempt.
    pub(crate) fn start(&mut self, at: Duration) {
        if !self.running && self.attempt == 0 {
            self.running = true;
            self.begin_attempt(at);
        }
    }

    /// Whether an attempt is in progress.
    pub(crate) fn is_running(&self) -> bool {
        self.running
    }

    /// Whether the survey waits for the link to try again an attempt it lost.
    pub(crate) fn awaiting_link(&self) -> bool {
        self.awaiting_link
    }

    /// Attempts the survey is allowed as of now: `max_attempts` plus those lost to the link.
    pub(crate) fn max_attempts(&self) -> u32 {
        self.max_attempts + self.link_losses
    }

    /// The link is back: the attempt lost to it is tried again (a new attempt).
    pub(crate) fn resume(&mut self, at: Duration) {
        if self.awaiting_link {
            self.awaiting_link = false;
            self.running = true;
            self.begin_attempt(at);
        }
    }

    /// The link was lost (or the sonde reset) while this survey runs: the attempt in progress
    /// is reported `aborted` with `reason` and, while retries are left, tried again at
    /// [`resume`](Self::resume). Nothing happens while already waiting for the link.
    pub(crate) fn link_lost(&mut self, reason: &str, at: Duration) {
        if !self.running {
            return;
        }
        self.sequencer.handle(Event::Cancel { at });
        let positions = self.drain_cancel();
        self.lose_attempt(reason.to_owned(), positions, None);
    }

    /// The attempt in progress (or the last one), from 1.
    pub(crate) fn attempt(&self) -> u32 {
        self.attempt
    }

    /// The sequencer (for its phase).
    pub(crate) fn sequencer(&self) -> &Sequencer {
        &self.sequencer
    }

    /// When the survey wants an [`Event::Tick`].
    #[must_use]
    pub(crate) fn poll_timeout(&self) -> Option<Duration> {
        if self.running { self.sequencer.poll_timeout() } else { None }
    }

    /// The next output, if any.
    #[must_use]
    pub(crate) fn poll(&mut self) -> Option<Output> {
        self.outputs.pop_front()
    }

    /// Feeds an event to the running attempt (message, decode error or tick).
    pub(crate) fn handle(&mut self, event: Event) {
        if !self.running {
            return;
        }
        self.sequencer.handle(event.clone());
        let at = match event {
            Event::Start { at }
            | Event::Cancel { at }
            | Event::Message { at, .. }
            | Event::DecodeError { at }
            | Event::Tick { at } => at,
        };
        self.drain(at);
    }

    /// Ends the survey from outside (link loss, cancel, shutdown): the attempt in progress is
    /// reported `aborted` with `reason` (after a `Send` stopping the stream, for a live link).
    /// While waiting for the link no attempt is in progress: the survey just ends, its last
    /// attempt (the one the link lost) its result.
    pub(crate) fn abort(&mut self, reason: &str, at: Duration) {
        if self.awaiting_link {
            self.awaiting_link = false;
            self.outputs.push_back(Output::Finished(Status::Aborted));
            return;
        }
        if !self.running {
            return;
        }
        self.sequencer.handle(Event::Cancel { at });
        let positions = self.drain_cancel();
        self.end_unfinished(Status::Aborted, reason.to_owned(), positions);
    }

    /// The cancelled pass's outputs; the positions it had finished.
    fn drain_cancel(&mut self) -> Vec<PositionStats> {
        let mut positions = Vec::new();
        while let Some(action) = self.sequencer.poll_action() {
            match action {
                Action::Send(command) => self.outputs.push_back(Output::Send(command)),
                Action::Cancelled { positions: done } => positions = done,
                other => self.outputs.push_back(Output::Progress(other)),
            }
        }
        positions
    }

    /// Reports the attempt in progress `aborted` (`error`) by a link loss; waits for the link
    /// to try it again if retries are left. `found_here`: the loss was found by the sequencer
    /// (silence), so the daemon is told why to drop the port.
    fn lose_attempt(
        &mut self,
        error: String,
        positions: Vec<PositionStats>,
        found_here: Option<String>,
    ) {
        if self.cycles.solution.is_some() {
            // A later cycle of a survey to a target: the completed cycles' result stands.
            if let Some(reason) = found_here {
                self.outputs.push_back(Output::LinkLost(reason));
            }
            self.end_unfinished(Status::Aborted, error, positions);
            return;
        }
        let retrying = self.link_retries_left > 0;
        let offset = self.cycles.positions.len();
        let mut all = std::mem::take(&mut self.cycles.positions);
        all.extend(positions.into_iter().map(|mut p| {
            p.slot += offset;
            p
        }));
        let cycles = self.outcome(None);
        self.outputs.push_back(Output::Attempt(Box::new(AttemptReport {
            attempt: self.attempt,
            status: Status::Aborted,
            error: Some(error),
            positions: all,
            capture: None,
            solution: None,
            retrying,
            cycles,
        })));
        if let Some(reason) = found_here {
            self.outputs.push_back(Output::LinkLost(reason));
        }
        self.running = false;
        if retrying {
            self.link_retries_left -= 1;
            self.link_losses += 1;
            self.awaiting_link = true;
        } else {
            self.outputs.push_back(Output::Finished(Status::Aborted));
        }
    }

    fn begin_attempt(&mut self, at: Duration) {
        self.attempt += 1;
        self.cycles = Cycles::default();
        self.outputs.push_back(Output::AttemptStarted(self.attempt));
        self.sequencer.handle(Event::Start { at });
        self.drain(at);
    }

    /// The cycle outcome of the attempt as it stands.
    fn outcome(&self, met: Option<bool>) -> CycleOutcome {
        let target = self.target.as_ref().map(|(t, _)| t.sigma_heading_deg);
        CycleOutcome {
            cycles: self.cycles.done,
            target_sigma_heading_deg: target,
            target_met: target.and(met),
            survey_s: survey_span_s(&self.cycles.capture),
        }
    }

    /// A pass that did not complete. In a survey to a target whose earlier cycles were solved
    /// and accepted, those stand: the attempt is theirs (accepted, target not met), and `error`
    /// says why the next cycle did not finish. Otherwise the attempt ends `status`.
    fn end_unfinished(&mut self, status: Status, error: String, mut positions: Vec<PositionStats>) {
        let offset = self.cycles.positions.len();
        positions.iter_mut().for_each(|p| p.slot += offset);
        let mut all = std::mem::take(&mut self.cycles.positions);
        all.extend(positions);
        let report = match self.cycles.solution.take() {
            Some(solution) => AttemptReport {
                attempt: self.attempt,
                status: Status::Accepted,
                error: Some(format!(
                    "cycle {} did not finish ({status}: {error}); the result is that of the {} \
                     completed cycle(s)",
                    self.cycles.done + 1,
                    self.cycles.done
                )),
                positions: all,
                capture: Some(self.cycles.capture.clone()),
                solution: Some(solution),
                retrying: false,
                cycles: self.outcome(Some(false)),
            },
            None => AttemptReport {
                attempt: self.attempt,
                status,
                error: Some(error),
                positions: all,
                capture: None,
                solution: None,
                retrying: false,
                cycles: self.outcome(None),
            },
        };
        self.finish_attempt(report);
    }

    fn drain(&mut self, at: Duration) {
        // Surveying to a target, the stream stop that ends a pass is held until the capture is
        // judged: when another cycle follows, the stream runs on (no restart between cycles, so
        // the next cycle's first move follows at once, in device time too).
        let mut held_stop = None;
        while let Some(action) = self.sequencer.poll_action() {
            if let Action::CaptureReady(result) = action {
                self.solved(result.capture, result.positions, at, held_stop.take());
                continue;
            }
            if let Some(stop) = held_stop.take() {
                self.outputs.push_back(Output::Send(stop));
            }
            match action {
                Action::Send(Command::Stream { rate_hz: 0 }) if self.target.is_some() => {
                    held_stop = Some(Command::Stream { rate_hz: 0 });
                }
                Action::Send(command) => self.outputs.push_back(Output::Send(command)),
                Action::CaptureReady(_) => {}
                Action::Failed { failure, positions } if failure.is_link_loss() => {
                    let reason = failure.to_string();
                    self.lose_attempt(format!("link lost: {reason}"), positions, Some(reason));
                }
                Action::Failed { failure, positions } => {
                    let status = if failure.is_abort() { Status::Aborted } else { Status::Failed };
                    self.end_unfinished(status, failure.to_string(), positions);
                }
                // Only `abort` cancels the sequencer, and it drains the cancel itself.
                Action::Cancelled { .. } => {}
                progress => self.outputs.push_back(Output::Progress(progress)),
            }
        }
        if let Some(stop) = held_stop {
            self.outputs.push_back(Output::Send(stop));
        }
    }

    /// A pass completed: solve all the attempt's cycles. `stop`, the pass's held stream stop,
    /// is sent unless another cycle follows.
    fn solved(
        &mut self,
        capture: Capture,
        mut positions: Vec<PositionStats>,
        at: Duration,
        stop: Option<Command>,
    ) {
        let offset = self.cycles.positions.len();
        positions.iter_mut().for_each(|p| p.slot += offset);
        self.cycles.done += 1;
        self.cycles.capture.positions.extend(capture.positions);
        self.cycles.positions.extend(positions);
        let outcome =
            if self.record_only { None } else { Some((self.solve)(&self.cycles.capture)) };
        let (status, error, solution) = match outcome {
            None => (Status::Accepted, None, None),
            Some(solved) => Self::judge(solved),
        };
        let met = match (&mut self.target, &solution) {
            (Some((target, predict)), Some(sol)) if status == Status::Accepted => {
                let sigma = sol.sigma.heading_deg;
                let met = sigma <= target.sigma_heading_deg;
                let cycles = &self.cycles;
                let elapsed = survey_span_s(&cycles.capture).unwrap_or(0.0);
                // The next cycle lasts about as long as the average one so far, plus the move
                // back to the start of the sequence (about a mean move between dwells).
                let gap = mean_gap_s(&cycles.capture);
                let next_end = elapsed + (elapsed + gap) / f64::from(cycles.done);
                if !met && next_end <= target.max_survey_s {
                    let prediction =
                        if cycles.done == 1 { predict(sol, &cycles.capture, target) } else { None };
                    self.outputs.push_back(Output::CycleDone {
                        attempt: self.attempt,
                        cycles: cycles.done,
                        sigma_heading_deg: sigma,
                        survey_s: elapsed,
                        prediction,
                    });
                    self.cycles.solution = solution;
                    self.sequencer.handle(Event::Start { at });
                    self.drain(at);
                    return;
                }
                Some(met)
            }
            _ => None,
        };
        if let Some(stop) = stop {
            self.outputs.push_back(Output::Send(stop));
        }
        let retrying = status == Status::Rejected && self.attempt < self.max_attempts();
        let cycles = self.outcome(met);
        self.cycles.solution = None;
        let positions = std::mem::take(&mut self.cycles.positions);
        let capture = Some(std::mem::take(&mut self.cycles.capture));
        self.finish_attempt(AttemptReport {
            attempt: self.attempt,
            status,
            error,
            positions,
            capture,
            solution,
            retrying,
            cycles,
        });
        if retrying {
            self.running = true;
            self.begin_attempt(at);
        }
    }

    fn judge(solved: Result<Solution, SolveError>) -> (Status, Option<String>, Option<Solution>) {
        match solved {
            Ok(solution) if solution.accepted => (Status::Accepted, None, Some(solution)),
            Ok(solution) => {
                let error = format!(
                    "S = {:.2} exceeds the threshold {:.2}: the capture is inconsistent",
                    solution.s, solution.s_threshold
                );
                (Status::Rejected, Some(error), Some(solution))
            }
            Err(err) => (Status::Failed, Some(format!("solver: {err}")), None),
        }
    }

    fn finish_attempt(&mut self, report: AttemptReport) {
        let status = report.status;
        let retrying = report.retrying;
        self.outputs.push_back(Output::Attempt(Box::new(report)));
        self.running = false;
        if !retrying {
            self.outputs.push_back(Output::Finished(status));
        }
    }
}

/// Device time from the first dwell's start to the last one's end, s (dwells with timing).
pub(crate) fn survey_span_s(capture: &Capture) -> Option<f64> {
    let bounds = |p: &crate::solver::IndexAverage| {
        p.timing.map(|t| {
            let half = 0.5 * t.duration_s.unwrap_or(0.0);
            (t.mid_time_s - half, t.mid_time_s + half)
        })
    };
    let first = capture.positions.first().and_then(bounds)?;
    let last = capture.positions.last().and_then(bounds)?;
    Some(last.1 - first.0)
}

/// Mean device time between one dwell's end and the next one's start, s (0 if unknown).
fn mean_gap_s(capture: &Capture) -> f64 {
    let gaps: Vec<f64> = capture
        .positions
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (w[0].timing?, w[1].timing?);
            let end = a.mid_time_s + 0.5 * a.duration_s.unwrap_or(0.0);
            let start = b.mid_time_s - 0.5 * b.duration_s.unwrap_or(0.0);
            Some((start - end).max(0.0))
        })
        .collect();
    if gaps.is_empty() { 0.0 } else { gaps.iter().sum::<f64>() / gaps.len() as f64 }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::protocol::{Message, MotorState, Sample};
    use crate::sequencer::{SurveyPlan, ValidPlan};

    /// No settling, 0.1 s dwells (10 samples at 100 Hz), limits fit to [`play`]'s ±σ.
    fn plan() -> SurveyPlan {
        SurveyPlan { min_dwell_samples: 5, ..SurveyPlan::scripted(0.0, 0.1, (1e-4, 1e-3)) }
    }

    /// A real solution (a level sonde at 45° N, noise-free), then given the scripted S.
    fn solution(s: f64) -> Solution {
        let config = crate::config::Config::for_latitude_deg(45.0).unwrap().solver_config();
        let omega_x = crate::units::EARTH_RATE_RAD_S * 45f64.to_radians().cos();
        // Level: gravity along body z only; the gyro reads +w_y, +w_x, -w_y, -w_x by index.
        let gyro = [0.0, omega_x, 0.0, -omega_x];
        let capture = Capture {
            positions: (0..4)
                .map(|n| crate::solver::IndexAverage {
                    index: n as u8,
                    board_angle_rad: None,
                    gyro_rad_s: gyro[n],
                    accel_x_m_s2: 0.0,
                    accel_y_m_s2: 0.0,
                    timing: None,
                })
                .collect(),
        };
        let mut solution = crate::solver::solve(&capture, &config).unwrap();
        solution.s = s;
        solution.accepted = s <= solution.s_threshold;
        solution
    }

    /// A solver returning the scripted values of S in turn, counting its calls.
    fn scripted_solver(values: Vec<f64>) -> (SolveFn, Arc<Mutex<usize>>) {
        let calls = Arc::new(Mutex::new(0));
        let counter = calls.clone();
        let solve: SolveFn = Box::new(move |capture: &Capture| {
            assert_eq!(capture.positions.len(), 4);
            let mut n = counter.lock().unwrap();
            let s = values[*n];
            *n += 1;
            Ok(solution(s))
        });
        (solve, calls)
    }

    /// Plays a still sonde answering every index command, until the survey stops.
    fn play(survey: &mut Survey) -> Vec<Output> {
        let mut outputs = Vec::new();
        let mut at = Duration::from_secs(1);
        let mut seq = 0u32;
        let mut device_us = 0u64;
        survey.start(at);
        let mut idle_rounds = 0;
        while survey.is_running() || idle_rounds == 0 {
            if !survey.is_running() {
                idle_rounds += 1;
            }
            let mut locks = Vec::new();
            while let Some(output) = survey.poll() {
                if let Output::Send(Command::Index { position }) = output {
                    locks.push(position);
                }
                outputs.push(output);
            }
            for position in locks {
                let locked = MotorState::Locked { position, angle_rad: 0.0 };
                survey.handle(Event::Message { message: Message::Motor(locked), at });
            }
            // Alternating ±σ keeps the scatter at the nominal sigma: a still sonde.
            let sign = if seq % 2 == 0 { 1.0 } else { -1.0 };
            let sample = Sample {
                seq,
                device_time_us: device_us,
                gyro_rad_s: 1e-5 + sign * 1e-4,
                accel_x_m_s2: 0.1 + sign * 1e-3,
                accel_y_m_s2: -0.1 + sign * 1e-3,
                temperature_c: 20.0,
            };
            seq += 1;
            device_us += 10_000;
            at += Duration::from_millis(1);
            survey.handle(Event::Message { message: Message::Sample(sample), at });
        }
        while let Some(output) = survey.poll() {
            outputs.push(output);
        }
        outputs
    }

    fn reports(outputs: &[Output]) -> Vec<AttemptReport> {
        outputs
            .iter()
            .filter_map(|o| if let Output::Attempt(r) = o { Some((**r).clone()) } else { None })
            .collect()
    }

    #[test]
    fn a_capture_over_the_s_threshold_is_captured_again_and_every_attempt_reported() {
        let (solve, calls) = scripted_solver(vec![40.0, 3.0]);
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3);
        let outputs = play(&mut survey);
        let reports = reports(&outputs);
        assert_eq!(*calls.lock().unwrap(), 2);
        assert_eq!(reports.len(), 2);
        assert_eq!((reports[0].attempt, reports[0].status), (1, Status::Rejected));
        assert!(reports[0].retrying);
        assert!(reports[0].error.as_deref().unwrap().contains("S = 40.00 exceeds"));
        assert_eq!((reports[1].attempt, reports[1].status), (2, Status::Accepted));
        assert_eq!(reports[1].capture.as_ref().unwrap().positions.len(), 4);
        assert_eq!(outputs.last(), Some(&Output::Finished(Status::Accepted)));
        // Each attempt re-ran the whole index sequence.
        let indexes =
            outputs.iter().filter(|o| matches!(o, Output::Send(Command::Index { .. }))).count();
        assert_eq!(indexes, 8);
    }

    /// A solver whose heading sigma falls as 1/√cycles (white noise), counting its calls.
    fn cycling_solver() -> (SolveFn, Arc<Mutex<Vec<usize>>>) {
        let calls = Arc::new(Mutex::new(Vec::new()));
        let seen = calls.clone();
        let solve: SolveFn = Box::new(move |capture: &Capture| {
            let dwells = capture.positions.len();
            seen.lock().unwrap().push(dwells);
            let mut sol = solution(3.0);
            sol.sigma.heading_deg = 1.0 / ((dwells / 4) as f64).sqrt();
            Ok(sol)
        });
        (solve, calls)
    }

    fn predicting() -> (PredictFn, Arc<Mutex<u32>>) {
        let calls = Arc::new(Mutex::new(0));
        let counter = calls.clone();
        let predict: PredictFn = Box::new(move |_, capture, target| {
            *counter.lock().unwrap() += 1;
            assert_eq!(capture.positions.len(), 4, "predicted from the first cycle");
            let cycles = (1.0 / target.sigma_heading_deg).powi(2).ceil() as u32;
            Some(CyclePrediction {
                cycles,
                sigma_heading_deg: 1.0 / f64::from(cycles).sqrt(),
                survey_s: 1.0,
                reaches_target: true,
            })
        });
        (predict, calls)
    }

    #[test]
    fn a_survey_to_a_target_runs_cycles_until_the_sigma_meets_it() {
        // σ = 1, 0.707, 0.577 after 1, 2, 3 cycles: a target of 0.6 takes three.
        let (solve, calls) = cycling_solver();
        let (predict, predictions) = predicting();
        let target = Target { sigma_heading_deg: 0.6, max_survey_s: 1e6 };
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3)
            .with_target(target, predict);
        let outputs = play(&mut survey);
        assert_eq!(*calls.lock().unwrap(), [4, 8, 12], "all cycles so far solved after each");
        assert_eq!(*predictions.lock().unwrap(), 1);
        let done: Vec<(u32, Option<u32>)> = outputs
            .iter()
            .filter_map(|o| match o {
                Output::CycleDone { cycles, prediction, .. } => {
                    Some((*cycles, prediction.map(|p| p.cycles)))
                }
                _ => None,
            })
            .collect();
        assert_eq!(done, [(1, Some(3)), (2, None)]);
        let reports = reports(&outputs);
        assert_eq!(reports.len(), 1, "one attempt of three cycles");
        let r = &reports[0];
        assert_eq!(r.status, Status::Accepted);
        assert_eq!(r.cycles.cycles, 3);
        assert_eq!(
            (r.cycles.target_sigma_heading_deg, r.cycles.target_met),
            (Some(0.6), Some(true))
        );
        assert_eq!(r.capture.as_ref().unwrap().positions.len(), 12);
        let slots: Vec<usize> = r.positions.iter().map(|p| p.slot).collect();
        assert_eq!(slots, (0..12).collect::<Vec<_>>(), "slots count on across cycles");
        assert!(r.cycles.survey_s.unwrap() > 0.0);
        // The stream runs on between cycles: one stop, at the end.
        let stops = outputs
            .iter()
            .filter(|o| matches!(o, Output::Send(Command::Stream { rate_hz: 0 })))
            .count();
        assert_eq!(stops, 1);
        let indexes =
            outputs.iter().filter(|o| matches!(o, Output::Send(Command::Index { .. }))).count();
        assert_eq!(indexes, 12);
    }

    #[test]
    fn the_time_cap_ends_a_survey_to_a_target_unmet() {
        // One cycle lasts about 0.4 s of device time here: a 0.5 s cap leaves no room for a
        // second, so the survey ends after one with the target not met.
        let (solve, calls) = cycling_solver();
        let (predict, _) = predicting();
        let target = Target { sigma_heading_deg: 0.6, max_survey_s: 0.5 };
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3)
            .with_target(target, predict);
        let outputs = play(&mut survey);
        assert_eq!(*calls.lock().unwrap(), [4]);
        let capped = reports(&outputs);
        assert_eq!(capped[0].status, Status::Accepted);
        assert_eq!((capped[0].cycles.cycles, capped[0].cycles.target_met), (1, Some(false)));
        // Without a target: one cycle, nothing said about a target.
        let (solve, _) = cycling_solver();
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3);
        let reports = reports(&play(&mut survey));
        assert_eq!(reports[0].cycles.cycles, 1);
        assert_eq!(reports[0].cycles.target_met, None);
    }

    #[test]
    fn attempts_stop_at_the_configured_maximum() {
        let (solve, calls) = scripted_solver(vec![40.0, 50.0, 60.0, 1.0]);
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3);
        let outputs = play(&mut survey);
        let reports = reports(&outputs);
        assert_eq!(*calls.lock().unwrap(), 3);
        assert!(reports.iter().all(|r| r.status == Status::Rejected));
        assert_eq!(reports.iter().map(|r| r.retrying).collect::<Vec<_>>(), [true, true, false]);
        assert_eq!(outputs.last(), Some(&Output::Finished(Status::Rejected)));
    }

    #[test]
    fn a_lock_timeout_fails_the_survey_and_silence_aborts_it() {
        for (silence_s, expected) in [(100.0, Status::Failed), (1.0, Status::Aborted)] {
            let (solve, calls) = scripted_solver(vec![]);
            let plan = SurveyPlan { silence_timeout_s: silence_s, ..plan() };
            let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan).unwrap()), solve, 3);
            survey.start(Duration::ZERO);
            // Wake whenever the survey asks: a status poll of the late lock comes first when
            // the silence timeout is longer than half the lock timeout, then the deadline.
            let mut outputs = Vec::new();
            for _ in 0..3 {
                let Some(wake) = survey.poll_timeout() else { break };
                survey.handle(Event::Tick { at: wake });
                outputs.extend(std::iter::from_fn(|| survey.poll()));
            }
            let polled = outputs.contains(&Output::Send(Command::Status));
            assert_eq!(polled, expected == Status::Failed, "{outputs:?}");
            let reports = reports(&outputs);
            assert_eq!(reports.len(), 1);
            assert_eq!(reports[0].status, expected, "{reports:?}");
            assert_eq!(*calls.lock().unwrap(), 0);
            assert!(!survey.is_running());
        }
    }

    /// Starts `survey`'s pending attempt and lets it fall silent; its outputs.
    fn silence(survey: &mut Survey) -> Vec<Output> {
        let mut outputs: Vec<_> = std::iter::from_fn(|| survey.poll()).collect();
        let wake = survey.poll_timeout().unwrap();
        survey.handle(Event::Tick { at: wake });
        outputs.extend(std::iter::from_fn(|| survey.poll()));
        outputs
    }

    #[test]
    fn an_attempt_lost_to_silence_drops_the_link_and_is_tried_again_a_bounded_number_of_times() {
        let (solve, _) = scripted_solver(vec![]);
        let plan = SurveyPlan { silence_timeout_s: 1.0, ..plan() };
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan).unwrap()), solve, 3);
        survey.start(Duration::ZERO);
        for lost in 1..=LINK_LOSS_RETRIES + 1 {
            let outputs = silence(&mut survey);
            let reports = reports(&outputs);
            assert_eq!(reports.len(), 1, "{outputs:?}");
            assert_eq!((reports[0].attempt, reports[0].status), (lost, Status::Aborted));
            let error = reports[0].error.as_deref().unwrap();
            assert!(error.starts_with("link lost: no frame from the sonde for 1.0 s"), "{error}");
            // The daemon is told to drop the port, after the report (whose record still names
            // the sonde).
            let at = |f: fn(&Output) -> bool| outputs.iter().position(f);
            let report_at = at(|o| matches!(o, Output::Attempt(_))).unwrap();
            let lost_at = at(|o| matches!(o, Output::LinkLost(r) if r.contains("no frame")));
            assert!(lost_at.is_some_and(|i| i > report_at), "{outputs:?}");
            let finished = outputs.contains(&Output::Finished(Status::Aborted));
            // Lost attempts do not count against max_attempts.
            assert_eq!(survey.max_attempts(), 3 + lost.min(LINK_LOSS_RETRIES));
            if lost <= LINK_LOSS_RETRIES {
                assert!(reports[0].retrying && !finished && survey.awaiting_link());
                assert_eq!(survey.poll_timeout(), None, "nothing to time while the link is away");
                survey.resume(Duration::from_secs(10 * u64::from(lost)));
            } else {
                assert!(!reports[0].retrying && finished && !survey.awaiting_link());
            }
        }
        assert!(!survey.is_running());
    }

    #[test]
    fn a_survey_waiting_for_the_link_ends_on_abort_and_a_loss_from_outside_is_retried() {
        let (solve, _) = scripted_solver(vec![3.0]);
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3);
        survey.start(Duration::ZERO);
        while survey.poll().is_some() {}
        survey.link_lost("link lost: end of file", Duration::from_secs(1));
        let outputs: Vec<_> = std::iter::from_fn(|| survey.poll()).collect();
        let reports = reports(&outputs);
        assert_eq!(reports[0].error.as_deref(), Some("link lost: end of file"));
        assert!(reports[0].retrying && survey.awaiting_link());
        // Found outside: the daemon knows, no LinkLost back to it.
        assert!(!outputs.iter().any(|o| matches!(o, Output::LinkLost(_))), "{outputs:?}");
        survey.abort("cancelled by the operator", Duration::from_secs(2));
        let outputs: Vec<_> = std::iter::from_fn(|| survey.poll()).collect();
        assert_eq!(outputs, [Output::Finished(Status::Aborted)]);
        assert!(!survey.awaiting_link() && !survey.is_running());
        // A static recording is never tried again.
        let mut recording = Survey::recording(Sequencer::new(ValidPlan::new(plan()).unwrap()));
        recording.start(Duration::ZERO);
        recording.link_lost("link lost: end of file", Duration::from_secs(1));
        let outputs: Vec<_> = std::iter::from_fn(|| recording.poll()).collect();
        assert_eq!(outputs.last(), Some(&Output::Finished(Status::Aborted)));
    }

    #[test]
    fn an_abort_is_reported_with_its_reason_and_stops_the_stream() {
        let (solve, _) = scripted_solver(vec![]);
        let mut survey = Survey::new(Sequencer::new(ValidPlan::new(plan()).unwrap()), solve, 3);
        survey.start(Duration::ZERO);
        while survey.poll().is_some() {}
        survey.abort("daemon shutting down", Duration::from_secs(1));
        let outputs: Vec<_> = std::iter::from_fn(|| survey.poll()).collect();
        assert_eq!(outputs[0], Output::Send(Command::Stream { rate_hz: 0 }));
        let reports = reports(&outputs);
        assert_eq!(reports[0].status, Status::Aborted);
        assert_eq!(reports[0].error.as_deref(), Some("daemon shutting down"));
        assert_eq!(outputs.last(), Some(&Output::Finished(Status::Aborted)));
    }
}
