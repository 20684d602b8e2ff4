//! Sans-IO line codec: encodes frames to bytes and decodes bytes (in any chunking) to frames.
//!
//! STUB laid down with the crate skeleton: the signatures are the contract other modules build
//! against; the protocol issue replaces the bodies.

use super::frame::{Command, Message};

/// Longest frame accepted on the wire, in bytes, including the framing characters.
pub const MAX_FRAME_LEN: usize = 160;

/// Why one line on the wire was rejected. The stream itself carries on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// Placeholder until the codec is written.
    #[error("codec not implemented")]
    Unimplemented,
}

/// Running counters of what the decoder has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecodeStats {
    /// Frames decoded successfully.
    pub frames: u64,
    /// Lines rejected for a checksum mismatch.
    pub bad_checksum: u64,
    /// Lines rejected for exceeding [`MAX_FRAME_LEN`].
    pub overlong: u64,
    /// Lines with a good checksum but a body that does not parse.
    pub malformed: u64,
    /// Bytes skipped outside any frame while resynchronising.
    pub garbage_bytes: u64,
}

/// A frame type that can be parsed from one checked line body.
pub trait Decode: Sized {
    /// Parses the body of one frame (checksum already verified, framing stripped).
    fn decode_body(body: &[u8]) -> Result<Self, DecodeError>;
}

impl Decode for Command {
    fn decode_body(_body: &[u8]) -> Result<Self, DecodeError> {
        Err(DecodeError::Unimplemented)
    }
}

impl Decode for Message {
    fn decode_body(_body: &[u8]) -> Result<Self, DecodeError> {
        Err(DecodeError::Unimplemented)
    }
}

/// Appends the wire form of `command` to `out`.
pub fn encode_command(_command: &Command, _out: &mut Vec<u8>) {
    todo!("protocol issue")
}

/// Appends the wire form of `message` to `out`.
pub fn encode_message(_message: &Message, _out: &mut Vec<u8>) {
    todo!("protocol issue")
}

/// Incremental decoder: push bytes as they arrive, pull frames out.
#[derive(Debug)]
pub struct Decoder<F> {
    stats: DecodeStats,
    _frame: std::marker::PhantomData<F>,
}

impl<F: Decode> Default for Decoder<F> {
    fn default() -> Self {
        Self::new()
    }
}

impl<F: Decode> Decoder<F> {
    /// A decoder with empty buffers and zero counters.
    pub fn new() -> Self {
        Self { stats: DecodeStats::default(), _frame: std::marker::PhantomData }
    }

    /// Feeds bytes received from the line, at any chunk boundary.
    pub fn push(&mut self, _bytes: &[u8]) {
        todo!("protocol issue")
    }

    /// The next complete frame or per-line error, or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Result<F, DecodeError>> {
        todo!("protocol issue")
    }

    /// Counters so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }
}
