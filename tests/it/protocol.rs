//! Protocol integration tests: the documented examples, round-trips and decoder properties.

use northfinder::protocol::codec::{
    DecodeError, Decoder, MAX_FRAME_LEN, encode_command, encode_message,
};
use northfinder::protocol::{Command, Message, MotorState, Sample};

const PROTOCOL_MD: &str = include_str!("../../docs/PROTOCOL.md");

/// The lines of the fenced block that follows the HTML comment starting with `marker`.
fn doc_block(marker: &str) -> Vec<&'static str> {
    let start = PROTOCOL_MD.find(marker).unwrap_or_else(|| panic!("{marker} not in PROTOCOL.md"));
    let after = &PROTOCOL_MD[start..];
    let open = after.find("```\n").expect("fence opens") + 4;
    let close = after[open..].find("```").expect("fence closes");
    after[open..open + close].lines().collect()
}

fn decode_one<F: northfinder::protocol::codec::Decode>(line: &str) -> F {
    let mut decoder = Decoder::<F>::new();
    decoder.push(line.as_bytes());
    decoder.push(b"\r\n");
    let frame = decoder.next_frame().unwrap_or_else(|| panic!("no frame from {line}"));
    assert!(decoder.next_frame().is_none());
    frame.unwrap_or_else(|e| panic!("{line}: {e}"))
}

#[test]
fn documented_command_lines_decode_and_re_encode_identically() {
    let lines = doc_block("<!-- commands:");
    assert_eq!(lines.len(), 8);
    for line in lines {
        let command: Command = decode_one(line);
        let mut wire = Vec::new();
        encode_command(&command, &mut wire);
        assert_eq!(wire, format!("{line}\r\n").as_bytes());
    }
}

#[test]
fn documented_session_decodes_and_re_encodes_identically() {
    let lines = doc_block("<!-- session:");
    let mut messages = Vec::new();
    for entry in &lines {
        let mut wire = Vec::new();
        if let Some(line) = entry.strip_prefix("> ") {
            encode_command(&decode_one::<Command>(line), &mut wire);
            assert_eq!(wire, format!("{line}\r\n").as_bytes());
        } else if let Some(line) = entry.strip_prefix("< ") {
            let message: Message = decode_one(line);
            encode_message(&message, &mut wire);
            assert_eq!(wire, format!("{line}\r\n").as_bytes());
            messages.push(message);
        } else {
            panic!("session line without direction: {entry}");
        }
    }
    // The prose reads sample 188 and the fault text; check them against the decoder.
    let sample = messages
        .iter()
        .find_map(|m| match m {
            Message::Sample(s) if s.seq == 188 => Some(*s),
            _ => None,
        })
        .expect("sample 188 in the session");
    assert_eq!(
        sample,
        Sample {
            seq: 188,
            device_time_us: 14_480_000,
            gyro_rad_s: 5.2012e-5,
            accel_x_m_s2: -0.341_102_5,
            accel_y_m_s2: -3.995_573_61,
            temperature_c: 41.281,
        }
    );
    assert!(messages.contains(&Message::Motor(MotorState::Fault {
        text: "no lock within 5 s, encoder at 93.1°".into()
    })));
}

#[test]
fn documented_frame_lengths_hold_for_the_longest_frames() {
    // PROTOCOL.md: a sample is at most 94 bytes, the longest sentence 156 (status + fault).
    let sample = Message::Sample(Sample {
        seq: u32::MAX,
        device_time_us: u64::MAX,
        gyro_rad_s: -10.0,
        accel_x_m_s2: -200.0,
        accel_y_m_s2: -200.0,
        temperature_c: -273.15,
    });
    let mut wire = Vec::new();
    encode_message(&sample, &mut wire);
    assert_eq!(wire.len(), 94);
    let status = Message::Status(northfinder::protocol::DeviceStatus {
        motor: MotorState::Fault { text: "%".repeat(200) + "x" },
        stream_rate_hz: u32::MAX,
        temperature_c: -273.15,
        device_time_us: u64::MAX,
    });
    wire.clear();
    encode_message(&status, &mut wire);
    // 32 escaped '%' (96 bytes) fill the text limit exactly.
    assert_eq!(wire.len(), 156);
    assert!(wire.len() <= MAX_FRAME_LEN);
    let mut decoder = Decoder::<Message>::new();
    decoder.push(&wire);
    assert!(matches!(decoder.next_frame(), Some(Ok(Message::Status(_)))));
    assert_ne!(decoder.next_frame(), Some(Err(DecodeError::Overlong)));
}

mod properties {
    use super::*;
    use northfinder::protocol::codec::{
        Decode, DecodeStats, FREE_TEXT_MAX_LEN, IDENT_TEXT_MAX_LEN, fit_text,
    };
    use northfinder::protocol::{CommandKind, DeviceStatus, Identity};
    use proptest::prelude::*;

    /// A value exactly representable on the wire: an integer count of `1/per_si` SI units.
    fn wire_value(limit: i64, per_si: f64) -> impl Strategy<Value = f64> {
        (-limit..=limit).prop_map(move |n| n as f64 / per_si)
    }

    fn motor_state() -> impl Strategy<Value = MotorState> {
        prop_oneof![
            any::<u8>().prop_map(|target| MotorState::Moving { target }),
            (any::<u8>(), wire_value(10_000_000_000, 1e9))
                .prop_map(|(position, angle_rad)| MotorState::Locked { position, angle_rad }),
            ".{0,40}".prop_map(|text| MotorState::Fault { text }),
        ]
    }

    fn sample() -> impl Strategy<Value = Sample> {
        (
            any::<u32>(),
            any::<u64>(),
            wire_value(10_000_000_000, 1e9),
            wire_value(200_000_000_000, 1e9),
            wire_value(200_000_000_000, 1e9),
            (-273_150i64..=1_000_000).prop_map(|n| n as f64 / 1e3),
        )
            .prop_map(|(seq, device_time_us, gyro, ax, ay, temp)| Sample {
                seq,
                device_time_us,
                gyro_rad_s: gyro,
                accel_x_m_s2: ax,
                accel_y_m_s2: ay,
                temperature_c: temp,
            })
    }

    fn kind() -> impl Strategy<Value = CommandKind> {
        prop_oneof![
            Just(CommandKind::Identify),
            Just(CommandKind::Index),
            Just(CommandKind::Stream),
            Just(CommandKind::Status),
        ]
    }

    /// Any message; texts are arbitrary Unicode, possibly longer than their field allows.
    fn message() -> impl Strategy<Value = Message> {
        prop_oneof![
            4 => sample().prop_map(Message::Sample),
            1 => (any::<u16>(), ".{0,50}", ".{0,50}", ".{0,50}").prop_map(|(v, m, s, f)| {
                Message::Identity(Identity {
                    model: m,
                    serial: s,
                    firmware: f,
                    protocol_version: v,
                })
            }),
            1 => kind().prop_map(Message::Ack),
            1 => (kind(), ".{0,120}").prop_map(|(command, reason)| Message::Nak { command, reason }),
            1 => motor_state().prop_map(Message::Motor),
            1 => (motor_state(), any::<u32>(), any::<u64>(), -273_150i64..=1_000_000).prop_map(
                |(motor, stream_rate_hz, device_time_us, temp)| {
                    Message::Status(DeviceStatus {
                        motor,
                        stream_rate_hz,
                        temperature_c: temp as f64 / 1e3,
                        device_time_us,
                    })
                }
            ),
            1 => (any::<u16>(), ".{0,120}").prop_map(|(code, text)| Message::Error { code, text }),
        ]
    }

    fn command() -> impl Strategy<Value = Command> {
        prop_oneof![
            Just(Command::Identify),
            any::<u8>().prop_map(|position| Command::Index { position }),
            any::<u32>().prop_map(|rate_hz| Command::Stream { rate_hz }),
            Just(Command::Status),
        ]
    }

    /// What the receiver gets back for `message`: texts cut to their field limits.
    fn as_received(message: &Message) -> Message {
        let ident = |s: &String| fit_text(s, IDENT_TEXT_MAX_LEN).to_owned();
        let free = |s: &String| fit_text(s, FREE_TEXT_MAX_LEN).to_owned();
        let motor = |m: &MotorState| match m {
            MotorState::Fault { text } => MotorState::Fault { text: free(text) },
            other => other.clone(),
        };
        match message {
            Message::Identity(id) => Message::Identity(Identity {
                model: ident(&id.model),
                serial: ident(&id.serial),
                firmware: ident(&id.firmware),
                protocol_version: id.protocol_version,
            }),
            Message::Nak { command, reason } => {
                Message::Nak { command: *command, reason: free(reason) }
            }
            Message::Motor(m) => Message::Motor(motor(m)),
            Message::Status(s) => {
                Message::Status(DeviceStatus { motor: motor(&s.motor), ..s.clone() })
            }
            Message::Error { code, text } => Message::Error { code: *code, text: free(text) },
            other => other.clone(),
        }
    }

    fn wire_of(messages: &[Message]) -> Vec<u8> {
        let mut out = Vec::new();
        for m in messages {
            encode_message(m, &mut out);
        }
        out
    }

    type Decoded<F> = (Vec<Result<F, DecodeError>>, DecodeStats);

    /// Decodes `bytes` pushed in chunks ending at `cuts` (sorted positions), checking the
    /// memory bound after every push.
    fn decode_chunked<F: Decode>(bytes: &[u8], cuts: &[usize]) -> Decoded<F> {
        let mut decoder = Decoder::<F>::new();
        let mut results = Vec::new();
        let mut start = 0;
        for &cut in cuts.iter().chain(std::iter::once(&bytes.len())) {
            let cut = cut.clamp(start, bytes.len());
            decoder.push_and_drain(&bytes[start..cut], |r| results.push(r));
            assert!(decoder.buffered_len() < MAX_FRAME_LEN, "{}", decoder.buffered_len());
            start = cut;
        }
        (results, decoder.stats())
    }

    fn ok_frames<F: Clone>(results: &[Result<F, DecodeError>]) -> Vec<F> {
        results.iter().filter_map(|r| r.as_ref().ok().cloned()).collect()
    }

    fn sorted_cuts(len: usize) -> impl Strategy<Value = Vec<usize>> {
        proptest::collection::vec(0..=len, 0..20).prop_map(|mut v| {
            v.sort_unstable();
            v
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn messages_round_trip(messages in proptest::collection::vec(message(), 1..10)) {
            let wire = wire_of(&messages);
            let (results, stats) = decode_chunked::<Message>(&wire, &[]);
            let expected: Vec<Result<Message, DecodeError>> =
                messages.iter().map(|m| Ok(as_received(m))).collect();
            prop_assert_eq!(results, expected);
            prop_assert_eq!(stats.frames, messages.len() as u64);
            prop_assert_eq!(stats.rejected_lines() + stats.garbage_bytes, 0);
        }

        #[test]
        fn every_encoded_frame_fits_the_limit(m in message()) {
            let wire = wire_of(std::slice::from_ref(&m));
            prop_assert!(wire.len() <= MAX_FRAME_LEN, "{} bytes", wire.len());
        }

        #[test]
        fn commands_round_trip(commands in proptest::collection::vec(command(), 1..10)) {
            let mut wire = Vec::new();
            for c in &commands {
                encode_command(c, &mut wire);
            }
            let (results, _) = decode_chunked::<Command>(&wire, &[]);
            let expected: Vec<Result<Command, DecodeError>> =
                commands.iter().cloned().map(Ok).collect();
            prop_assert_eq!(results, expected);
        }

        #[test]
        fn samples_in_range_arrive_within_half_a_wire_unit(
            gyro in -10.0f64..10.0, ax in -200.0f64..200.0, temp in -273.0f64..1000.0,
        ) {
            let sent = Sample {
                seq: 1, device_time_us: 2, gyro_rad_s: gyro, accel_x_m_s2: ax,
                accel_y_m_s2: -ax, temperature_c: temp,
            };
            let (results, _) = decode_chunked::<Message>(&wire_of(&[Message::Sample(sent)]), &[]);
            let Some(Ok(Message::Sample(got))) = results.first().cloned() else {
                return Err(TestCaseError::fail(format!("{results:?}")));
            };
            // Half a unit, plus the f64 rounding of scaling (relative 1e-15 of the value).
            prop_assert!((got.gyro_rad_s - gyro).abs() <= 0.5e-9 * (1.0 + 1e-6));
            prop_assert!((got.accel_x_m_s2 - ax).abs() <= 0.5e-9 * (1.0 + 1e-5));
            prop_assert!((got.accel_y_m_s2 + ax).abs() <= 0.5e-9 * (1.0 + 1e-5));
            prop_assert!((got.temperature_c - temp).abs() <= 0.5e-3 * (1.0 + 1e-9));
            // What came off the wire re-encodes to the same bytes.
            let again = wire_of(&[Message::Sample(got)]);
            prop_assert_eq!(again, wire_of(&[Message::Sample(sent)]));
        }

        #[test]
        fn any_chunking_gives_identical_results(
            messages in proptest::collection::vec(message(), 1..8),
            noise in proptest::collection::vec(any::<u8>(), 0..64),
            cut_seed in sorted_cuts(2000),
        ) {
            // Frames with noise between them (including '$', CR, LF and overlong junk).
            let mut wire = Vec::new();
            for (i, m) in messages.iter().enumerate() {
                wire.extend_from_slice(&noise[..noise.len().min(i * 7)]);
                encode_message(m, &mut wire);
            }
            let whole = decode_chunked::<Message>(&wire, &[]);
            let cuts: Vec<usize> = cut_seed.iter().map(|c| c % (wire.len() + 1)).collect();
            let mut cuts = cuts;
            cuts.sort_unstable();
            prop_assert_eq!(decode_chunked::<Message>(&wire, &cuts), whole.clone());
            let bytewise: Vec<usize> = (0..wire.len()).collect();
            prop_assert_eq!(decode_chunked::<Message>(&wire, &bytewise), whole);
        }

        #[test]
        fn garbage_between_frames_never_loses_a_good_frame(
            frames in proptest::collection::vec(
                (proptest::collection::vec(any::<u8>(), 0..300), message()), 1..6),
            cut_seed in sorted_cuts(4000),
        ) {
            let mut wire = Vec::new();
            let mut garbage_len = 0u64;
            for (garbage, m) in &frames {
                wire.extend_from_slice(garbage);
                garbage_len += garbage.len() as u64;
                encode_message(m, &mut wire);
            }
            let cuts: Vec<usize> = cut_seed.iter().map(|c| c % (wire.len() + 1)).collect();
            let (results, stats) = decode_chunked::<Message>(&wire, &cuts);
            // Every good frame arrives, in order; random garbage practically never forms a
            // frame of its own (that needs a CRC match and a valid body), so assert that the
            // good frames are exactly what was decoded.
            let expected: Vec<Message> = frames.iter().map(|(_, m)| as_received(m)).collect();
            prop_assert_eq!(ok_frames(&results), expected);
            // Garbage bytes are counted, never more than were inserted.
            prop_assert!(stats.garbage_bytes <= garbage_len);
        }

        #[test]
        fn a_changed_byte_never_yields_a_wrong_frame(
            m in message(), next in message(), pos in any::<prop::sample::Index>(), xor in 1u8..=255,
        ) {
            let mut wire = wire_of(std::slice::from_ref(&m));
            let frame_len = wire.len();
            let i = pos.index(frame_len);
            let was = wire[i];
            wire[i] ^= xor;
            encode_message(&next, &mut wire);
            let (results, stats) = decode_chunked::<Message>(&wire, &[]);
            let got = ok_frames(&results);
            let (m, next) = (as_received(&m), as_received(&next));
            // The following frame always survives, and nothing else arrives except the
            // original itself when the change was CR -> LF (the frame is intact).
            let cr_to_lf = was == b'\r' && wire[i] == b'\n';
            if cr_to_lf {
                prop_assert_eq!(got, vec![m, next]);
            } else {
                prop_assert_eq!(got, vec![next]);
                prop_assert!(stats.rejected_lines() + stats.garbage_bytes > 0);
            }
        }

        #[test]
        fn arbitrary_bytes_never_panic_and_memory_stays_bounded(
            bytes in proptest::collection::vec(
                prop_oneof![any::<u8>(), Just(b'$'), Just(b'\n'), Just(b'*'), Just(b',')], 0..3000),
            cut_seed in sorted_cuts(3000),
        ) {
            let cuts: Vec<usize> = cut_seed.iter().map(|c| c % (bytes.len() + 1)).collect();
            let (results, stats) = decode_chunked::<Message>(&bytes, &cuts);
            prop_assert_eq!(results.len() as u64, stats.frames + stats.rejected_lines());
            let (results, stats) = decode_chunked::<Command>(&bytes, &cuts);
            prop_assert_eq!(results.len() as u64, stats.frames + stats.rejected_lines());
        }
    }
}
