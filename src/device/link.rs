//! The framed link: bytes from any async stream through the codec to [`Message`]s, and
//! [`Command`]s back to bytes.

use std::io;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

use crate::protocol::codec::{self, DecodeError, Decoder};
use crate::protocol::{Command, Message};

/// Bytes read from the port per system call at most.
const READ_CHUNK: usize = 8192;

/// What arrived on the link.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Inbound {
    /// A decoded frame.
    Message(Message),
    /// A line the codec rejected (counted; the stream carries on).
    Rejected(DecodeError),
}

/// Why the link is unusable. Every variant means "the sonde is gone": close and reconnect.
#[derive(Debug, thiserror::Error)]
pub(crate) enum LinkError {
    /// The port reported end of file (the other side closed, e.g. the pty master went away).
    #[error("the serial port was closed by the other side (end of file)")]
    Closed,
    /// Reading or writing failed (EIO after a USB unplug, ...).
    #[error("serial port {op} failed: {source}")]
    Io {
        /// "read" or "write".
        op: &'static str,
        /// The cause.
        source: io::Error,
    },
}

/// A framed, full-duplex link to the sonde over any byte stream (a serial port, a pty, or an
/// in-memory pipe in tests).
#[derive(Debug)]
pub(crate) struct Link<S> {
    stream: S,
    decoder: Decoder<Message>,
    read_buf: Box<[u8]>,
    write_buf: Vec<u8>,
}

impl<S: AsyncRead + AsyncWrite + Unpin> Link<S> {
    /// Wraps `stream`.
    pub(crate) fn new(stream: S) -> Self {
        Self {
            stream,
            decoder: Decoder::new(),
            read_buf: vec![0; READ_CHUNK].into_boxed_slice(),
            write_buf: Vec::with_capacity(codec::MAX_FRAME_LEN),
        }
    }

    /// The next frame or rejected line.
    ///
    /// Cancel-safe: bytes are handed to the decoder only once a read has completed, so it can
    /// sit in a `select!` beside timers and control requests.
    pub(crate) async fn recv(&mut self) -> Result<Inbound, LinkError> {
        loop {
            if let Some(frame) = self.try_recv() {
                return Ok(frame);
            }
            let n = match self.stream.read(&mut self.read_buf).await {
                Ok(0) => return Err(LinkError::Closed),
                Ok(n) => n,
                Err(err) if err.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => return Err(LinkError::Io { op: "read", source }),
            };
            self.decoder.push(&self.read_buf[..n]);
        }
    }

    /// A frame already decoded from bytes received, without waiting.
    pub(crate) fn try_recv(&mut self) -> Option<Inbound> {
        self.decoder.next_frame().map(|frame| match frame {
            Ok(message) => Inbound::Message(message),
            Err(err) => Inbound::Rejected(err),
        })
    }

    /// Writes one command and flushes it.
    pub(crate) async fn send(&mut self, command: &Command) -> Result<(), LinkError> {
        self.write_buf.clear();
        codec::encode_command(command, &mut self.write_buf);
        let io = |source| LinkError::Io { op: "write", source };
        self.stream.write_all(&self.write_buf).await.map_err(io)?;
        self.stream.flush().await.map_err(io)
    }

    #[cfg(test)]
    /// Codec counters so far.
    pub(crate) fn stats(&self) -> crate::protocol::codec::DecodeStats {
        self.decoder.stats()
    }
}

#[cfg(test)]
mod tests {
    use tokio::io::duplex;

    use super::*;
    use crate::protocol::{Identity, Sample};

    fn identity() -> Identity {
        Identity {
            model: "NF-1".into(),
            serial: "SN42".into(),
            firmware: "1.0.0".into(),
            protocol_version: 1,
        }
    }

    fn wire(message: &Message) -> Vec<u8> {
        let mut out = Vec::new();
        codec::encode_message(message, &mut out);
        out
    }

    #[tokio::test]
    async fn identify_round_trip_over_a_pipe_with_other_traffic() {
        let (host, mut sonde) = duplex(4096);
        let mut link = Link::new(host);
        let sonde_task = tokio::spawn(async move {
            let mut decoder = Decoder::<Command>::new();
            let mut buf = [0u8; 256];
            loop {
                let n = sonde.read(&mut buf).await.unwrap();
                decoder.push(&buf[..n]);
                if let Some(Ok(Command::Identify)) = decoder.next_frame() {
                    break;
                }
            }
            // Garbage, a sample, then the answer written one byte at a time.
            sonde.write_all(b"\x00garbage\r\n").await.unwrap();
            let sample = Sample {
                seq: 1,
                device_time_us: 10,
                gyro_rad_s: 1e-5,
                accel_x_m_s2: 0.1,
                accel_y_m_s2: 0.2,
                temperature_c: 20.0,
            };
            sonde.write_all(&wire(&Message::Sample(sample))).await.unwrap();
            for byte in wire(&Message::Identity(identity())) {
                sonde.write_all(&[byte]).await.unwrap();
            }
            sonde
        });
        link.send(&Command::Identify).await.unwrap();
        // The garbage is passed over, the sample comes through, then the identity.
        let mut messages = Vec::new();
        while !matches!(messages.last(), Some(Message::Identity(_))) {
            if let Inbound::Message(message) = link.recv().await.unwrap() {
                messages.push(message);
            }
        }
        assert!(matches!(messages[..], [Message::Sample(_), Message::Identity(_)]), "{messages:?}");
        assert_eq!(messages[1], Message::Identity(identity()));
        assert_eq!(link.stats().frames, 2);
        // The sonde hangs up: the link reports it closed.
        drop(sonde_task.await.unwrap());
        assert!(matches!(link.recv().await, Err(LinkError::Closed)));
    }

    #[tokio::test]
    async fn a_bad_line_is_reported_and_the_stream_carries_on() {
        let (host, mut sonde) = duplex(4096);
        let mut link = Link::new(host);
        let mut bytes = wire(&Message::Ack(crate::protocol::CommandKind::Index));
        // Corrupt one payload byte of the first frame (the checksum no longer matches).
        bytes[2] ^= 0x01;
        bytes.extend(wire(&Message::Ack(crate::protocol::CommandKind::Stream)));
        sonde.write_all(&bytes).await.unwrap();
        assert!(matches!(link.recv().await.unwrap(), Inbound::Rejected(_)));
        assert_eq!(
            link.recv().await.unwrap(),
            Inbound::Message(Message::Ack(crate::protocol::CommandKind::Stream))
        );
    }
}
