//! Notices that a host has opened the pty slave, so the simulator knows when to serve the
//! master; when the last holder then closes it, a fresh pty is served at the same link, as a
//! real port is free again once the process holding it goes away.
//!
//! A host (the daemon, through `serialport`) opens the port with `TIOCEXCL` and clears it with
//! `TIOCNXCL` when it closes cleanly. A host that is killed (a watchdog `SIGABRT`, `SIGKILL`)
//! never clears it. On a USB adapter that does not matter: the kernel frees the tty at its last
//! close, and the flag with it. A pty's slave tty lives as long as its master, so the flag
//! outlives the host and every later non-root open fails with EBUSY ("Device or resource
//! busy"); only a new pty pair is free of it.
//!
//! So the simulator does not hold the slave itself: when nobody holds it the master reports
//! hang-up (reads give EIO), which is the kernel's exact "last holder gone". A fresh pty is in
//! that state too, before any host came, and tokio keeps a hang-up readiness for good once it
//! has seen one, so the master is registered with the runtime only once a host has opened the
//! slave: an inotify watch on the slave's device node says when (`IN_OPEN`; inotify merges
//! identical events queued back to back, harmless here, one open is all it needs to know).

use std::os::fd::{AsFd, AsRawFd, RawFd};
use std::path::Path;

use nix::sys::inotify::{AddWatchFlags, InitFlags, Inotify};
use tokio::io::unix::AsyncFd;

use super::SimError;

/// An inotify instance as a raw fd for tokio's `AsyncFd`.
#[derive(Debug)]
struct Watch(Inotify);

impl AsRawFd for Watch {
    fn as_raw_fd(&self) -> RawFd {
        self.0.as_fd().as_raw_fd()
    }
}

/// A watch on one pty slave's opens, not yet served (needs no runtime, so
/// [`super::Simulator::start`] can create it before the link is published).
#[derive(Debug)]
pub(crate) struct HostWatch(Inotify);

/// A [`HostWatch`] registered with the runtime.
#[derive(Debug)]
pub(crate) struct ServedHostWatch {
    watch: AsyncFd<Watch>,
}

impl HostWatch {
    /// Watches `slave_path`; must be created before the slave is published, so no host's open
    /// is missed.
    pub(crate) fn new(slave_path: &Path) -> Result<Self, SimError> {
        let fail = |what: &str, e: nix::Error| {
            SimError::Pty(format!("{what} {}: {e}", slave_path.display()))
        };
        let inotify = Inotify::init(InitFlags::IN_NONBLOCK | InitFlags::IN_CLOEXEC)
            .map_err(|e| fail("inotify for", e))?;
        inotify.add_watch(slave_path, AddWatchFlags::IN_OPEN).map_err(|e| fail("watch", e))?;
        Ok(Self(inotify))
    }

    /// Registers the watch with the current tokio runtime.
    pub(crate) fn serve(self) -> Result<ServedHostWatch, SimError> {
        // SAFETY: `Watch` owns the inotify fd and nothing closes or replaces it while the
        // `AsyncFd` holds it (they are dropped together).
        let watch = unsafe {
            AsyncFd::register_with_interest(Watch(self.0), tokio::io::Interest::READABLE)
        }
        .map_err(|e| SimError::Io {
            what: "register the inotify watch",
            source: e.into_parts().1,
        })?;
        Ok(ServedHostWatch { watch })
    }
}

impl ServedHostWatch {
    /// Waits until a host has opened the slave (at once if one did since the watch was added).
    pub(crate) async fn opened(&mut self) -> Result<(), SimError> {
        loop {
            let mut guard = self
                .watch
                .readable()
                .await
                .map_err(|e| SimError::Io { what: "wait for the inotify watch", source: e })?;
            match guard.try_io(|w| w.get_ref().0.read_events().map_err(Into::into)) {
                Ok(Ok(events)) => {
                    if events.iter().any(|e| e.mask.contains(AddWatchFlags::IN_OPEN)) {
                        return Ok(());
                    }
                }
                Ok(Err(e)) => {
                    return Err(SimError::Io { what: "read the inotify watch", source: e });
                }
                Err(_would_block) => {}
            }
        }
    }
}
