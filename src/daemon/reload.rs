//! Keeping the service manager informed and obeyed: SIGHUP re-reads the configuration and makes
//! ready what it needs before anything changes (the core decides when it takes effect), and the
//! systemd watchdog is notified at half its period.

use std::time::Duration;

use tokio::time::Instant;
use tracing::{error, info};

use super::settings::Settings;
use super::{ReloadError, ReloadFn};
use crate::journal::{Journal, JournalError};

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

/// What a reloaded configuration needs, made ready before anything is swapped, so that putting
/// it in force (now or after the survey in progress) cannot fail: a reload is all or nothing.
pub(super) struct Staged {
    /// Its journal, opened, when it is another than the one in use.
    pub(super) journal: Option<Journal>,
}

/// Loads the configuration again with `reload` (SIGHUP, or a control `reload`: `why` says
/// which) and stages what it needs beside the `current` settings. `Err`: nothing to put in
/// force, and why (the old configuration stays, whole).
pub(super) fn load(
    reload: Option<&mut ReloadFn>,
    current: &Settings,
    why: &str,
) -> Result<(Settings, Staged), Reloaded> {
    let Some(reload) = reload else {
        tracing::warn!("{why}: no config file to reload (started without --config)");
        return Err(Reloaded::NoConfigFile);
    };
    match reload().and_then(|settings| Ok((stage(&settings, current)?, settings))) {
        Ok((staged, settings)) => {
            info!(config_digest = %settings.journal.config_digest, "{why}: configuration reloaded");
            Ok((settings, staged))
        }
        Err(err) => {
            error!("{why}: new configuration refused, keeping the old one: {err}");
            Err(Reloaded::Refused(err))
        }
    }
}

/// Opens `new`'s journal if it moves (refusing a FIFO, a device, a directory that cannot be
/// made, as the start does) and makes its raw directory if that moves (0750, as the journal's).
fn stage(new: &Settings, current: &Settings) -> Result<Staged, ReloadError> {
    let journal_path = &new.journal.journal_path;
    let journal = if *journal_path == current.journal.journal_path {
        None
    } else if let Some(kind) = crate::journal::not_a_regular_file(journal_path) {
        return Err(JournalError::NotAFile { path: journal_path.clone(), kind }.into());
    } else {
        Some(Journal::open(journal_path)?)
    };
    if let Some(dir) = &new.journal.raw_directory
        && current.journal.raw_directory.as_ref() != Some(dir)
    {
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(crate::journal::JOURNAL_DIR_MODE)
            .create(dir)
            .map_err(|source| ReloadError::RawDirectory { dir: dir.clone(), source })?;
    }
    Ok(Staged { journal })
}
