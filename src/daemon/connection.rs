//! The link to the sonde, the shell around the pure [`LinkMonitor`]: open and close the port,
//! write what the monitor asks, log its verdicts (up, lost, refused, reset) and hand them to
//! the loop as [`LinkEffect`]s for the survey and the watchers.

use std::time::Duration;

use tokio::time::Instant;
use tracing::{debug, error, info, warn};

use super::DaemonError;
use super::link_monitor::{LinkAction, LinkMonitor, LinkPhase};
use super::settings::LinkSettings;
use crate::device::{self, Inbound, Link};
use crate::protocol::{Command, Identity, Message};

type SerialLink = Link<tokio_serial::SerialStream>;

/// What the rest of the daemon must know of the link's verdicts (the connection has logged
/// them and closed the port where they say so).
#[derive(Debug)]
pub(super) enum LinkEffect {
    /// Lost, or the sonde refused: the port is closed and reopened after the backoff.
    Down { reason: String },
    /// The sonde is identified and usable; `reconnect`: one had been before.
    Up { identity: Identity, reconnect: bool },
    /// The sonde reset itself and is being identified again (the port stays open).
    Reset { reason: String },
}

/// The port (while open) and the link's state machine.
pub(super) struct Connection {
    port: Option<SerialLink>,
    monitor: LinkMonitor,
    /// Host time zero of the monitor's `at` (the loop's origin).
    origin: Instant,
    /// `--once`: a port that does not open ends the run instead of being retried.
    once: bool,
    /// Whether a sonde was ever identified (so the next identify counts as a reconnect).
    ever_connected: bool,
}

impl Connection {
    /// Down, due to open at once, with the link's timing from `link`.
    pub(super) fn new(link: &LinkSettings, origin: Instant, once: bool) -> Self {
        let monitor = LinkMonitor::new(link.times, Duration::ZERO);
        Self { port: None, monitor, origin, once, ever_connected: false }
    }

    fn at(&self) -> Duration {
        Instant::now().duration_since(self.origin)
    }

    /// Identified and usable.
    pub(super) fn is_up(&self) -> bool {
        self.monitor.is_up()
    }

    /// Identified with no status poll in flight: a survey may start.
    pub(super) fn ready_for_survey(&self) -> bool {
        self.monitor.ready_for_survey()
    }

    /// The identity of the sonde, while up.
    pub(super) fn identity(&self) -> Option<&Identity> {
        self.monitor.identity()
    }

    /// The link's phase and since when (host time since the origin), for `status`.
    pub(super) fn phase(&self) -> (LinkPhase, Duration) {
        (self.monitor.phase(), self.monitor.since())
    }

    /// Why the link is down, if it is.
    pub(super) fn reason(&self) -> Option<&str> {
        self.monitor.reason()
    }

    /// When the link wants a wake.
    pub(super) fn deadline(&self) -> Option<Instant> {
        // `checked_add`: a time that far out (no wake due) is no wake at all.
        self.monitor.poll_timeout().and_then(|t| self.origin.checked_add(t))
    }

    /// The idle-link probe pauses while a survey attempt runs.
    pub(super) fn set_surveying(&mut self, surveying: bool) {
        let at = self.at();
        self.monitor.set_surveying(surveying, at);
    }

    /// A frame for the link's state machine (identities, status replies).
    pub(super) fn on_message(&mut self, message: &Message) {
        let at = self.at();
        self.monitor.on_message(message, at);
    }

    /// The survey found the link silent: it counts as lost (closed and reopened on the
    /// connection's next turn).
    pub(super) fn lost(&mut self, reason: &str) {
        let at = self.at();
        self.monitor.lost(at, reason);
    }

    /// New settings (reload): the new timing, and with a new port a reconnect at once with the
    /// backoff reset.
    pub(super) fn apply(&mut self, link: &LinkSettings, port_changed: bool) {
        self.monitor.set_times(link.times);
        if port_changed {
            info!(device = %link.port.path.display(), "serial settings changed: reconnecting");
            let at = self.at();
            self.port = None;
            self.monitor.restart(at);
        }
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

    /// Runs the link's state machine at host time now (unless `stopping`): opens the port when
    /// due, writes what it asks, and returns its verdicts.
    pub(super) async fn drive(
        &mut self,
        link: &LinkSettings,
        stopping: bool,
    ) -> Result<Vec<LinkEffect>, DaemonError> {
        if !stopping {
            let at = self.at();
            self.monitor.tick(at);
        }
        self.actions(link, stopping).await
    }

    /// Carries out the monitor's pending actions; returns its verdicts. Only an `Open` can
    /// fail (`--once`), and only a tick queues one.
    pub(super) async fn actions(
        &mut self,
        link: &LinkSettings,
        stopping: bool,
    ) -> Result<Vec<LinkEffect>, DaemonError> {
        let mut effects = Vec::new();
        while let Some(action) = self.monitor.poll() {
            match action {
                LinkAction::Open if stopping => {}
                LinkAction::Open => self.open_port(link)?,
                LinkAction::Send(command) => {
                    let Some(port) = &mut self.port else { continue };
                    debug!(?command, "send");
                    if let Err(err) = port.send(&command).await {
                        let at = self.at();
                        self.monitor.lost(at, &err.to_string());
                    }
                }
                LinkAction::Lost { reason, was_up } => {
                    self.port = None;
                    let retry_in_s = self.retry_in_s();
                    if was_up {
                        warn!(reason, retry_in_s, "link to the sonde lost");
                    } else {
                        warn!(reason, retry_in_s, "sonde not usable");
                    }
                    effects.push(LinkEffect::Down { reason });
                }
                LinkAction::Refused { reason } => {
                    self.port = None;
                    let retry_in_s = self.retry_in_s();
                    error!(reason, retry_in_s, "sonde refused");
                    effects.push(LinkEffect::Down { reason });
                }
                LinkAction::Up(identity) => {
                    info!(
                        model = %identity.model,
                        serial = %identity.serial,
                        firmware = %identity.firmware,
                        protocol_version = identity.protocol_version,
                        "sonde identified"
                    );
                    let reconnect = self.ever_connected;
                    self.ever_connected = true;
                    effects.push(LinkEffect::Up { identity, reconnect });
                }
                LinkAction::Reset(identity) => {
                    let reason = format!(
                        "sonde reset (it identified itself unasked: serial {}, firmware {})",
                        identity.serial, identity.firmware
                    );
                    warn!(reason, "sonde reset: identifying it again");
                    effects.push(LinkEffect::Reset { reason });
                }
            }
        }
        Ok(effects)
    }

    fn open_port(&mut self, link: &LinkSettings) -> Result<(), DaemonError> {
        let at = self.at();
        match device::open(&link.port) {
            Ok(stream) => {
                info!(device = %link.port.path.display(), "serial port open, identifying the sonde");
                self.port = Some(Link::new(stream));
                self.monitor.opened(at);
            }
            Err(err) if self.once => return Err(DaemonError::Open(err)),
            Err(err) => {
                let reason = err.to_string();
                self.monitor.open_failed(at, &reason);
                warn!(retry_in_s = self.retry_in_s(), "{reason}");
            }
        }
        Ok(())
    }

    /// While down, seconds until the port is reopened (logged with a loss).
    fn retry_in_s(&self) -> f64 {
        self.monitor.retry_in(self.at()).unwrap_or_default().as_secs_f64()
    }

    /// The port failed (EOF, a read or write error): the link is lost.
    pub(super) async fn failed(
        &mut self,
        reason: &str,
        link: &LinkSettings,
        stopping: bool,
    ) -> Vec<LinkEffect> {
        let at = self.at();
        self.monitor.lost(at, reason);
        // Only `Open` can fail, and it is never queued by a loss.
        self.actions(link, stopping).await.unwrap_or_default()
    }

    /// Writes `commands` to the sonde; a failed write loses the link (its verdicts returned).
    pub(super) async fn send_all(
        &mut self,
        commands: Vec<Command>,
        link: &LinkSettings,
        stopping: bool,
    ) -> Vec<LinkEffect> {
        for command in commands {
            let Some(port) = &mut self.port else { break };
            debug!(?command, "send");
            if let Err(err) = port.send(&command).await {
                return self.failed(&err.to_string(), link, stopping).await;
            }
        }
        Vec::new()
    }
}
