//! The link to the sonde: open the port, identify the sonde, and reopen a lost link with
//! exponential backoff (never a busy loop).

use std::time::Duration;

use tokio::time::Instant;
use tracing::{debug, info, warn};

use super::DaemonError;
use super::attempts::AttemptStatus;
use super::service::Service;
use crate::device::{self, Inbound, Link};
use crate::protocol::{Command, Identity};

type SerialLink = Link<tokio_serial::SerialStream>;

enum LinkState {
    /// No port; reopen at `retry_at`.
    Down { retry_at: Instant },
    /// Port open, waiting for the identity until `deadline`.
    Identifying { link: SerialLink, deadline: Instant },
    /// Identified and usable.
    Up { link: SerialLink, identity: Identity },
}

/// The port's state and the reconnect backoff.
pub(super) struct Connection {
    state: LinkState,
    /// Pause before the next reopen; doubles up to `reconnect_max`, reset on identify.
    backoff: Duration,
    /// Whether a sonde was ever identified (so the next identify counts as a reconnect).
    ever_connected: bool,
}

impl Connection {
    /// Down, due to open at `now`.
    pub(super) fn new(now: Instant, backoff: Duration) -> Self {
        Self { state: LinkState::Down { retry_at: now }, backoff, ever_connected: false }
    }

    /// Identified and usable.
    pub(super) fn is_up(&self) -> bool {
        matches!(self.state, LinkState::Up { .. })
    }

    pub(super) fn is_identifying(&self) -> bool {
        matches!(self.state, LinkState::Identifying { .. })
    }

    /// The identity of the sonde, while up.
    pub(super) fn identity(&self) -> Option<&Identity> {
        match &self.state {
            LinkState::Up { identity, .. } => Some(identity),
            _ => None,
        }
    }

    /// When the connection wants a wake: the reopen time or the identify deadline.
    pub(super) fn deadline(&self) -> Option<Instant> {
        match &self.state {
            LinkState::Down { retry_at } => Some(*retry_at),
            LinkState::Identifying { deadline, .. } => Some(*deadline),
            LinkState::Up { .. } => None,
        }
    }

    /// The identify deadline, while identifying.
    pub(super) fn identify_deadline(&self) -> Option<Instant> {
        match &self.state {
            LinkState::Identifying { deadline, .. } => Some(*deadline),
            _ => None,
        }
    }

    fn link_mut(&mut self) -> Option<&mut SerialLink> {
        match &mut self.state {
            LinkState::Identifying { link, .. } | LinkState::Up { link, .. } => Some(link),
            LinkState::Down { .. } => None,
        }
    }

    /// The next frame from the sonde; pending forever while the port is closed.
    pub(super) async fn recv(&mut self) -> Result<Inbound, device::LinkError> {
        match self.link_mut() {
            Some(link) => link.recv().await,
            None => std::future::pending().await,
        }
    }

    /// A frame already decoded from the last read, if any.
    pub(super) fn try_recv(&mut self) -> Option<Inbound> {
        self.link_mut()?.try_recv()
    }

    /// Drops the port (if open) and reopens it at once with the backoff reset (new serial
    /// settings).
    pub(super) fn restart(&mut self, backoff: Duration) {
        self.backoff = backoff;
        self.state = LinkState::Down { retry_at: Instant::now() };
    }

    fn schedule_reconnect(&mut self, reconnect_max: Duration) {
        self.state = LinkState::Down { retry_at: Instant::now() + self.backoff };
        self.backoff = (self.backoff * 2).min(reconnect_max);
    }
}

impl Service {
    /// Opens the port and sends `Identify` if the reopen time has come.
    pub(super) async fn connect_if_due(&mut self) -> Result<(), DaemonError> {
        let LinkState::Down { retry_at } = self.connection.state else { return Ok(()) };
        if Instant::now() < retry_at || self.stopping {
            return Ok(());
        }
        match device::open(&self.settings.port) {
            Ok(stream) => {
                info!(device = %self.settings.port.path.display(), "serial port open, identifying the sonde");
                let mut link = Link::new(stream);
                let deadline = Instant::now() + self.settings.identify_timeout;
                match link.send(&Command::Identify).await {
                    Ok(()) => self.connection.state = LinkState::Identifying { link, deadline },
                    Err(err) => self.link_lost(&format!("identify: {err}")),
                }
            }
            Err(err) if self.once => return Err(DaemonError::Open(err)),
            Err(err) => {
                warn!(retry_in_s = self.connection.backoff.as_secs_f64(), "{err}");
                self.connection.schedule_reconnect(self.settings.reconnect_max);
            }
        }
        Ok(())
    }

    /// The link is gone: abort the survey in progress, close the port, reopen later.
    pub(super) fn link_lost(&mut self, reason: &str) {
        let was_up = self.connection.is_up();
        if let Some(running) = &mut self.running {
            let at = Instant::now().duration_since(self.origin);
            running.survey.abort(&format!("link lost: {reason}"), at);
        }
        // Drain the aborted attempt (its `Send`s go nowhere: the port is being dropped).
        self.connection.state = LinkState::Down { retry_at: Instant::now() };
        let _ = self.drain_survey();
        let retry_in_s = self.connection.backoff.as_secs_f64();
        let device_path = self.settings.port.path.display().to_string();
        self.events.publish(&super::events::link_down(&device_path, reason));
        if was_up {
            warn!(reason, retry_in_s, "link to the sonde lost");
        } else {
            warn!(reason, retry_in_s, "sonde not usable");
        }
        if self.once && self.once_result.is_none() {
            self.once_result = Some(AttemptStatus::Aborted);
        }
        self.connection.schedule_reconnect(self.settings.reconnect_max);
    }

    /// The sonde answered `Identify`: the link is up.
    pub(super) fn identified(&mut self, identity: Identity) {
        let connection = &mut self.connection;
        let LinkState::Identifying { .. } = connection.state else { return };
        let LinkState::Identifying { link, .. } =
            std::mem::replace(&mut connection.state, LinkState::Down { retry_at: Instant::now() })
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
        if connection.ever_connected {
            self.counters.reconnects += 1;
        }
        connection.ever_connected = true;
        connection.backoff = self.settings.reconnect_min;
        self.events.publish(&crate::control::Event::Link {
            state: crate::control::events::LinkState::Up,
            device_path: self.settings.port.path.display().to_string(),
            device: Some(identity.clone()),
            reason: None,
        });
        connection.state = LinkState::Up { link, identity };
    }

    /// Writes `commands` to the sonde; a failed write loses the link.
    pub(super) async fn send_all(&mut self, commands: Vec<Command>) {
        for command in commands {
            let Some(link) = self.connection.link_mut() else { return };
            debug!(?command, "send");
            if let Err(err) = link.send(&command).await {
                self.link_lost(&err.to_string());
                return;
            }
        }
    }
}
