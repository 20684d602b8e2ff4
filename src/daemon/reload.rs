//! Keeping the service manager informed and obeyed: SIGHUP re-reads the configuration (applied
//! between surveys), and the systemd watchdog is notified at half its period.

use std::time::Duration;

use tokio::time::Instant;
use tracing::{error, info};

use super::ReloadError;
use super::service::Service;
use super::settings::Settings;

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

impl Service {
    /// Loads the configuration again (SIGHUP, or a control `reload` — `why` says which); a
    /// refused one leaves the old in force.
    pub(super) fn reload(&mut self, why: &str) -> Reloaded {
        let Some(reload) = self.reload_fn.as_mut() else {
            tracing::warn!("{why}: no config file to reload (started without --config)");
            return Reloaded::NoConfigFile;
        };
        match reload() {
            Ok(settings) => {
                let config_digest = settings.config_digest.clone();
                info!(config_digest = %config_digest, "{why}: configuration reloaded");
                let deferred = self.running.is_some();
                if deferred {
                    info!("the new configuration takes effect after the survey in progress");
                    self.pending_settings = Some(settings);
                } else {
                    self.apply_settings(settings);
                }
                Reloaded::Taken { config_digest, deferred }
            }
            Err(err) => {
                error!("{why}: new configuration refused, keeping the old one: {err}");
                Reloaded::Refused(err)
            }
        }
    }

    /// Puts reloaded settings in force: a new journal path reopens the journal, new serial
    /// settings reconnect, a new interval restarts the interval trigger.
    pub(super) fn apply_settings(&mut self, settings: Settings) {
        if settings.journal_path != self.settings.journal_path {
            self.sink.reopen(&settings.journal_path);
        }
        let port_changed = settings.port != self.settings.port;
        if settings.trigger_interval != self.settings.trigger_interval {
            self.jobs.set_interval(settings.trigger_interval);
        }
        self.settings = settings;
        self.connection.monitor.set_times(self.settings.link_times());
        if port_changed {
            info!(device = %self.settings.port.path.display(), "serial settings changed: reconnecting");
            let at = self.at();
            self.connection.restart(at);
        }
    }
}
