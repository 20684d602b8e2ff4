//! Typed frames of the sonde protocol, in SI units, independent of their encoding on the wire.

use serde::{Deserialize, Serialize};

/// A command from the host (surface computer) to the sonde.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Ask the sonde to report its [`Identity`].
    Identify,
    /// Turn the sensor board to index position `position` (0..=3 on the standard sonde).
    Index {
        /// Target index position.
        position: u8,
    },
    /// Start streaming samples at `rate_hz`; `0` stops the stream.
    Stream {
        /// Sample rate in Hz, 0 to stop.
        rate_hz: u32,
    },
    /// Ask the sonde for a [`DeviceStatus`] report.
    Status,
}

/// Which command an acknowledgement or rejection refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CommandKind {
    /// [`Command::Identify`].
    Identify,
    /// [`Command::Index`].
    Index,
    /// [`Command::Stream`].
    Stream,
    /// [`Command::Status`].
    Status,
}

impl Command {}

/// Who the sonde is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    /// Model name, e.g. `NF-1`.
    pub model: String,
    /// Serial number.
    pub serial: String,
    /// Firmware version string.
    pub firmware: String,
    /// Protocol version the sonde speaks (this document: 1).
    pub protocol_version: u16,
}

/// Which way the indexing motor turns the board for increasing index numbers: what ties an
/// index position to its nominal board angle in a LOCKED report (`docs/PROTOCOL.md`), a
/// property of the sonde that the host's calibration states and the simulator models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotorDirection {
    /// Index n is the board turned by +n·90° about body z (the paper's C_n).
    #[default]
    Positive,
    /// Index n is the board turned by −n·90°.
    Negative,
}

/// State of the indexing motor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MotorState {
    /// Travelling towards index `target`.
    Moving {
        /// Target index position.
        target: u8,
    },
    /// Locked at index `position`; `angle_rad` is the board angle its encoder measured.
    ///
    /// Board angle θ is defined by v_board = Rz(−θ)·v_body with the passive Rz of
    /// `docs/CONVENTIONS.md` (so index n of a positive-turning motor is nominally θ = n·π/2 and
    /// gives the paper's C_n).
    Locked {
        /// Index position reached.
        position: u8,
        /// Measured board angle about the tool axis, radians.
        angle_rad: f64,
    },
    /// The motor failed; `text` says why.
    Fault {
        /// Human-readable fault description.
        text: String,
    },
}

/// One sensor sample, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Sequence number, incremented by one per sample (wraps at 2^32); gaps mean lost frames.
    pub seq: u32,
    /// Device time of the sample, microseconds since sonde power-up (monotonic).
    pub device_time_us: u64,
    /// Gyro rate about board y, rad/s.
    pub gyro_rad_s: f64,
    /// Specific force along board x, m/s².
    pub accel_x_m_s2: f64,
    /// Specific force along board y, m/s².
    pub accel_y_m_s2: f64,
    /// Board temperature, °C.
    pub temperature_c: f64,
}

/// Answer to [`Command::Status`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceStatus {
    /// Current motor state.
    pub motor: MotorState,
    /// Current stream rate, Hz (0 = not streaming).
    pub stream_rate_hz: u32,
    /// Board temperature, °C.
    pub temperature_c: f64,
    /// Device time of the report, microseconds since power-up.
    pub device_time_us: u64,
}

/// A message from the sonde to the host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Reply to [`Command::Identify`].
    Identity(Identity),
    /// A command was accepted.
    Ack(CommandKind),
    /// A command was refused; `reason` says why.
    Nak {
        /// The refused command.
        command: CommandKind,
        /// Why it was refused.
        reason: String,
    },
    /// Motor state change (sent unsolicited on every change).
    Motor(MotorState),
    /// A sensor sample.
    Sample(Sample),
    /// Reply to [`Command::Status`].
    Status(DeviceStatus),
    /// An error the sonde detected on its side (e.g. a bad checksum in a command it received).
    Error {
        /// Numeric error code (see `docs/PROTOCOL.md`).
        code: u16,
        /// Human-readable description.
        text: String,
    },
}
