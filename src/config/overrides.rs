//! The `northfinder run` flags that replace config values (a contract: `--device`, `--journal`,
//! `--latitude-deg`, `--z-axis`, `--control-socket`).

use std::path::PathBuf;

use super::{Config, ConfigError, error::Location, validate::Issue};
use crate::solver::ZAxis;

/// Values given on the command line; each `Some` replaces the file's value.
///
/// `--once` is not here: it changes what the daemon does, not its configuration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// `--device PATH`: `serial.device`.
    pub device: Option<PathBuf>,
    /// `--journal PATH`: `journal.path`.
    pub journal: Option<PathBuf>,
    /// `--latitude-deg L`: `site.latitude_deg`.
    pub latitude_deg: Option<f64>,
    /// `--z-axis up|down`: `solver.z_axis`. Choosing the prior on the command line also clears
    /// `solver.expected_azimuth_deg`, so the flag is what decides the mirror ambiguity.
    pub z_axis: Option<ZAxis>,
    /// `--control-socket PATH`: `control.socket_path`.
    pub control_socket: Option<PathBuf>,
}

impl Overrides {
    /// The flag that sets config key `key`, if one of these overrides does.
    pub(crate) fn flag_for(&self, key: &str) -> Option<&'static str> {
        match key {
            "serial.device" if self.device.is_some() => Some("--device"),
            "journal.path" if self.journal.is_some() => Some("--journal"),
            "site.latitude_deg" if self.latitude_deg.is_some() => Some("--latitude-deg"),
            "solver.z_axis" | "solver.expected_azimuth_deg" if self.z_axis.is_some() => {
                Some("--z-axis")
            }
            "control.socket_path" if self.control_socket.is_some() => Some("--control-socket"),
            _ => None,
        }
    }

    /// Writes the overrides into `config` (all but the latitude, which the parser handles
    /// because a file may lack it).
    pub(crate) fn apply_to(&self, config: &mut Config) {
        if let Some(device) = &self.device {
            config.serial.device.clone_from(device);
        }
        if let Some(journal) = &self.journal {
            config.journal.path.clone_from(journal);
        }
        if let Some(latitude_deg) = self.latitude_deg {
            config.site.latitude_deg = latitude_deg;
        }
        if let Some(z_axis) = self.z_axis {
            config.solver.z_axis = z_axis;
            config.solver.expected_azimuth_deg = None;
        }
        if let Some(socket) = &self.control_socket {
            config.control.socket_path.clone_from(socket);
        }
    }

    /// Turns a validation issue into an error attributed to its flag when an override set the
    /// key, else to `origin` at the location `locate` finds for the key.
    pub(crate) fn attribute(
        &self,
        issue: Issue,
        origin: &str,
        locate: impl Fn(&str) -> Option<Location>,
    ) -> ConfigError {
        match self.flag_for(&issue.key) {
            Some(flag) => ConfigError::Invalid {
                origin: format!("command line ({flag})"),
                key: issue.key,
                location: None,
                reason: issue.reason,
            },
            None => ConfigError::Invalid {
                origin: origin.to_owned(),
                location: locate(&issue.key),
                key: issue.key,
                reason: issue.reason,
            },
        }
    }
}
