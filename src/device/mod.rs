//! Device IO: the serial port and the framed link over the codec, driven by tokio.
//!
//! [`port::open`] opens the configured serial device with its line settings; [`Link`] frames
//! any `AsyncRead + AsyncWrite` stream (the port, a pty, an in-memory pipe in tests) into
//! [`crate::protocol::Message`]s in and [`crate::protocol::Command`]s out.

pub(crate) mod link;
pub(crate) mod port;

pub(crate) use link::{Inbound, Link, LinkError};
pub(crate) use port::{FlowControl, OpenError, Parity, PortSettings, open};
