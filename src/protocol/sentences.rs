//! The sentence catalogue: which typed frame maps to which sentence id and field list.

use super::error::{Decode, DecodeError};
use super::fields::{
    ACCEL_X_NM_S2, ACCEL_Y_NM_S2, ANGLE_NRAD, FREE_TEXT_MAX, Fields, GYRO_NRAD_S, IDENT_TEXT_MAX,
    TEMPERATURE_MC, put_fixed, put_text, put_unsigned,
};
use super::frame::{Command, CommandKind, DeviceStatus, Identity, Message, MotorState, Sample};

/// Host → sonde: identify query.
const IDQ: &[u8] = b"NFIDQ";
/// Host → sonde: index the motor.
const IDX: &[u8] = b"NFIDX";
/// Host → sonde: start/stop the sample stream.
const STR: &[u8] = b"NFSTR";
/// Host → sonde: status query.
const STQ: &[u8] = b"NFSTQ";

/// Sonde → host: identity.
const IDN: &[u8] = b"NFIDN";
/// Sonde → host: command accepted.
const ACK: &[u8] = b"NFACK";
/// Sonde → host: command refused.
const NAK: &[u8] = b"NFNAK";
/// Sonde → host: motor state.
const MOT: &[u8] = b"NFMOT";
/// Sonde → host: sensor sample.
const SMP: &[u8] = b"NFSMP";
/// Sonde → host: status report.
const STS: &[u8] = b"NFSTS";
/// Sonde → host: error report.
const ERR: &[u8] = b"NFERR";

/// The mnemonic an ACK/NAK uses for a command: its sentence id without the `NF` talker.
fn kind_mnemonic(kind: CommandKind) -> &'static [u8] {
    match kind {
        CommandKind::Identify => b"IDQ",
        CommandKind::Index => b"IDX",
        CommandKind::Stream => b"STR",
        CommandKind::Status => b"STQ",
    }
}

fn parse_kind(fields: &mut Fields<'_>) -> Result<CommandKind, DecodeError> {
    match fields.next("command")? {
        b"IDQ" => Ok(CommandKind::Identify),
        b"IDX" => Ok(CommandKind::Index),
        b"STR" => Ok(CommandKind::Stream),
        b"STQ" => Ok(CommandKind::Status),
        _ => Err(fields.malformed("command", "not one of IDQ, IDX, STR, STQ")),
    }
}

/// The error for a sentence id this frame direction does not know.
fn unknown(sentence: &[u8]) -> DecodeError {
    DecodeError::UnknownSentence { id: String::from_utf8_lossy(sentence).into_owned() }
}

/// Appends the body (between `$` and `*`) of `command`.
pub(crate) fn put_command_body(command: &Command, out: &mut Vec<u8>) {
    match command {
        Command::Identify => out.extend_from_slice(IDQ),
        Command::Index { position } => {
            out.extend_from_slice(IDX);
            out.push(b',');
            put_unsigned(out, u64::from(*position));
        }
        Command::Stream { rate_hz } => {
            out.extend_from_slice(STR);
            out.push(b',');
            put_unsigned(out, u64::from(*rate_hz));
        }
        Command::Status => out.extend_from_slice(STQ),
    }
}

impl Decode for Command {
    fn decode_body(body: &[u8]) -> Result<Self, DecodeError> {
        let mut fields = Fields::new(body);
        let command = match fields.sentence() {
            IDQ => Command::Identify,
            IDX => Command::Index { position: fields.unsigned("position", u8::MAX.into())? as u8 },
            STR => Command::Stream { rate_hz: fields.unsigned("rate_hz", u32::MAX.into())? as u32 },
            STQ => Command::Status,
            other => return Err(unknown(other)),
        };
        fields.finish()?;
        Ok(command)
    }
}

/// Appends the motor-state fields shared by `NFMOT` and `NFSTS`.
fn put_motor(motor: &MotorState, out: &mut Vec<u8>) {
    match motor {
        MotorState::Moving { target } => {
            out.extend_from_slice(b"MOVING,");
            put_unsigned(out, u64::from(*target));
        }
        MotorState::Locked { position, angle_rad } => {
            out.extend_from_slice(b"LOCKED,");
            put_unsigned(out, u64::from(*position));
            out.push(b',');
            put_fixed(out, ANGLE_NRAD, *angle_rad);
        }
        MotorState::Fault { text } => {
            out.extend_from_slice(b"FAULT,");
            put_text(out, text, FREE_TEXT_MAX);
        }
    }
}

fn parse_motor(fields: &mut Fields<'_>) -> Result<MotorState, DecodeError> {
    match fields.next("motor_state")? {
        b"MOVING" => Ok(MotorState::Moving { target: fields.unsigned("target", 255)? as u8 }),
        b"LOCKED" => Ok(MotorState::Locked {
            position: fields.unsigned("position", 255)? as u8,
            angle_rad: fields.fixed(ANGLE_NRAD)?,
        }),
        b"FAULT" => Ok(MotorState::Fault { text: fields.text("text")? }),
        _ => Err(fields.malformed("motor_state", "not one of MOVING, LOCKED, FAULT")),
    }
}

/// Appends the body (between `$` and `*`) of `message`.
pub(crate) fn put_message_body(message: &Message, out: &mut Vec<u8>) {
    match message {
        Message::Identity(Identity { model, serial, firmware, protocol_version }) => {
            out.extend_from_slice(IDN);
            out.push(b',');
            put_unsigned(out, u64::from(*protocol_version));
            for text in [model, serial, firmware] {
                out.push(b',');
                put_text(out, text, IDENT_TEXT_MAX);
            }
        }
        Message::Ack(kind) => {
            out.extend_from_slice(ACK);
            out.push(b',');
            out.extend_from_slice(kind_mnemonic(*kind));
        }
        Message::Nak { command, reason } => {
            out.extend_from_slice(NAK);
            out.push(b',');
            out.extend_from_slice(kind_mnemonic(*command));
            out.push(b',');
            put_text(out, reason, FREE_TEXT_MAX);
        }
        Message::Motor(motor) => {
            out.extend_from_slice(MOT);
            out.push(b',');
            put_motor(motor, out);
        }
        Message::Sample(sample) => {
            out.extend_from_slice(SMP);
            out.push(b',');
            put_unsigned(out, u64::from(sample.seq));
            out.push(b',');
            put_unsigned(out, sample.device_time_us);
            out.push(b',');
            put_fixed(out, GYRO_NRAD_S, sample.gyro_rad_s);
            out.push(b',');
            put_fixed(out, ACCEL_X_NM_S2, sample.accel_x_m_s2);
            out.push(b',');
            put_fixed(out, ACCEL_Y_NM_S2, sample.accel_y_m_s2);
            out.push(b',');
            put_fixed(out, TEMPERATURE_MC, sample.temperature_c);
        }
        Message::Status(status) => {
            out.extend_from_slice(STS);
            out.push(b',');
            put_unsigned(out, status.device_time_us);
            out.push(b',');
            put_unsigned(out, u64::from(status.stream_rate_hz));
            out.push(b',');
            put_fixed(out, TEMPERATURE_MC, status.temperature_c);
            out.push(b',');
            put_motor(&status.motor, out);
        }
        Message::Error { code, text } => {
            out.extend_from_slice(ERR);
            out.push(b',');
            put_unsigned(out, u64::from(*code));
            out.push(b',');
            put_text(out, text, FREE_TEXT_MAX);
        }
    }
}

impl Decode for Message {
    fn decode_body(body: &[u8]) -> Result<Self, DecodeError> {
        let mut fields = Fields::new(body);
        let message = match fields.sentence() {
            SMP => Message::Sample(Sample {
                seq: fields.unsigned("seq", u32::MAX.into())? as u32,
                device_time_us: fields.unsigned("device_time_us", u64::MAX)?,
                gyro_rad_s: fields.fixed(GYRO_NRAD_S)?,
                accel_x_m_s2: fields.fixed(ACCEL_X_NM_S2)?,
                accel_y_m_s2: fields.fixed(ACCEL_Y_NM_S2)?,
                temperature_c: fields.fixed(TEMPERATURE_MC)?,
            }),
            IDN => Message::Identity(Identity {
                protocol_version: fields.unsigned("protocol_version", u16::MAX.into())? as u16,
                model: fields.text("model")?,
                serial: fields.text("serial")?,
                firmware: fields.text("firmware")?,
            }),
            ACK => Message::Ack(parse_kind(&mut fields)?),
            NAK => {
                Message::Nak { command: parse_kind(&mut fields)?, reason: fields.text("reason")? }
            }
            MOT => Message::Motor(parse_motor(&mut fields)?),
            STS => Message::Status(DeviceStatus {
                device_time_us: fields.unsigned("device_time_us", u64::MAX)?,
                stream_rate_hz: fields.unsigned("stream_rate_hz", u32::MAX.into())? as u32,
                temperature_c: fields.fixed(TEMPERATURE_MC)?,
                motor: parse_motor(&mut fields)?,
            }),
            ERR => Message::Error {
                code: fields.unsigned("code", u16::MAX.into())? as u16,
                text: fields.text("text")?,
            },
            other => return Err(unknown(other)),
        };
        fields.finish()?;
        Ok(message)
    }
}
