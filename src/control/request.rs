//! Control requests: the request types and a pure, size-capped parser for one JSON request
//! line.
//!
//! One request is one JSON object on one line (`\n`-terminated, at most
//! [`MAX_REQUEST_LINE_BYTES`] bytes before the newline). The parser is strict on purpose —
//! unknown commands, unknown or duplicated fields, wrong types and out-of-range values are
//! errors — so that an operator's typo is answered with a reason instead of being
//! half-understood. The replies are in [`super::reply`].

use std::fmt;

use crate::readable::Readable;
use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde_json::Value;

/// Largest request line accepted, in bytes, not counting the terminating newline.
///
/// The biggest legitimate request (a survey with a maximal label) is well under 1 KiB; 4 KiB
/// leaves room for whitespace while bounding what a misbehaving client can make us buffer.
pub(crate) const MAX_REQUEST_LINE_BYTES: usize = 4096;

/// Longest survey label accepted, in characters (Unicode scalar values).
pub(crate) const MAX_LABEL_CHARS: usize = 200;

/// Largest measured depth accepted, metres. The deepest boreholes drilled are ~12.3 km; 20 km
/// catches a unit slip (feet for metres, millimetres) without refusing any real well.
pub(crate) const MAX_DEPTH_M: f64 = 20_000.0;

/// A request from a control client.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Queue a survey.
    Survey(SurveyRequest),
    /// Report the daemon's state.
    Status,
    /// Report the last journal record.
    Last,
    /// Cancel the survey in progress (recorded as `aborted`) and drop queued ones.
    Cancel,
    /// Load the configuration file again (what SIGHUP does) and answer whether it was taken.
    Reload,
    /// Subscribe to the daemon's progress events: one reply, then event lines until the
    /// client closes (see `control::events`).
    Watch,
    /// Queue a static recording (`record_static`): hold one index position and record every
    /// sample for a time, for `northfinder characterize`.
    RecordStatic(StaticRequest),
    /// Open a run of the sonde in a hole (`run_start`); journaled.
    RunStart(RunStartRequest),
    /// Close the open run (`run_end`); journaled.
    RunEnd,
}

/// Largest hole file text a `run_start` carries, bytes (a hole file is a few lines; this keeps
/// the request under [`MAX_REQUEST_LINE_BYTES`] with its JSON escapes).
pub(crate) const MAX_HOLE_FILE_BYTES: usize = 2048;

/// Parameters of a `run_start` request.
#[derive(Debug, Clone, PartialEq)]
pub struct RunStartRequest {
    /// The hole (validated like a hole file's `id`).
    pub(crate) hole_id: String,
    /// In-run (default) or out-run.
    pub(crate) direction: crate::hole::RunDirection,
    /// A hole file defining (or redefining) the hole: its name (for errors) and its text,
    /// parsed by the daemon (`hole::hole_file`); `None`: the hole's newest definition in the
    /// journal.
    pub(crate) hole_file: Option<HoleFileText>,
}

/// A hole file sent over the socket.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct HoleFileText {
    /// Where it came from (names it in errors).
    pub(crate) name: String,
    /// Its TOML text.
    pub(crate) text: String,
}

/// Parameters of a `record_static` request.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticRequest {
    /// Index position to hold (0..=3).
    pub(crate) position: u8,
    /// Device time to record, s (validated: finite, 0 < d ≤
    /// [`crate::sequencer::MAX_STATIC_DURATION_S`]).
    pub(crate) duration_s: f64,
    /// Hold the reply until the recording has ended and answer with its journal record.
    pub(crate) wait: bool,
}

/// Parameters of a survey request.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SurveyRequest {
    /// Hold the reply until the survey has ended and answer with its final journal record.
    pub wait: bool,
    /// Free text stored in the journal record (validated: ≤ [`MAX_LABEL_CHARS`], no control
    /// characters, not empty).
    pub label: Option<String>,
    /// Measured depth of the survey station, metres (validated: finite, 0 ≤ d ≤
    /// [`MAX_DEPTH_M`]).
    pub depth_m: Option<f64>,
    /// A repeat station: taken on purpose at the depth of an earlier station of the open run.
    pub repeat: bool,
    /// Survey this station to this 1-sigma heading, degrees, instead of the config's
    /// `survey.target_sigma_heading_deg` (validated: finite, 0 < x ≤ 180).
    pub target_sigma_heading_deg: Option<f64>,
}

impl Request {
    /// The command name as written in the `cmd` field.
    pub(crate) fn command_name(&self) -> &'static str {
        match self {
            Request::Survey(_) => "survey",
            Request::Status => "status",
            Request::Last => "last",
            Request::Cancel => "cancel",
            Request::Reload => "reload",
            Request::Watch => "watch",
            Request::RecordStatic(_) => "record_static",
            Request::RunStart(_) => "run_start",
            Request::RunEnd => "run_end",
        }
    }

    /// Whether the reply is held until the survey or recording ends (`wait`).
    pub(crate) fn waits(&self) -> bool {
        match self {
            Request::Survey(survey) => survey.wait,
            Request::RecordStatic(recording) => recording.wait,
            _ => false,
        }
    }

    /// This request as a JSON object (the inverse of [`parse_request`]).
    pub(crate) fn to_json(&self) -> Value {
        let mut object = serde_json::Map::new();
        object.insert("cmd".into(), Value::from(self.command_name()));
        if let Request::Survey(survey) = self {
            if survey.wait {
                object.insert("wait".into(), Value::Bool(true));
            }
            if let Some(label) = &survey.label {
                object.insert("label".into(), Value::from(label.as_str()));
            }
            if let Some(depth_m) = survey.depth_m {
                object.insert("depth_m".into(), Value::from(depth_m));
            }
            if survey.repeat {
                object.insert("repeat".into(), Value::Bool(true));
            }
            if let Some(target) = survey.target_sigma_heading_deg {
                object.insert("target_sigma_heading_deg".into(), Value::from(target));
            }
        }
        if let Request::RunStart(run) = self {
            object.insert("hole_id".into(), Value::from(run.hole_id.as_str()));
            object.insert("direction".into(), Value::from(run.direction.as_str()));
            if let Some(file) = &run.hole_file {
                object.insert("hole_file_name".into(), Value::from(file.name.as_str()));
                object.insert("hole_file_text".into(), Value::from(file.text.as_str()));
            }
        }
        if let Request::RecordStatic(recording) = self {
            object.insert("position".into(), Value::from(recording.position));
            object.insert("duration_s".into(), Value::from(recording.duration_s));
            if recording.wait {
                object.insert("wait".into(), Value::Bool(true));
            }
        }
        Value::Object(object)
    }

    /// This request as one line of the protocol, newline included.
    pub(crate) fn to_line(&self) -> String {
        let mut line = self.to_json().to_string();
        line.push('\n');
        line
    }
}

/// Why a request line was refused. The `Display` text is what goes into the error reply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum RequestError {
    /// The line is longer than [`MAX_REQUEST_LINE_BYTES`].
    #[error("request line too long: more than {max_bytes} bytes")]
    TooLong {
        /// The cap.
        max_bytes: usize,
    },
    /// The line is empty or only whitespace.
    #[error("empty request: send one JSON object per line, e.g. {{\"cmd\":\"status\"}}")]
    Empty,
    /// The line is not UTF-8.
    #[error("request is not valid UTF-8 (byte {valid_up_to})")]
    NotUtf8 {
        /// Length of the valid UTF-8 prefix.
        valid_up_to: usize,
    },
    /// The line is not valid JSON (or has a duplicated key).
    #[error("malformed JSON: {reason}")]
    Json {
        /// serde_json's description, with line and column.
        reason: String,
    },
    /// The JSON value is not an object.
    #[error("request must be a JSON object, got {found}")]
    NotObject {
        /// What was found instead (`array`, `string`, ...).
        found: &'static str,
    },
    /// No `cmd` field.
    #[error("missing field `cmd` (one of: {COMMANDS})")]
    MissingCommand,
    /// `cmd` names no command.
    #[error("unknown command `{cmd}` (one of: {COMMANDS})")]
    UnknownCommand {
        /// The command given (truncated to 64 characters).
        cmd: String,
    },
    /// A field the command does not take.
    #[error("unknown field `{field}` for command `{cmd}` (allowed: {allowed})")]
    UnknownField {
        /// The command.
        cmd: &'static str,
        /// The field given (truncated to 64 characters).
        field: String,
        /// The fields the command takes.
        allowed: &'static str,
    },
    /// A field of the wrong JSON type.
    #[error("field `{field}` must be {expected}, got {found}")]
    WrongType {
        /// The field.
        field: &'static str,
        /// The type it must have.
        expected: &'static str,
        /// The type it had.
        found: &'static str,
    },
    /// A field whose value is out of range.
    #[error("field `{field}` out of range: {reason}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// Why.
        reason: String,
    },
}

const COMMANDS: &str =
    "survey, status, last, cancel, reload, watch, record_static, run_start, run_end";
const RUN_START_FIELDS: &str = "cmd, hole_id, direction, hole_file_name, hole_file_text";
const STATIC_FIELDS: &str = "cmd, position, duration_s, wait";
const SURVEY_FIELDS: &str = "cmd, wait, label, depth_m, repeat, target_sigma_heading_deg";
const NO_FIELDS: &str = "cmd";

/// Parses one request line (without or with its trailing `\n` / `\r\n`).
///
/// Pure and total: any byte string gives a [`Request`] or a [`RequestError`], never a panic,
/// and lines over [`MAX_REQUEST_LINE_BYTES`] are refused before any parsing.
pub(crate) fn parse_request(line: &[u8]) -> Result<Request, RequestError> {
    let line = line.strip_suffix(b"\n").unwrap_or(line);
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.len() > MAX_REQUEST_LINE_BYTES {
        return Err(RequestError::TooLong { max_bytes: MAX_REQUEST_LINE_BYTES });
    }
    let text = std::str::from_utf8(line)
        .map_err(|e| RequestError::NotUtf8 { valid_up_to: e.valid_up_to() })?;
    if text.trim().is_empty() {
        return Err(RequestError::Empty);
    }
    let value: StrictValue =
        serde_json::from_str(text).map_err(|e| RequestError::Json { reason: e.to_string() })?;
    let StrictValue(value) = value;
    let Value::Object(mut object) = value else {
        return Err(RequestError::NotObject { found: json_type(&value) });
    };
    let cmd = match object.remove("cmd") {
        None => return Err(RequestError::MissingCommand),
        Some(Value::String(cmd)) => cmd,
        Some(other) => {
            return Err(RequestError::WrongType {
                field: "cmd",
                expected: "a string",
                found: json_type(&other),
            });
        }
    };
    match cmd.as_str() {
        "survey" => parse_survey(object).map(Request::Survey),
        "status" => no_fields("status", object).map(|()| Request::Status),
        "last" => no_fields("last", object).map(|()| Request::Last),
        "cancel" => no_fields("cancel", object).map(|()| Request::Cancel),
        "reload" => no_fields("reload", object).map(|()| Request::Reload),
        "watch" => no_fields("watch", object).map(|()| Request::Watch),
        "record_static" => parse_static(object).map(Request::RecordStatic),
        "run_start" => parse_run_start(object).map(Request::RunStart),
        "run_end" => no_fields("run_end", object).map(|()| Request::RunEnd),
        _ => Err(RequestError::UnknownCommand { cmd: truncate_for_message(&cmd) }),
    }
}

fn no_fields(
    cmd: &'static str,
    object: serde_json::Map<String, Value>,
) -> Result<(), RequestError> {
    match object.into_iter().next() {
        None => Ok(()),
        Some((field, _)) => Err(RequestError::UnknownField {
            cmd,
            field: truncate_for_message(&field),
            allowed: NO_FIELDS,
        }),
    }
}

fn parse_survey(object: serde_json::Map<String, Value>) -> Result<SurveyRequest, RequestError> {
    let mut survey = SurveyRequest::default();
    for (field, value) in object {
        match field.as_str() {
            "wait" => match value {
                Value::Bool(wait) => survey.wait = wait,
                other => return Err(wrong_type("wait", "a boolean", &other)),
            },
            "label" => match value {
                Value::Null => {}
                Value::String(label) => survey.label = Some(validate_label(label)?),
                other => return Err(wrong_type("label", "a string", &other)),
            },
            "depth_m" => match value {
                Value::Null => {}
                Value::Number(number) => {
                    // Every JSON number converts to f64 (possibly rounded or infinite).
                    let depth_m = number.as_f64().unwrap_or(f64::NAN);
                    survey.depth_m = Some(validate_depth_m(depth_m)?);
                }
                other => return Err(wrong_type("depth_m", "a number (metres)", &other)),
            },
            "repeat" => match value {
                Value::Bool(repeat) => survey.repeat = repeat,
                other => return Err(wrong_type("repeat", "a boolean", &other)),
            },
            "target_sigma_heading_deg" => match value {
                Value::Null => {}
                Value::Number(number) => {
                    let target = number.as_f64().unwrap_or(f64::NAN);
                    survey.target_sigma_heading_deg =
                        Some(validate_target_sigma_heading_deg(target)?);
                }
                other => {
                    return Err(wrong_type(
                        "target_sigma_heading_deg",
                        "a number (degrees)",
                        &other,
                    ));
                }
            },
            _ => {
                return Err(RequestError::UnknownField {
                    cmd: "survey",
                    field: truncate_for_message(&field),
                    allowed: SURVEY_FIELDS,
                });
            }
        }
    }
    Ok(survey)
}

fn parse_static(object: serde_json::Map<String, Value>) -> Result<StaticRequest, RequestError> {
    let (mut position, mut duration_s, mut wait) = (None, None, false);
    for (field, value) in object {
        match field.as_str() {
            "wait" => match value {
                Value::Bool(w) => wait = w,
                other => return Err(wrong_type("wait", "a boolean", &other)),
            },
            "position" => match value.as_u64() {
                Some(p) => position = Some(validate_position(p)?),
                None => return Err(wrong_type("position", "an index 0..=3", &value)),
            },
            "duration_s" => match value {
                Value::Number(number) => {
                    let d = number.as_f64().unwrap_or(f64::NAN);
                    duration_s = Some(validate_duration_s(d)?);
                }
                other => return Err(wrong_type("duration_s", "a number (seconds)", &other)),
            },
            _ => {
                return Err(RequestError::UnknownField {
                    cmd: "record_static",
                    field: truncate_for_message(&field),
                    allowed: STATIC_FIELDS,
                });
            }
        }
    }
    let missing = |field| RequestError::OutOfRange { field, reason: "is required".into() };
    Ok(StaticRequest {
        position: position.ok_or(missing("position"))?,
        duration_s: duration_s.ok_or(missing("duration_s"))?,
        wait,
    })
}

fn parse_run_start(
    object: serde_json::Map<String, Value>,
) -> Result<RunStartRequest, RequestError> {
    let (mut hole_id, mut direction, mut name, mut text) = (None, None, None, None);
    for (field, value) in object {
        let string = |field: &'static str, value: Value| match value {
            Value::String(s) => Ok(s),
            other => Err(wrong_type(field, "a string", &other)),
        };
        match field.as_str() {
            "hole_id" => hole_id = Some(validate_hole_id(string("hole_id", value)?)?),
            "direction" => {
                let text = string("direction", value)?;
                direction = Some(text.parse::<crate::hole::RunDirection>().map_err(|_| {
                    RequestError::OutOfRange {
                        field: "direction",
                        reason: format!("{:?} is not `in` or `out`", truncate_for_message(&text)),
                    }
                })?)
            }
            "hole_file_name" => name = Some(string("hole_file_name", value)?),
            "hole_file_text" => {
                text = Some(validate_hole_file_text(string("hole_file_text", value)?)?)
            }
            _ => {
                return Err(RequestError::UnknownField {
                    cmd: "run_start",
                    field: truncate_for_message(&field),
                    allowed: RUN_START_FIELDS,
                });
            }
        }
    }
    let hole_id = hole_id
        .ok_or(RequestError::OutOfRange { field: "hole_id", reason: "is required".into() })?;
    let hole_file = match (name, text) {
        (None, None) => None,
        (name, Some(text)) => Some(HoleFileText {
            name: name.map_or_else(|| "hole file".to_owned(), |n| truncate_for_message(&n)),
            text,
        }),
        (Some(_), None) => {
            return Err(RequestError::OutOfRange {
                field: "hole_file_text",
                reason: "is required with hole_file_name".into(),
            });
        }
    };
    Ok(RunStartRequest { hole_id, direction: direction.unwrap_or_default(), hole_file })
}

/// Checks a hole id as a hole file's `id` is checked.
pub(crate) fn validate_hole_id(hole_id: String) -> Result<String, RequestError> {
    crate::hole::hole_file::validate_hole_id(&hole_id)
        .map(|()| hole_id)
        .map_err(|reason| RequestError::OutOfRange { field: "hole_id", reason: reason.to_string() })
}

/// Checks the size of a hole file's text (at most [`MAX_HOLE_FILE_BYTES`]).
pub(crate) fn validate_hole_file_text(text: String) -> Result<String, RequestError> {
    if text.len() > MAX_HOLE_FILE_BYTES {
        return Err(RequestError::OutOfRange {
            field: "hole_file_text",
            reason: format!(
                "{} bytes, at most {MAX_HOLE_FILE_BYTES} (a hole file is a few lines)",
                text.len()
            ),
        });
    }
    Ok(text)
}

/// Checks an index position: 0..=3.
pub(crate) fn validate_position(position: u64) -> Result<u8, RequestError> {
    match u8::try_from(position) {
        Ok(p) if p <= 3 => Ok(p),
        _ => Err(RequestError::OutOfRange {
            field: "position",
            reason: format!("{position} is not an index position (0..=3)"),
        }),
    }
}

/// Checks a static recording's duration: finite, positive, at most
/// [`crate::sequencer::MAX_STATIC_DURATION_S`].
pub(crate) fn validate_duration_s(duration_s: f64) -> Result<f64, RequestError> {
    let max = crate::sequencer::MAX_STATIC_DURATION_S;
    if duration_s.is_finite() && duration_s > 0.0 && duration_s <= max {
        Ok(duration_s)
    } else {
        Err(RequestError::OutOfRange {
            field: "duration_s",
            reason: format!("{} s is outside (0, {max}] s", Readable(duration_s)),
        })
    }
}

/// Checks a survey label: not empty, at most [`MAX_LABEL_CHARS`] characters, no control
/// characters (they would corrupt log lines and terminals).
pub(crate) fn validate_label(label: String) -> Result<String, RequestError> {
    let chars = label.chars().count();
    if label.trim().is_empty() {
        return Err(RequestError::OutOfRange {
            field: "label",
            reason: "must not be empty (omit it instead)".into(),
        });
    }
    if chars > MAX_LABEL_CHARS {
        return Err(RequestError::OutOfRange {
            field: "label",
            reason: format!("{chars} characters, at most {MAX_LABEL_CHARS} allowed"),
        });
    }
    if let Some(position) = label.chars().position(char::is_control) {
        return Err(RequestError::OutOfRange {
            field: "label",
            reason: format!("control character at character {position}"),
        });
    }
    Ok(label)
}

/// Checks a measured depth: finite and within 0..=[`MAX_DEPTH_M`] metres.
pub(crate) fn validate_depth_m(depth_m: f64) -> Result<f64, RequestError> {
    if !depth_m.is_finite() {
        return Err(RequestError::OutOfRange {
            field: "depth_m",
            reason: "must be a finite number of metres".into(),
        });
    }
    if !(0.0..=MAX_DEPTH_M).contains(&depth_m) {
        return Err(RequestError::OutOfRange {
            field: "depth_m",
            reason: format!("{} m is outside 0..={MAX_DEPTH_M} m", Readable(depth_m)),
        });
    }
    // −0 is 0: journaled as `0.0`, not `-0.0`.
    Ok(depth_m + 0.0)
}

/// Checks a target heading sigma: finite, 0 < target ≤ 180 degrees.
pub(crate) fn validate_target_sigma_heading_deg(target: f64) -> Result<f64, RequestError> {
    if !(target.is_finite() && target > 0.0 && target <= 180.0) {
        return Err(RequestError::OutOfRange {
            field: "target_sigma_heading_deg",
            reason: format!("{target}° is not a heading sigma: give 0 < x <= 180 degrees"),
        });
    }
    Ok(target)
}

fn wrong_type(field: &'static str, expected: &'static str, found: &Value) -> RequestError {
    RequestError::WrongType { field, expected, found: json_type(found) }
}

/// The JSON type name of a value, for error messages.
fn json_type(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Client-supplied text echoed in an error is cut short so that replies stay small.
fn truncate_for_message(text: &str) -> String {
    const MAX_ECHO_CHARS: usize = 64;
    let mut out: String =
        text.chars().take(MAX_ECHO_CHARS).map(|c| if c.is_control() { '?' } else { c }).collect();
    if text.chars().count() > MAX_ECHO_CHARS {
        out.push('…');
    }
    out
}

/// A JSON value whose objects, at any depth, have no duplicated keys: `{"cmd":"status",
/// "cmd":"cancel"}` is ambiguous and refused rather than resolved silently to the last key.
struct StrictValue(Value);

impl<'de> Deserialize<'de> for StrictValue {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(StrictVisitor).map(StrictValue)
    }
}

struct StrictVisitor;

impl<'de> Visitor<'de> for StrictVisitor {
    type Value = Value;

    fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
        formatter.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        // serde_json never hands out a non-finite f64; Null is the safe fallback if it did.
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items = Vec::new();
        while let Some(StrictValue(item)) = seq.next_element()? {
            items.push(item);
        }
        Ok(Value::Array(items))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut object = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if object.contains_key(&key) {
                return Err(de::Error::custom(format_args!(
                    "duplicate key `{}`",
                    truncate_for_message(&key)
                )));
            }
            let StrictValue(value) = map.next_value()?;
            object.insert(key, value);
        }
        Ok(Value::Object(object))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn parse(text: &str) -> Result<Request, RequestError> {
        parse_request(text.as_bytes())
    }

    #[test]
    fn minus_zero_depth_is_zero() {
        let Ok(Request::Survey(survey)) = parse(r#"{"cmd":"survey","depth_m":-0.0}"#) else {
            panic!("refused")
        };
        assert_eq!(survey.depth_m.map(f64::to_bits), Some(0.0f64.to_bits()));
        assert_eq!(validate_depth_m(-0.0).map(f64::to_bits), Ok(0.0f64.to_bits()));
        let huge = validate_depth_m(1e300).unwrap_err().to_string();
        assert!(huge.contains("1e300 m is outside"), "{huge}");
    }

    #[test]
    fn look_alike_hole_ids_are_refused() {
        for id in ["DDH\\u202e100", "DDH\\u200b1", "a/b", "..", "<H>", "H\\u2028"] {
            let text = format!(r#"{{"cmd":"run_start","hole_id":"{id}"}}"#);
            match parse(&text) {
                Err(RequestError::OutOfRange { field: "hole_id", reason }) => {
                    assert!(reason.contains("letters, digits, space and - _ . # only"), "{reason}")
                }
                other => panic!("{id}: {other:?}"),
            }
        }
        assert!(parse(r#"{"cmd":"run_start","hole_id":"DDH-001 #2"}"#).is_ok());
    }

    #[test]
    fn parses_every_command() {
        assert_eq!(parse(r#"{"cmd":"status"}"#), Ok(Request::Status));
        assert_eq!(parse("{\"cmd\":\"last\"}\r\n"), Ok(Request::Last));
        assert_eq!(parse(r#" { "cmd" : "cancel" } "#), Ok(Request::Cancel));
        assert_eq!(parse(r#"{"cmd":"reload"}"#), Ok(Request::Reload));
        assert_eq!(parse(r#"{"cmd":"watch"}"#), Ok(Request::Watch));
        assert!(parse(r#"{"cmd":"watch","survey_id":"x"}"#).is_err());
        assert_eq!(
            parse(r#"{"cmd":"survey","wait":true,"label":"stn 12","depth_m":123.4}"#),
            Ok(Request::Survey(SurveyRequest {
                wait: true,
                label: Some("stn 12".into()),
                depth_m: Some(123.4),
                repeat: false,
                target_sigma_heading_deg: None,
            }))
        );
        assert_eq!(
            parse(r#"{"cmd":"survey","target_sigma_heading_deg":0.1}"#),
            Ok(Request::Survey(SurveyRequest {
                target_sigma_heading_deg: Some(0.1),
                ..Default::default()
            }))
        );
        for bad in ["0", "-1", "181", "\"x\""] {
            let line = format!(r#"{{"cmd":"survey","target_sigma_heading_deg":{bad}}}"#);
            let error = parse(&line).unwrap_err().to_string();
            assert!(error.contains("target_sigma_heading_deg"), "{bad}: {error}");
        }
        assert_eq!(
            parse(r#"{"cmd":"survey","depth_m":0}"#),
            Ok(Request::Survey(SurveyRequest { depth_m: Some(0.0), ..Default::default() }))
        );
        assert_eq!(
            parse(r#"{"cmd":"survey","label":null,"depth_m":null,"wait":false}"#),
            Ok(Request::Survey(SurveyRequest::default()))
        );
    }

    #[test]
    fn refuses_malformed_and_unknown() {
        let cases: &[(&str, &str)] = &[
            ("", "empty request"),
            ("   ", "empty request"),
            ("{", "malformed JSON"),
            ("garbage", "malformed JSON"),
            (r#"{"cmd":"status"} trailing"#, "malformed JSON"),
            ("[1,2]", "must be a JSON object, got an array"),
            ("{}", "missing field `cmd`"),
            (r#"{"cmd":7}"#, "field `cmd` must be a string, got a number"),
            (r#"{"cmd":"reboot"}"#, "unknown command `reboot`"),
            (r#"{"cmd":"status","x":1}"#, "unknown field `x` for command `status`"),
            (r#"{"cmd":"survey","wiat":true}"#, "unknown field `wiat`"),
            (r#"{"cmd":"status","cmd":"cancel"}"#, "duplicate key `cmd`"),
            (r#"{"cmd":"survey","wait":"yes"}"#, "field `wait` must be a boolean"),
            (r#"{"cmd":"survey","label":5}"#, "field `label` must be a string"),
            (r#"{"cmd":"survey","depth_m":"12"}"#, "field `depth_m` must be a number"),
            (r#"{"cmd":"survey","depth_m":-1}"#, "outside 0..=20000 m"),
            (r#"{"cmd":"survey","depth_m":1e400}"#, "malformed JSON"),
            (r#"{"cmd":"survey","depth_m":NaN}"#, "malformed JSON"),
            (r#"{"cmd":"survey","depth_m":25000}"#, "outside"),
            (r#"{"cmd":"survey","label":""}"#, "must not be empty"),
            (r#"{"cmd":"survey","label":"a\u0007b"}"#, "control character at character 1"),
            (r#"{"cmd":"survey","label":"a\nb"}"#, "control character"),
        ];
        for (line, expected) in cases {
            let error = parse(line).expect_err(line).to_string();
            assert!(error.contains(expected), "{line:?} gave {error:?}, wanted {expected:?}");
        }
        let long_label = format!(r#"{{"cmd":"survey","label":"{}"}}"#, "é".repeat(201));
        assert!(parse(&long_label).unwrap_err().to_string().contains("201 characters"));
        let ok_label = format!(r#"{{"cmd":"survey","label":"{}"}}"#, "é".repeat(200));
        assert!(parse(&ok_label).is_ok());
        assert_eq!(
            parse_request(b"{\"cmd\":\"st\xffatus\"}"),
            Err(RequestError::NotUtf8 { valid_up_to: 10 })
        );
    }

    #[test]
    fn parses_and_checks_record_static() {
        assert_eq!(
            parse(r#"{"cmd":"record_static","position":2,"duration_s":43200,"wait":true}"#),
            Ok(Request::RecordStatic(StaticRequest {
                position: 2,
                duration_s: 43200.0,
                wait: true
            }))
        );
        let request =
            Request::RecordStatic(StaticRequest { position: 0, duration_s: 0.5, wait: false });
        assert!(!request.waits() && request.command_name() == "record_static");
        assert_eq!(parse(&request.to_line()), Ok(request));
        let cases: &[(&str, &str)] = &[
            (
                r#"{"cmd":"record_static","duration_s":10}"#,
                "field `position` out of range: is required",
            ),
            (
                r#"{"cmd":"record_static","position":1}"#,
                "field `duration_s` out of range: is required",
            ),
            (
                r#"{"cmd":"record_static","position":4,"duration_s":10}"#,
                "4 is not an index position",
            ),
            (
                r#"{"cmd":"record_static","position":-1,"duration_s":10}"#,
                "field `position` must be an index",
            ),
            (
                r#"{"cmd":"record_static","position":1.5,"duration_s":10}"#,
                "field `position` must be an index",
            ),
            (r#"{"cmd":"record_static","position":1,"duration_s":0}"#, "0 s is outside"),
            (r#"{"cmd":"record_static","position":1,"duration_s":1e9}"#, "outside"),
            (r#"{"cmd":"record_static","position":1,"duration_s":"1h"}"#, "must be a number"),
            (
                r#"{"cmd":"record_static","position":1,"duration_s":1,"label":"x"}"#,
                "unknown field `label`",
            ),
        ];
        for (line, expected) in cases {
            let error = parse(line).expect_err(line).to_string();
            assert!(error.contains(expected), "{line:?} gave {error:?}, wanted {expected:?}");
        }
    }

    #[test]
    fn enforces_the_line_cap_before_parsing() {
        // Exactly at the cap (padding whitespace) is accepted, one byte more is not.
        let body = r#"{"cmd":"status"}"#;
        let at_cap = format!("{body}{}", " ".repeat(MAX_REQUEST_LINE_BYTES - body.len()));
        assert_eq!(parse(&format!("{at_cap}\n")), Ok(Request::Status));
        let over = format!("{at_cap} ");
        assert_eq!(parse(&over), Err(RequestError::TooLong { max_bytes: MAX_REQUEST_LINE_BYTES }));
    }

    #[test]
    fn echoed_client_text_is_bounded_and_sanitised() {
        let cmd = format!("x\u{1b}{}", "y".repeat(500));
        let line = serde_json::json!({ "cmd": cmd }).to_string();
        let error = parse(&line).unwrap_err().to_string();
        assert!(error.len() < 200, "{error}");
        assert!(!error.contains('\u{1b}'));
    }

    /// serde_json's default (fast) float parser may be one ulp off the shortest-representation
    /// text it printed, so depths are compared to 1e-9 m, far below any measurement.
    fn normalise_depth(request: Result<Request, RequestError>) -> Result<Request, RequestError> {
        request.map(|request| match request {
            Request::Survey(mut survey) => {
                survey.depth_m = survey.depth_m.map(|d| (d * 1e9).round() / 1e9);
                survey.target_sigma_heading_deg =
                    survey.target_sigma_heading_deg.map(|d| (d * 1e9).round() / 1e9);
                Request::Survey(survey)
            }
            other => other,
        })
    }

    fn arb_request() -> impl Strategy<Value = Request> {
        let survey = (
            any::<bool>(),
            proptest::option::of("[a-zA-Z0-9 éø_./-]{1,200}"),
            proptest::option::of(0.0..=MAX_DEPTH_M),
            proptest::option::of(1e-3..=180.0f64),
        )
            .prop_filter("label not blank", |(_, label, _, _)| {
                label.as_ref().is_none_or(|l| !l.trim().is_empty())
            })
            .prop_map(|(wait, label, depth_m, target_sigma_heading_deg)| {
                Request::Survey(SurveyRequest {
                    wait,
                    label,
                    depth_m,
                    repeat: false,
                    target_sigma_heading_deg,
                })
            });
        let recording = (0u8..=3, 1u32..=604_800, any::<bool>()).prop_map(|(position, d, wait)| {
            Request::RecordStatic(StaticRequest { position, duration_s: f64::from(d), wait })
        });
        prop_oneof![
            survey,
            recording,
            Just(Request::Status),
            Just(Request::Last),
            Just(Request::Cancel),
            Just(Request::Reload),
            Just(Request::Watch),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Arbitrary bytes never panic; whatever parses re-serialises to an equal request.
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..6000)) {
            if let Ok(request) = parse_request(&bytes) {
                prop_assert_eq!(
                    normalise_depth(parse_request(request.to_line().as_bytes())),
                    normalise_depth(Ok(request))
                );
            }
            if bytes.len() > MAX_REQUEST_LINE_BYTES + 2 {
                prop_assert!(parse_request(&bytes).is_err());
            }
        }

        /// JSON-shaped noise (the interesting part of the input space) never panics either.
        #[test]
        fn json_shaped_noise_never_panics(
            line in r#"\{("(cmd|wait|label|depth_m|x)":(true|null|-?[0-9.e+]{1,8}|"[a-z\\u0-9]{0,8}"|\[\]|\{\}),?){0,5}\}"#
        ) {
            if let Ok(request) = parse_request(line.as_bytes()) {
                prop_assert_eq!(
                    normalise_depth(parse_request(request.to_line().as_bytes())),
                    normalise_depth(Ok(request))
                );
            }
        }

        /// Every valid request survives the wire.
        #[test]
        fn valid_requests_round_trip(request in arb_request()) {
            let line = request.to_line();
            prop_assert!(line.len() <= MAX_REQUEST_LINE_BYTES);
            prop_assert_eq!(
                normalise_depth(parse_request(line.as_bytes())),
                normalise_depth(Ok(request))
            );
        }
    }
}
