//! The link to the sonde, the shell around the pure [`LinkMonitor`]: open and close the port,
//! write what the monitor asks, and carry its verdicts (up, lost, refused, reset) to the
//! survey, the logs and the watchers.

use std::time::Duration;

use tokio::time::Instant;
use tracing::{debug, error, info, warn};

use super::DaemonError;
use super::link_monitor::{LinkAction, LinkMonitor, LinkPhase};
use super::service::Service;
use crate::device::{self, Inbound, Link};
use crate::journal::Status;
use crate::protocol::{Command, Identity, Message};

type SerialLink = Link<tokio_serial::SerialStream>;

/// The port (while open) and the link's state machine.
pub(super) struct Connection {
    port: Option<SerialLink>,
    pub(super) monitor: LinkMonitor,
    /// Whether a sonde was ever identified (so the next identify counts as a reconnect).
    ever_connected: bool,
}

impl Connection {
    /// Down, due to open at once.
    pub(super) fn new(monitor: LinkMonitor) -> Self {
        Self { port: None, monitor, ever_connected: false }
    }

    /// Identified and usable.
    pub(super) fn is_up(&self) -> bool {
        self.monitor.is_up()
    }

    /// The identity of the sonde, while up.
    pub(super) fn identity(&self) -> Option<&Identity> {
        self.monitor.identity()
    }

    /// Drops the port (if open) and reopens it at once with the backoff reset (new serial
    /// settings).
    pub(super) fn restart(&mut self, at: Duration) {
        self.port = None;
        self.monitor.restart(at);
    }

    /// The next frame from the sonde; pending forever while the port is closed.
    pub(super) async fn recv(&mut self) -> Result<Inbound, device::LinkError> {
        match &mut self.port {
            Some(link) => link.recv().await,
            None => std::future::pending().await,
        }
    }

    /// A frame already decoded from the last read, if any.
    pub(super) fn try_recv(&mut self) -> Option<Inbound> {
        self.port.as_mut()?.try_recv()
    }
}

impl Service {
    /// Runs the link's state machine at host time now: opens the port when due, writes what it
    /// asks, and acts on its verdicts.
    pub(super) async fn drive_link(&mut self) -> Result<(), DaemonError> {
        let at = self.at();
        if !self.stopping {
            self.connection.monitor.tick(at);
        }
        self.link_actions().await
    }

    /// Carries out the monitor's pending actions.
    pub(super) async fn link_actions(&mut self) -> Result<(), DaemonError> {
        while let Some(action) = self.connection.monitor.poll() {
            match action {
                LinkAction::Open if self.stopping => {}
                LinkAction::Open => self.open_port()?,
                LinkAction::Send(command) => {
                    let Some(link) = &mut self.connection.port else { continue };
                    debug!(?command, "send");
                    if let Err(err) = link.send(&command).await {
                        self.connection.monitor.lost(self.at(), &err.to_string());
                    }
                }
                LinkAction::Lost { reason, was_up } => {
                    self.connection.port = None;
                    self.link_down(&reason);
                    let retry_in_s = self.retry_in_s();
                    if was_up {
                        warn!(reason, retry_in_s, "link to the sonde lost");
                    } else {
                        warn!(reason, retry_in_s, "sonde not usable");
                    }
                }
                LinkAction::Refused { reason } => {
                    self.connection.port = None;
                    self.link_down(&reason);
                    let retry_in_s = self.retry_in_s();
                    error!(reason, retry_in_s, "sonde refused");
                }
                LinkAction::Up(identity) => self.identified(identity),
                LinkAction::Reset(identity) => {
                    let reason = format!(
                        "sonde reset (it identified itself unasked: serial {}, firmware {})",
                        identity.serial, identity.firmware
                    );
                    warn!(reason, "sonde reset: identifying it again");
                    self.abort_for_link(&reason);
                    let device_path = self.settings.port.path.display().to_string();
                    self.events.publish(&super::events::link_down(&device_path, &reason));
                }
            }
        }
        Ok(())
    }

    fn open_port(&mut self) -> Result<(), DaemonError> {
        let at = self.at();
        match device::open(&self.settings.port) {
            Ok(stream) => {
                info!(device = %self.settings.port.path.display(), "serial port open, identifying the sonde");
                self.connection.port = Some(Link::new(stream));
                self.connection.monitor.opened(at);
            }
            Err(err) if self.once => return Err(DaemonError::Open(err)),
            Err(err) => {
                let reason = err.to_string();
                self.connection.monitor.open_failed(at, &reason);
                warn!(retry_in_s = self.retry_in_s(), "{reason}");
            }
        }
        Ok(())
    }

    /// While down, seconds until the port is reopened (logged with a loss).
    fn retry_in_s(&self) -> f64 {
        self.connection.monitor.retry_in(self.at()).unwrap_or_default().as_secs_f64()
    }

    /// The port failed (EOF, a read or write error): the link is lost.
    pub(super) async fn port_failed(&mut self, reason: &str) {
        self.connection.monitor.lost(self.at(), reason);
        // Only `Open` can fail, and it is never queued by a loss.
        let _ = self.link_actions().await;
    }

    /// The attempt in progress is void (link lost, sonde reset): journaled `aborted`, tried
    /// again once the link is back if the survey has retries left.
    fn abort_for_link(&mut self, reason: &str) {
        if let Some(running) = &mut self.running {
            running.survey.link_lost(reason, self.origin.elapsed());
        }
        // Its `Send`s go nowhere that matters: the port is closed or being re-identified.
        let _ = self.drain_survey();
    }

    /// The link is down: the survey's attempt is aborted, watchers are told.
    fn link_down(&mut self, reason: &str) {
        self.abort_for_link(&format!("link lost: {reason}"));
        let device_path = self.settings.port.path.display().to_string();
        self.events.publish(&super::events::link_down(&device_path, reason));
        if self.once && self.once_result.is_none() && self.running.is_none() {
            self.once_result = Some(Status::Aborted);
        }
    }

    /// A frame for the link's state machine (identities, status replies).
    pub(super) fn link_frame(&mut self, message: &Message) {
        let at = self.at();
        self.connection.monitor.on_message(message, at);
    }

    /// The sonde is identified and usable.
    fn identified(&mut self, identity: Identity) {
        info!(
            model = %identity.model,
            serial = %identity.serial,
            firmware = %identity.firmware,
            protocol_version = identity.protocol_version,
            "sonde identified"
        );
        if self.connection.ever_connected {
            self.counters.reconnects += 1;
        }
        self.connection.ever_connected = true;
        self.events.publish(&crate::control::Event::Link {
            state: crate::control::events::LinkState::Up,
            device_path: self.settings.port.path.display().to_string(),
            device: Some(identity),
            reason: None,
        });
    }

    /// Writes `commands` to the sonde; a failed write loses the link.
    pub(super) async fn send_all(&mut self, commands: Vec<Command>) {
        for command in commands {
            let Some(link) = &mut self.connection.port else { return };
            debug!(?command, "send");
            if let Err(err) = link.send(&command).await {
                self.port_failed(&err.to_string()).await;
                return;
            }
        }
    }

    /// Whether the link is identified with no status poll in flight.
    pub(super) fn link_ready(&self) -> bool {
        self.connection.monitor.ready_for_survey()
    }

    /// The link's phase and since when, for `status`.
    pub(super) fn link_phase(&self) -> (LinkPhase, Duration) {
        (self.connection.monitor.phase(), self.connection.monitor.since())
    }

    /// When the link wants a wake.
    pub(super) fn link_deadline(&self) -> Option<Instant> {
        // `checked_add`: a time that far out (no wake due) is no wake at all.
        self.connection.monitor.poll_timeout().and_then(|t| self.origin.checked_add(t))
    }
}
