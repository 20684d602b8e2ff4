//! Logging setup: a `tracing` subscriber writing to stderr (journald takes it under systemd),
//! human-readable by default or one JSON object per line, filtered by the config's level or by
//! `RUST_LOG` when that is set. The config's `[log]` section ([`LogConfig`]) and the check of
//! its filter ([`parse_filter`]) live here, so the config imports them and logging imports
//! nothing of the config.

use std::io::{IsTerminal, Write};

use serde::{Deserialize, Serialize};
use tracing::Subscriber;
use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::MakeWriter;

/// `[log]`: logging to stderr (journald under systemd).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Output format.
    pub(crate) format: LogFormat,
    /// Filter directive (`tracing_subscriber::EnvFilter` syntax, e.g. `info` or
    /// `info,northfinder::sequencer=debug`); `RUST_LOG`, when set, takes precedence.
    pub level: String,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self { format: LogFormat::Human, level: "info".to_owned() }
    }
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum LogFormat {
    /// One readable line per event.
    #[default]
    Human,
    /// One JSON object per event and line.
    Json,
}

/// The environment variable whose filter, when set and not empty, replaces the configured one.
pub(crate) const LOG_ENV_VAR: &str = "RUST_LOG";

/// Why logging could not be set up.
#[derive(Debug, thiserror::Error)]
pub(crate) enum LoggingError {
    /// The filter text does not parse.
    #[error("{origin}: {directive:?} is not a log filter: {reason}")]
    BadFilter {
        /// Where the filter came from (`RUST_LOG`, `log.level`, ...).
        origin: String,
        /// The filter text.
        directive: String,
        /// The parser's complaint.
        reason: FilterError,
    },
    /// A global subscriber was already installed (logging initialised twice).
    #[error("logging is already initialised")]
    AlreadyInitialised,
}

/// The filter logging was set up with, for a start-up log line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ActiveFilter {
    /// Where it came from: [`LOG_ENV_VAR`] or `log.level`.
    pub(crate) origin: &'static str,
    /// The filter text.
    pub(crate) directive: String,
}

/// Installs the global subscriber (events go synchronously to stderr, so there is nothing to
/// flush at exit): `format`, filtered by `RUST_LOG` if set and not empty, else by `level`
/// (`EnvFilter` syntax: `info`, `warn,northfinder::daemon=debug`, ...).
///
/// A bad `RUST_LOG` is an error (naming `RUST_LOG`), not silently ignored; a caller that wants
/// to carry on can then [`install`] the configured level.
pub(crate) fn init(format: LogFormat, level: &str) -> Result<ActiveFilter, LoggingError> {
    match std::env::var(LOG_ENV_VAR).ok().filter(|value| !value.trim().is_empty()) {
        Some(value) => install(format, LOG_ENV_VAR, &value),
        None => install(format, "log.level", level),
    }
}

/// [`init`] with the `[log]` section of the config.
pub(crate) fn init_from_config(log: &LogConfig) -> Result<ActiveFilter, LoggingError> {
    init(log.format, &log.level)
}

/// Installs the global subscriber with exactly `directive` (no `RUST_LOG`); `origin` names it
/// in an error and in the returned [`ActiveFilter`]. Colour only when stderr is a terminal.
pub(crate) fn install(
    format: LogFormat,
    origin: &'static str,
    directive: &str,
) -> Result<ActiveFilter, LoggingError> {
    let ansi = std::io::stderr().is_terminal();
    let subscriber = build(format, origin, directive, ansi, || LossyStderr)?;
    tracing::subscriber::set_global_default(subscriber)
        .map_err(|_| LoggingError::AlreadyInitialised)?;
    Ok(ActiveFilter { origin, directive: directive.to_owned() })
}

/// Builds (without installing) a subscriber writing to `writer`; `origin` names where
/// `directive` came from in an error. Exposed for tests and for scoped use with
/// `tracing::subscriber::with_default`.
pub(crate) fn build<W>(
    format: LogFormat,
    origin: &str,
    directive: &str,
    ansi: bool,
    writer: W,
) -> Result<Box<dyn Subscriber + Send + Sync>, LoggingError>
where
    W: for<'writer> MakeWriter<'writer> + Send + Sync + 'static,
{
    let filter = parse_filter(directive).map_err(|reason| LoggingError::BadFilter {
        origin: origin.to_owned(),
        directive: directive.to_owned(),
        reason,
    })?;
    // A failed write must not become tracing-subscriber's own `eprintln!` about it (which
    // panics when stderr is what failed); the writer counts it instead.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .log_internal_errors(false);
    Ok(match format {
        LogFormat::Human => Box::new(builder.with_ansi(ansi).with_target(true).finish()),
        // Event fields at the top level of each object, beside `timestamp`, `level`, `target`
        // and the current span, so `jq 'select(.survey_id == ...)'` works.
        LogFormat::Json => Box::new(
            builder
                .json()
                .flatten_event(true)
                .with_current_span(true)
                .with_span_list(false)
                .finish(),
        ),
    })
}

/// The levels a bare directive may name.
const LEVELS: [&str; 6] = ["trace", "debug", "info", "warn", "error", "off"];

/// Why a filter directive list was refused.
#[derive(Debug, thiserror::Error)]
pub(crate) enum FilterError {
    /// A bare word that is neither a level nor this crate's or a module's path (`infoo`).
    #[error("`{part}` is not a level (one of {}) nor `target=level`", LEVELS.join(", "))]
    NotALevel {
        /// The directive at fault.
        part: String,
    },
    /// `target=level` with a level that is not one.
    #[error("`{level}` in `{part}` is not a level (one of {})", LEVELS.join(", "))]
    BadLevel {
        /// The level as written.
        level: String,
        /// The directive it ends.
        part: String,
    },
    /// `EnvFilter`'s own parser refused it.
    #[error(transparent)]
    Syntax(#[from] tracing_subscriber::filter::ParseError),
}

/// Parses an `EnvFilter` directive list, refusing what `EnvFilter` takes silently but nobody
/// means: a bare word that is not a level (`infoo` is a *target* filter, which turns off every
/// other log line) unless it names this crate or a module path.
pub(crate) fn parse_filter(directive: &str) -> Result<EnvFilter, FilterError> {
    for part in directive.split(',').map(str::trim).filter(|part| !part.is_empty()) {
        let bare = !part.contains(['=', '[', ':']);
        if bare
            && !part.starts_with("northfinder")
            && !LEVELS.contains(&part.to_ascii_lowercase().as_str())
        {
            return Err(FilterError::NotALevel { part: part.to_owned() });
        }
        if let Some((_, level)) = part.rsplit_once('=')
            && !LEVELS.contains(&level.trim().to_ascii_lowercase().as_str())
        {
            return Err(FilterError::BadLevel { level: level.to_owned(), part: part.to_owned() });
        }
    }
    Ok(EnvFilter::builder().parse(directive)?)
}

/// Stderr for the log: a write that fails is dropped and reported as done,
/// so nothing above it (tracing-subscriber, `eprintln!`) turns it into a panic. An instrument
/// daemon whose log disk is full must go on surveying.
struct LossyStderr;

impl Write for LossyStderr {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        let _ = std::io::stderr().write_all(bytes);
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let _ = std::io::stderr().flush();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::sync::{Arc, Mutex};

    use super::*;

    /// A `MakeWriter` collecting everything written into one shared buffer.
    #[derive(Clone, Default)]
    struct Capture(Arc<Mutex<Vec<u8>>>);

    impl Write for Capture {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl<'a> MakeWriter<'a> for Capture {
        type Writer = Capture;
        fn make_writer(&'a self) -> Capture {
            self.clone()
        }
    }

    fn log_with(format: LogFormat, directive: &str) -> String {
        let capture = Capture::default();
        let subscriber = build(format, "test", directive, false, capture.clone()).unwrap();
        tracing::subscriber::with_default(subscriber, || {
            let span = tracing::info_span!("survey", survey_id = "20261214T011530Z-a3f9c2");
            let _entered = span.enter();
            tracing::info!(position = 2, dwell_s = 20.0, "dwell captured");
            tracing::warn!(reason = "gyro scatter 4.1x", "dwell rejected");
            tracing::debug!("not shown at info");
        });
        String::from_utf8(capture.0.lock().unwrap().clone()).unwrap()
    }

    #[test]
    fn json_lines_carry_fields_at_top_level() {
        let text = log_with(LogFormat::Json, "info");
        let lines: Vec<serde_json::Value> =
            text.lines().map(|line| serde_json::from_str(line).unwrap()).collect();
        assert_eq!(lines.len(), 2, "{text}");
        assert_eq!(lines[0]["level"], "INFO");
        assert_eq!(lines[0]["message"], "dwell captured");
        assert_eq!(lines[0]["position"], 2);
        assert_eq!(lines[0]["span"]["survey_id"], "20261214T011530Z-a3f9c2");
        assert_eq!(lines[1]["level"], "WARN");
        assert_eq!(lines[1]["reason"], "gyro scatter 4.1x");
    }

    #[test]
    fn human_lines_are_readable_and_filtered() {
        let text = log_with(LogFormat::Human, "info");
        assert_eq!(text.lines().count(), 2, "{text}");
        let warn = text.lines().nth(1).unwrap();
        assert!(warn.contains(" WARN "), "{warn}");
        assert!(warn.contains("survey{survey_id=\"20261214T011530Z-a3f9c2\"}"), "{warn}");
        assert!(warn.contains("dwell rejected reason=\"gyro scatter 4.1x\""), "{warn}");
        assert!(!text.contains('\u{1b}'), "no colour codes when not a terminal");
        // A level filter drops what is below it.
        let text = log_with(LogFormat::Human, "warn");
        assert_eq!(text.lines().count(), 1, "{text}");
        assert!(text.contains("dwell rejected"), "{text}");
        // Per-module directives work: debug for this module only.
        let text = log_with(LogFormat::Human, "warn,northfinder::logging=debug");
        assert!(text.contains("not shown at info"), "{text}");
    }

    #[test]
    fn bad_filter_is_reported_with_its_origin() {
        let Err(error) = build(LogFormat::Human, "RUST_LOG", "=oops=", false, std::io::sink) else {
            panic!("a bad filter was accepted");
        };
        let message = error.to_string();
        assert!(message.starts_with("RUST_LOG: \"=oops=\" is not a log filter"), "{message}");
    }
}
