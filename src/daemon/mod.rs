//! The daemon: survey triggers, the sequencer driven over the device, the journal.
//!
//! [`run`] is the whole daemon behind `northfinder run`: it connects to the sonde (and
//! reconnects with backoff), runs surveys when triggered (at start, every N seconds, SIGUSR1,
//! the control socket), re-captures while S exceeds the threshold, journals every attempt, and
//! stops cleanly when `shutdown` completes.

pub mod attempts;
pub mod progress;
pub mod raw;
pub mod record;
pub mod service;
pub mod settings;

use std::future::Future;

pub use attempts::AttemptStatus;
pub use service::{Options, ReloadFn};
pub use settings::Settings;

pub use crate::control::Envelope as ControlEnvelope;

/// How the daemon ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Stopped on request.
    Stopped,
    /// `--once`: the survey ended with this status.
    Surveyed(AttemptStatus),
    /// `--once`: stopped before the survey ended.
    Interrupted,
}

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The survey plan is unusable.
    #[error("survey plan: {0}")]
    Plan(crate::sequencer::PlanError),
    /// The journal could not be opened.
    #[error("{0}")]
    Journal(String),
    /// The serial port could not be opened (`--once` only; the daemon retries).
    #[error("{0}")]
    Open(String),
    /// The control socket could not be set up.
    #[error("{0}")]
    Control(String),
    /// Signal handlers could not be installed.
    #[error("cannot install signal handlers: {0}")]
    Signals(String),
}

/// Runs the daemon with `settings` until `shutdown` completes.
pub async fn run(
    settings: Settings,
    shutdown: impl Future<Output = ()>,
) -> Result<Outcome, DaemonError> {
    let options = Options { once: false, control: None, reload: None, signals: true };
    service::run(settings, options, shutdown).await
}
