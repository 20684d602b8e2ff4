//! The leaf the codec and the field and sentence parsers share: why a line was rejected
//! ([`DecodeError`]), what a frame type must do to be decoded ([`Decode`]) and the longest line
//! accepted, so neither side imports the other for them (quinn-proto's `coding.rs`).

/// Longest frame accepted on the wire, in bytes, including the framing characters.
pub const MAX_FRAME_LEN: usize = 160;

/// Why one line on the wire was rejected. The stream itself carries on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The CRC-16 sent with the line does not match its body.
    #[error("bad checksum: line says {received:04X}, body gives {computed:04X}")]
    BadChecksum {
        /// Checksum written in the line.
        received: u16,
        /// Checksum computed over the received body.
        computed: u16,
    },
    /// The line reached [`MAX_FRAME_LEN`] bytes without a terminator; it is discarded up to
    /// the next `\n` or `$`.
    #[error("line longer than {MAX_FRAME_LEN} bytes, discarded")]
    Overlong,
    /// A `$` arrived before the line's terminator: the partial line is dropped and the `$`
    /// starts a new frame.
    #[error("line interrupted by a new '$' before its end, dropped")]
    Truncated,
    /// The framing or a field is wrong; `what` names the sentence, field and problem.
    #[error("malformed frame: {what}")]
    Malformed {
        /// What is wrong, e.g. `NFSMP gyro_nrad_s: not a decimal integer`.
        what: String,
    },
    /// The checksum is good but the sentence id is not one this side understands (e.g. a
    /// newer protocol version, or a frame meant for the other direction).
    #[error("unknown sentence {id:?}")]
    UnknownSentence {
        /// The sentence id as received.
        id: String,
    },
}

/// A frame type that can be parsed from one checked line body.
pub trait Decode: Sized {
    /// Parses the body of one frame (checksum already verified, framing stripped).
    fn decode_body(body: &[u8]) -> Result<Self, DecodeError>;
}
