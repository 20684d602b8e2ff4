//! The control-socket server: binds the Unix socket safely, runs one task per client with a
//! bounded line reader and read/write timeouts, and hands each parsed request to the daemon
//! loop as an [`Envelope`].
//!
//! The server owns no daemon state: the loop that owns it answers through the envelope's
//! oneshot. Nothing a client does — stalling, sending half a line, sending megabytes, never
//! reading — can block the accept loop or another client: each connection has its own task,
//! every read and write is under a timeout, and a line is never buffered past
//! [`MAX_REQUEST_LINE_BYTES`].

use std::future::Future;
use std::io;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{
    AsyncBufRead, AsyncBufReadExt, AsyncReadExt, AsyncWrite, AsyncWriteExt, BufReader,
};
use tokio::net::UnixStream;
use tokio::sync::{Semaphore, mpsc, oneshot, watch};
use tokio::task::JoinSet;
use tokio::time::timeout;

use super::events::{EVENT_BUFFER, Event, EventHub, MAX_WATCHERS};
use super::reply::{ErrorCode, Reply, ReplyBody};
use super::request::{MAX_REQUEST_LINE_BYTES, Request, parse_request};

/// Where the daemon listens unless configured otherwise (systemd's `RuntimeDirectory=`).
pub(crate) const DEFAULT_SOCKET_PATH: &str = "/run/northfinder/control.sock";

/// Socket permissions unless configured otherwise: owner and group may connect, others not.
pub(crate) const DEFAULT_SOCKET_MODE: u32 = 0o660;

/// One request handed to the daemon loop, with the channel its answer goes back on.
///
/// For `survey` with `wait`, the loop keeps `reply` until the survey has ended; for every other
/// request it answers at once. Dropping `reply` unanswered makes the client see an error.
#[derive(Debug)]
pub struct Envelope {
    /// The validated request.
    pub request: Request,
    /// Where the answer goes.
    pub reply: oneshot::Sender<Reply>,
}

/// How the server binds and treats clients.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerSettings {
    pub(crate) socket_path: PathBuf,
    /// Group given ownership of the socket (`None`: the daemon's primary group).
    pub(crate) socket_group: Option<String>,
    /// Permission bits of the socket (e.g. `0o660`).
    pub(crate) socket_mode: u32,
    /// Longest a client may take to send a complete request line (and longest an idle
    /// connection is kept open between requests).
    pub read_timeout: Duration,
    /// Longest a reply write may block on a client that does not read.
    pub write_timeout: Duration,
    /// Longest the daemon loop may take to take and answer a request (except `survey` with
    /// `wait`, which waits for the survey however long it takes).
    pub reply_timeout: Duration,
    /// Connections served at once; one more is told so and closed.
    pub max_connections: usize,
    /// After shutdown is requested, how long clients still waiting for an answer are given
    /// before their connections are dropped.
    pub(crate) shutdown_grace: Duration,
    /// The progress events `watch` clients subscribe to (the daemon publishes into it).
    pub(crate) events: EventHub,
}

impl ServerSettings {
    /// Defaults for a socket at `socket_path`: mode 0660, the daemon's own group, 10 s to send
    /// a request, 5 s to take a reply, 10 s for the daemon to answer, 64 connections, 2 s grace.
    pub fn new(socket_path: impl Into<PathBuf>) -> Self {
        ServerSettings {
            socket_path: socket_path.into(),
            socket_group: None,
            socket_mode: DEFAULT_SOCKET_MODE,
            read_timeout: Duration::from_secs(10),
            write_timeout: Duration::from_secs(5),
            reply_timeout: Duration::from_secs(10),
            max_connections: 64,
            shutdown_grace: Duration::from_secs(2),
            events: EventHub::new(),
        }
    }
}

impl ServerSettings {
    /// The settings of the config's `[control]` section, with the default timeouts and limits.
    pub(crate) fn from_config(control: &crate::config::ControlConfig) -> Self {
        ServerSettings {
            socket_group: control.socket_group.clone(),
            socket_mode: control.socket_mode_bits(),
            ..ServerSettings::new(&control.socket_path)
        }
    }
}

/// Why the control socket could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The configured group does not exist.
    #[error(
        "control socket {path}: group `{group}` does not exist (create it, e.g. with systemd-sysusers, or change control.socket_group)"
    )]
    GroupNotFound {
        /// Socket path.
        path: PathBuf,
        /// The group name.
        group: String,
    },
    /// The group database could not be read.
    #[error("control socket {path}: cannot look up group `{group}`: {source}")]
    GroupLookup {
        /// Socket path.
        path: PathBuf,
        /// The group name.
        group: String,
        /// The cause.
        source: nix::Error,
    },
    /// The mode has bits outside 0o777.
    #[error("control socket {path}: mode {mode:#o} is not a permission mode (0..=0o777)")]
    BadMode {
        /// Socket path.
        path: PathBuf,
        /// The mode given.
        mode: u32,
    },
    /// Something that is not a socket is in the way; it is never removed.
    #[error("control socket {path}: the path exists and is not a socket; refusing to remove it")]
    NotASocket {
        /// Socket path.
        path: PathBuf,
    },
    /// Another process is listening on the socket.
    #[error(
        "control socket {path}: another process is listening on it (is a daemon already running?)"
    )]
    InUse {
        /// Socket path.
        path: PathBuf,
    },
    /// The socket's directory does not take it (missing, or not writable by this user).
    #[error(
        "control socket {path}: cannot create it in {}: {source}; choose a socket this user can \
         create with --control-socket PATH (or control.socket_path in the config), and give ctl \
         the same path (--socket PATH, $NORTHFINDER_SOCKET or ctl --config FILE)",
        directory.display()
    )]
    Directory {
        /// Socket path.
        path: PathBuf,
        /// Its directory.
        directory: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// A filesystem or socket operation failed.
    #[error("control socket {path}: cannot {action}: {source}")]
    Io {
        /// Socket path.
        path: PathBuf,
        /// What was being done (`bind`, `remove the stale socket`, ...).
        action: &'static str,
        /// The cause.
        source: io::Error,
    },
}

/// A bound control socket, not yet serving. Binding is separate from serving so the daemon can
/// report a bad socket setup at start, before it tells systemd it is ready.
///
/// Dropping it removes the socket file, but only if the file is still the one it created.
#[derive(Debug)]
pub struct ControlSocket {
    listener: Option<std::os::unix::net::UnixListener>,
    path: PathBuf,
    /// (device, inode) of the socket file created, so that drop never removes a file someone
    /// else put there since.
    file_id: (u64, u64),
}

impl ControlSocket {
    /// Creates the socket at `settings.socket_path`: looks up the group first (so a bad group
    /// changes nothing), removes a stale socket left by a dead daemon (never a live one, never
    /// a non-socket file), binds, then applies the mode and group.
    pub fn bind(settings: &ServerSettings) -> Result<Self, ServerError> {
        let path = settings.socket_path.clone();
        if settings.socket_mode > 0o777 {
            return Err(ServerError::BadMode { path, mode: settings.socket_mode });
        }
        let gid = match &settings.socket_group {
            None => None,
            Some(group) => match nix::unistd::Group::from_name(group) {
                Ok(Some(found)) => Some(found.gid),
                Ok(None) => {
                    return Err(ServerError::GroupNotFound { path, group: group.clone() });
                }
                Err(source) => {
                    return Err(ServerError::GroupLookup { path, group: group.clone(), source });
                }
            },
        };
        remove_stale_socket(&path)?;
        let io_error = |action: &'static str| {
            let path = path.clone();
            move |source| ServerError::Io { path, action, source }
        };
        // Bound, given its mode and group inside a private (0700) directory beside the final
        // path, then renamed into place: the socket is never reachable with the mode the
        // umask left it (0777 under umask 000) before the chmod.
        let parent = match path.parent() {
            Some(dir) if !dir.as_os_str().is_empty() => dir.to_owned(),
            _ => std::path::PathBuf::from("."),
        };
        let private = PrivateDir::create(&parent).map_err(|source| ServerError::Directory {
            path: path.clone(),
            directory: parent.clone(),
            source,
        })?;
        let staged = private.0.join("control.sock");
        let listener = std::os::unix::net::UnixListener::bind(&staged).map_err(io_error("bind"))?;
        std::fs::set_permissions(&staged, std::fs::Permissions::from_mode(settings.socket_mode))
            .map_err(io_error("set its mode"))?;
        if let Some(gid) = gid {
            nix::unistd::chown(&staged, None, Some(gid)).map_err(|errno| ServerError::Io {
                path: path.clone(),
                action: "give it to the configured group",
                source: io::Error::from(errno),
            })?;
        }
        std::fs::rename(&staged, &path).map_err(io_error("move it into place"))?;
        drop(private);
        let metadata = std::fs::symlink_metadata(&path).map_err(io_error("inspect"))?;
        // From here on the socket file exists and is ours: `socket` removes it on any error.
        let socket = ControlSocket {
            listener: Some(listener),
            path: path.clone(),
            file_id: (metadata.dev(), metadata.ino()),
        };
        socket
            .listener
            .as_ref()
            .map(|l| l.set_nonblocking(true))
            .transpose()
            .map_err(io_error("make it non-blocking"))?;
        tracing::info!(
            path = %path.display(),
            mode = format_args!("{:#o}", settings.socket_mode),
            group = settings.socket_group.as_deref().unwrap_or("(daemon's own)"),
            "control socket listening"
        );
        Ok(socket)
    }
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        // Close first so no client connects to a file about to vanish.
        drop(self.listener.take());
        if let Ok(metadata) = std::fs::symlink_metadata(&self.path)
            && (metadata.dev(), metadata.ino()) == self.file_id
            && let Err(error) = std::fs::remove_file(&self.path)
        {
            tracing::warn!(path = %self.path.display(), %error, "cannot remove control socket");
        }
    }
}

/// Removes `path` if it is a socket nobody listens on; leaves nothing else alone.
/// A directory only the daemon can enter, removed (with anything left in it) on drop.
struct PrivateDir(std::path::PathBuf);

impl PrivateDir {
    fn create(parent: &Path) -> io::Result<PrivateDir> {
        use std::os::unix::fs::DirBuilderExt;
        let mut attempt = 0u32;
        loop {
            let dir =
                parent.join(format!(".northfinder-bind.{}.{attempt}.tmp", std::process::id()));
            match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
                Ok(()) => return Ok(PrivateDir(dir)),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && attempt < 100 => attempt += 1,
                Err(e) => return Err(e),
            }
        }
    }
}

impl Drop for PrivateDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn remove_stale_socket(path: &Path) -> Result<(), ServerError> {
    let metadata = match std::fs::symlink_metadata(path) {
        Ok(metadata) => metadata,
        Err(error) if error.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(source) => {
            return Err(ServerError::Io {
                path: path.into(),
                action: "inspect the existing path",
                source,
            });
        }
    };
    if !metadata.file_type().is_socket() {
        return Err(ServerError::NotASocket { path: path.into() });
    }
    match std::os::unix::net::UnixStream::connect(path) {
        Ok(_) => Err(ServerError::InUse { path: path.into() }),
        Err(error) if error.kind() == io::ErrorKind::ConnectionRefused => {
            tracing::info!(path = %path.display(), "removing stale control socket");
            std::fs::remove_file(path).map_err(|source| ServerError::Io {
                path: path.into(),
                action: "remove the stale socket",
                source,
            })
        }
        Err(source) => {
            Err(ServerError::Io { path: path.into(), action: "probe the existing socket", source })
        }
    }
}

/// Serves `socket` until `shutdown` completes, sending each request to the daemon loop on `tx`.
///
/// On shutdown it stops accepting, removes the socket file, gives clients still waiting for an
/// answer `settings.shutdown_grace`, then drops the remaining connections. Errors accepting a
/// connection are logged and survived (with a pause, so fd exhaustion does not busy-loop).
/// Must run inside a tokio runtime.
pub async fn serve(
    mut socket: ControlSocket,
    settings: ServerSettings,
    tx: mpsc::Sender<Envelope>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), ServerError> {
    let std_listener = socket
        .listener
        .take()
        .expect("a ControlSocket holds its listener until it is served or dropped");
    let listener =
        tokio::net::UnixListener::from_std(std_listener).map_err(|source| ServerError::Io {
            path: socket.path.clone(),
            action: "register it with the runtime",
            source,
        })?;
    let settings = Arc::new(settings);
    let slots = Arc::new(Semaphore::new(settings.max_connections));
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut tasks = JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => {
                    let settings = Arc::clone(&settings);
                    match Arc::clone(&slots).try_acquire_owned() {
                        Ok(slot) => {
                            let tx = tx.clone();
                            let stop_rx = stop_rx.clone();
                            tasks.spawn(async move {
                                serve_connection(stream, &settings, &tx, stop_rx).await;
                                drop(slot);
                            });
                        }
                        Err(_) => {
                            tracing::warn!(
                                max = settings.max_connections,
                                "control socket: too many connections, refusing one"
                            );
                            tasks.spawn(async move {
                                let (_, mut writer) = stream.into_split();
                                let reply = Reply::error(ErrorCode::Busy, format!(
                                    "too many control connections (at most {}); try again",
                                    settings.max_connections
                                ));
                                let _ = write_reply(&mut writer, &reply, settings.write_timeout).await;
                            });
                        }
                    }
                }
                Err(error) => {
                    tracing::warn!(%error, "control socket: accept failed");
                    // EMFILE and friends persist until a connection closes: pause instead of
                    // spinning on the error.
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            Some(joined) = tasks.join_next(), if !tasks.is_empty() => {
                if let Err(error) = joined {
                    tracing::error!(%error, "control connection task failed");
                }
            }
        }
    }
    drop(listener);
    drop(socket);
    let _ = stop_tx.send(true);
    let drained =
        timeout(settings.shutdown_grace, async { while tasks.join_next().await.is_some() {} })
            .await;
    if drained.is_err() {
        tracing::info!(
            connections = tasks.len(),
            "control socket: dropping connections still open after the shutdown grace"
        );
        tasks.shutdown().await;
    }
    Ok(())
}

/// What the bounded reader found.
enum LineRead {
    /// A line (newline included if there was one).
    Line(Vec<u8>),
    /// More than the cap without a newline.
    TooLong,
    /// The client closed its end.
    Eof,
}

/// Reads one line, never holding more than the cap plus the line ending.
async fn read_bounded_line<R: AsyncBufRead + Unpin>(
    reader: &mut R,
    max_bytes: usize,
) -> io::Result<LineRead> {
    let mut line = Vec::new();
    // Room for the content, then "\r\n"; the parser checks the content length exactly.
    let limit = (max_bytes + 2) as u64;
    let read = (&mut *reader).take(limit).read_until(b'\n', &mut line).await?;
    let content = line.strip_suffix(b"\n").unwrap_or(&line);
    let content = content.strip_suffix(b"\r").unwrap_or(content).len();
    Ok(if read == 0 {
        LineRead::Eof
    } else if content > max_bytes {
        // Over the cap even if the whole line fitted the read: refused and closed, the same
        // whatever its length.
        LineRead::TooLong
    } else if line.ends_with(b"\n") || line.len() <= max_bytes {
        // Either a full line, or a final unterminated line followed by EOF.
        LineRead::Line(line)
    } else {
        LineRead::TooLong
    })
}

async fn write_reply<W: AsyncWrite + Unpin>(
    writer: &mut W,
    reply: &Reply,
    write_timeout: Duration,
) -> io::Result<()> {
    let line = reply.to_line();
    match timeout(write_timeout, async {
        writer.write_all(line.as_bytes()).await?;
        writer.flush().await
    })
    .await
    {
        Ok(result) => result,
        Err(_) => Err(io::Error::new(io::ErrorKind::TimedOut, "client did not take the reply")),
    }
}

/// Serves one client: request lines in, one reply line out per request, until the client
/// closes, stalls, oversteps the line cap, or the server shuts down.
async fn serve_connection(
    stream: UnixStream,
    settings: &ServerSettings,
    tx: &mpsc::Sender<Envelope>,
    mut stop_rx: watch::Receiver<bool>,
) {
    let peer_uid = stream.peer_cred().map(|cred| cred.uid()).ok();
    let (reader, mut writer) = stream.into_split();
    let mut reader = BufReader::new(reader);
    loop {
        let read = tokio::select! {
            read = timeout(settings.read_timeout, read_bounded_line(&mut reader, MAX_REQUEST_LINE_BYTES)) => read,
            _ = stop_rx.wait_for(|stopped| *stopped) => return,
        };
        let line = match read {
            Err(_elapsed) => {
                let reply = Reply::error(
                    ErrorCode::BadRequest,
                    format!(
                        "no complete request line within {} s; closing the connection",
                        settings.read_timeout.as_secs_f64()
                    ),
                );
                let _ = write_reply(&mut writer, &reply, settings.write_timeout).await;
                return;
            }
            Ok(Err(error)) => {
                tracing::debug!(%error, "control connection read failed");
                return;
            }
            Ok(Ok(LineRead::Eof)) => return,
            Ok(Ok(LineRead::TooLong)) => {
                // The rest of the line is still unread; skipping it could take unbounded time,
                // so the connection is closed after the error.
                let reply = Reply::error(
                    ErrorCode::BadRequest,
                    format!(
                        "request line too long: more than {MAX_REQUEST_LINE_BYTES} bytes; closing the connection"
                    ),
                );
                tracing::warn!(?peer_uid, "control socket: oversized request line refused");
                let _ = write_reply(&mut writer, &reply, settings.write_timeout).await;
                return;
            }
            Ok(Ok(LineRead::Line(line))) => line,
        };
        let reply = match parse_request(&line) {
            Err(error) => {
                tracing::warn!(?peer_uid, %error, "control socket: request refused");
                Reply::from(error)
            }
            Ok(Request::Watch) => {
                tracing::info!(?peer_uid, "control socket: watch");
                serve_watcher(reader, writer, settings, stop_rx).await;
                return;
            }
            Ok(request) => {
                tracing::info!(?peer_uid, request = %request.to_json(), "control request");
                forward(request, settings, tx).await
            }
        };
        if let Err(error) = write_reply(&mut writer, &reply, settings.write_timeout).await {
            tracing::debug!(%error, "control connection write failed");
            return;
        }
    }
}

/// Serves a `watch` client: the `watching` reply, then every event until the client closes,
/// stops taking bytes for the write timeout, or the server shuts down. The subscription is
/// made before the reply is written, so the client misses nothing published after it.
async fn serve_watcher<R: AsyncBufRead + Unpin>(
    mut reader: R,
    mut writer: tokio::net::unix::OwnedWriteHalf,
    settings: &ServerSettings,
    mut stop_rx: watch::Receiver<bool>,
) {
    let Some((_permit, mut events)) = settings.events.subscribe() else {
        let reply = Reply::error(
            ErrorCode::Busy,
            format!("too many watchers (at most {MAX_WATCHERS}); close one and try again"),
        );
        let _ = write_reply(&mut writer, &reply, settings.write_timeout).await;
        return;
    };
    let reply = Reply::Ok(ReplyBody::Watching { buffer_events: EVENT_BUFFER });
    if write_reply(&mut writer, &reply, settings.write_timeout).await.is_err() {
        return;
    }
    let mut discard = [0u8; 256];
    loop {
        let line: std::sync::Arc<str> = tokio::select! {
            received = events.recv() => match received {
                Ok(line) => line,
                Err(tokio::sync::broadcast::error::RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "watch client lagging");
                    Event::Lagged { missed }.to_line().into()
                }
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
            },
            // Anything the client sends is ignored; its end of file ends the subscription.
            read = reader.read(&mut discard) => match read {
                Ok(0) | Err(_) => return,
                Ok(_) => continue,
            },
            _ = stop_rx.wait_for(|stopped| *stopped) => return,
        };
        let written = timeout(settings.write_timeout, async {
            writer.write_all(line.as_bytes()).await?;
            writer.flush().await
        })
        .await;
        if !matches!(written, Ok(Ok(()))) {
            tracing::info!("watch client not taking events: disconnected");
            return;
        }
    }
}

/// Hands a request to the daemon loop and waits for its answer.
async fn forward(
    request: Request,
    settings: &ServerSettings,
    tx: &mpsc::Sender<Envelope>,
) -> Reply {
    let waits = request.waits();
    let (reply_tx, reply_rx) = oneshot::channel();
    let envelope = Envelope { request, reply: reply_tx };
    match timeout(settings.reply_timeout, tx.send(envelope)).await {
        Err(_) => {
            return Reply::error(
                ErrorCode::Busy,
                format!(
                    "daemon busy: request not taken within {} s",
                    settings.reply_timeout.as_secs_f64()
                ),
            );
        }
        Ok(Err(_)) => return Reply::error(ErrorCode::ShuttingDown, "daemon is shutting down"),
        Ok(Ok(())) => {}
    }
    let answer =
        if waits { Ok(reply_rx.await) } else { timeout(settings.reply_timeout, reply_rx).await };
    match answer {
        Ok(Ok(reply)) => reply,
        Ok(Err(_)) => Reply::error(
            ErrorCode::ShuttingDown,
            "daemon dropped the request without answering (shutting down?)",
        ),
        Err(_) => Reply::error(
            ErrorCode::Busy,
            format!("daemon did not answer within {} s", settings.reply_timeout.as_secs_f64()),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn read_all_lines(input: &[u8], max: usize) -> Vec<String> {
        let mut reader = BufReader::with_capacity(7, input);
        let mut out = Vec::new();
        loop {
            match read_bounded_line(&mut reader, max).await.unwrap() {
                LineRead::Eof => return out,
                LineRead::TooLong => {
                    out.push("<too long>".into());
                    return out;
                }
                LineRead::Line(line) => out.push(String::from_utf8(line).unwrap()),
            }
        }
    }

    #[tokio::test]
    async fn bounded_reader_splits_lines_and_stops_at_the_cap() {
        assert_eq!(read_all_lines(b"ab\ncd\r\nlast", 4).await, ["ab\n", "cd\r\n", "last"]);
        // 4 content bytes + CRLF fit; 7 bytes without a newline do not.
        assert_eq!(read_all_lines(b"abcd\r\nabcdefg\n", 4).await, ["abcd\r\n", "<too long>"]);
        assert_eq!(read_all_lines(b"", 4).await, Vec::<String>::new());
    }

    #[tokio::test]
    async fn an_unanswered_request_says_why_in_its_code() {
        let mut settings = ServerSettings::new("/nonexistent/control.sock");
        settings.reply_timeout = Duration::from_millis(20);
        let code = |reply: Reply| reply.error_code();
        // The loop has gone (the daemon stopped): nothing will ever take the request.
        let (tx, rx) = mpsc::channel(1);
        drop(rx);
        let gone = forward(Request::Status, &settings, &tx).await;
        assert_eq!(code(gone), Some(ErrorCode::ShuttingDown));
        // The loop takes requests but drops them unanswered (it is stopping).
        let (tx, mut rx) = mpsc::channel::<Envelope>(1);
        let dropping = tokio::spawn(async move { while rx.recv().await.is_some() {} });
        let dropped = forward(Request::Status, &settings, &tx).await;
        assert_eq!(code(dropped), Some(ErrorCode::ShuttingDown));
        dropping.abort();
        // The loop takes the request and answers nothing in time, or takes nothing at all.
        let (tx, mut rx) = mpsc::channel::<Envelope>(1);
        let kept = forward(Request::Last, &settings, &tx).await;
        assert_eq!(code(kept), Some(ErrorCode::Busy));
        let full = forward(Request::Last, &settings, &tx).await;
        assert_eq!(code(full), Some(ErrorCode::Busy));
        assert!(rx.recv().await.is_some());
    }

    #[test]
    fn bind_refuses_a_non_socket_and_a_missing_group_and_a_bad_mode() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("control.sock");
        std::fs::write(&path, "precious").unwrap();
        let error = ControlSocket::bind(&ServerSettings::new(&path)).unwrap_err();
        assert!(matches!(error, ServerError::NotASocket { .. }), "{error}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "precious");

        let path = dir.path().join("other.sock");
        let mut settings = ServerSettings::new(&path);
        settings.socket_group = Some("no-such-group-northfinder".into());
        let error = ControlSocket::bind(&settings).unwrap_err().to_string();
        assert!(error.contains("`no-such-group-northfinder` does not exist"), "{error}");
        assert!(!path.exists(), "a refused setup must create nothing");

        let mut settings = ServerSettings::new(&path);
        settings.socket_mode = 0o1777;
        assert!(matches!(ControlSocket::bind(&settings), Err(ServerError::BadMode { .. })));
    }

    #[test]
    fn bind_replaces_a_stale_socket_but_not_a_live_one_and_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("control.sock");
        // A socket file nobody listens on: what a crashed daemon leaves.
        drop(std::os::unix::net::UnixListener::bind(&path).unwrap());
        assert!(path.exists());
        let mut settings = ServerSettings::new(&path);
        settings.socket_mode = 0o640;
        let socket = ControlSocket::bind(&settings).unwrap();
        let metadata = std::fs::symlink_metadata(&path).unwrap();
        assert!(metadata.file_type().is_socket());
        assert_eq!(metadata.permissions().mode() & 0o777, 0o640);

        let error = ControlSocket::bind(&settings).unwrap_err();
        assert!(matches!(error, ServerError::InUse { .. }), "{error}");

        drop(socket);
        assert!(!path.exists(), "dropping the socket removes its file");
    }

    #[test]
    fn settings_follow_the_config_section() {
        let control = crate::config::ControlConfig {
            socket_path: "/tmp/x.sock".into(),
            socket_group: Some("surveyors".into()),
            socket_mode: "0640".into(),
            ..Default::default()
        };
        let settings = ServerSettings::from_config(&control);
        assert_eq!(settings.socket_path, PathBuf::from("/tmp/x.sock"));
        assert_eq!(settings.socket_group.as_deref(), Some("surveyors"));
        assert_eq!(settings.socket_mode, 0o640);
        let defaults = ServerSettings::from_config(&Default::default());
        assert_eq!(defaults.socket_path, PathBuf::from(DEFAULT_SOCKET_PATH));
        assert_eq!(defaults.socket_mode, DEFAULT_SOCKET_MODE);
    }

    #[test]
    fn bind_gives_the_socket_to_the_configured_group() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("control.sock");
        // Our own primary group always exists and chown to it needs no privilege.
        let gid = nix::unistd::getgid();
        let group = nix::unistd::Group::from_gid(gid).unwrap().unwrap();
        let mut settings = ServerSettings::new(&path);
        settings.socket_group = Some(group.name.clone());
        let _socket = ControlSocket::bind(&settings).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().gid(), gid.as_raw());
    }
}
