//! The link to the sonde as a pure state machine: when to open the port, how to identify the
//! sonde (and refuse one whose protocol version this host does not speak), when an idle link is
//! probed with a status poll, and when the link counts as lost, with the reconnect backoff.
//!
//! No IO and no clock: host time comes in as a `Duration` since any fixed origin with every
//! call, and what the shell (`connection.rs`) must do leaves through [`LinkMonitor::poll`].

use std::collections::VecDeque;
use std::time::Duration;

use crate::protocol::codec::PROTOCOL_VERSION;
use crate::protocol::{Command, Identity, Message};

/// Protocol versions this host speaks (`docs/PROTOCOL.md` §6, §12): a sonde identifying with
/// any other is refused.
pub(crate) const SUPPORTED_PROTOCOL_VERSIONS: &[u16] = &[PROTOCOL_VERSION];

/// The timing the monitor runs by (from the `[serial]` settings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LinkTimes {
    /// Longest wait for the answer to `Identify` or `Status`.
    pub(crate) reply_timeout: Duration,
    /// Pause between status polls of an idle link.
    pub(crate) idle_probe_interval: Duration,
    /// First pause before reopening a lost port; doubles up to `reconnect_max`.
    pub(crate) reconnect_min: Duration,
    /// Longest pause before reopening.
    pub(crate) reconnect_max: Duration,
}

/// What the shell must do.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum LinkAction {
    /// Open the port, then call [`LinkMonitor::opened`] or [`LinkMonitor::open_failed`].
    Open,
    /// Write this command to the sonde.
    Send(Command),
    /// Close the port: the link is lost. `was_up`: it had been identified and usable.
    Lost { reason: String, was_up: bool },
    /// Close the port: the sonde identified itself but is not usable (its protocol version).
    Refused { reason: String },
    /// The sonde is identified and usable.
    Up(Identity),
    /// The sonde reset itself (an identity nobody asked for, `docs/PROTOCOL.md` §6): whatever
    /// was in progress is void. The port stays open and the sonde is identified again.
    Reset(Identity),
}

/// Where the link is, for status reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LinkPhase {
    /// No port; reopened at the retry time.
    Down,
    /// Port open, identification under way.
    Identifying,
    /// Identified and usable.
    Up,
}

/// The idle-link probe, while up.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Probe {
    /// A status poll is due at this time.
    Due(Duration),
    /// A status poll was sent; its answer is due by this time.
    Waiting(Duration),
    /// A survey is running: its own silence timeout watches the link, and its status polls
    /// must not be mistaken for the probe's.
    Paused,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Down {
        retry_at: Duration,
    },
    /// `Identify` sent; once an identity has come, `Status` sent. Up on the status reply: the
    /// sonde answers in order, so every identity before it (an unsolicited power-up one and
    /// the answer to ours) is in by then, and none after it is an answer to us.
    Identifying {
        deadline: Duration,
        identity: Option<Identity>,
    },
    Up {
        identity: Identity,
        probe: Probe,
    },
}

/// The link's state machine. Feed it host time and the sonde's frames, drain [`LinkAction`]s,
/// wake it at [`poll_timeout`](Self::poll_timeout).
#[derive(Debug, Clone)]
pub(crate) struct LinkMonitor {
    times: LinkTimes,
    state: State,
    backoff: Duration,
    /// Host time the link last became usable or stopped being so.
    since: Duration,
    /// Why the link is not up (the last loss or refusal); `None` while up or before the first.
    reason: Option<String>,
    actions: VecDeque<LinkAction>,
}

impl LinkMonitor {
    /// Down, due to open at `at`.
    pub(crate) fn new(times: LinkTimes, at: Duration) -> Self {
        Self {
            times,
            state: State::Down { retry_at: at },
            backoff: times.reconnect_min,
            since: at,
            reason: None,
            actions: VecDeque::new(),
        }
    }

    /// New timing (a reloaded configuration); the running timers keep their times.
    pub(crate) fn set_times(&mut self, times: LinkTimes) {
        self.times = times;
        self.backoff = self.backoff.clamp(times.reconnect_min, times.reconnect_max);
    }

    /// The next action, if any.
    #[must_use]
    pub(crate) fn poll(&mut self) -> Option<LinkAction> {
        self.actions.pop_front()
    }

    /// Where the link is.
    pub(crate) fn phase(&self) -> LinkPhase {
        match self.state {
            State::Down { .. } => LinkPhase::Down,
            State::Identifying { .. } => LinkPhase::Identifying,
            State::Up { .. } => LinkPhase::Up,
        }
    }

    /// Identified and usable.
    pub(crate) fn is_up(&self) -> bool {
        self.phase() == LinkPhase::Up
    }

    /// Up with no status poll in flight: a survey may start (a probe's late status report
    /// would otherwise reach the survey as a lock report).
    pub(crate) fn ready_for_survey(&self) -> bool {
        matches!(self.state, State::Up { probe: Probe::Due(_) | Probe::Paused, .. })
    }

    /// The identity of the sonde, while up.
    pub(crate) fn identity(&self) -> Option<&Identity> {
        match &self.state {
            State::Up { identity, .. } => Some(identity),
            _ => None,
        }
    }

    /// Host time the link last became usable or stopped being so.
    pub(crate) fn since(&self) -> Duration {
        self.since
    }

    /// Why the link is not up, if it was lost or refused.
    pub(crate) fn reason(&self) -> Option<&str> {
        self.reason.as_deref()
    }

    /// When the monitor wants a [`tick`](Self::tick).
    #[must_use]
    pub(crate) fn poll_timeout(&self) -> Option<Duration> {
        match &self.state {
            State::Down { retry_at } => Some(*retry_at),
            State::Identifying { deadline, .. } => Some(*deadline),
            State::Up { probe: Probe::Due(t) | Probe::Waiting(t), .. } => Some(*t),
            State::Up { probe: Probe::Paused, .. } => None,
        }
    }

    /// Time passed: open when due, lose the link on a missing answer, send a due probe.
    pub(crate) fn tick(&mut self, at: Duration) {
        let reply_s = self.times.reply_timeout.as_secs_f64();
        match &mut self.state {
            State::Down { retry_at } if at >= *retry_at => {
                // Nothing is due until the shell reports how the open went.
                *retry_at = Duration::MAX;
                self.actions.push_back(LinkAction::Open);
            }
            State::Identifying { deadline, identity } if at >= *deadline => {
                let what = if identity.is_some() { "status request" } else { "identify" };
                let reason = format!("the sonde did not answer {what} within {reply_s:.1} s");
                self.lost(at, &reason);
            }
            State::Up { probe: Probe::Waiting(deadline), .. } if at >= *deadline => {
                let reason =
                    format!("the idle sonde did not answer a status poll within {reply_s:.1} s");
                self.lost(at, &reason);
            }
            State::Up { probe: probe @ Probe::Due(_), .. } => {
                if let Probe::Due(due) = *probe
                    && at >= due
                {
                    *probe = Probe::Waiting(at + self.times.reply_timeout);
                    self.actions.push_back(LinkAction::Send(Command::Status));
                }
            }
            _ => {}
        }
    }

    /// The port opened at `at`: identify the sonde.
    pub(crate) fn opened(&mut self, at: Duration) {
        self.identify(at);
    }

    /// The port did not open (the shell logs why): try again after the backoff.
    pub(crate) fn open_failed(&mut self, at: Duration, reason: &str) {
        self.reason = Some(reason.to_owned());
        self.schedule_reopen(at);
    }

    /// The link is gone (EOF, a failed read or write, a survey that heard nothing): close the
    /// port, reopen after the backoff. Ignored while already down.
    pub(crate) fn lost(&mut self, at: Duration, reason: &str) {
        let was_up = match self.state {
            State::Down { .. } => return,
            State::Identifying { .. } => false,
            State::Up { .. } => true,
        };
        if was_up {
            self.since = at;
        }
        self.reason = Some(reason.to_owned());
        self.actions.push_back(LinkAction::Lost { reason: reason.to_owned(), was_up });
        self.schedule_reopen(at);
    }

    /// Drops the port and reopens it at once with the backoff reset (new serial settings).
    pub(crate) fn restart(&mut self, at: Duration) {
        if self.is_up() {
            self.since = at;
        }
        self.reason = Some("configuration reloaded: reopening the port".into());
        self.backoff = self.times.reconnect_min;
        self.state = State::Down { retry_at: at };
    }

    /// Whether a survey is running (the probe pauses while one does, and the next poll is
    /// one interval after it ended).
    pub(crate) fn set_surveying(&mut self, surveying: bool, at: Duration) {
        let interval = self.times.idle_probe_interval;
        if let State::Up { probe, .. } = &mut self.state {
            match (*probe, surveying) {
                (Probe::Paused, false) => *probe = Probe::Due(at + interval),
                // A survey starts only with no poll in flight (`ready_for_survey`).
                (Probe::Due(_), true) => *probe = Probe::Paused,
                _ => {}
            }
        }
    }

    /// A frame from the sonde.
    pub(crate) fn on_message(&mut self, message: &Message, at: Duration) {
        let interval = self.times.idle_probe_interval;
        match (&mut self.state, message) {
            (State::Identifying { identity, .. }, Message::Identity(reported)) => {
                if !SUPPORTED_PROTOCOL_VERSIONS.contains(&reported.protocol_version) {
                    let reason = format!(
                        "sonde {} (serial {}, firmware {}) speaks protocol version {}; this \
                         daemon speaks version {}: not surveyed",
                        reported.model,
                        reported.serial,
                        reported.firmware,
                        reported.protocol_version,
                        supported_list()
                    );
                    self.reason = Some(reason.clone());
                    self.actions.push_back(LinkAction::Refused { reason });
                    self.schedule_reopen(at);
                    return;
                }
                if identity.replace(reported.clone()).is_none() {
                    self.actions.push_back(LinkAction::Send(Command::Status));
                }
            }
            (State::Identifying { identity: identity @ Some(_), .. }, Message::Status(_)) => {
                let identity = identity.take().expect("matched Some");
                self.actions.push_back(LinkAction::Up(identity.clone()));
                self.backoff = self.times.reconnect_min;
                self.since = at;
                self.reason = None;
                self.state = State::Up { identity, probe: Probe::Due(at + interval) };
            }
            (State::Up { .. }, Message::Identity(reported)) => {
                self.since = at;
                self.reason = Some(format!(
                    "the sonde reset (it identified itself unasked: serial {}, firmware {})",
                    reported.serial, reported.firmware
                ));
                self.actions.push_back(LinkAction::Reset(reported.clone()));
                self.identify(at);
            }
            (State::Up { probe: probe @ Probe::Waiting(_), .. }, Message::Status(_)) => {
                *probe = Probe::Due(at + interval);
            }
            _ => {}
        }
    }

    fn identify(&mut self, at: Duration) {
        self.state = State::Identifying { deadline: at + self.times.reply_timeout, identity: None };
        self.actions.push_back(LinkAction::Send(Command::Identify));
    }

    fn schedule_reopen(&mut self, at: Duration) {
        self.state = State::Down { retry_at: at + self.backoff };
        self.backoff = (self.backoff * 2).min(self.times.reconnect_max);
    }

    /// The pause after the next failed reopen.
    #[cfg(test)]
    pub(crate) fn backoff(&self) -> Duration {
        self.backoff
    }

    /// While down, how long from `at` until the port is reopened.
    pub(crate) fn retry_in(&self, at: Duration) -> Option<Duration> {
        match self.state {
            State::Down { retry_at } => Some(retry_at.saturating_sub(at)),
            _ => None,
        }
    }
}

fn supported_list() -> String {
    let names: Vec<String> = SUPPORTED_PROTOCOL_VERSIONS.iter().map(u16::to_string).collect();
    names.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{DeviceStatus, MotorState};

    const S: Duration = Duration::from_secs(1);

    fn times() -> LinkTimes {
        LinkTimes {
            reply_timeout: 2 * S,
            idle_probe_interval: 10 * S,
            reconnect_min: S / 2,
            reconnect_max: 4 * S,
        }
    }

    fn identity(version: u16, firmware: &str) -> Message {
        Message::Identity(Identity {
            model: "NF-1".into(),
            serial: "0042".into(),
            firmware: firmware.into(),
            protocol_version: version,
        })
    }

    fn status() -> Message {
        Message::Status(DeviceStatus {
            device_time_us: 1,
            stream_rate_hz: 0,
            temperature_c: 20.0,
            motor: MotorState::Locked { position: 0, angle_rad: 0.0 },
        })
    }

    fn drain(m: &mut LinkMonitor) -> Vec<LinkAction> {
        std::iter::from_fn(|| m.poll()).collect()
    }

    /// Opened and identified at `at`: up.
    fn up_at(at: Duration) -> LinkMonitor {
        let mut m = LinkMonitor::new(times(), at);
        m.tick(at);
        assert_eq!(drain(&mut m), [LinkAction::Open]);
        m.opened(at);
        assert_eq!(drain(&mut m), [LinkAction::Send(Command::Identify)]);
        m.on_message(&identity(1, "1.0"), at);
        assert_eq!(drain(&mut m), [LinkAction::Send(Command::Status)]);
        m.on_message(&status(), at);
        assert!(matches!(&drain(&mut m)[..], [LinkAction::Up(_)]));
        assert!(m.is_up() && m.ready_for_survey());
        m
    }

    #[test]
    fn a_power_up_identity_and_the_answer_to_ours_are_one_identification() {
        let mut m = LinkMonitor::new(times(), Duration::ZERO);
        m.tick(Duration::ZERO);
        m.opened(Duration::ZERO);
        let _ = drain(&mut m);
        // The power-up report, then the answer to our Identify, then the status reply.
        m.on_message(&identity(1, "1.0"), S);
        m.on_message(&identity(1, "1.1"), S);
        assert_eq!(drain(&mut m), [LinkAction::Send(Command::Status)], "one status request");
        m.on_message(&status(), S);
        let actions = drain(&mut m);
        let [LinkAction::Up(id)] = &actions[..] else { panic!("{actions:?}") };
        assert_eq!(id.firmware, "1.1", "the newest identity counts");
        // A status report after it is no reset.
        m.on_message(&status(), 2 * S);
        assert!(drain(&mut m).is_empty());
        assert!(m.is_up());
    }

    #[test]
    fn an_unsupported_protocol_version_is_refused_and_retried_with_backoff() {
        for version in [0, 2, 65535] {
            let mut m = LinkMonitor::new(times(), Duration::ZERO);
            m.tick(Duration::ZERO);
            m.opened(Duration::ZERO);
            let _ = drain(&mut m);
            m.on_message(&identity(version, "9.0"), S);
            let actions = drain(&mut m);
            let [LinkAction::Refused { reason }] = &actions[..] else { panic!("{actions:?}") };
            assert!(reason.contains(&format!("protocol version {version}")), "{reason}");
            assert!(reason.contains("speaks version 1"), "{reason}");
            assert_eq!(m.phase(), LinkPhase::Down);
            assert_eq!(m.reason(), Some(reason.as_str()));
            // Reopened after the backoff (a swapped sonde is picked up), never surveyed.
            assert_eq!(m.poll_timeout(), Some(S + S / 2));
            m.on_message(&status(), S);
            assert!(!m.is_up() && drain(&mut m).is_empty());
        }
    }

    #[test]
    fn an_idle_link_is_polled_and_lost_when_the_poll_goes_unanswered() {
        let mut m = up_at(Duration::ZERO);
        assert_eq!(m.poll_timeout(), Some(10 * S));
        m.tick(10 * S - Duration::from_millis(1));
        assert!(drain(&mut m).is_empty(), "not before the interval");
        m.tick(10 * S);
        assert_eq!(drain(&mut m), [LinkAction::Send(Command::Status)]);
        assert!(!m.ready_for_survey(), "no survey while a poll is in flight");
        // Answered: the next poll one interval later.
        m.on_message(&status(), 11 * S);
        assert_eq!(m.poll_timeout(), Some(21 * S));
        m.tick(21 * S);
        assert_eq!(drain(&mut m), [LinkAction::Send(Command::Status)]);
        // Samples are no answer: a sonde deaf to commands is lost.
        m.on_message(&Message::Ack(crate::protocol::CommandKind::Stream), 22 * S);
        m.tick(23 * S - Duration::from_millis(1));
        assert!(drain(&mut m).is_empty());
        m.tick(23 * S);
        let actions = drain(&mut m);
        let [LinkAction::Lost { reason, was_up: true }] = &actions[..] else {
            panic!("{actions:?}")
        };
        assert!(reason.contains("did not answer a status poll within 2.0 s"), "{reason}");
        assert_eq!((m.phase(), m.since(), m.reason()), (LinkPhase::Down, 23 * S, Some(&**reason)));
        assert_eq!(m.poll_timeout(), Some(23 * S + S / 2));
    }

    #[test]
    fn no_probe_while_surveying_and_the_next_one_an_interval_after() {
        let mut m = up_at(Duration::ZERO);
        m.set_surveying(true, S);
        assert_eq!(m.poll_timeout(), None);
        m.tick(100 * S);
        // The survey's own status poll and its answer leave the monitor alone.
        m.on_message(&status(), 100 * S);
        assert!(drain(&mut m).is_empty());
        m.set_surveying(false, 200 * S);
        assert_eq!(m.poll_timeout(), Some(210 * S));
    }

    #[test]
    fn an_unasked_identity_while_up_is_a_reset_and_the_sonde_is_identified_again() {
        let mut m = up_at(Duration::ZERO);
        m.on_message(&identity(1, "2.0"), 5 * S);
        let actions = drain(&mut m);
        assert!(
            matches!(&actions[..], [LinkAction::Reset(id), LinkAction::Send(Command::Identify)]
                if id.firmware == "2.0"),
            "{actions:?}"
        );
        assert_eq!(m.phase(), LinkPhase::Identifying);
        assert!(m.reason().unwrap().contains("reset"));
        m.on_message(&identity(1, "2.0"), 5 * S);
        m.on_message(&status(), 5 * S);
        let actions = drain(&mut m);
        assert!(matches!(&actions[..], [LinkAction::Send(Command::Status), LinkAction::Up(id)]
            if id.firmware == "2.0"));
        assert_eq!(m.identity().unwrap().firmware, "2.0");
    }

    #[test]
    fn backoff_doubles_to_its_bound_and_resets_once_up() {
        let mut m = LinkMonitor::new(times(), Duration::ZERO);
        let mut at = Duration::ZERO;
        let mut waits = Vec::new();
        for _ in 0..5 {
            m.tick(at);
            assert_eq!(drain(&mut m), [LinkAction::Open]);
            m.open_failed(at, "no such file");
            let next = m.poll_timeout().unwrap();
            waits.push((next - at).as_secs_f64());
            at = next;
        }
        assert_eq!(waits, [0.5, 1.0, 2.0, 4.0, 4.0]);
        assert_eq!(m.reason(), Some("no such file"));
        // Identify unanswered: lost, not up.
        m.tick(at);
        m.opened(at);
        let _ = drain(&mut m);
        m.tick(at + 2 * S);
        let actions = drain(&mut m);
        assert!(
            matches!(&actions[..], [LinkAction::Lost { was_up: false, reason }]
                if reason.contains("did not answer identify")),
            "{actions:?}"
        );
        let at = m.poll_timeout().unwrap();
        m.tick(at);
        m.opened(at);
        m.on_message(&identity(1, "1.0"), at);
        m.on_message(&status(), at);
        let _ = drain(&mut m);
        assert!(m.is_up());
        assert_eq!(m.backoff(), S / 2);
    }
}
