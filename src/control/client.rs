//! The control-socket client behind `northfinder ctl`: one request, one reply, with errors that
//! tell an operator what to check.
//!
//! Blocking std IO on purpose: the client does one exchange and exits, so it needs no runtime.

use std::io::{self, BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

use super::reply::Reply;
use super::request::Request;

/// Largest reply line the client accepts, in bytes. A status or a journal record is a few KiB;
/// 1 MiB is far beyond any legitimate reply while keeping a confused peer from exhausting memory.
pub const MAX_REPLY_LINE_BYTES: usize = 1 << 20;

/// Why an exchange with the daemon failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No socket at the path.
    #[error("is the daemon running? socket {path}: no such file")]
    NoSocket {
        /// Socket path.
        path: PathBuf,
    },
    /// A socket file without a listener.
    #[error("is the daemon running? socket {path}: connection refused (stale socket file)")]
    Refused {
        /// Socket path.
        path: PathBuf,
    },
    /// Not allowed to connect.
    #[error(
        "socket {path}: permission denied (is your user in the socket's group, e.g. `northfinder`?)"
    )]
    PermissionDenied {
        /// Socket path.
        path: PathBuf,
    },
    /// The daemon did not answer in time.
    #[error("socket {path}: no reply within {timeout_s} s")]
    Timeout {
        /// Socket path.
        path: PathBuf,
        /// The timeout, seconds.
        timeout_s: f64,
    },
    /// The daemon closed the connection without a reply.
    #[error("socket {path}: the daemon closed the connection without replying")]
    NoReply {
        /// Socket path.
        path: PathBuf,
    },
    /// The reply was not a protocol reply.
    #[error("socket {path}: unreadable reply: {reason}")]
    BadReply {
        /// Socket path.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Any other IO error.
    #[error("socket {path}: {source}")]
    Io {
        /// Socket path.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
}

/// One complete reply: the parsed reply and the JSON exactly as received (for printing).
#[derive(Debug, Clone, PartialEq)]
pub struct Exchange {
    /// The typed reply.
    pub reply: Reply,
    /// The reply's JSON object as the daemon sent it.
    pub raw: serde_json::Value,
}

/// Sends `request` to the daemon at `socket_path` and returns its reply.
///
/// `timeout` bounds connecting, sending and waiting for the reply; `None` waits for ever (what
/// `survey --wait` wants: a survey takes minutes).
pub fn request(
    socket_path: &Path,
    request: &Request,
    timeout: Option<Duration>,
) -> Result<Exchange, ClientError> {
    let path = socket_path.to_path_buf();
    let io_error = |source: io::Error| classify(&path, source, timeout);
    let mut stream = UnixStream::connect(&path).map_err(io_error)?;
    stream.set_read_timeout(timeout).map_err(io_error)?;
    stream.set_write_timeout(timeout).map_err(io_error)?;
    stream.write_all(request.to_line().as_bytes()).map_err(io_error)?;
    let mut line = Vec::new();
    let read = BufReader::new(&stream)
        .take(MAX_REPLY_LINE_BYTES as u64)
        .read_until(b'\n', &mut line)
        .map_err(io_error)?;
    if read == 0 {
        return Err(ClientError::NoReply { path });
    }
    if !line.ends_with(b"\n") {
        return Err(ClientError::BadReply {
            path,
            reason: if line.len() >= MAX_REPLY_LINE_BYTES {
                format!("longer than {MAX_REPLY_LINE_BYTES} bytes")
            } else {
                "connection closed mid-line".into()
            },
        });
    }
    let bad_reply = |reason: String| ClientError::BadReply { path: path.clone(), reason };
    let raw: serde_json::Value =
        serde_json::from_slice(&line).map_err(|e| bad_reply(e.to_string()))?;
    let reply = Reply::from_json(raw.clone()).map_err(|e| bad_reply(e.to_string()))?;
    Ok(Exchange { reply, raw })
}

fn classify(path: &Path, source: io::Error, timeout: Option<Duration>) -> ClientError {
    let path = path.to_path_buf();
    match source.kind() {
        io::ErrorKind::NotFound => ClientError::NoSocket { path },
        io::ErrorKind::ConnectionRefused => ClientError::Refused { path },
        io::ErrorKind::PermissionDenied => ClientError::PermissionDenied { path },
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => ClientError::Timeout {
            path,
            timeout_s: timeout.map_or(f64::INFINITY, |t| t.as_secs_f64()),
        },
        _ => ClientError::Io { path, source },
    }
}
