//! The sonde wire protocol: frame types and a sans-IO codec (bytes in, frames out).
//!
//! The wire format itself is specified in `docs/PROTOCOL.md`; this module is its executable form.

pub mod codec;
pub mod frame;

pub use frame::{Command, CommandKind, DeviceStatus, Identity, Message, MotorState, Sample};
