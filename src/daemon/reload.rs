//! Keeping the service manager informed and obeyed: SIGHUP re-reads the configuration (the core
//! decides when it takes effect), and the systemd watchdog is notified at half its period.

use std::time::Duration;

use tokio::time::Instant;
use tracing::{error, info};

use super::settings::Settings;
use super::{ReloadError, ReloadFn};

/// What came of a reload.
pub(super) enum Reloaded {
    /// Taken: in force now, or (`deferred`) when the survey in progress ends.
    Taken {
        /// Digest of the new configuration.
        config_digest: String,
        /// Waiting for the survey in progress.
        deferred: bool,
    },
    /// Nothing to reload: the daemon was started without a config file.
    NoConfigFile,
    /// Refused; the old configuration stays.
    Refused(ReloadError),
}

/// The systemd watchdog (`WatchdogSec=`): notified every half period.
pub(super) struct Watchdog {
    period: Duration,
    last: Instant,
}

impl Watchdog {
    /// The watchdog systemd asked for, if any, last notified `now`.
    pub(super) fn from_systemd(now: Instant) -> Option<Self> {
        sd_notify::watchdog_enabled().map(|period| Self { period: period / 2, last: now })
    }

    /// When the next notification is due.
    pub(super) fn due_at(&self) -> Instant {
        self.last + self.period
    }

    /// Notifies systemd if the time has come.
    pub(super) fn pet_if_due(&mut self, now: Instant) {
        if now >= self.due_at() {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            self.last = now;
        }
    }
}

/// Loads the configuration again with `reload` (SIGHUP, or a control `reload`: `why` says
/// which). `Err`: nothing to put in force, and why (the old configuration stays).
pub(super) fn load(reload: Option<&mut ReloadFn>, why: &str) -> Result<Settings, Reloaded> {
    let Some(reload) = reload else {
        tracing::warn!("{why}: no config file to reload (started without --config)");
        return Err(Reloaded::NoConfigFile);
    };
    match reload() {
        Ok(settings) => {
            info!(config_digest = %settings.journal.config_digest, "{why}: configuration reloaded");
            Ok(settings)
        }
        Err(err) => {
            error!("{why}: new configuration refused, keeping the old one: {err}");
            Err(Reloaded::Refused(err))
        }
    }
}
