//! `northfinder run`: load the config (with command-line overrides), set up logging, and run
//! the daemon until SIGTERM/SIGINT (or, with `--once`, for one survey).

use std::path::PathBuf;
use std::process::ExitCode;

use super::output::complain;
use crate::config::{Config, Overrides};
use crate::control::{self, ControlSocket, ServerSettings};
use crate::daemon::{self, Options, Outcome, Settings};
use crate::journal::Status;
use crate::solver::ZAxis;

/// Exit status of `--once` when the survey ended without an accepted result.
pub(crate) const EXIT_NOT_ACCEPTED: u8 = 1;
/// Exit status when the daemon could not start (bad config, journal, port, ...).
pub(crate) const EXIT_STARTUP: u8 = 2;

/// Arguments of `northfinder run`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// The daemon's TOML config file (see config/northfinder.toml).
    #[arg(long, value_name = "FILE")]
    pub(crate) config: PathBuf,
    /// Serial device of the sonde (overrides serial.device).
    #[arg(long, value_name = "PATH")]
    pub(crate) device: Option<PathBuf>,
    /// Journal file (overrides journal.path).
    #[arg(long, value_name = "PATH")]
    pub(crate) journal: Option<PathBuf>,
    /// Site latitude, degrees north (overrides site.latitude_deg).
    #[arg(long, value_name = "L", allow_negative_numbers = true)]
    pub(crate) latitude_deg: Option<f64>,
    /// Which way the tool axis points, the mirror-ambiguity prior (overrides solver.z_axis).
    #[arg(long, value_name = "up|down", value_parser = parse_z_axis)]
    pub(crate) z_axis: Option<ZAxis>,
    /// Control socket path (overrides control.socket_path).
    #[arg(long, value_name = "PATH")]
    pub(crate) control_socket: Option<PathBuf>,
    /// Run one survey (with its re-captures), then exit: 0 if accepted, 1 if not, 2 if the
    /// daemon could not start.
    #[arg(long)]
    pub(crate) once: bool,
}

/// A `--z-axis` value that is neither `up` nor `down`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not `up` or `down`")]
pub(crate) struct ZAxisError(String);

/// Parses `up` or `down`.
pub(crate) fn parse_z_axis(text: &str) -> Result<ZAxis, ZAxisError> {
    match text {
        "up" => Ok(ZAxis::Up),
        "down" => Ok(ZAxis::Down),
        other => Err(ZAxisError(other.to_owned())),
    }
}

impl Args {
    fn overrides(&self) -> Overrides {
        Overrides {
            device: self.device.clone(),
            journal: self.journal.clone(),
            latitude_deg: self.latitude_deg,
            z_axis: self.z_axis,
            control_socket: self.control_socket.clone(),
        }
    }
}

/// Runs `northfinder run`.
pub(crate) fn run(args: Args) -> ExitCode {
    ignore_file_size_signal();
    let overrides = args.overrides();
    let config = match Config::load_with(&args.config, &overrides) {
        Ok(config) => config,
        Err(err) => {
            complain!("northfinder run: {err}");
            return ExitCode::from(EXIT_STARTUP);
        }
    };
    init_logging(&config);
    for warning in config.warnings() {
        tracing::warn!("{warning}");
    }
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(runtime) => runtime,
        Err(err) => {
            complain!("northfinder run: cannot start the async runtime: {err}");
            return ExitCode::from(EXIT_STARTUP);
        }
    };
    let config_path = args.config.clone();
    let reload: daemon::ReloadFn = Box::new(move || {
        let config = Config::load_with(&config_path, &overrides)?;
        Ok(Settings::from_config(&config)?)
    });
    let settings = Settings::from_config(&config);
    let control = config.control.enabled.then(|| ServerSettings::from_config(&config.control));
    let once = args.once;
    let outcome = runtime.block_on(async move {
        let settings = settings?;
        let shutdown = terminate_signal().map_err(daemon::DaemonError::Signals)?;
        // Bound before the daemon reports ready, so a bad socket setup stops the start.
        let events = control.as_ref().map(|server_settings| server_settings.events.clone());
        let (control_rx, server) = match control {
            None => (None, None),
            Some(server_settings) => {
                let socket = ControlSocket::bind(&server_settings)?;
                let (tx, rx) = tokio::sync::mpsc::channel(32);
                let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
                let stop = async move {
                    let _ = stop_rx.await;
                };
                let task = tokio::spawn(control::serve(socket, server_settings, tx, stop));
                (Some(rx), Some((stop_tx, task)))
            }
        };
        let options =
            Options { once, control: control_rx, reload: Some(reload), events, signals: true };
        let outcome = daemon::service::run(settings, options, shutdown).await;
        if let Some((stop_tx, task)) = server {
            let _ = stop_tx.send(());
            match task.await {
                Ok(Err(err)) => tracing::warn!("control socket: {err}"),
                Err(err) => tracing::warn!("control socket task: {err}"),
                Ok(Ok(())) => {}
            }
        }
        outcome
    });
    match outcome {
        Ok(Outcome::Stopped) | Ok(Outcome::Surveyed(Status::Accepted)) => ExitCode::SUCCESS,
        Ok(Outcome::Surveyed(status)) => {
            complain!("northfinder run: the survey ended {status}");
            ExitCode::from(EXIT_NOT_ACCEPTED)
        }
        Ok(Outcome::NotJournaled(status)) => {
            complain!(
                "northfinder run: the survey ended {status} but is not journaled (the journal \
                 could not take its record; the log holds it whole): not accepted"
            );
            ExitCode::from(EXIT_NOT_ACCEPTED)
        }
        Ok(Outcome::Interrupted) => {
            complain!("northfinder run: stopped before the survey ended");
            ExitCode::from(EXIT_NOT_ACCEPTED)
        }
        Err(err) => {
            tracing::error!("{err}");
            complain!("northfinder run: {err}");
            ExitCode::from(EXIT_STARTUP)
        }
    }
}

/// A future completing on SIGTERM or SIGINT (the handlers are installed before it returns).
pub(super) fn terminate_signal() -> std::io::Result<impl std::future::Future<Output = ()>> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = term.recv() => tracing::info!("SIGTERM: stopping"),
            _ = int.recv() => tracing::info!("SIGINT: stopping"),
        }
    })
}

/// Ignores SIGXFSZ, so a write past the file-size limit (`ulimit -f`, `LimitFSIZE=`) fails
/// with EFBIG, which the journal counts and reports like a full disk, instead of killing the
/// daemon mid-record (exit 153) with its socket left behind and the survey lost.
fn ignore_file_size_signal() {
    use nix::sys::signal::{SigHandler, Signal, signal};
    // SAFETY: installs SIG_IGN, no handler code; nothing else in the process sets this signal.
    if let Err(err) = unsafe { signal(Signal::SIGXFSZ, SigHandler::SigIgn) } {
        complain!("northfinder run: cannot ignore SIGXFSZ: {err}");
    }
}

fn init_logging(config: &Config) {
    // A bad RUST_LOG must not stop a survey daemon: say so and fall back to the config's level
    // (which the config validation has already checked).
    if let Err(err @ crate::logging::LoggingError::BadFilter { .. }) =
        crate::logging::init_from_config(&config.log)
    {
        complain!("northfinder run: {err}; using log.level = {:?}", config.log.level);
        let _ = crate::logging::install(config.log.format, "log.level", &config.log.level);
    }
}
