//! The sonde wire protocol: frame types and a sans-IO codec (bytes in, frames out).
//!
//! The wire format itself is specified in `docs/PROTOCOL.md`; this module is its executable form.

mod checksum;
pub mod codec;
mod error;
mod fields;
pub(crate) mod frame;
mod sentences;

pub use frame::{
    Command, CommandKind, DeviceStatus, Identity, Message, MotorDirection, MotorState, Sample,
};
