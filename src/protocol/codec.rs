//! Sans-IO line codec: encodes frames to bytes and decodes bytes (in any chunking) to frames.
//!
//! A frame is one line `$<body>*<CRC-16 as 4 upper-case hex digits>\r\n` (see
//! `docs/PROTOCOL.md`). The decoder is a small state machine over a line buffer of at most
//! [`MAX_FRAME_LEN`] bytes: it resynchronises on `$`, and every rejected line is counted in
//! [`DecodeStats`] and reported as a [`DecodeError`] without disturbing the frames around it.

use super::checksum::crc16;
pub use super::error::{Decode, DecodeError, MAX_FRAME_LEN};
use super::fields::{self, hex_digit};
use super::frame::{Command, Message};
use super::sentences::{put_command_body, put_message_body};

/// Protocol version described by `docs/PROTOCOL.md` and spoken by this codec.
pub(crate) const PROTOCOL_VERSION: u16 = 1;

/// Longest identity string (model, serial, firmware) on the wire, in bytes after escaping.
pub const IDENT_TEXT_MAX_LEN: usize = fields::IDENT_TEXT_MAX;

/// Longest free text (NAK reason, motor fault, error text) on the wire, in bytes after escaping.
pub const FREE_TEXT_MAX_LEN: usize = fields::FREE_TEXT_MAX;

/// The part of `text` the encoder sends in a field limited to `max_len` escaped bytes: the
/// longest prefix, cut at a character boundary, whose escaped form fits.
pub fn fit_text(text: &str, max_len: usize) -> &str {
    fields::truncated_text(text, max_len)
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
    /// Lines with a good checksum but a body that does not parse, or broken framing (no `*`,
    /// a checksum that is not four upper-case hex digits).
    pub malformed: u64,
    /// Bytes skipped outside any frame while resynchronising.
    pub garbage_bytes: u64,
    /// Lines cut short by a `$` before their terminator.
    pub truncated: u64,
    /// Lines with a good checksum and an unknown sentence id.
    pub(crate) unknown_sentence: u64,
}

impl DecodeStats {
    /// Lines rejected for any reason (garbage bytes outside frames not included).
    pub fn rejected_lines(&self) -> u64 {
        self.bad_checksum + self.overlong + self.malformed + self.truncated + self.unknown_sentence
    }

    fn count(&mut self, result: &Result<impl Sized, DecodeError>) {
        let counter = match result {
            Ok(_) => &mut self.frames,
            Err(DecodeError::BadChecksum { .. }) => &mut self.bad_checksum,
            Err(DecodeError::Overlong) => &mut self.overlong,
            Err(DecodeError::Truncated) => &mut self.truncated,
            Err(DecodeError::Malformed { .. }) => &mut self.malformed,
            Err(DecodeError::UnknownSentence { .. }) => &mut self.unknown_sentence,
        };
        *counter += 1;
    }
}

/// Closes a frame whose body starts at `out[start]` (just after the `$`).
fn finish_frame(out: &mut Vec<u8>, start: usize) {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let crc = crc16(&out[start..]);
    out.extend_from_slice(&[
        b'*',
        HEX[usize::from(crc >> 12)],
        HEX[usize::from((crc >> 8) & 0xF)],
        HEX[usize::from((crc >> 4) & 0xF)],
        HEX[usize::from(crc & 0xF)],
        b'\r',
        b'\n',
    ]);
}

/// Appends the wire form of `command` to `out`.
pub fn encode_command(command: &Command, out: &mut Vec<u8>) {
    out.push(b'$');
    let start = out.len();
    put_command_body(command, out);
    finish_frame(out, start);
}

/// Appends the wire form of `message` to `out`.
///
/// Text is escaped and cut to its field limit; a number the wire cannot carry (NaN, infinite,
/// out of its documented range) is sent as an empty field, which the receiver rejects as
/// malformed rather than accept a wrong value.
pub fn encode_message(message: &Message, out: &mut Vec<u8>) {
    out.push(b'$');
    let start = out.len();
    put_message_body(message, out);
    finish_frame(out, start);
}

/// Checks the framing and checksum of one complete line (after its `$`, LF removed) and
/// parses its body.
fn decode_line<F: Decode>(line: &[u8]) -> Result<F, DecodeError> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    let Some(star) = line.iter().position(|&b| b == b'*') else {
        return Err(DecodeError::Malformed { what: "no '*' before the checksum".into() });
    };
    let body = &line[..star];
    let received = match line[star + 1..] {
        [a, b, c, d] => [a, b, c, d]
            .into_iter()
            .try_fold(0u16, |acc, digit| hex_digit(digit).map(|v| acc << 4 | u16::from(v))),
        _ => None,
    };
    let Some(received) = received else {
        return Err(DecodeError::Malformed {
            what: "checksum is not 4 upper-case hex digits then the line end".into(),
        });
    };
    let computed = crc16(body);
    if received != computed {
        return Err(DecodeError::BadChecksum { received, computed });
    }
    F::decode_body(body)
}

/// Where the decoder is within the byte stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Outside a frame, skipping bytes until a `$`.
    Seeking,
    /// Inside a frame; the line buffer holds what came after its `$`.
    InLine,
    /// Skipping the rest of an overlong line up to `\n` or `$`.
    Discarding,
}

/// Incremental decoder: push bytes as they arrive, pull frames out.
///
/// Memory: a line buffer of at most [`MAX_FRAME_LEN`] bytes plus the bytes pushed and not yet
/// scanned by [`Decoder::next_frame`]; drain after each push and it stays bounded whatever the
/// input. No allocation per frame in the steady state except for text-carrying frames.
#[derive(Debug)]
pub struct Decoder<F> {
    stats: DecodeStats,
    state: State,
    /// The current line after its `$`, terminator excluded; shorter than `MAX_FRAME_LEN`.
    /// Empty while a line lies wholly inside `pending`, which is then decoded in place.
    line: Vec<u8>,
    /// Bytes pushed but not yet scanned start at `pending[scanned..]`.
    pending: Vec<u8>,
    scanned: usize,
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
        Self {
            stats: DecodeStats::default(),
            state: State::Seeking,
            line: Vec::with_capacity(MAX_FRAME_LEN),
            pending: Vec::new(),
            scanned: 0,
            _frame: std::marker::PhantomData,
        }
    }

    /// Feeds bytes received from the line, at any chunk boundary.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.scanned == self.pending.len() {
            self.pending.clear();
        } else {
            self.pending.drain(..self.scanned);
        }
        self.scanned = 0;
        self.pending.extend_from_slice(bytes);
    }

    /// Feeds `bytes` and hands every frame or error they complete to `sink`, in order.
    pub fn push_and_drain(&mut self, bytes: &[u8], mut sink: impl FnMut(Result<F, DecodeError>)) {
        self.push(bytes);
        while let Some(result) = self.next_frame() {
            sink(result);
        }
    }

    /// The next complete frame or per-line error, or `None` when more bytes are needed.
    #[must_use]
    pub fn next_frame(&mut self) -> Option<Result<F, DecodeError>> {
        while let Some(result) = self.step() {
            if let Some(result) = result {
                self.stats.count(&result);
                return Some(result);
            }
        }
        None
    }

    /// Scans forward until one line is complete (`Some(Some(_))`), progress was made without
    /// completing a line (`Some(None)`), or all pending bytes are consumed (`None`).
    fn step(&mut self) -> Option<Option<Result<F, DecodeError>>> {
        let rest = &self.pending[self.scanned..];
        if rest.is_empty() {
            self.pending.clear();
            self.scanned = 0;
            return None;
        }
        let outcome = match self.state {
            State::Seeking => match rest.iter().position(|&b| b == b'$') {
                Some(i) => {
                    self.stats.garbage_bytes += i as u64;
                    self.scanned += i + 1;
                    self.line.clear();
                    self.state = State::InLine;
                    None
                }
                None => {
                    self.stats.garbage_bytes += rest.len() as u64;
                    self.scanned += rest.len();
                    None
                }
            },
            State::InLine => {
                let end = rest.iter().position(|&b| b == b'\n' || b == b'$');
                let taken = end.unwrap_or(rest.len());
                // Length so far counts the '$'.
                if 1 + self.line.len() + taken >= MAX_FRAME_LEN {
                    // Too long whatever follows: the terminator would make it exceed the limit.
                    self.state = State::Discarding;
                    self.line.clear();
                    Some(Err(DecodeError::Overlong))
                } else {
                    match end.map(|i| rest[i]) {
                        Some(b'\n') => {
                            self.state = State::Seeking;
                            // The common case, a line within one push, is decoded in place.
                            let result = if self.line.is_empty() {
                                decode_line(&rest[..taken])
                            } else {
                                self.line.extend_from_slice(&rest[..taken]);
                                decode_line(&self.line)
                            };
                            self.scanned += taken + 1;
                            Some(result)
                        }
                        Some(_) => {
                            // A '$': leave it to start the next line.
                            self.scanned += taken;
                            self.state = State::Seeking;
                            Some(Err(DecodeError::Truncated))
                        }
                        None => {
                            self.line.extend_from_slice(&rest[..taken]);
                            self.scanned += taken;
                            None
                        }
                    }
                }
            }
            State::Discarding => match rest.iter().position(|&b| b == b'\n' || b == b'$') {
                Some(i) if rest[i] == b'\n' => {
                    self.scanned += i + 1;
                    self.state = State::Seeking;
                    None
                }
                Some(i) => {
                    self.scanned += i;
                    self.state = State::Seeking;
                    None
                }
                None => {
                    self.scanned += rest.len();
                    None
                }
            },
        };
        Some(outcome)
    }

    /// Counters so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Bytes held inside the decoder (partial line plus pushed bytes not yet scanned).
    pub fn buffered_len(&self) -> usize {
        usize::from(self.state == State::InLine) + self.line.len() + self.pending.len()
            - self.scanned
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::frame::{CommandKind, DeviceStatus, Identity, MotorState, Sample};

    fn sample() -> Message {
        Message::Sample(Sample {
            seq: 42,
            device_time_us: 1_000_000,
            gyro_rad_s: 7.2921e-5,
            accel_x_m_s2: -0.012_345_678,
            accel_y_m_s2: 9.806_65,
            temperature_c: 25.125,
        })
    }

    fn wire(message: &Message) -> Vec<u8> {
        let mut out = Vec::new();
        encode_message(message, &mut out);
        out
    }

    fn decode_all<F: Decode>(bytes: &[u8]) -> (Vec<Result<F, DecodeError>>, DecodeStats) {
        let mut decoder = Decoder::<F>::new();
        let mut results = Vec::new();
        decoder.push_and_drain(bytes, |r| results.push(r));
        (results, decoder.stats())
    }

    /// A line with a correct checksum around an arbitrary body.
    fn framed(body: &str) -> Vec<u8> {
        format!("${body}*{:04X}\r\n", crc16(body.as_bytes())).into_bytes()
    }

    #[test]
    fn sample_has_the_documented_wire_form() {
        let line = wire(&sample());
        let body = "NFSMP,42,1000000,72921,-12345678,9806650000,25125";
        assert_eq!(line, framed(body));
    }

    #[test]
    fn every_message_kind_round_trips() {
        let messages = [
            sample(),
            Message::Identity(Identity {
                model: "NF-1".into(),
                serial: "SN 0042, rev*B".into(),
                firmware: "1.2.3".into(),
                protocol_version: PROTOCOL_VERSION,
            }),
            Message::Ack(CommandKind::Index),
            Message::Nak { command: CommandKind::Stream, reason: "rate 0..=10000 Hz".into() },
            Message::Motor(MotorState::Moving { target: 3 }),
            Message::Motor(MotorState::Locked { position: 2, angle_rad: 3.150_001_234 }),
            Message::Motor(MotorState::Fault { text: "stall at 47°".into() }),
            Message::Status(DeviceStatus {
                motor: MotorState::Locked { position: 0, angle_rad: -0.000_001_5 },
                stream_rate_hz: 100,
                temperature_c: -40.0,
                device_time_us: u64::MAX,
            }),
            Message::Error { code: 3, text: "malformed command".into() },
        ];
        let mut stream = Vec::new();
        for m in &messages {
            encode_message(m, &mut stream);
        }
        let (results, stats) = decode_all::<Message>(&stream);
        let decoded: Vec<Message> = results.into_iter().map(Result::unwrap).collect();
        assert_eq!(decoded, messages);
        assert_eq!(stats.frames, messages.len() as u64);
        assert_eq!(stats.rejected_lines() + stats.garbage_bytes, 0);
    }

    #[test]
    fn every_command_round_trips() {
        let commands = [
            Command::Identify,
            Command::Index { position: 3 },
            Command::Stream { rate_hz: 100 },
            Command::Stream { rate_hz: 0 },
            Command::Status,
        ];
        let mut stream = Vec::new();
        for c in &commands {
            encode_command(c, &mut stream);
        }
        let (results, _) = decode_all::<Command>(&stream);
        let decoded: Vec<Command> = results.into_iter().map(Result::unwrap).collect();
        assert_eq!(decoded, commands);
    }

    #[test]
    fn byte_by_byte_equals_one_chunk() {
        let mut stream = b"noise".to_vec();
        stream.extend(wire(&sample()));
        stream.extend(b"$NFSMP,1*0000\r\n");
        stream.extend(wire(&Message::Ack(CommandKind::Stream)));
        let (whole, whole_stats) = decode_all::<Message>(&stream);
        let mut decoder = Decoder::<Message>::new();
        let mut split = Vec::new();
        for b in &stream {
            decoder.push_and_drain(std::slice::from_ref(b), |r| split.push(r));
        }
        assert_eq!(split, whole);
        assert_eq!(decoder.stats(), whole_stats);
        assert_eq!(whole.len(), 3);
    }

    #[test]
    fn lf_only_terminator_is_accepted() {
        let mut line = wire(&sample());
        line.remove(line.len() - 2);
        let (results, _) = decode_all::<Message>(&line);
        assert_eq!(results, vec![Ok(sample())]);
    }

    #[test]
    fn garbage_is_skipped_and_counted() {
        let mut stream = b"\x00\xFFhello\r\n".to_vec();
        stream.extend(wire(&sample()));
        let (results, stats) = decode_all::<Message>(&stream);
        assert_eq!(results, vec![Ok(sample())]);
        assert_eq!(stats.garbage_bytes, 9);
    }

    #[test]
    fn bad_checksum_is_reported_and_the_next_frame_survives() {
        let mut stream = wire(&sample());
        stream[10] = if stream[10] == b'7' { b'8' } else { b'7' };
        stream.extend(wire(&sample()));
        let (results, stats) = decode_all::<Message>(&stream);
        assert!(matches!(results[0], Err(DecodeError::BadChecksum { .. })), "{results:?}");
        assert_eq!(results[1], Ok(sample()));
        assert_eq!(stats.bad_checksum, 1);
        assert_eq!(stats.frames, 1);
    }

    #[test]
    fn overlong_line_is_discarded_up_to_its_terminator() {
        let long = framed(&format!("NFERR,1,{}", "x".repeat(MAX_FRAME_LEN)));
        let mut stream = long.clone();
        stream.extend(wire(&sample()));
        let (results, stats) = decode_all::<Message>(&stream);
        assert_eq!(results, vec![Err(DecodeError::Overlong), Ok(sample())]);
        assert_eq!(stats.overlong, 1);
        assert_eq!(stats.garbage_bytes, 0);
    }

    #[test]
    fn frame_of_exactly_max_len_is_accepted_one_more_is_not() {
        // "$NFERR,1," + text + "*HHHH\r\n" is 9 + n + 7 bytes.
        let n = MAX_FRAME_LEN - 16;
        let text = "y".repeat(n);
        let fits = framed(&format!("NFERR,1,{text}"));
        assert_eq!(fits.len(), MAX_FRAME_LEN);
        let (results, _) = decode_all::<Message>(&fits);
        assert_eq!(results, vec![Ok(Message::Error { code: 1, text })]);
        let too_long = framed(&format!("NFERR,1,{}", "y".repeat(n + 1)));
        let (results, _) = decode_all::<Message>(&too_long);
        assert_eq!(results, vec![Err(DecodeError::Overlong)]);
    }

    #[test]
    fn dollar_inside_a_line_truncates_it_and_starts_a_new_frame() {
        let mut stream = b"$NFSMP,1,2".to_vec();
        stream.extend(wire(&sample()));
        let (results, stats) = decode_all::<Message>(&stream);
        assert_eq!(results, vec![Err(DecodeError::Truncated), Ok(sample())]);
        assert_eq!(stats.truncated, 1);
    }

    #[test]
    fn broken_framing_is_malformed() {
        for bad in [&b"$NFSMP,1\r\n"[..], b"$NFACK,IDX*12\r\n", b"$NFACK,IDX*12345\r\n"] {
            let (results, stats) = decode_all::<Message>(bad);
            assert!(matches!(results[..], [Err(DecodeError::Malformed { .. })]), "{results:?}");
            assert_eq!(stats.malformed, 1);
        }
    }

    /// PROTOCOL.md writes the checksum as four upper-case hex digits (`0-9A-F`): lower-case
    /// digits are malformed framing, not the same number. Only the checksum's digits are
    /// lower-cased, on a line whose checksum has a letter in it, so the body is untouched and
    /// the upper-case original is shown to decode: the case of the digits is all that differs.
    #[test]
    fn lower_case_checksum_digits_are_malformed() {
        let line = (0..64)
            .map(|seq| {
                let Message::Sample(s) = sample() else { unreachable!() };
                wire(&Message::Sample(Sample { seq, ..s }))
            })
            .find(|line| line.iter().rev().take(6).any(u8::is_ascii_uppercase))
            .expect("a checksum with a letter among 64 sequence numbers");
        assert!(matches!(decode_all::<Message>(&line).0[..], [Ok(_)]));
        let star = line.iter().position(|&b| b == b'*').unwrap();
        let mut lowered = line.clone();
        lowered[star + 1..].make_ascii_lowercase();
        assert_eq!(lowered[..star], line[..star], "the body is unchanged");
        let (results, stats) = decode_all::<Message>(&lowered);
        match &results[..] {
            [Err(DecodeError::Malformed { what })] => {
                assert!(what.contains("upper-case"), "{what}")
            }
            other => panic!("expected Malformed, got {other:?}"),
        }
        assert_eq!((stats.malformed, stats.bad_checksum), (1, 0));
    }

    #[test]
    fn bad_fields_are_malformed_with_a_named_field() {
        let cases = [
            ("NFSMP,1,2,3,4,5", "temperature_mc"),
            ("NFSMP,1,2,nan,4,5,6", "gyro_nrad_s"),
            ("NFSMP,1,2,3,4,5,6,7", "too many fields"),
            ("NFSMP,4294967296,2,3,4,5,6", "seq"),
            ("NFSMP,1,2,10000000001,4,5,6", "gyro_nrad_s"),
            ("NFSMP,1,2,,4,5,6", "gyro_nrad_s"),
            ("NFMOT,SPINNING,1", "motor_state"),
            ("NFACK,XYZ", "command"),
            ("NFIDN,1,NF-1,%ZZ,1.0", "serial"),
        ];
        for (body, field) in cases {
            let (results, stats) = decode_all::<Message>(&framed(body));
            match &results[..] {
                [Err(DecodeError::Malformed { what })] => {
                    assert!(what.contains(field), "{body}: {what}")
                }
                other => panic!("{body}: {other:?}"),
            }
            assert_eq!(stats.malformed, 1);
        }
    }

    #[test]
    fn unknown_sentence_is_counted_separately() {
        let (results, stats) = decode_all::<Message>(&framed("NFXYZ,1"));
        assert_eq!(results, vec![Err(DecodeError::UnknownSentence { id: "NFXYZ".into() })]);
        assert_eq!(stats.unknown_sentence, 1);
        // A command is an unknown sentence to the host-side decoder.
        let mut line = Vec::new();
        encode_command(&Command::Status, &mut line);
        let (results, _) = decode_all::<Message>(&line);
        assert!(matches!(results[..], [Err(DecodeError::UnknownSentence { .. })]));
    }

    #[test]
    fn unencodable_numbers_are_lost_visibly() {
        let Message::Sample(mut s) = sample() else { unreachable!() };
        s.gyro_rad_s = f64::NAN;
        let (results, _) = decode_all::<Message>(&wire(&Message::Sample(s)));
        assert!(matches!(results[..], [Err(DecodeError::Malformed { .. })]));
    }

    #[test]
    fn long_text_is_cut_to_fit_the_frame() {
        let long = "é".repeat(200);
        let m = Message::Status(DeviceStatus {
            motor: MotorState::Fault { text: long.clone() },
            stream_rate_hz: u32::MAX,
            temperature_c: -273.15,
            device_time_us: u64::MAX,
        });
        let line = wire(&m);
        assert!(line.len() <= MAX_FRAME_LEN, "{}", line.len());
        let (results, _) = decode_all::<Message>(&line);
        let Ok(Message::Status(DeviceStatus { motor: MotorState::Fault { text }, .. })) =
            &results[0]
        else {
            panic!("{results:?}")
        };
        assert_eq!(text, fit_text(&long, FREE_TEXT_MAX_LEN));
        assert!(long.starts_with(text.as_str()) && !text.is_empty());
    }

    #[test]
    fn memory_stays_bounded_on_endless_garbage() {
        let mut decoder = Decoder::<Message>::new();
        let chunk: Vec<u8> = (0..1000u32).map(|i| if i % 500 == 0 { b'$' } else { b'a' }).collect();
        for _ in 0..100 {
            decoder.push_and_drain(&chunk, |_| {});
            assert!(decoder.buffered_len() < MAX_FRAME_LEN);
        }
        assert_eq!(decoder.stats().overlong, 200);
    }
}
