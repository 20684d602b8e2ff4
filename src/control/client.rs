//! The control-socket client behind `northfinder ctl`: one request, one reply, with errors that
//! tell an operator what to check.
//!
//! Blocking std IO on purpose: the client does one exchange and exits, so it needs no runtime.

use std::io::{self, BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

use super::events::Event;
use super::reply::Reply;
use super::request::Request;

/// Largest reply line the client accepts, in bytes. A status or a journal record is a few KiB;
/// 1 MiB is far beyond any legitimate reply while keeping a confused peer from exhausting memory.
pub(crate) const MAX_REPLY_LINE_BYTES: usize = 1 << 20;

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
    /// Something other than a socket is at the path.
    #[error("{path} is {kind}, not the daemon's control socket (check --socket)")]
    NotASocket {
        /// The path.
        path: PathBuf,
        /// What is there: "a regular file", "a directory", ...
        kind: &'static str,
    },
    /// Not allowed to connect; `advice` says what to do (from the socket's group and ours).
    #[error("socket {path}: permission denied: {advice}")]
    PermissionDenied {
        /// Socket path.
        path: PathBuf,
        /// What to do about it, e.g. "you are not in group northfinder: `sudo usermod -aG
        /// northfinder $USER` and log in again".
        advice: String,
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
    pub(crate) raw: serde_json::Value,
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
    let (_, exchange) = exchange(socket_path, request, timeout)?;
    Ok(exchange)
}

/// A `watch` subscription: the daemon's progress events, one per line, as they happen.
#[derive(Debug)]
pub struct Watch {
    reader: BufReader<UnixStream>,
    path: PathBuf,
}

/// One line of a `watch` stream.
#[derive(Debug, Clone, PartialEq)]
pub struct WatchLine {
    /// The line's JSON object as the daemon sent it (for printing).
    pub raw: serde_json::Value,
    /// The event, if this version knows its kind (a newer daemon may send more kinds).
    pub event: Option<Event>,
}

/// Subscribes to the daemon's progress events. `timeout` bounds connecting and the
/// subscription's reply; the events themselves are waited for without limit.
pub fn watch(socket_path: &Path, timeout: Option<Duration>) -> Result<Watch, ClientError> {
    let (reader, exchange) = exchange(socket_path, &Request::Watch, timeout)?;
    let path = socket_path.to_path_buf();
    match exchange.reply {
        Reply::Ok(super::ReplyBody::Watching { .. }) => {}
        other => {
            let reason = match other.error_text() {
                Some(text) => format!("watch refused: {text}"),
                None => format!("not a watch reply: {}", exchange.raw),
            };
            return Err(ClientError::BadReply { path, reason });
        }
    }
    reader
        .get_ref()
        .set_read_timeout(None)
        .map_err(|source| ClientError::Io { path: path.clone(), source })?;
    Ok(Watch { reader, path })
}

impl Watch {
    /// The next event line; `None` when the daemon closed the stream (it stopped).
    pub fn next_line(&mut self) -> Result<Option<WatchLine>, ClientError> {
        let path = &self.path;
        let Some(raw) = read_line(&mut self.reader, path, None)? else { return Ok(None) };
        let event = serde_json::from_value(raw.clone()).ok();
        Ok(Some(WatchLine { raw, event }))
    }
}

/// Connects, sends `request` and reads its reply, keeping the connection for what follows.
fn exchange(
    socket_path: &Path,
    request: &Request,
    timeout: Option<Duration>,
) -> Result<(BufReader<UnixStream>, Exchange), ClientError> {
    let path = socket_path.to_path_buf();
    let io_error = |source: io::Error| classify(&path, source, timeout);
    let mut stream = UnixStream::connect(&path).map_err(io_error)?;
    stream.set_read_timeout(timeout).map_err(io_error)?;
    stream.set_write_timeout(timeout).map_err(io_error)?;
    stream.write_all(request.to_line().as_bytes()).map_err(io_error)?;
    let mut reader = BufReader::new(stream);
    let Some(raw) = read_line(&mut reader, &path, timeout)? else {
        return Err(ClientError::NoReply { path });
    };
    let reply = Reply::from_json(raw.clone())
        .map_err(|e| ClientError::BadReply { path: path.clone(), reason: e.to_string() })?;
    Ok((reader, Exchange { reply, raw }))
}

/// One JSON line from the daemon, at most [`MAX_REPLY_LINE_BYTES`]; `None` at end of stream.
fn read_line(
    reader: &mut BufReader<UnixStream>,
    path: &Path,
    timeout: Option<Duration>,
) -> Result<Option<serde_json::Value>, ClientError> {
    let mut line = Vec::new();
    let read = reader
        .by_ref()
        .take(MAX_REPLY_LINE_BYTES as u64)
        .read_until(b'\n', &mut line)
        .map_err(|source| classify(path, source, timeout))?;
    if read == 0 {
        return Ok(None);
    }
    let bad_reply = |reason: String| ClientError::BadReply { path: path.to_path_buf(), reason };
    if !line.ends_with(b"\n") {
        return Err(bad_reply(if line.len() >= MAX_REPLY_LINE_BYTES {
            format!("longer than {MAX_REPLY_LINE_BYTES} bytes")
        } else {
            "connection closed mid-line".into()
        }));
    }
    serde_json::from_slice(&line).map(Some).map_err(|e| bad_reply(e.to_string()))
}

/// What is at `path` if it is not a socket (`None` for a socket or what cannot be inspected).
fn what_is_at(path: &Path) -> Option<&'static str> {
    crate::file_kind::file_kind(path).filter(|kind| *kind != "a socket")
}

fn classify(path: &Path, source: io::Error, timeout: Option<Duration>) -> ClientError {
    let path = path.to_path_buf();
    match source.kind() {
        io::ErrorKind::NotFound => ClientError::NoSocket { path },
        io::ErrorKind::ConnectionRefused => match what_is_at(&path) {
            Some(kind) => ClientError::NotASocket { path, kind },
            None => ClientError::Refused { path },
        },
        io::ErrorKind::PermissionDenied => {
            let advice = permission_advice(&path);
            ClientError::PermissionDenied { path, advice }
        }
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => ClientError::Timeout {
            path,
            timeout_s: timeout.map_or(f64::INFINITY, |t| t.as_secs_f64()),
        },
        _ => ClientError::Io { path, source },
    }
}

/// What an operator refused the socket should do, from the group owning the socket (or, if
/// the socket cannot even be looked at, its directory) and this process's groups.
fn permission_advice(path: &Path) -> String {
    use std::os::unix::fs::MetadataExt;
    let owner_gid = std::fs::metadata(path)
        .or_else(|_| std::fs::metadata(path.parent().unwrap_or(Path::new("/"))))
        .map(|metadata| metadata.gid());
    let Ok(gid) = owner_gid else {
        return "ask the administrator which group may use the control socket and join it".into();
    };
    let gid = nix::unistd::Gid::from_raw(gid);
    let group = nix::unistd::Group::from_gid(gid).ok().flatten();
    let name = group.as_ref().map_or_else(|| gid.to_string(), |g| g.name.clone());
    advice_for(&name, gid, group.as_ref())
}

/// The advice for a socket owned by group `name`: join it, log in again, or (already a member
/// in this session) have the socket's mode fixed.
pub(crate) fn advice_for(
    name: &str,
    gid: nix::unistd::Gid,
    group: Option<&nix::unistd::Group>,
) -> String {
    // Group 0 gives root's files: never suggest joining it.
    if gid.as_raw() == 0 {
        return format!(
            "the control socket belongs to group {name} (gid 0): run ctl as root, or ask the \
             administrator to give the socket the northfinder group the package creates \
             (control.socket_group = \"northfinder\" in the daemon's config) and to add you to it"
        );
    }
    let in_session = nix::unistd::getgroups().is_ok_and(|groups| groups.contains(&gid))
        || nix::unistd::getegid() == gid;
    if in_session {
        return format!(
            "you are in group {name} but the socket does not let the group connect: set \
             control.socket_mode = \"0660\" in the daemon's config and reload it"
        );
    }
    let user = nix::unistd::User::from_uid(nix::unistd::getuid()).ok().flatten();
    let listed = match (group, &user) {
        (Some(group), Some(user)) => group.mem.contains(&user.name),
        _ => false,
    };
    if listed {
        format!(
            "you were added to group {name} after this session began: log out and in again \
             (or run `newgrp {name}`)"
        )
    } else {
        format!("you are not in group {name}: `sudo usermod -aG {name} $USER` and log in again")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A socket of group root (gid 0) is never answered with "join group root".
    #[test]
    fn a_root_group_socket_is_never_advice_to_join_root() {
        let advice = advice_for("root", nix::unistd::Gid::from_raw(0), None);
        assert!(!advice.contains("usermod"), "{advice}");
        assert!(advice.contains("run ctl as root"), "{advice}");
        assert!(advice.contains("northfinder group"), "{advice}");
        let other = advice_for("surveyors", nix::unistd::Gid::from_raw(54_321), None);
        assert!(other.contains("`sudo usermod -aG surveyors $USER`"), "{other}");
    }
}
