//! The daemon's main loop: one task that owns the link, the survey, the queue and the journal,
//! and wakes on bytes from the sonde, timers, control requests and signals.
//!
//! Everything that decides lives in the pure cores ([`crate::sequencer`],
//! [`super::attempts`]); this loop moves bytes and time into them and carries their outputs to
//! the port, the journal, the raw files, the logs and the control clients.

use std::collections::VecDeque;
use std::future::Future;
use std::time::Duration;

use serde_json::Value;
use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;
use tracing::{debug, error, info, warn};

use super::attempts::{AttemptReport, AttemptStatus, Output, SolveFn, Survey};
use super::raw::{self, RawRecorder};
use super::record::{self, SurveyMeta};
use super::settings::Settings;
use super::{ControlEnvelope, DaemonError, Outcome, progress};
use crate::control::{
    Counters, DaemonState, JournalHealth, Reply, ReplyBody, Request, ResultSummary, StatusReport,
    SurveyRequest,
};
use crate::device::{self, Inbound, Link};
use crate::journal::{self, Journal};
use crate::protocol::{Command, Identity, Message, MotorState};
use crate::sequencer::{Event, Phase, Sequencer};
use crate::solver::Capture;

/// Loads the configuration again (SIGHUP); `Err` carries the reason it was refused.
pub type ReloadFn = Box<dyn FnMut() -> Result<Settings, String> + Send>;

/// How the loop is run besides its settings.
pub struct Options {
    /// One survey (with its retries) then return its status.
    pub once: bool,
    /// Control requests, if a control socket is served.
    pub control: Option<mpsc::Receiver<ControlEnvelope>>,
    /// Re-reads the config on SIGHUP, if set.
    pub reload: Option<ReloadFn>,
    /// Install SIGUSR1 (survey now) and SIGHUP (reload) handlers.
    pub signals: bool,
}

impl std::fmt::Debug for Options {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Options").field("once", &self.once).field("signals", &self.signals).finish()
    }
}

/// Surveys that may wait in the queue behind the running one; more are refused.
pub const MAX_QUEUED_SURVEYS: usize = 16;

struct Job {
    id: String,
    trigger: &'static str,
    label: Option<String>,
    depth_m: Option<f64>,
    waiters: Vec<oneshot::Sender<Reply>>,
}

struct Running {
    job: Job,
    survey: Survey,
    raw: Option<RawRecorder>,
    started: Instant,
    attempt_started: Instant,
    last_record: Option<Value>,
}

enum Connection {
    /// No port; reopen at `retry_at`.
    Down { retry_at: Instant },
    /// Port open, waiting for the identity until `deadline`.
    Identifying { link: Link<tokio_serial::SerialStream>, deadline: Instant },
    /// Identified and usable.
    Up { link: Link<tokio_serial::SerialStream>, identity: Identity },
}

enum Wake {
    Shutdown,
    Inbound(Result<Inbound, device::LinkError>),
    Timer,
    Control(ControlEnvelope),
    ControlClosed,
    SurveySignal,
    ReloadSignal,
}

struct Service {
    settings: Settings,
    pending_settings: Option<Settings>,
    journal: Journal,
    journal_health: JournalHealth,
    origin: Instant,
    connection: Connection,
    backoff: Duration,
    ever_connected: bool,
    queue: VecDeque<Job>,
    running: Option<Running>,
    counters: Counters,
    last_record: Option<Value>,
    next_interval: Option<Instant>,
    watchdog: Option<(Duration, Instant)>,
    survey_serial: u64,
    once: bool,
    once_result: Option<AttemptStatus>,
    stopping: bool,
}

/// Runs the loop until `shutdown` completes (or, with `once`, the survey ends).
pub async fn run(
    settings: Settings,
    mut options: Options,
    shutdown: impl Future<Output = ()>,
) -> Result<Outcome, DaemonError> {
    settings.plan.validate().map_err(DaemonError::Plan)?;
    let journal =
        Journal::open(&settings.journal_path).map_err(|e| DaemonError::Journal(e.to_string()))?;
    let last_record = match journal::read_journal_as::<serde_json::Map<String, Value>>(
        &settings.journal_path,
    ) {
        Ok(mut read) => {
            for (line, reason) in &read.skipped {
                warn!(journal = %settings.journal_path.display(), line, "journal line skipped: {reason}");
            }
            read.records.pop().map(Value::Object)
        }
        Err(err) => {
            warn!("{err}");
            None
        }
    };
    let now = Instant::now();
    let mut service = Service {
        journal_health: JournalHealth {
            path: settings.journal_path.display().to_string(),
            ok: true,
            records_written: 0,
            write_errors: 0,
            last_error: None,
        },
        journal,
        pending_settings: None,
        origin: now,
        connection: Connection::Down { retry_at: now },
        backoff: settings.reconnect_min,
        ever_connected: false,
        queue: VecDeque::new(),
        running: None,
        counters: Counters::default(),
        last_record,
        next_interval: settings.trigger_interval.map(|every| now + every),
        watchdog: sd_notify::watchdog_enabled().map(|period| (period / 2, now)),
        survey_serial: 0,
        once: options.once,
        once_result: None,
        stopping: false,
        settings,
    };
    if service.once {
        service.enqueue(SurveyRequest::default(), "once");
    } else if service.settings.trigger_at_start {
        service.enqueue(SurveyRequest::default(), "start");
    }
    info!(
        device = %service.settings.port.path.display(),
        journal = %service.settings.journal_path.display(),
        config_digest = %service.settings.config_digest,
        "northfinder daemon ready"
    );
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);

    let (mut usr1, mut hup) = if options.signals {
        use tokio::signal::unix::{SignalKind, signal};
        let install = |kind| signal(kind).map_err(|e| DaemonError::Signals(e.to_string()));
        (Some(install(SignalKind::user_defined1())?), Some(install(SignalKind::hangup())?))
    } else {
        (None, None)
    };
    let mut control = options.control.take();
    tokio::pin!(shutdown);

    loop {
        service.connect_if_due().await?;
        service.start_next_survey().await;
        if service.once && service.once_result.is_some() {
            break;
        }
        let wake_at = service.next_wake();
        let wake = tokio::select! {
            () = &mut shutdown => Wake::Shutdown,
            inbound = recv(&mut service.connection) => Wake::Inbound(inbound),
            () = tokio::time::sleep_until(wake_at) => Wake::Timer,
            envelope = recv_control(&mut control) => match envelope {
                Some(envelope) => Wake::Control(envelope),
                None => Wake::ControlClosed,
            },
            Some(()) = recv_signal(&mut usr1) => Wake::SurveySignal,
            Some(()) = recv_signal(&mut hup) => Wake::ReloadSignal,
        };
        match wake {
            Wake::Shutdown => break,
            Wake::Inbound(inbound) => service.on_inbound(inbound).await,
            Wake::Timer => service.on_timer().await,
            Wake::Control(envelope) => service.on_control(envelope).await,
            Wake::ControlClosed => control = None,
            Wake::SurveySignal if service.settings.trigger_on_sigusr1 => {
                info!("SIGUSR1: survey requested");
                service.enqueue(SurveyRequest::default(), "sigusr1");
            }
            Wake::SurveySignal => info!("SIGUSR1 ignored (trigger.on_sigusr1 = false)"),
            Wake::ReloadSignal => service.reload(options.reload.as_mut()).await,
        }
    }
    service.stop().await;
    match (service.once, service.once_result) {
        (true, Some(status)) => Ok(Outcome::Surveyed(status)),
        (true, None) => Ok(Outcome::Interrupted),
        (false, _) => Ok(Outcome::Stopped),
    }
}

async fn recv(connection: &mut Connection) -> Result<Inbound, device::LinkError> {
    match connection {
        Connection::Identifying { link, .. } | Connection::Up { link, .. } => link.recv().await,
        Connection::Down { .. } => std::future::pending().await,
    }
}

async fn recv_control(
    control: &mut Option<mpsc::Receiver<ControlEnvelope>>,
) -> Option<ControlEnvelope> {
    match control {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

async fn recv_signal(signal: &mut Option<tokio::signal::unix::Signal>) -> Option<()> {
    match signal {
        Some(signal) => signal.recv().await,
        None => std::future::pending().await,
    }
}

impl Service {
    fn at(&self) -> Duration {
        Instant::now().duration_since(self.origin)
    }

    fn next_wake(&self) -> Instant {
        let mut wake = Instant::now() + Duration::from_secs(3600);
        let mut consider = |t: Instant| wake = wake.min(t);
        if let Some(running) = &self.running
            && let Some(timeout) = running.survey.poll_timeout()
        {
            consider(self.origin + timeout);
        }
        match &self.connection {
            Connection::Down { retry_at } => consider(*retry_at),
            Connection::Identifying { deadline, .. } => consider(*deadline),
            Connection::Up { .. } => {}
        }
        if let Some(t) = self.next_interval {
            consider(t);
        }
        if let Some((period, last)) = self.watchdog {
            consider(last + period);
        }
        wake
    }

    fn identity(&self) -> Option<&Identity> {
        match &self.connection {
            Connection::Up { identity, .. } => Some(identity),
            _ => None,
        }
    }

    // ---------------------------------------------------------------- connection

    async fn connect_if_due(&mut self) -> Result<(), DaemonError> {
        let Connection::Down { retry_at } = self.connection else { return Ok(()) };
        if Instant::now() < retry_at || self.stopping {
            return Ok(());
        }
        match device::open(&self.settings.port) {
            Ok(stream) => {
                info!(device = %self.settings.port.path.display(), "serial port open, identifying the sonde");
                let mut link = Link::new(stream);
                let deadline = Instant::now() + self.settings.identify_timeout;
                match link.send(&Command::Identify).await {
                    Ok(()) => self.connection = Connection::Identifying { link, deadline },
                    Err(err) => self.link_lost(&format!("identify: {err}")),
                }
            }
            Err(err) if self.once => return Err(DaemonError::Open(err.to_string())),
            Err(err) => {
                warn!(retry_in_s = self.backoff.as_secs_f64(), "{err}");
                self.schedule_reconnect();
            }
        }
        Ok(())
    }

    fn schedule_reconnect(&mut self) {
        self.connection = Connection::Down { retry_at: Instant::now() + self.backoff };
        self.backoff = (self.backoff * 2).min(self.settings.reconnect_max);
    }

    /// The link is gone: abort the survey in progress, close the port, reopen later.
    fn link_lost(&mut self, reason: &str) {
        let was_up = matches!(self.connection, Connection::Up { .. });
        if let Some(running) = &mut self.running {
            let at = Instant::now().duration_since(self.origin);
            running.survey.abort(&format!("link lost: {reason}"), at);
        }
        // Drain the aborted attempt (its `Send`s go nowhere: the port is being dropped).
        self.connection = Connection::Down { retry_at: Instant::now() };
        let _ = self.drain_survey();
        if was_up {
            warn!(reason, retry_in_s = self.backoff.as_secs_f64(), "link to the sonde lost");
        } else {
            warn!(reason, retry_in_s = self.backoff.as_secs_f64(), "sonde not usable");
        }
        if self.once && self.once_result.is_none() {
            self.once_result = Some(AttemptStatus::Aborted);
        }
        self.schedule_reconnect();
    }

    fn identified(&mut self, identity: Identity) {
        let Connection::Identifying { .. } = self.connection else { return };
        let Connection::Identifying { link, .. } =
            std::mem::replace(&mut self.connection, Connection::Down { retry_at: Instant::now() })
        else {
            unreachable!()
        };
        info!(
            model = %identity.model,
            serial = %identity.serial,
            firmware = %identity.firmware,
            protocol_version = identity.protocol_version,
            "sonde identified"
        );
        if self.ever_connected {
            self.counters.reconnects += 1;
        }
        self.ever_connected = true;
        self.backoff = self.settings.reconnect_min;
        self.connection = Connection::Up { link, identity };
    }

    async fn send_all(&mut self, commands: Vec<Command>) {
        for command in commands {
            let link = match &mut self.connection {
                Connection::Up { link, .. } | Connection::Identifying { link, .. } => link,
                Connection::Down { .. } => return,
            };
            debug!(?command, "send");
            if let Err(err) = link.send(&command).await {
                self.link_lost(&err.to_string());
                return;
            }
        }
    }

    // ---------------------------------------------------------------- inbound

    async fn on_inbound(&mut self, first: Result<Inbound, device::LinkError>) {
        let mut next = Some(first);
        while let Some(inbound) = next.take() {
            match inbound {
                Err(err) => {
                    self.link_lost(&err.to_string());
                    return;
                }
                Ok(inbound) => self.on_frame(inbound),
            }
            // Frames already decoded from the same read: handle them without another
            // trip through `select!` (at time-scale max a read holds a hundred frames).
            next = match &mut self.connection {
                Connection::Identifying { link, .. } | Connection::Up { link, .. } => {
                    link.try_recv().map(Ok)
                }
                Connection::Down { .. } => None,
            };
        }
        let commands = self.drain_survey();
        self.send_all(commands).await;
    }

    fn on_frame(&mut self, inbound: Inbound) {
        let at = self.at();
        match inbound {
            Inbound::Rejected(err) => {
                self.counters.errors += 1;
                debug!(%err, "line rejected by the codec");
                if let Some(running) = &mut self.running {
                    running.survey.handle(Event::DecodeError { at });
                }
            }
            Inbound::Message(message) => {
                self.counters.frames += 1;
                match &message {
                    Message::Identity(identity) => {
                        if let Connection::Identifying { .. } = self.connection {
                            self.identified(identity.clone());
                            return;
                        }
                    }
                    Message::Error { code, text } => {
                        warn!(code, text, "the sonde reports an error")
                    }
                    Message::Motor(MotorState::Fault { text }) if self.running.is_none() => {
                        warn!(text, "motor fault reported while idle")
                    }
                    _ => {}
                }
                let Some(running) = &mut self.running else { return };
                let sample =
                    if let Message::Sample(sample) = &message { Some(*sample) } else { None };
                running.survey.handle(Event::Message { message, at });
                if let (Some(sample), Some(raw)) = (sample, &mut running.raw) {
                    let phase = running.survey.sequencer().phase();
                    if let Err(err) = raw.record(&sample, phase) {
                        warn!("{err}; raw recording of this attempt stopped");
                        running.raw = None;
                    }
                }
            }
        }
    }

    // ---------------------------------------------------------------- timers

    async fn on_timer(&mut self) {
        let now = Instant::now();
        if let Some((period, last)) = self.watchdog
            && now >= last + period
        {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            self.watchdog = Some((period, now));
        }
        if let Connection::Identifying { deadline, .. } = self.connection
            && now >= deadline
        {
            let timeout_s = self.settings.identify_timeout.as_secs_f64();
            self.link_lost(&format!("the sonde did not answer identify within {timeout_s:.1} s"));
        }
        if let Some(t) = self.next_interval
            && now >= t
        {
            let every = self.settings.trigger_interval.unwrap_or(Duration::from_secs(3600));
            self.next_interval = Some(now + every);
            if self.queue.is_empty() && self.running.is_none() {
                info!(interval_s = every.as_secs_f64(), "interval trigger: survey");
                self.enqueue(SurveyRequest::default(), "interval");
            } else {
                debug!("interval trigger skipped: a survey is running or queued");
            }
        }
        let at = self.at();
        if let Some(running) = &mut self.running {
            running.survey.handle(Event::Tick { at });
        }
        let commands = self.drain_survey();
        self.send_all(commands).await;
    }

    // ---------------------------------------------------------------- surveys

    fn new_survey_id(&mut self) -> String {
        self.survey_serial += 1;
        let stamp = time::OffsetDateTime::now_utc();
        let format =
            time::macros::format_description!("[year][month][day]T[hour][minute][second]Z");
        let stamp = stamp.format(&format).unwrap_or_else(|_| "unknown".into());
        format!("{stamp}-{:04}", self.survey_serial)
    }

    fn enqueue(&mut self, request: SurveyRequest, trigger: &'static str) -> String {
        let id = self.new_survey_id();
        self.queue.push_back(Job {
            id: id.clone(),
            trigger,
            label: request.label,
            depth_m: request.depth_m,
            waiters: Vec::new(),
        });
        id
    }

    async fn start_next_survey(&mut self) {
        if self.running.is_some() || self.stopping {
            return;
        }
        if let Some(settings) = self.pending_settings.take() {
            self.apply_settings(settings);
        }
        if !matches!(self.connection, Connection::Up { .. }) {
            return;
        }
        let Some(job) = self.queue.pop_front() else { return };
        let solver_config = self.settings.solver.clone();
        let use_angles = self.settings.use_measured_board_angles;
        let solve: SolveFn = Box::new(move |capture: &Capture| {
            let mut capture = capture.clone();
            if !use_angles {
                capture.positions.iter_mut().for_each(|p| p.board_angle_rad = None);
            }
            crate::solver::solve(&capture, &solver_config)
        });
        let sequencer = Sequencer::new(self.settings.plan.clone());
        let mut survey = Survey::new(sequencer, solve, self.settings.max_attempts);
        info!(
            survey_id = %job.id,
            trigger = job.trigger,
            label = job.label.as_deref().unwrap_or(""),
            positions = ?self.settings.plan.positions,
            dwell_s = self.settings.plan.dwell_s,
            settle_s = self.settings.plan.settle_s,
            max_attempts = self.settings.max_attempts,
            "survey started"
        );
        survey.start(self.at());
        self.running = Some(Running {
            job,
            survey,
            raw: None,
            started: Instant::now(),
            attempt_started: Instant::now(),
            last_record: None,
        });
        let commands = self.drain_survey();
        self.send_all(commands).await;
    }

    /// Carries the survey's outputs out; returns the commands to send.
    fn drain_survey(&mut self) -> Vec<Command> {
        let mut commands = Vec::new();
        while let Some(output) = self.running.as_mut().and_then(|r| r.survey.poll()) {
            let Some(running) = &mut self.running else { break };
            match output {
                Output::Send(command) => commands.push(command),
                Output::Progress(action) => {
                    progress::log_action(&running.job.id, &action);
                    if let crate::sequencer::Action::DwellRejected { .. } = action {
                        self.counters.retries += 1;
                    }
                    if let crate::sequencer::Action::PositionDone(p) = &action {
                        self.counters.sequence_gaps += p.seq_gaps;
                    }
                }
                Output::AttemptStarted(attempt) => {
                    running.attempt_started = Instant::now();
                    let id = running.job.id.clone();
                    info!(survey_id = %id, attempt, max_attempts = self.settings.max_attempts, "attempt started");
                    if let Some(path) = self.settings.raw_samples_path(&id, attempt) {
                        match RawRecorder::create(&path) {
                            Ok(recorder) => running.raw = Some(recorder),
                            Err(err) => warn!("{err}; this attempt is not recorded raw"),
                        }
                    }
                }
                Output::Attempt(report) => self.journal_attempt(*report),
                Output::Finished(status) => self.finish_survey(status),
            }
        }
        commands
    }

    fn journal_attempt(&mut self, report: AttemptReport) {
        let Some(running) = &mut self.running else { return };
        let id = running.job.id.clone();
        if report.retrying {
            self.counters.retries += 1;
        }
        // Raw files first, so the record can point at them.
        let mut raw_files = None;
        if let Some(recorder) = running.raw.take() {
            let samples = recorder.samples();
            match recorder.finish() {
                Ok(samples_path) => {
                    let capture_path = self.settings.raw_capture_path(&id, report.attempt);
                    let mut capture_written = None;
                    if let (Some(path), Some(capture)) = (capture_path, &report.capture) {
                        match raw::write_capture(
                            &path,
                            report.attempt,
                            capture,
                            self.settings.use_measured_board_angles,
                        ) {
                            Ok(()) => capture_written = Some(path),
                            Err(err) => warn!("{err}"),
                        }
                    }
                    info!(survey_id = %id, samples, path = %samples_path.display(), "raw samples recorded");
                    raw_files = Some((
                        samples_path.display().to_string(),
                        capture_written.map(|p| p.display().to_string()),
                    ));
                }
                Err(err) => warn!("{err}"),
            }
        }
        let identity = match &self.connection {
            Connection::Up { identity, .. } => Some(identity.clone()),
            _ => None,
        };
        let device_path = self.settings.port.path.display().to_string();
        let meta = SurveyMeta {
            survey_id: &id,
            label: running.job.label.as_deref(),
            depth_m: running.job.depth_m,
            device: identity.as_ref(),
            device_path: &device_path,
            config_digest: &self.settings.config_digest,
            max_attempts: self.settings.max_attempts,
            expected_samples_per_dwell: self.settings.expected_samples_per_dwell,
        };
        let raw_refs = raw_files.as_ref().map(|(s, c)| (s.as_str(), c.as_deref().unwrap_or("")));
        let time_utc = journal::format_utc(time::OffsetDateTime::now_utc());
        let record = record::build(&meta, &report, &time_utc, raw_refs);
        progress::log_attempt(&id, &report, running.attempt_started.elapsed().as_secs_f64());
        match self.journal.append_value(&record) {
            Ok(()) => {
                // `ok` describes the last write (the `status` contract): a disk that recovers
                // shows healthy again, with the old error still in `last_error`.
                if !self.journal_health.ok {
                    info!(survey_id = %id, "journal writable again");
                }
                self.journal_health.ok = true;
                self.journal_health.records_written += 1;
            }
            Err(err) => {
                error!(survey_id = %id, "journal write failed, record kept in memory only: {err}");
                self.journal_health.ok = false;
                self.journal_health.write_errors += 1;
                self.journal_health.last_error = Some(err.to_string());
            }
        }
        running.last_record = Some(record.clone());
        self.last_record = Some(record);
    }

    fn finish_survey(&mut self, status: AttemptStatus) {
        let Some(running) = self.running.take() else { return };
        self.counters.surveys += 1;
        let elapsed = running.started.elapsed().as_secs_f64();
        let attempts = running.survey.attempt();
        match status {
            AttemptStatus::Accepted => {
                info!(survey_id = %running.job.id, attempts, wall_s = elapsed, "survey accepted")
            }
            _ => warn!(
                survey_id = %running.job.id,
                attempts,
                wall_s = elapsed,
                status = status.as_str(),
                "survey ended without an accepted result"
            ),
        }
        let record = running.last_record.unwrap_or(Value::Null);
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

    // ---------------------------------------------------------------- control

    async fn on_control(&mut self, envelope: ControlEnvelope) {
        let ControlEnvelope { request, reply } = envelope;
        debug!(command = request.command_name(), "control request");
        match request {
            Request::Survey(_) if self.queue.len() >= MAX_QUEUED_SURVEYS => {
                // Many clients are welcome, an unbounded backlog is not: a script stuck in a
                // loop must not queue a week of surveys or grow the daemon without limit.
                warn!(queued = self.queue.len(), "survey refused: the queue is full");
                let text = format!(
                    "survey queue full: {} surveys are already queued; wait for them or `cancel`",
                    self.queue.len()
                );
                let _ = reply.send(Reply::Error(text));
            }
            Request::Survey(survey) => {
                let wait = survey.wait;
                let ahead = self.queue.len() + usize::from(self.running.is_some());
                let id = self.enqueue(survey, "control");
                info!(survey_id = %id, ahead, "survey requested over the control socket");
                if wait {
                    if let Some(job) = self.queue.back_mut() {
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
                let record = self.last_record.clone();
                let _ = reply.send(Reply::Ok(ReplyBody::Last { record }));
            }
            Request::Cancel => {
                let mut ids = Vec::new();
                if let Some(running) = &mut self.running {
                    ids.push(running.job.id.clone());
                    let at = Instant::now().duration_since(self.origin);
                    running.survey.abort("cancelled by the operator", at);
                }
                for job in self.queue.drain(..) {
                    for waiter in job.waiters {
                        let text = format!("survey {} cancelled before it started", job.id);
                        let _ = waiter.send(Reply::Error(text));
                    }
                    ids.push(job.id);
                }
                info!(survey_ids = ?ids, "cancel requested");
                let _ = reply.send(Reply::Ok(ReplyBody::Cancelled { survey_ids: ids }));
                let commands = self.drain_survey();
                self.send_all(commands).await;
            }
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
        } else if self.running.is_some() {
            DaemonState::Surveying
        } else if matches!(self.connection, Connection::Up { .. }) {
            DaemonState::Idle
        } else {
            DaemonState::Connecting
        };
        StatusReport {
            state,
            survey_id: self.running.as_ref().map(|r| r.job.id.clone()),
            queued: self.queue.len(),
            board_position,
            board_locked,
            connected: matches!(self.connection, Connection::Up { .. }),
            device_path: self.settings.port.path.display().to_string(),
            device: self.identity().cloned(),
            counters: self.counters,
            journal: self.journal_health.clone(),
            last_result: self.last_record.as_ref().map(ResultSummary::from_record),
            uptime_s: self.origin.elapsed().as_secs_f64(),
        }
    }

    // ---------------------------------------------------------------- reload and stop

    async fn reload(&mut self, reload: Option<&mut ReloadFn>) {
        let Some(reload) = reload else {
            warn!("SIGHUP: no config file to reload (started without --config)");
            return;
        };
        match reload() {
            Ok(settings) => {
                if let Err(err) = settings.plan.validate() {
                    error!("SIGHUP: new configuration refused, keeping the old one: {err}");
                    return;
                }
                info!(config_digest = %settings.config_digest, "SIGHUP: configuration reloaded");
                if self.running.is_some() {
                    info!("the new configuration takes effect after the survey in progress");
                    self.pending_settings = Some(settings);
                } else {
                    self.apply_settings(settings);
                }
            }
            Err(err) => error!("SIGHUP: new configuration refused, keeping the old one: {err}"),
        }
    }

    fn apply_settings(&mut self, settings: Settings) {
        if settings.journal_path != self.settings.journal_path {
            match Journal::open(&settings.journal_path) {
                Ok(journal) => {
                    self.journal = journal;
                    self.journal_health = JournalHealth {
                        path: settings.journal_path.display().to_string(),
                        ok: true,
                        records_written: 0,
                        write_errors: 0,
                        last_error: None,
                    };
                }
                Err(err) => error!("cannot open the new journal, keeping the old one: {err}"),
            }
        }
        let port_changed = settings.port != self.settings.port;
        if settings.trigger_interval != self.settings.trigger_interval {
            self.next_interval = settings.trigger_interval.map(|every| Instant::now() + every);
        }
        self.settings = settings;
        if port_changed {
            info!(device = %self.settings.port.path.display(), "serial settings changed: reconnecting");
            self.backoff = self.settings.reconnect_min;
            self.connection = Connection::Down { retry_at: Instant::now() };
        }
    }

    async fn stop(&mut self) {
        self.stopping = true;
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        if let Some(running) = &mut self.running {
            let at = Instant::now().duration_since(self.origin);
            running.survey.abort("daemon shutting down", at);
        }
        let commands = self.drain_survey();
        // Best effort: stop the stream so the sonde is quiet, but never hang on a dead port.
        let _ = tokio::time::timeout(Duration::from_millis(500), self.send_all(commands)).await;
        for job in self.queue.drain(..) {
            for waiter in job.waiters {
                let _ = waiter.send(Reply::Error(format!(
                    "daemon shutting down: survey {} not started",
                    job.id
                )));
            }
        }
        info!("northfinder daemon stopped");
    }
}
