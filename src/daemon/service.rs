//! The daemon's main loop: one task that owns the link, the survey, the queue and the journal,
//! and wakes on bytes from the sonde, timers, control requests and signals.
//!
//! Everything that decides lives in the pure cores ([`crate::sequencer`],
//! [`super::attempts`]); this loop moves bytes and time into them and carries their outputs to
//! the port, the journal, the raw files, the logs and the control clients. Each part of the
//! state has its own file: `connection`, `jobs`, `running`, `sink`, `control`, `reload`.

use std::future::Future;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio::time::Instant;
use tracing::{debug, info, warn};

use super::connection::Connection;
use super::jobs::{JobQueue, Trigger};
use super::link_monitor::LinkMonitor;
use super::reload::Watchdog;
use super::running::Running;
use super::settings::Settings;
use super::sink::JournalSink;
use super::{ControlEnvelope, DaemonError, Options, Outcome};
use crate::control::{Counters, Reply, SurveyRequest};
use crate::device::{self, Inbound};
use crate::journal::Status;
use crate::protocol::{Message, MotorState};
use crate::sequencer::Event;

pub use super::jobs::MAX_QUEUED_SURVEYS;

enum Wake {
    Shutdown,
    Inbound(Result<Inbound, device::LinkError>),
    Timer,
    Control(ControlEnvelope),
    ControlClosed,
    SurveySignal,
    ReloadSignal,
}

/// The daemon's state, one field per part (each part's file says what it does with it).
pub(super) struct Service {
    pub(super) settings: Settings,
    /// A reloaded configuration waiting for the survey in progress to end.
    pub(super) pending_settings: Option<Settings>,
    pub(super) sink: JournalSink,
    /// Host time zero of the pure cores' `at` parameters.
    pub(super) origin: Instant,
    pub(super) connection: Connection,
    pub(super) jobs: JobQueue,
    pub(super) running: Option<Running>,
    pub(super) counters: Counters,
    pub(super) watchdog: Option<Watchdog>,
    pub(super) once: bool,
    /// Loads the configuration again (SIGHUP, control `reload`).
    pub(super) reload_fn: Option<super::ReloadFn>,
    /// Progress events for watchers.
    pub(super) events: super::events::Publisher,
    pub(super) once_result: Option<Status>,
    pub(super) stopping: bool,
}

/// Runs the loop until `shutdown` completes (or, with `once`, the survey ends).
pub(crate) async fn run(
    settings: Settings,
    mut options: Options,
    shutdown: impl Future<Output = ()>,
) -> Result<Outcome, DaemonError> {
    tokio::pin!(shutdown);
    // The journal is opened and read back on a thread of its own while this task still
    // answers SIGTERM/SIGINT: a journal on a stalled filesystem (a hung NFS server, a file
    // under another process's lease) must not make the daemon unstoppable.
    let sink = tokio::select! {
        opened = open_journal(&settings.journal_path) => opened?,
        () = &mut shutdown => {
            info!(journal = %settings.journal_path.display(), "stopped while opening the journal");
            return Ok(if options.once { Outcome::Interrupted } else { Outcome::Stopped });
        }
    };
    sink.refresh_index_after_start();
    let now = Instant::now();
    let jobs = JobQueue::new(settings.trigger_interval, now, sink.last_survey_serial());
    let mut service = Service {
        sink,
        pending_settings: None,
        origin: now,
        connection: Connection::new(LinkMonitor::new(settings.link_times(), Duration::ZERO)),
        jobs,
        running: None,
        counters: Counters::default(),
        watchdog: Watchdog::from_systemd(now),
        once: options.once,
        reload_fn: options.reload.take(),
        events: super::events::Publisher::new(options.events.take()),
        once_result: None,
        stopping: false,
        settings,
    };
    if service.once {
        service.jobs.push(SurveyRequest::default(), Trigger::Once);
    } else if service.settings.trigger_at_start {
        service.jobs.push(SurveyRequest::default(), Trigger::Start);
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
        let install = |kind| signal(kind).map_err(DaemonError::Signals);
        (Some(install(SignalKind::user_defined1())?), Some(install(SignalKind::hangup())?))
    } else {
        (None, None)
    };
    let mut control = options.control.take();

    loop {
        service.drive_link().await?;
        service.start_next_survey().await;
        service.sync_probe();
        if service.once && service.once_result.is_some() {
            break;
        }
        let wake_at = service.next_wake();
        let wake = tokio::select! {
            () = &mut shutdown => Wake::Shutdown,
            inbound = service.connection.recv() => Wake::Inbound(inbound),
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
                service.jobs.push(SurveyRequest::default(), Trigger::Sigusr1);
            }
            Wake::SurveySignal => info!("SIGUSR1 ignored (trigger.on_sigusr1 = false)"),
            Wake::ReloadSignal => {
                let _ = service.reload("SIGHUP");
            }
        }
    }
    service.stop().await;
    match (service.once, service.once_result) {
        (true, Some(status)) => Ok(Outcome::Surveyed(status)),
        (true, None) => Ok(Outcome::Interrupted),
        (false, _) => Ok(Outcome::Stopped),
    }
}

/// [`JournalSink::open`] on a thread of its own. A plain thread rather than tokio's blocking
/// pool: the runtime waits for its blocking tasks when it shuts down, and a thread stuck in
/// `open` must not hold up the exit once the daemon is told to stop.
async fn open_journal(path: &std::path::Path) -> Result<JournalSink, DaemonError> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    let owned = path.to_owned();
    let spawned = std::thread::Builder::new().name("journal-open".into()).spawn(move || {
        let _ = tx.send(JournalSink::open(&owned));
    });
    match spawned {
        Ok(_) => match rx.await {
            Ok(opened) => opened,
            // The thread panicked before answering.
            Err(_) => Err(DaemonError::JournalOpenPanicked { path: path.to_owned() }),
        },
        // No thread to be had: open it here, unguarded.
        Err(_) => JournalSink::open(path),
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
    /// Host time since the daemon started, the `at` of the pure cores.
    pub(super) fn at(&self) -> Duration {
        Instant::now().duration_since(self.origin)
    }

    /// The idle-link probe pauses while a survey attempt runs.
    fn sync_probe(&mut self) {
        let surveying = self.running.as_ref().is_some_and(|r| r.survey.is_running());
        let at = self.at();
        self.connection.monitor.set_surveying(surveying, at);
    }

    fn next_wake(&self) -> Instant {
        let mut wake = Instant::now() + Duration::from_secs(3600);
        let mut consider = |t: Instant| wake = wake.min(t);
        if let Some(running) = &self.running
            && let Some(timeout) = running.survey.poll_timeout()
        {
            consider(self.origin + timeout);
        }
        if let Some(t) = self.link_deadline() {
            consider(t);
        }
        if let Some(t) = self.jobs.next_interval() {
            consider(t);
        }
        if let Some(watchdog) = &self.watchdog {
            consider(watchdog.due_at());
        }
        wake
    }

    async fn on_inbound(&mut self, first: Result<Inbound, device::LinkError>) {
        let mut next = Some(first);
        while let Some(inbound) = next.take() {
            match inbound {
                Err(err) => {
                    self.port_failed(&err.to_string()).await;
                    return;
                }
                Ok(inbound) => self.on_frame(inbound),
            }
            // A reset or a refusal acts before the next frame reaches the survey. Only an
            // `Open` can fail, and frames never queue one.
            let _ = self.link_actions().await;
            // Frames already decoded from the same read: handle them without another
            // trip through `select!` (at time-scale max a read holds a hundred frames).
            next = self.connection.try_recv().map(Ok);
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
                self.link_frame(&message);
                match &message {
                    // The link's business (identification, reset), never the survey's.
                    Message::Identity(_) => return,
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
                    let written = match &mut running.static_recording {
                        Some(recording) => {
                            recording.on_sample(&running.job.id, &sample, phase, raw)
                        }
                        None => raw.record(&sample, phase),
                    };
                    if let Err(err) = written {
                        warn!("{err}; raw recording of this attempt stopped");
                        running.raw = None;
                        if running.static_recording.is_some() {
                            // The file is the recording: stop rather than hold the sonde for
                            // hours recording nothing.
                            running.survey.abort(&err.to_string(), at);
                        }
                    }
                }
            }
        }
    }

    async fn on_timer(&mut self) {
        let now = Instant::now();
        if let Some(watchdog) = &mut self.watchdog {
            watchdog.pet_if_due(now);
        }
        let every = self.settings.trigger_interval.unwrap_or(Duration::from_secs(3600));
        if self.jobs.interval_due(now, every) {
            if self.jobs.is_empty() && self.running.is_none() {
                info!(interval_s = every.as_secs_f64(), "interval trigger: survey");
                self.jobs.push(SurveyRequest::default(), Trigger::Interval);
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
        let dropped: Vec<_> = self.jobs.drain().collect();
        for job in dropped {
            let text = format!("daemon shutting down: survey {} not started", job.id);
            self.publish_not_started(&job.id, &text);
            for waiter in job.waiters {
                let _ = waiter
                    .send(Reply::error(crate::control::ErrorCode::ShuttingDown, text.clone()));
            }
        }
        info!("northfinder daemon stopped");
    }
}
