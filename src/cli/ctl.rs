//! `northfinder ctl`: sends one request to a running daemon's control socket and prints the
//! reply as JSON; `watch` follows the daemon's progress events, and `survey --wait` on a
//! terminal shows the survey live and ends with a short summary (`--json`, or stdout not a
//! terminal, prints the reply JSON exactly as before: a contract for scripts).
//!
//! Exit status: 0 the daemon carried the request out (for `survey --wait`: and the survey was
//! accepted); 1 the daemon answered with an error (a refused `reload` included); 2 bad
//! arguments; 3 the daemon could not be reached, did not answer in time, or stopped before the
//! survey ended; 4 `survey --wait` (or `record-static --wait`) ended with a survey that was not
//! accepted (rejected, aborted or failed; the record or the summary is printed all the same; a
//! recording that was cancelled or failed still names its file).

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Subcommand;

use super::output::{complain, say};
use crate::control::client;
use crate::control::request::{self, Request, StaticRequest, SurveyRequest};
use crate::control::server::DEFAULT_SOCKET_PATH;
use crate::control::{ErrorCode, Event, Reply, ReplyBody};
use crate::journal::Status;

use super::{live, replies};

/// How long a request other than `survey --wait` waits for its reply unless `--timeout-s` says.
const DEFAULT_TIMEOUT_S: f64 = 10.0;

/// Arguments of `northfinder ctl`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// The daemon's control socket [default: $NORTHFINDER_SOCKET, else --config's
    /// control.socket_path, else /run/northfinder/control.sock].
    #[arg(long, value_name = "PATH")]
    pub(crate) socket: Option<PathBuf>,
    /// The daemon's config file: its control.socket_path is the socket (when neither --socket
    /// nor $NORTHFINDER_SOCKET is given).
    #[arg(long, value_name = "FILE")]
    pub(crate) config: Option<PathBuf>,
    /// Seconds to wait for the reply [default: 10; `survey --wait` waits for the survey to end
    /// however long it takes].
    #[arg(long, value_name = "S")]
    pub(crate) timeout_s: Option<f64>,
    /// Print the reply on one line instead of pretty-printed.
    #[arg(long)]
    pub(crate) compact: bool,
    /// Machine output even on a terminal: the reply JSON for `survey --wait`, JSON lines for
    /// `watch` (what a pipe gets anyway).
    #[arg(long, global = true)]
    pub(crate) json: bool,
    /// The request.
    #[command(subcommand)]
    pub(crate) command: CtlCommand,
}

/// The requests `ctl` can send.
#[derive(Debug, Clone, PartialEq, Subcommand)]
pub(crate) enum CtlCommand {
    /// Queue a survey (it starts at once if the daemon is idle).
    Survey {
        /// Wait for the survey to end and print its final journal record.
        #[arg(long)]
        wait: bool,
        /// Text stored with the survey's journal records (at most 200 characters).
        #[arg(long, value_name = "TEXT")]
        label: Option<String>,
        /// Measured depth of the station, metres (required inside a run: `ctl run start`).
        #[arg(long, value_name = "D", allow_negative_numbers = true)]
        depth_m: Option<f64>,
        /// A repeat station: on purpose at the depth of an earlier station of the open run.
        #[arg(long, requires = "depth_m")]
        repeat: bool,
        /// Survey this station to this 1-sigma heading, degrees (cycles of the position
        /// sequence until met or `survey.max_survey_s`), instead of the config's target.
        #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
        target_sigma_heading_deg: Option<f64>,
    },
    /// Show what the daemon is doing: state, board position, link, device, counters, journal
    /// health, last result.
    Status,
    /// Print the newest journal record.
    Last,
    /// Cancel the survey in progress (recorded as aborted) and drop queued ones.
    Cancel,
    /// Make the daemon load its config file again (what SIGHUP does); exits 1 if the new
    /// config is refused (the old one stays in force, the reason is printed).
    Reload,
    /// Follow the daemon's progress events live until interrupted (human lines on a
    /// terminal, JSON lines with `--json` or into a pipe).
    Watch,
    /// Hold one index position and record every sample for a time, to the raw directory, for
    /// `northfinder characterize --input FILE` (with `--wait`, the file is printed on stderr
    /// and in the record's `raw_samples_path` when the recording ends).
    RecordStatic {
        /// Index position to hold (0..=3).
        #[arg(long, value_name = "N")]
        position: u64,
        /// Device time to record, s (e.g. 43200 for 12 h).
        #[arg(long, value_name = "S")]
        duration_s: f64,
        /// Wait for the recording to end and print its journal record.
        #[arg(long)]
        wait: bool,
    },
    /// Start or end a run of the sonde in a hole; stations (`survey --depth-m D`) taken
    /// in between belong to it (journaled: `northfinder hole --journal` rebuilds the hole).
    #[command(subcommand)]
    Run(RunCommand),
}

/// `ctl run ...`.
#[derive(Debug, Clone, PartialEq, Subcommand)]
pub(crate) enum RunCommand {
    /// Open a run in hole ID (known from an earlier run in the journal, or defined by
    /// `--hole-file`).
    Start {
        /// The hole's id.
        #[arg(long, value_name = "ID")]
        hole: String,
        /// Hole file (TOML: id, tie-on, grid convergence, vertical-section azimuth; docs/HOLE.md)
        /// defining or redefining the hole.
        #[arg(long, value_name = "FILE")]
        hole_file: Option<PathBuf>,
        /// `in` (going down, depths increasing) or `out` (coming up).
        #[arg(long, value_name = "in|out", default_value = "in")]
        direction: crate::hole::RunDirection,
    },
    /// Close the open run.
    End,
}

/// Why `ctl` refused its arguments before sending anything.
#[derive(Debug, thiserror::Error)]
pub(crate) enum CtlArgError {
    /// A value the daemon would refuse.
    #[error(transparent)]
    Request(#[from] request::RequestError),
    /// The hole file cannot be read.
    #[error("cannot read hole file {path}: {source}")]
    HoleFileRead {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The hole file is a FIFO, a directory, a device...: refused, never read (a FIFO blocks).
    #[error("hole file {} is {kind}, not a regular file", path.display())]
    HoleFileNotAFile {
        /// The file.
        path: PathBuf,
        /// What is there: "a FIFO", "a directory", ...
        kind: &'static str,
    },
    /// The hole file is refused (as the daemon would refuse it).
    #[error(transparent)]
    HoleFile(#[from] crate::hole::hole_file::HoleFileError),
    /// The hole file defines another hole.
    #[error("hole file {path} defines hole {defined}, not {asked}")]
    HoleMismatch {
        /// The file.
        path: PathBuf,
        /// Its id.
        defined: String,
        /// `--hole`.
        asked: String,
    },
}

/// The environment variable naming the control socket when `--socket` is not given.
pub(crate) const SOCKET_ENV: &str = "NORTHFINDER_SOCKET";

/// Why the socket could not be found from `--config`.
#[derive(Debug, thiserror::Error)]
pub(crate) enum SocketConfigError {
    /// The file cannot be read.
    #[error("--config {}: cannot read it: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not TOML, or its control.socket_path is not a string.
    #[error("--config {}: {reason}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// The socket `ctl` talks to: `--socket`, else `$NORTHFINDER_SOCKET` (`env`), else the
/// `control.socket_path` of `--config FILE` (its default when the file leaves it out), else
/// the packaged default. Only that one key is read: a config the daemon would refuse for
/// another reason (a missing latitude) still names its socket.
pub(crate) fn socket_path(
    socket: Option<&std::path::Path>,
    env: Option<std::ffi::OsString>,
    config: Option<&std::path::Path>,
) -> Result<PathBuf, SocketConfigError> {
    if let Some(socket) = socket {
        return Ok(socket.to_owned());
    }
    if let Some(env) = env.filter(|e| !e.is_empty()) {
        return Ok(PathBuf::from(env));
    }
    let Some(path) = config else { return Ok(PathBuf::from(DEFAULT_SOCKET_PATH)) };
    let text = std::fs::read_to_string(path)
        .map_err(|source| SocketConfigError::Read { path: path.to_owned(), source })?;
    let parse = |reason: String| SocketConfigError::Parse { path: path.to_owned(), reason };
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| parse(e.to_string()))?;
    match table.get("control").and_then(|c| c.get("socket_path")) {
        None => Ok(PathBuf::from(DEFAULT_SOCKET_PATH)),
        Some(toml::Value::String(socket)) => Ok(PathBuf::from(socket)),
        Some(other) => Err(parse(format!(
            "control.socket_path must be a string (a path), not {}",
            other.type_str()
        ))),
    }
}

/// Reads and checks a hole file as the daemon will (so its errors name the file's own lines).
fn read_hole_file(
    path: &std::path::Path,
    hole: &str,
) -> Result<request::HoleFileText, CtlArgError> {
    use std::io::Read;
    let read_error = |source| CtlArgError::HoleFileRead { path: path.to_owned(), source };
    let mut bytes = Vec::new();
    let file = crate::file_kind::open_regular(path).map_err(|err| match err {
        crate::file_kind::OpenRegularError::NotAFile(kind) => {
            CtlArgError::HoleFileNotAFile { path: path.to_owned(), kind }
        }
        crate::file_kind::OpenRegularError::Io(source) => read_error(source),
    })?;
    file.take(request::MAX_HOLE_FILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    let text = String::from_utf8(bytes).map_err(|e| {
        read_error(std::io::Error::new(std::io::ErrorKind::InvalidData, e.utf8_error()))
    })?;
    let text = request::validate_hole_file_text(text)?;
    let name = path.display().to_string();
    let defined = crate::hole::hole_file::parse_hole_file(&text, &name)?;
    if defined.id != hole {
        return Err(CtlArgError::HoleMismatch {
            path: path.to_owned(),
            defined: defined.id,
            asked: hole.to_owned(),
        });
    }
    Ok(request::HoleFileText { name, text })
}

impl CtlCommand {
    /// The protocol request for this command, with the same validation the daemon applies (so
    /// a bad label or depth is refused before anything is sent).
    pub(crate) fn to_request(&self) -> Result<Request, CtlArgError> {
        Ok(match self {
            CtlCommand::Survey { wait, label, depth_m, repeat, target_sigma_heading_deg } => {
                Request::Survey(SurveyRequest {
                    wait: *wait,
                    label: label.clone().map(request::validate_label).transpose()?,
                    depth_m: depth_m.map(request::validate_depth_m).transpose()?,
                    repeat: *repeat,
                    target_sigma_heading_deg: target_sigma_heading_deg
                        .map(request::validate_target_sigma_heading_deg)
                        .transpose()?,
                })
            }
            CtlCommand::Run(RunCommand::Start { hole, hole_file, direction }) => {
                let hole_id = request::validate_hole_id(hole.clone())?;
                let hole_file =
                    hole_file.as_deref().map(|p| read_hole_file(p, hole)).transpose()?;
                Request::RunStart(request::RunStartRequest {
                    hole_id,
                    direction: *direction,
                    hole_file,
                })
            }
            CtlCommand::Run(RunCommand::End) => Request::RunEnd,
            CtlCommand::Status => Request::Status,
            CtlCommand::Last => Request::Last,
            CtlCommand::Cancel => Request::Cancel,
            CtlCommand::Reload => Request::Reload,
            CtlCommand::Watch => Request::Watch,
            CtlCommand::RecordStatic { position, duration_s, wait } => {
                Request::RecordStatic(StaticRequest {
                    position: request::validate_position(*position)?,
                    duration_s: request::validate_duration_s(*duration_s)?,
                    wait: *wait,
                })
            }
        })
    }
}

/// The shortest `--timeout-s` (a zero socket timeout is refused by the OS).
const MIN_TIMEOUT_S: f64 = 0.001;
/// The longest `--timeout-s` (about 31 years; `survey --wait` without it waits for ever).
const MAX_TIMEOUT_S: f64 = 1e9;

/// Runs `northfinder ctl`.
pub(crate) fn run(args: Args) -> ExitCode {
    let request = match args.command.to_request() {
        Ok(request) => request,
        Err(error) => {
            complain!("northfinder ctl: {error}");
            return ExitCode::from(2);
        }
    };
    let waits = request.waits();
    let timeout = match args.timeout_s {
        Some(s) if (MIN_TIMEOUT_S..=MAX_TIMEOUT_S).contains(&s) => Some(Duration::from_secs_f64(s)),
        Some(s) => {
            complain!(
                "northfinder ctl: --timeout-s {s}: must be between {MIN_TIMEOUT_S} and \
                 {MAX_TIMEOUT_S} seconds"
            );
            return ExitCode::from(2);
        }
        None if waits => None,
        None => Some(Duration::from_secs_f64(DEFAULT_TIMEOUT_S)),
    };
    let socket = match socket_path(
        args.socket.as_deref(),
        std::env::var_os(SOCKET_ENV),
        args.config.as_deref(),
    ) {
        Ok(socket) => socket,
        Err(error) => {
            complain!("northfinder ctl: {error}");
            return ExitCode::from(2);
        }
    };
    let terminal = std::io::stdout().is_terminal() && !args.json;
    match &request {
        Request::Watch => return follow(&socket, timeout, terminal),
        Request::Survey(survey) if survey.wait && terminal && !args.compact => {
            return live_survey(&socket, survey, timeout);
        }
        _ => {}
    }
    let exchange = match client::request(&socket, &request, timeout) {
        Ok(exchange) => exchange,
        Err(error) => {
            complain!("northfinder ctl: {error}");
            return ExitCode::from(3);
        }
    };
    let human = match &exchange.reply {
        _ if !terminal || args.compact => None,
        Reply::Ok(ReplyBody::Status(report)) => Some(replies::status(report)),
        Reply::Ok(ReplyBody::Last { record }) => Some(replies::last(record.as_deref())),
        Reply::Ok(ReplyBody::Run { record }) => Some(replies::run(record)),
        Reply::Ok(ReplyBody::Cancelled { survey_ids }) => Some(replies::cancelled(survey_ids)),
        _ => None,
    };
    let printed = if let Some(text) = human {
        text.trim_end().to_owned()
    } else if args.compact {
        exchange.raw.to_string()
    } else {
        serde_json::to_string_pretty(&exchange.raw).unwrap_or_else(|_| exchange.raw.to_string())
    };
    if let Err(error) = say!("{printed}") {
        return error.exit("ctl");
    }
    match &exchange.reply {
        // The survey ran but its record is not on disk: not accepted, as for a rejected one.
        Reply::Error { code: ErrorCode::NotJournaled, error: text } => {
            complain!("northfinder ctl: {text}");
            ExitCode::from(4)
        }
        Reply::Error { error: text, .. } | Reply::Refused { error: text, .. } => {
            complain!("northfinder ctl: the daemon refused the request: {text}");
            ExitCode::FAILURE
        }
        Reply::Ok(ReplyBody::Survey { survey_id, record }) => {
            let status = record.as_ref().map(|r| r.status);
            if let Some(recording) = record.as_ref().and_then(|r| r.static_recording.as_ref()) {
                let path = &recording.path;
                complain!(
                    "static recording: {path}\nnext: northfinder characterize --input {path}"
                );
            }
            if status == Some(Status::Accepted) {
                ExitCode::SUCCESS
            } else {
                let error = record.as_ref().and_then(|r| r.error.as_deref()).unwrap_or("");
                complain!(
                    "northfinder ctl: survey {survey_id} ended {}{}{error}",
                    status.map_or_else(|| "without a status".to_owned(), |s| s.to_string()),
                    if error.is_empty() { "" } else { ": " }
                );
                ExitCode::from(4)
            }
        }
        Reply::Ok(_) => ExitCode::SUCCESS,
    }
}

/// `ctl watch`: every event until the daemon stops (exit 0) or the connection fails (3).
fn follow(socket: &std::path::Path, timeout: Option<Duration>, terminal: bool) -> ExitCode {
    let mut watch = match client::watch(socket, timeout) {
        Ok(watch) => watch,
        Err(error) => {
            complain!("northfinder ctl: {error}");
            return ExitCode::from(3);
        }
    };
    let mut display = live::Display::new(true);
    let mut out = std::io::stdout().lock();
    loop {
        match watch.next_line() {
            Ok(Some(line)) => {
                let text = match (&line.event, terminal) {
                    (Some(event), true) => display.show(event),
                    _ => format!("{}\n", line.raw),
                };
                if let Err(error) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
                    // The reader went away (`ctl watch | head`): nothing left to do, exit 0 as
                    // before. Any other failure (a full disk) is the 74 of every command.
                    if error.kind() == std::io::ErrorKind::BrokenPipe {
                        return ExitCode::SUCCESS;
                    }
                    return super::output::StdoutError(error).exit("ctl");
                }
            }
            Ok(None) => {
                let _ = out.write_all(display.close().as_bytes());
                complain!("northfinder ctl: the daemon closed the event stream (stopped?)");
                return ExitCode::SUCCESS;
            }
            Err(error) => {
                complain!("northfinder ctl: {error}");
                return ExitCode::from(3);
            }
        }
    }
}

/// `ctl survey --wait` on a terminal: subscribe, queue the survey, show its events live, then
/// the summary. Exit status as for the JSON form.
fn live_survey(
    socket: &std::path::Path,
    survey: &SurveyRequest,
    reply_timeout: Option<Duration>,
) -> ExitCode {
    let timeout = reply_timeout.or(Some(Duration::from_secs_f64(DEFAULT_TIMEOUT_S)));
    let fail = |error: client::ClientError| {
        complain!("northfinder ctl: {error}");
        ExitCode::from(3)
    };
    // Subscribed before the survey is queued, so none of its events can be missed.
    let mut watch = match client::watch(socket, timeout) {
        Ok(watch) => watch,
        Err(error) => return fail(error),
    };
    let queue = Request::Survey(SurveyRequest { wait: false, ..survey.clone() });
    let survey_id = match client::request(socket, &queue, timeout) {
        Ok(client::Exchange {
            reply: Reply::Ok(ReplyBody::Queued { survey_id, ahead }), ..
        }) => {
            if ahead > 0 {
                if let Err(error) = say!("survey {survey_id} queued behind {ahead}") {
                    return error.exit("ctl");
                }
            }
            survey_id
        }
        Ok(exchange) => {
            let text = exchange.reply.error_text().unwrap_or("unexpected reply").to_owned();
            complain!("northfinder ctl: the daemon refused the request: {text}");
            return ExitCode::FAILURE;
        }
        Err(error) => return fail(error),
    };
    exit_on_interrupt(format!(
        "\nnorthfinder ctl: stopped following; survey {survey_id} goes on in the daemon \
         (`northfinder ctl watch` follows it, `northfinder ctl last` shows it once done, \
         `northfinder ctl cancel` stops it)\n"
    ));
    let mut display = live::Display::new(false);
    let mut summary = live::Summary::default();
    let mut out = std::io::stdout().lock();
    loop {
        let line = match watch.next_line() {
            Ok(Some(line)) => line,
            Ok(None) => {
                let _ = out.write_all(display.close().as_bytes());
                complain!("northfinder ctl: the daemon stopped before survey {survey_id} ended");
                return ExitCode::from(3);
            }
            Err(error) => return fail(error),
        };
        let Some(event) = line.event else { continue };
        let ours = event.survey_id().is_none_or(|id| id == survey_id);
        if !ours {
            continue;
        }
        summary.note(&event);
        if let Event::Lagged { .. } = event
            && let Some(ended) = ended_meanwhile(socket, &survey_id, timeout)
        {
            // The survey's end may be among the events lost: its journal record tells.
            summary = ended;
        }
        let _ = out.write_all(display.show(&event).as_bytes());
        let _ = out.flush();
        if summary.ended() {
            let _ = out.write_all(display.close().as_bytes());
            let _ = out.write_all(summary.render().as_bytes());
            let _ = out.flush();
            return if summary.accepted() { ExitCode::SUCCESS } else { ExitCode::from(4) };
        }
    }
}

/// On Ctrl-C, prints `note` on stderr and exits 130 (the shell's code for an interrupt): the
/// survey is the daemon's, and leaving the terminal must say it runs on. A thread of its own
/// waits for the signal, so the follower's blocking reads need no care.
fn exit_on_interrupt(note: String) {
    std::thread::spawn(move || {
        let Ok(runtime) = tokio::runtime::Builder::new_current_thread().enable_io().build() else {
            return;
        };
        if runtime.block_on(tokio::signal::ctrl_c()).is_ok() {
            let _ = std::io::stderr().write_all(note.as_bytes());
            std::process::exit(130);
        }
    });
}

/// After a lag: the summary of `survey_id` from its final record, if it is no longer running
/// and is the newest record (`None`: still running or queued, keep following).
fn ended_meanwhile(
    socket: &std::path::Path,
    survey_id: &str,
    timeout: Option<Duration>,
) -> Option<live::Summary> {
    let ask = |request: Request| client::request(socket, &request, timeout).ok().map(|e| e.reply);
    if let Some(Reply::Ok(ReplyBody::Status(status))) = ask(Request::Status)
        && status.survey_id.as_deref() == Some(survey_id)
    {
        return None;
    }
    match ask(Request::Last) {
        Some(Reply::Ok(ReplyBody::Last { record: Some(record) }))
            if record.survey_id == survey_id =>
        {
            Some(live::Summary::from_record(&record))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Wrapper {
        #[command(flatten)]
        args: Args,
    }

    fn parse(argv: &[&str]) -> Result<Args, clap::Error> {
        Wrapper::try_parse_from(std::iter::once("ctl").chain(argv.iter().copied())).map(|w| w.args)
    }

    #[test]
    fn the_contract_flags_parse_into_requests() {
        let args = parse(&["survey", "--wait", "--label", "stn 4", "--depth-m", "1234.5"]).unwrap();
        assert_eq!(args.socket, None);
        assert_eq!(
            args.command.to_request().unwrap(),
            Request::Survey(SurveyRequest {
                wait: true,
                label: Some("stn 4".into()),
                depth_m: Some(1234.5),
                repeat: false,
                target_sigma_heading_deg: None,
            })
        );
        let args = parse(&["--socket", "/tmp/x.sock", "--compact", "status"]).unwrap();
        assert_eq!(args.socket, Some(PathBuf::from("/tmp/x.sock")));
        assert!(args.compact);
        assert_eq!(args.command.to_request().unwrap(), Request::Status);
        assert_eq!(parse(&["last"]).unwrap().command.to_request().unwrap(), Request::Last);
        assert_eq!(parse(&["cancel"]).unwrap().command.to_request().unwrap(), Request::Cancel);
        assert!(parse(&["reboot"]).is_err());
        let args = parse(&["record-static", "--position", "1", "--duration-s", "43200", "--wait"]);
        assert_eq!(
            args.unwrap().command.to_request().unwrap(),
            Request::RecordStatic(StaticRequest { position: 1, duration_s: 43200.0, wait: true })
        );
        let args = parse(&["record-static", "--position", "7", "--duration-s", "10"]).unwrap();
        assert!(args.command.to_request().unwrap_err().to_string().contains("index position"));
        let args = parse(&["record-static", "--position", "0", "--duration-s", "0"]).unwrap();
        assert!(args.command.to_request().unwrap_err().to_string().contains("duration_s"));
        assert!(parse(&["record-static", "--duration-s", "10"]).is_err());
    }

    #[test]
    fn the_socket_is_the_flag_else_the_environment_else_the_config_else_the_default() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("northfinder.toml");
        std::fs::write(&config, "[site]\n[control]\nsocket_path = \"/tmp/from-config.sock\"\n")
            .unwrap();
        let flag = Some(std::path::Path::new("/tmp/flag.sock"));
        let env = || Some(std::ffi::OsString::from("/tmp/env.sock"));
        let at = |p: &str| PathBuf::from(p);
        assert_eq!(socket_path(flag, env(), Some(&config)).unwrap(), at("/tmp/flag.sock"));
        assert_eq!(socket_path(None, env(), Some(&config)).unwrap(), at("/tmp/env.sock"));
        assert_eq!(socket_path(None, None, Some(&config)).unwrap(), at("/tmp/from-config.sock"));
        // An empty variable is no variable.
        let empty = Some(std::ffi::OsString::new());
        assert_eq!(socket_path(None, empty, Some(&config)).unwrap(), at("/tmp/from-config.sock"));
        assert_eq!(socket_path(None, None, None).unwrap(), at(DEFAULT_SOCKET_PATH));
        // A config without the key: the daemon's default, which is the packaged one.
        std::fs::write(&config, "[site]\nlatitude_deg = 60\n").unwrap();
        assert_eq!(socket_path(None, None, Some(&config)).unwrap(), at(DEFAULT_SOCKET_PATH));
        assert_eq!(crate::config::ControlConfig::default().socket_path, at(DEFAULT_SOCKET_PATH));
        std::fs::write(&config, "[control]\nsocket_path = 3\n").unwrap();
        let error = socket_path(None, None, Some(&config)).unwrap_err().to_string();
        assert!(error.contains("control.socket_path must be a string"), "{error}");
        let missing = dir.path().join("missing.toml");
        let error = socket_path(None, None, Some(&missing)).unwrap_err().to_string();
        assert!(error.contains("missing.toml: cannot read it"), "{error}");
    }

    #[test]
    fn bad_values_are_refused_before_sending() {
        let args = parse(&["survey", "--depth-m", "-3"]).unwrap();
        assert!(args.command.to_request().unwrap_err().to_string().contains("depth_m"));
        let args = parse(&["survey", "--label", "a\tb"]).unwrap();
        assert!(args.command.to_request().unwrap_err().to_string().contains("control character"));
        assert!(parse(&["survey", "--depth-m", "deep"]).is_err());
    }
}
