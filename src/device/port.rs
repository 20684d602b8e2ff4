//! Opening the serial port with the configured line settings (tokio-serial).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use tokio_serial::{DataBits, SerialPortBuilderExt, SerialStream, StopBits};

/// Parity setting of the line (`serial.parity` in the config: `none`, `odd`, `even`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum Parity {
    /// No parity bit.
    #[default]
    None,
    /// Odd parity.
    Odd,
    /// Even parity.
    Even,
}

/// Flow control of the line (`serial.flow_control` in the config: `none`, `software`,
/// `hardware`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum FlowControl {
    /// None.
    #[default]
    None,
    /// XON/XOFF.
    Software,
    /// RTS/CTS.
    Hardware,
}

/// Where the sonde is and how the line is set up.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct PortSettings {
    /// Device path, e.g. `/dev/ttyUSB0` or a udev symlink.
    pub(crate) path: PathBuf,
    pub(crate) baud_rate: u32,
    /// Data bits per character (5..=8).
    pub(crate) data_bits: u8,
    pub(crate) parity: Parity,
    /// Stop bits (1 or 2).
    pub(crate) stop_bits: u8,
    pub(crate) flow_control: FlowControl,
}

impl PortSettings {
    #[cfg(test)]
    /// 115200 8N1 without flow control on `path`, the sonde's documented default.
    pub(crate) fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            baud_rate: 115_200,
            data_bits: 8,
            parity: Parity::None,
            stop_bits: 1,
            flow_control: FlowControl::None,
        }
    }
}

/// Why the port could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// A line setting has no meaning.
    #[error("serial port {path}: {what}")]
    BadSetting {
        /// The port.
        path: PathBuf,
        /// What is wrong.
        what: BadSetting,
    },
    /// The daemon's user may not open the device; `advice` says what to change.
    #[error("cannot open serial port {path}: permission denied: {advice}")]
    PermissionDenied {
        /// The port.
        path: PathBuf,
        /// What to do, from the device's group: the group membership or the udev rule.
        advice: String,
    },
    /// The operating system refused.
    #[error("cannot open serial port {path}: {source}")]
    Open {
        /// The port.
        path: PathBuf,
        /// The cause.
        source: tokio_serial::Error,
    },
}

/// A line setting the port cannot be opened with.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BadSetting {
    /// Data bits other than 5..=8.
    #[error("{0} data bits is not 5, 6, 7 or 8")]
    DataBits(u8),
    /// Stop bits other than 1 or 2.
    #[error("{0} stop bits is not 1 or 2")]
    StopBits(u8),
    /// The device path is not UTF-8 (the serial library takes a `&str`).
    #[error("path {} is not valid UTF-8", .0.display())]
    PathNotUtf8(PathBuf),
}

/// Opens the serial port raw, exclusive, non-blocking, with `settings`' line settings.
///
/// Must be called inside a tokio runtime (the port registers with its reactor).
pub(crate) fn open(settings: &PortSettings) -> Result<SerialStream, OpenError> {
    let bad = |what| OpenError::BadSetting { path: settings.path.clone(), what };
    let data_bits = match settings.data_bits {
        5 => DataBits::Five,
        6 => DataBits::Six,
        7 => DataBits::Seven,
        8 => DataBits::Eight,
        n => return Err(bad(BadSetting::DataBits(n))),
    };
    let stop_bits = match settings.stop_bits {
        1 => StopBits::One,
        2 => StopBits::Two,
        n => return Err(bad(BadSetting::StopBits(n))),
    };
    let parity = match settings.parity {
        Parity::None => tokio_serial::Parity::None,
        Parity::Odd => tokio_serial::Parity::Odd,
        Parity::Even => tokio_serial::Parity::Even,
    };
    let flow_control = match settings.flow_control {
        FlowControl::None => tokio_serial::FlowControl::None,
        FlowControl::Software => tokio_serial::FlowControl::Software,
        FlowControl::Hardware => tokio_serial::FlowControl::Hardware,
    };
    let path = settings
        .path
        .to_str()
        .ok_or_else(|| bad(BadSetting::PathNotUtf8(settings.path.clone())))?;
    tokio_serial::new(path, settings.baud_rate)
        .data_bits(data_bits)
        .stop_bits(stop_bits)
        .parity(parity)
        .flow_control(flow_control)
        .open_native_async()
        .map_err(|source| match source.kind {
            tokio_serial::ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => {
                OpenError::PermissionDenied {
                    path: settings.path.clone(),
                    advice: device_advice(&settings.path),
                }
            }
            _ => OpenError::Open { path: settings.path.clone(), source },
        })
}

/// What to do when the device node refuses the daemon's user: join the node's group, or give
/// the node the right group with the shipped udev rule (and, under systemd, allow it).
pub(crate) fn device_advice(path: &std::path::Path) -> String {
    use std::os::unix::fs::MetadataExt;
    let group =
        std::fs::metadata(path).ok().map(|m| nix::unistd::Gid::from_raw(m.gid())).map(|gid| {
            nix::unistd::Group::from_gid(gid)
                .ok()
                .flatten()
                .map_or_else(|| gid.to_string(), |g| g.name)
        });
    let user = nix::unistd::User::from_uid(nix::unistd::geteuid())
        .ok()
        .flatten()
        .map_or_else(|| "northfinder".to_owned(), |u| u.name);
    let group = group.unwrap_or_else(|| "dialout".into());
    format!(
        "the device belongs to group {group} and user {user} is not allowed to open it: \
         `sudo usermod -aG {group} {user}` (then restart the daemon), or install \
         systemd/99-northfinder.rules under /etc/udev/rules.d so the sonde's adapter gets the \
         group the daemon runs with (`udevadm control --reload && udevadm trigger`); under \
         systemd the unit's DeviceAllow= must also list it"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_missing_port_is_reported_as_not_found_with_its_path() {
        let err = open(&PortSettings::new("/nonexistent/ttyNF0")).unwrap_err();
        let OpenError::Open { source, .. } = &err else { panic!("{err:?}") };
        let not_found = source.kind() == tokio_serial::ErrorKind::NoDevice
            || source.kind() == tokio_serial::ErrorKind::Io(std::io::ErrorKind::NotFound);
        assert!(not_found, "{err:?}");
        assert!(err.to_string().contains("/nonexistent/ttyNF0"), "{err}");
    }

    #[tokio::test]
    async fn nonsense_line_settings_are_refused_before_opening() {
        let settings = PortSettings { data_bits: 9, ..PortSettings::new("/dev/null") };
        let err = open(&settings).unwrap_err();
        assert!(err.to_string().contains("9 data bits"), "{err}");
    }
}
