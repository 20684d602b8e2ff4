//! Protocol integration tests: the documented examples, round-trips and decoder properties.

use northfinder::protocol::codec::{
    DecodeError, Decoder, MAX_FRAME_LEN, encode_command, encode_message,
};
use northfinder::protocol::{Command, Message, MotorState, Sample};

const PROTOCOL_MD: &str = include_str!("../docs/PROTOCOL.md");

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
