//! TOML text to a validated [`Config`]: syntax and type errors located by dotted key and
//! line/column, overrides applied, then the range checks.

use serde::Deserialize;
use toml::de::{DeTable, DeValue};

use super::error::Location;
use super::{
    CalibrationConfig, Config, ConfigError, ControlConfig, JournalConfig, LogConfig, Overrides,
    RawConfig, SensorsConfig, SerialConfig, SiteConfig, SolverSection, SurveyConfig, TriggerConfig,
    validate,
};
use crate::hole::QcThresholds;

/// The file as written: like [`Config`] but the latitude may be missing (a flag may give it).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct FileConfig {
    serial: SerialConfig,
    site: FileSite,
    sensors: SensorsConfig,
    calibration: CalibrationConfig,
    survey: SurveyConfig,
    solver: SolverSection,
    journal: JournalConfig,
    raw: RawConfig,
    log: LogConfig,
    trigger: TriggerConfig,
    control: ControlConfig,
    qc: QcThresholds,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct FileSite {
    latitude_deg: Option<f64>,
    height_m: f64,
    gravity_m_s2: Option<f64>,
}

/// Parses `text` (named `origin` in errors), applies `overrides` and validates.
pub(crate) fn parse(
    text: &str,
    origin: &str,
    overrides: &Overrides,
) -> Result<Config, ConfigError> {
    let document = DeTable::parse(text).map_err(|error| ConfigError::Syntax {
        origin: origin.to_owned(),
        location: Location::of_offset(text, error.span().map_or(0, |span| span.start)),
        message: error.message().trim_end().to_owned(),
    })?;
    let file = FileConfig::deserialize(toml::de::Deserializer::from(document.clone()))
        .map_err(|error| type_error(text, origin, document.get_ref(), &error))?;

    let locate =
        |key: &str| find_key(document.get_ref(), key).map(|o| Location::of_offset(text, o));
    let Some(latitude_deg) = overrides.latitude_deg.or(file.site.latitude_deg) else {
        return Err(ConfigError::Invalid {
            origin: origin.to_owned(),
            key: "site.latitude_deg".to_owned(),
            location: locate("site"),
            reason: "required: the site's latitude, degrees north positive (set it in [site] \
                     or give --latitude-deg)"
                .to_owned(),
        });
    };
    let mut config = Config {
        serial: file.serial,
        site: SiteConfig {
            latitude_deg,
            height_m: file.site.height_m,
            gravity_m_s2: file.site.gravity_m_s2,
        },
        sensors: file.sensors,
        calibration: file.calibration,
        survey: file.survey,
        solver: file.solver,
        journal: file.journal,
        raw: file.raw,
        log: file.log,
        trigger: file.trigger,
        control: file.control,
        qc: file.qc,
    };
    overrides.apply_to(&mut config);
    match validate::check(&config).into_iter().next() {
        Some(issue) => Err(overrides.attribute(issue, origin, locate)),
        None => Ok(config),
    }
}

/// An error of the typed deserialisation (unknown key, wrong type), located by its span.
fn type_error(
    text: &str,
    origin: &str,
    document: &DeTable<'_>,
    error: &toml::de::Error,
) -> ConfigError {
    let offset = error.span().map(|span| span.start);
    let mut path = Vec::new();
    if let Some(offset) = offset {
        path_at(document, offset, &mut path);
    }
    let message = error.message().trim_end();
    // serde says "unknown field `x`, expected one of ..."; make sure `x` ends the key path even
    // when the span only covers the enclosing table.
    let unknown = backticked_after(message, "unknown field `");
    if let Some(unknown) = unknown {
        if path.last().map(String::as_str) != Some(unknown) {
            path.push(unknown.to_owned());
        }
    }
    let reason = match (unknown, message.split_once("expected ")) {
        (Some(_), Some((_, expected))) => format!("unknown key; expected {expected}"),
        (Some(_), None) => "unknown key".to_owned(),
        (None, _) => message.to_owned(),
    };
    ConfigError::Invalid {
        origin: origin.to_owned(),
        key: if path.is_empty() { "(top level)".to_owned() } else { path.join(".") },
        location: offset.map(|offset| Location::of_offset(text, offset)),
        reason,
    }
}

/// The text between `prefix` and the next backtick in `message`.
fn backticked_after<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    let rest = &message[message.find(prefix)? + prefix.len()..];
    rest.split('`').next()
}

/// Pushes onto `path` the keys leading to the innermost key or value containing byte `offset`.
fn path_at(table: &DeTable<'_>, offset: usize, path: &mut Vec<String>) -> bool {
    for (key, value) in table.iter() {
        path.push(key.get_ref().to_string());
        if key.span().contains(&offset) || value_path_at(value, offset, path) {
            return true;
        }
        path.pop();
    }
    false
}

fn value_path_at(
    value: &toml::Spanned<DeValue<'_>>,
    offset: usize,
    path: &mut Vec<String>,
) -> bool {
    match value.get_ref() {
        // Header tables' spans do not cover their bodies, so search the entries themselves.
        DeValue::Table(table) => path_at(table, offset, path) || value.span().contains(&offset),
        DeValue::Array(items) => {
            for (n, item) in items.iter().enumerate() {
                let last = path.len() - 1;
                let base_len = path[last].len();
                path[last].push_str(&format!("[{n}]"));
                if value_path_at(item, offset, path) {
                    return true;
                }
                path.truncate(last + 1);
                path[last].truncate(base_len);
            }
            value.span().contains(&offset)
        }
        _ => value.span().contains(&offset),
    }
}

/// Byte offset of the value of dotted `key` (`a.b`, `a.b[2]`) in the document, if written.
fn find_key(document: &DeTable<'_>, key: &str) -> Option<usize> {
    let mut table = document;
    let mut segments = key.split('.').peekable();
    while let Some(segment) = segments.next() {
        let (name, index) = match segment.split_once('[') {
            Some((name, rest)) => (name, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (segment, None),
        };
        let (found_key, value) = table.iter().find(|(k, _)| k.get_ref() == name)?;
        let value = match (index, value.get_ref()) {
            (Some(n), DeValue::Array(items)) => items.get(n)?,
            _ => value,
        };
        match (segments.peek(), value.get_ref()) {
            (None, DeValue::Table(_)) => return Some(found_key.span().start),
            (None, _) => return Some(value.span().start),
            (Some(_), DeValue::Table(inner)) => table = inner,
            (Some(_), _) => return None,
        }
    }
    None
}
