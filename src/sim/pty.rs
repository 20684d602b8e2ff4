//! The pseudo-terminal front: serves a [`Sonde`] on a pty whose slave is published at a stable
//! symlink, paces device time against wall time (or as fast as the line carries frames), and
//! applies the line faults (corrupted bytes) and the unplug fault.
//!
//! One tokio task owns the master fd through `AsyncFd`; each turn of its loop polls the reader
//! first (`biased` select), so a writer kept busy by a fast stream never starves commands.

use std::fs::File;
use std::future::Future;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::time::Duration;

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use tokio::io::unix::AsyncFd;
use tokio::time::Instant;

use super::SimError;
use super::config::{SimConfig, TimeScale};
use super::faults::{self, ByteCorruptor, Window};
use super::host_watch::HostWatch;
use super::sonde::{RngStream, Sonde, SondeStats, rng_for};
use super::truth::Truth;
use crate::protocol::codec::{Decoder, encode_message};
use crate::protocol::{Command, Message};

/// In max mode, how many bytes are generated before the loop turns round to the reader.
const MAX_MODE_CHUNK_BYTES: usize = 4096;

/// In max mode, the most sonde events processed before the loop turns round (bounds the work
/// between two looks at the reader when events produce no bytes, e.g. all frames dropped).
const MAX_MODE_CHUNK_EVENTS: usize = 1024;

/// In paced modes, the most sonde events processed before the loop turns round.
const PACED_CHUNK_EVENTS: usize = 2048;

/// In paced modes, unwritten output beyond this is discarded, as a UART's output is lost when
/// nobody listens, instead of piling up in memory.
const PACED_BACKLOG_LIMIT_BYTES: usize = 256 * 1024;

/// What the simulator did, returned when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SimReport {
    /// The sonde's counters.
    pub sonde: SondeStats,
    /// Bytes written to the pty.
    pub(crate) bytes_written: u64,
    /// Bytes discarded because nobody read them (paced modes only).
    pub bytes_discarded: u64,
    /// Bytes corrupted by the corruption fault.
    pub bytes_corrupted: u64,
    /// Command lines the sonde could not decode.
    pub(crate) bad_commands: u64,
    /// Times the tty was unplugged.
    pub unplugs: u64,
    /// Device time reached, µs.
    pub(crate) device_time_us: u64,
}

/// One open pseudo-terminal: the master we serve and the slave's path. We do not hold the
/// slave: when the last host closes it the master reports hang-up, and a fresh pty is served
/// at the link (see [`super::host_watch`] for why).
#[derive(Debug)]
struct Pty {
    master: File,
    slave_path: PathBuf,
    /// Tells whether a host has opened the slave yet.
    host_watch: HostWatch,
}

fn open_pty() -> Result<Pty, SimError> {
    let pair = nix::pty::openpty(None, None).map_err(|e| SimError::Pty(format!("openpty: {e}")))?;
    let slave_path = nix::unistd::ttyname(pair.slave.as_fd())
        .map_err(|e| SimError::Pty(format!("ttyname of the pty slave: {e}")))?;
    // Raw: no echo, no CR/LF translation, no signals from control characters.
    let mut termios =
        tcgetattr(pair.slave.as_fd()).map_err(|e| SimError::Pty(format!("tcgetattr: {e}")))?;
    cfmakeraw(&mut termios);
    tcsetattr(pair.slave.as_fd(), SetArg::TCSANOW, &termios)
        .map_err(|e| SimError::Pty(format!("tcsetattr: {e}")))?;
    tcsetattr(pair.master.as_fd(), SetArg::TCSANOW, &termios)
        .map_err(|e| SimError::Pty(format!("tcsetattr on the master: {e}")))?;
    fcntl(pair.master.as_fd(), FcntlArg::F_SETFL(OFlag::O_NONBLOCK))
        .map_err(|e| SimError::Pty(format!("set O_NONBLOCK: {e}")))?;
    // Watch before the slave is published, so no host's open goes unseen; then close our slave
    // (the raw termios stays with the tty, which lives as long as the master).
    let host_watch = HostWatch::new(&slave_path)?;
    drop(pair.slave);
    Ok(Pty { master: File::from(pair.master), slave_path, host_watch })
}

/// The published symlink; removed on drop if it still points at our slave.
#[derive(Debug)]
struct Link {
    path: PathBuf,
    target: PathBuf,
}

impl Link {
    /// Publishes `target` at `path`, replacing a symlink there (stale from an earlier run) but
    /// refusing to clobber anything else.
    fn publish(path: &Path, target: &Path) -> Result<Self, SimError> {
        let refuse = |reason: String| SimError::Link { path: path.to_path_buf(), reason };
        match std::fs::symlink_metadata(path) {
            Ok(meta) if !meta.file_type().is_symlink() => {
                return Err(refuse("exists and is not a symlink; refusing to replace it".into()));
            }
            Ok(_) | Err(_) => {}
        }
        // Create beside it and rename over: the path never points nowhere mid-replacement.
        let file_name = path.file_name().ok_or_else(|| refuse("has no file name".into()))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(file_name);
        tmp_name.push(format!(".tmp{}", std::process::id()));
        let tmp = path.with_file_name(tmp_name);
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(target, &tmp)
            .map_err(|e| refuse(format!("cannot create a symlink beside it: {e}")))?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            refuse(format!("cannot move the symlink into place: {e}"))
        })?;
        Ok(Self { path: path.to_path_buf(), target: target.to_path_buf() })
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if std::fs::read_link(&self.path).is_ok_and(|t| t == self.target) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Maps wall time to device time at a fixed rate from an anchor.
#[derive(Debug, Clone, Copy)]
struct Pacer {
    scale: f64,
    wall0: Instant,
    dev0_us: u64,
}

impl Pacer {
    fn new(scale: f64, dev0_us: u64) -> Self {
        Self { scale, wall0: Instant::now(), dev0_us }
    }

    fn device_now_us(&self) -> u64 {
        let elapsed = self.wall0.elapsed().as_secs_f64();
        self.dev0_us + (elapsed * self.scale * 1e6) as u64
    }

    fn wall_at(&self, dev_us: u64) -> Instant {
        let ahead_s = dev_us.saturating_sub(self.dev0_us) as f64 * 1e-6 / self.scale;
        // Cap far-future wakes (the loop recomputes them anyway); one µs late rather than early,
        // so the device time computed at the wake has reached `dev_us` despite rounding.
        self.wall0 + Duration::from_secs_f64(ahead_s.min(3600.0)) + Duration::from_micros(1)
    }
}

enum Outcome {
    Shutdown,
    Unplug(Window),
    /// The last host closed the slave: serve a fresh pty at the link at once. Carries the old
    /// master, to be closed only once the link points at the new pty (closing it removes the
    /// old slave's node, and the link would point nowhere meanwhile).
    HostLeft(AsyncFd<File>),
}

/// A simulated sonde on a pseudo-terminal.
///
/// [`Simulator::start`] opens the pty and publishes the link (it exists when `start` returns);
/// [`Simulator::run`] serves it until the shutdown future completes, then removes the link.
#[derive(Debug)]
pub struct Simulator {
    sonde: Sonde,
    link_path: PathBuf,
    pty: Option<Pty>,
    link: Option<Link>,
    time_scale: TimeScale,
    corruptor: ByteCorruptor,
    unplug: Option<Window>,
    report: SimReport,
    /// A new attitude asked for through a [`PoseHandle`], taken before the next command.
    pose: PoseHandle,
}

/// Moves a running [`Simulator`]'s sonde to a new true attitude between surveys (the hole
/// demo's stations, `simulate --trajectory`'s moves): the attitude set here is taken before the
/// next command the sonde handles, so a survey started after [`PoseHandle::set`] runs wholly
/// at it. Each move is counted: the sonde draws the `n`-th one's noise from its own stream.
#[derive(Debug, Clone, Default)]
pub(crate) struct PoseHandle(std::sync::Arc<std::sync::Mutex<Pose>>);

/// The attitude asked for and not taken yet, and the moves asked for so far.
#[derive(Debug, Default)]
struct Pose {
    pending: Option<super::config::AttitudeConfig>,
    moves: u64,
}

impl PoseHandle {
    /// Asks for `attitude` (replaces one not taken yet); the number of this move, from 1.
    pub(crate) fn set(&self, attitude: super::config::AttitudeConfig) -> u64 {
        let mut pose = self.0.lock().unwrap_or_else(|p| p.into_inner());
        pose.pending = Some(attitude);
        pose.moves += 1;
        pose.moves
    }

    fn take(&self) -> Option<(super::config::AttitudeConfig, u64)> {
        let mut pose = self.0.lock().unwrap_or_else(|p| p.into_inner());
        let moves = pose.moves;
        pose.pending.take().map(|attitude| (attitude, moves))
    }
}

impl Simulator {
    /// Validates `config`, builds the sonde, opens a pty and publishes its slave at `link`.
    pub fn start(config: SimConfig, link: &Path) -> Result<Self, SimError> {
        let sonde = Sonde::new(&config)?;
        let pty = open_pty()?;
        let published = Link::publish(link, &pty.slave_path)?;
        tracing::info!(
            link = %link.display(),
            slave = %pty.slave_path.display(),
            seed = config.seed,
            time_scale = ?config.time_scale,
            "simulated sonde listening"
        );
        Ok(Self {
            corruptor: ByteCorruptor::new(
                &config.faults,
                rng_for(config.seed, RngStream::Corruption),
            ),
            unplug: faults::unplug_window(&config),
            time_scale: config.time_scale,
            sonde,
            link_path: link.to_path_buf(),
            pty: Some(pty),
            link: Some(published),
            report: SimReport::default(),
            pose: PoseHandle::default(),
        })
    }

    /// The truth the simulator plays.
    pub fn truth(&self) -> &Truth {
        self.sonde.truth()
    }

    /// A handle that moves the sonde to a new attitude while it runs.
    pub(crate) fn pose_handle(&self) -> PoseHandle {
        self.pose.clone()
    }

    /// The path of the current pty slave (what the link points at).
    pub fn slave_path(&self) -> Option<&Path> {
        self.pty.as_ref().map(|p| p.slave_path.as_path())
    }

    /// Serves the sonde until `shutdown` completes; removes the link before returning.
    pub async fn run(mut self, shutdown: impl Future<Output = ()>) -> Result<SimReport, SimError> {
        let mut shutdown = std::pin::pin!(shutdown);
        let result = self.serve_all(shutdown.as_mut()).await;
        self.link = None;
        self.pty = None;
        self.report.sonde = self.sonde.stats();
        self.report.bytes_corrupted = self.corruptor.corrupted();
        self.report.device_time_us = self.sonde.now_us();
        tracing::info!(report = ?self.report, "simulated sonde stopped");
        result.map(|()| self.report)
    }

    async fn serve_all(
        &mut self,
        mut shutdown: Pin<&mut impl Future<Output = ()>>,
    ) -> Result<(), SimError> {
        loop {
            let pty = self.pty.take().expect("a pty while serving");
            match self.serve(pty, shutdown.as_mut()).await? {
                Outcome::Shutdown => return Ok(()),
                Outcome::HostLeft(old_master) => {
                    // As a real port is free again once its holder has gone (the host's
                    // exclusive open ends with it): a new pty at the same link, the sonde
                    // running on. What it sent meanwhile waited in the old pty and is lost.
                    let pty = open_pty()?;
                    self.link = Some(Link::publish(&self.link_path, &pty.slave_path)?);
                    drop(old_master);
                    tracing::info!(slave = %pty.slave_path.display(), "host closed the port; a fresh pty serves the link");
                    self.pty = Some(pty);
                }
                Outcome::Unplug(window) => {
                    self.report.unplugs += 1;
                    let away_s = (window.end_us - window.start_us) as f64 * 1e-6;
                    let wall_s = match self.time_scale {
                        TimeScale::Factor(x) => away_s / x,
                        TimeScale::Max => away_s,
                    };
                    tracing::warn!(away_s, link = %self.link_path.display(), "fault: tty unplugged");
                    tokio::select! {
                        _ = tokio::time::sleep(Duration::from_secs_f64(wall_s)) => {}
                        _ = shutdown.as_mut() => return Ok(()),
                    }
                    // The sonde ran on while unplugged; what it sent is lost.
                    // (The window is [start, end): what is due at `end` goes to the new pty.)
                    drop(self.sonde.advance(window.end_us.saturating_sub(1)));
                    let pty = open_pty()?;
                    self.link = Some(Link::publish(&self.link_path, &pty.slave_path)?);
                    tracing::warn!(slave = %pty.slave_path.display(), "fault: tty plugged back in");
                    self.pty = Some(pty);
                }
            }
        }
    }

    fn encode(&mut self, messages: &[Message], out: &mut Vec<u8>) {
        let start = out.len();
        for m in messages {
            encode_message(m, out);
        }
        self.corruptor.apply(&mut out[start..]);
    }

    /// Serves one pty until shutdown or until the unplug fault takes it away.
    async fn serve(
        &mut self,
        pty: Pty,
        mut shutdown: Pin<&mut impl Future<Output = ()>>,
    ) -> Result<Outcome, SimError> {
        let io_err =
            |what: &'static str| move |source: std::io::Error| SimError::Io { what, source };
        // The master is served (registered with the runtime) only once a host has opened the
        // slave: until then it reports hang-up, which tokio would keep reporting for good
        // (see [`super::host_watch`]). Until then the sonde runs on and its output waits in
        // `out` (paced modes discard beyond the backlog limit, as without a reader).
        let mut unserved_master = Some(pty.master);
        let mut master: Option<AsyncFd<File>> = None;
        let slave_path = pty.slave_path;
        let mut host_watch = pty.host_watch.serve()?;
        let mut decoder = Decoder::<Command>::new();
        let mut out: Vec<u8> = Vec::with_capacity(2 * MAX_MODE_CHUNK_BYTES);
        let mut written = 0usize;
        let mut messages: Vec<Message> = Vec::new();
        let mut read_buf = [0u8; 4096];
        // Factor mode: one pacer for the whole connection. Max mode: a 1× pacer only while the
        // sonde is silent (nothing on the line, so nothing to run ahead of).
        // Frames discarded since the backlog last had room (paced modes).
        let mut overrun_frames: u64 = 0;
        let mut pacer = match self.time_scale {
            TimeScale::Factor(x) => Some(Pacer::new(x, self.sonde.now_us())),
            TimeScale::Max => None,
        };
        loop {
            if let Some(w) = self.unplug.filter(|w| self.sonde.now_us() >= w.start_us) {
                self.unplug = None;
                // Take the link away first, then close both ends: a client that sees EOF/EIO
                // finds the path gone.
                self.link = None;
                drop(master);
                drop(unserved_master);
                tracing::debug!(slave = %slave_path.display(), "closing the pty");
                return Ok(Outcome::Unplug(w));
            }
            let mut wake: Option<Instant> = None;
            let mut behind = false;
            match self.time_scale {
                TimeScale::Factor(_) => {
                    let p = pacer.expect("pacer in factor mode");
                    let mut target = p.device_now_us().max(self.sonde.now_us());
                    if let Some(w) = self.unplug {
                        target = target.min(w.start_us.max(self.sonde.now_us()));
                    }
                    messages.clear();
                    // Bounded, so a sonde that cannot keep up (CPU-bound at a high rate and
                    // scale) lags behind wall time but still turns round to the reader.
                    behind =
                        !self.sonde.advance_bounded_into(target, PACED_CHUNK_EVENTS, &mut messages);
                    if out.len() - written > PACED_BACKLOG_LIMIT_BYTES {
                        let mut dropped = Vec::new();
                        self.encode(&messages, &mut dropped);
                        self.report.bytes_discarded += dropped.len() as u64;
                        overrun_frames += messages.len() as u64;
                    } else {
                        if overrun_frames > 0 && !messages.is_empty() {
                            // PROTOCOL.md §7 code 10: taken but not sent (seq shows how many).
                            let text = format!("sample overrun: {overrun_frames} frames not sent");
                            messages.insert(0, Message::Error { code: 10, text });
                            overrun_frames = 0;
                        }
                        let msgs = std::mem::take(&mut messages);
                        self.encode(&msgs, &mut out);
                        messages = msgs;
                    }
                    let next = self.sonde.next_event_us();
                    let next = match (next, self.unplug) {
                        (Some(a), Some(w)) => Some(a.min(w.start_us)),
                        (a, w) => a.or(w.map(|w| w.start_us)),
                    };
                    wake = next.map(|t| p.wall_at(t));
                }
                TimeScale::Max if written == out.len() => {
                    out.clear();
                    written = 0;
                    if let Some(end) = self.sonde.silent_until_us() {
                        let p = *pacer.get_or_insert_with(|| Pacer::new(1.0, self.sonde.now_us()));
                        let target = p.device_now_us().min(end).max(self.sonde.now_us());
                        // The sonde mutes what falls inside the silence; what is due at its end
                        // goes out.
                        messages.clear();
                        self.sonde.advance_into(target, &mut messages);
                        let msgs = std::mem::take(&mut messages);
                        self.encode(&msgs, &mut out);
                        messages = msgs;
                        if target >= end {
                            pacer = None;
                            continue;
                        }
                        wake = Some(p.wall_at(end));
                    } else {
                        pacer = None;
                        let mut events = 0;
                        while out.len() < MAX_MODE_CHUNK_BYTES && events < MAX_MODE_CHUNK_EVENTS {
                            events += 1;
                            let Some(mut t) = self.sonde.next_event_us() else { break };
                            if let Some(w) = self.unplug {
                                t = t.min(w.start_us.max(self.sonde.now_us()));
                            }
                            messages.clear();
                            self.sonde.advance_into(t, &mut messages);
                            let msgs = std::mem::take(&mut messages);
                            self.encode(&msgs, &mut out);
                            messages = msgs;
                            let unplug_due = self.unplug.is_some_and(|w| t >= w.start_us);
                            if unplug_due || self.sonde.silent_until_us().is_some() {
                                break;
                            }
                        }
                    }
                }
                TimeScale::Max => {}
            }
            let pending = written < out.len();
            // Work due but nothing to wait for (max mode with all frames dropped, a silence or the
            // unplug just reached; a paced sonde behind wall time): turn round at once. Yield
            // rather than loop, so the runtime's IO driver runs and readiness stays current.
            let spin = behind
                || (matches!(self.time_scale, TimeScale::Max)
                    && !pending
                    && pacer.is_none()
                    && (self.sonde.next_event_us().is_some()
                        || self.sonde.silent_until_us().is_some()));
            let sleep_until = wake.unwrap_or_else(|| Instant::now() + Duration::from_secs(3600));
            tokio::select! {
                biased;
                () = shutdown.as_mut() => {
                    return Ok(Outcome::Shutdown);
                }
                guard = async { master.as_ref().expect("served master").readable().await },
                    if master.is_some() =>
                {
                    let mut guard = guard.map_err(io_err("wait for the pty master"))?;
                    // Hang-up seen: nobody held the slave at that moment, even if a host has
                    // opened it again since (then reads give EAGAIN, and tokio would report
                    // the hang-up for good: serve a fresh pty, that host reopens the link).
                    let mut host_left = guard.ready().is_read_closed();
                    loop {
                        match guard.try_io(|f| f.get_ref().read(&mut read_buf)) {
                            Ok(Ok(0)) => break,
                            Ok(Ok(n)) => decoder.push(&read_buf[..n]),
                            Ok(Err(e)) if e.kind() == ErrorKind::Interrupted => continue,
                            // EIO: nobody holds the slave any more; the last host has gone
                            // (what it sent before is still handled below).
                            Ok(Err(e)) if e.raw_os_error() == Some(nix::libc::EIO) => {
                                host_left = true;
                                break;
                            }
                            Ok(Err(e)) => return Err(SimError::Io { what: "read the pty master", source: e }),
                            Err(_would_block) => break,
                        }
                    }
                    messages.clear();
                    // Paced modes: commands act at the device time of their arrival.
                    if let Some(p) = pacer {
                        let now = p.device_now_us().max(self.sonde.now_us());
                        let capped = match self.unplug {
                            Some(w) => now.min(w.start_us.max(self.sonde.now_us())),
                            None => now,
                        };
                        self.sonde.advance_into(capped, &mut messages);
                    }
                    while let Some(frame) = decoder.next_frame() {
                        if let Some((attitude, station)) = self.pose.take() {
                            tracing::info!(?attitude, station, "sonde moved to a new attitude");
                            self.sonde.set_attitude(attitude, station);
                        }
                        match frame {
                            Ok(command) => {
                                tracing::debug!(?command, device_time_us = self.sonde.now_us(), "command");
                                self.sonde.handle_into(&command, &mut messages);
                            }
                            Err(e) => {
                                self.report.bad_commands += 1;
                                tracing::debug!(error = %e, "undecodable command line");
                                messages.extend(self.sonde.bad_command(&e));
                            }
                        }
                    }
                    let msgs = std::mem::take(&mut messages);
                    self.encode(&msgs, &mut out);
                    messages = msgs;
                    if host_left {
                        drop(guard);
                        return Ok(Outcome::HostLeft(master.take().expect("served master")));
                    }
                }
                opened = host_watch.opened(), if master.is_none() => {
                    opened?;
                    let file = unserved_master.take().expect("an unserved master");
                    // SAFETY: the `File` owns the master fd and nothing replaces or closes it
                    // while the `AsyncFd` holds it (they are dropped together when we return).
                    let served = unsafe { AsyncFd::register(file) }
                        .map_err(|e| io_err("register the pty master")(e.into_parts().1))?;
                    tracing::debug!(slave = %slave_path.display(), "a host opened the pty");
                    master = Some(served);
                }
                guard = async { master.as_ref().expect("served master").writable().await },
                    if pending && master.is_some() =>
                {
                    let mut guard = guard.map_err(io_err("wait for the pty master"))?;
                    while written < out.len() {
                        match guard.try_io(|f| f.get_ref().write(&out[written..])) {
                            Ok(Ok(n)) => {
                                written += n;
                                self.report.bytes_written += n as u64;
                            }
                            Ok(Err(e)) if e.kind() == ErrorKind::Interrupted => continue,
                            Ok(Err(e)) => return Err(SimError::Io { what: "write the pty master", source: e }),
                            Err(_would_block) => break,
                        }
                    }
                    if written == out.len() {
                        out.clear();
                        written = 0;
                    }
                }
                () = tokio::time::sleep_until(sleep_until), if wake.is_some() => {}
                () = tokio::task::yield_now(), if spin => {}
            }
        }
    }
}
