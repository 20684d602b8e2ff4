//! The daemon's own decisions as a pure state machine: what is queued and refused, when the next
//! job starts, when a reloaded configuration takes effect, when the interval trigger fires or is
//! skipped, what a cancel or a shutdown does to the queued jobs and their clients, and when
//! `--once` is over.
//!
//! The shape is quinn-proto's: [`Core::handle`] takes an [`Event`], [`Core::handle_timeout`] the
//! time, and what the loop must do leaves through [`Core::poll`] as an [`Effect`];
//! [`Core::poll_timeout`] says when the core wants the time. No IO and no clock: host time
//! (since any fixed origin) and the wall-clock time that stamps survey ids come in as [`Now`].
//! The clients' reply channels are a type parameter `W`, so the loop hands in its channels and
//! the tests plain values. The survey itself (`attempts::Survey`) and the link
//! (`link_monitor::LinkMonitor`) are pure cores of their own, driven by the loop beside this one.

use std::collections::VecDeque;
use std::time::Duration;

use time::OffsetDateTime;
use tracing::{debug, info, warn};

use super::hole_run::RunRefusal;
use super::jobs::{Job, JobQueue, SurveyIds, Trigger};
use super::settings::{Settings, TriggerSettings};
use crate::control::{
    ErrorCode, Event as Published, Reply, ReplyBody, StaticRequest, SurveyRequest,
};
use crate::journal::{Record, StationRun, Status};

/// Surveys that may wait in the queue behind the running one; more are refused.
pub const MAX_QUEUED_SURVEYS: usize = 16;

/// Why a survey gets no id: the reservation beside the journal could not be written.
const NO_ID: &str = "no survey id is reserved: the survey id reservation beside the journal \
    (`<journal>.ids.json`) cannot be written (see the log); free space on its filesystem";

/// The interval when none is set (the trigger is then off and never due).
const NO_INTERVAL: Duration = Duration::from_secs(3600);

/// The time of an event: host time since the loop's origin, and the wall clock for survey ids.
#[derive(Debug, Clone, Copy)]
pub(super) struct Now {
    /// Host time since the loop's origin (monotonic).
    pub(super) at: Duration,
    /// The wall clock (only stamps survey ids).
    pub(super) utc: OffsetDateTime,
}

/// What happened, for the core to decide on.
pub(super) enum Event<W> {
    /// SIGUSR1.
    SurveySignal,
    /// A control `survey` request; `station` is its place in the open run as the hole book
    /// checked it (against [`Core::station_depths`]), or why it is refused.
    Survey { request: SurveyRequest, station: Result<Option<StationRun>, RunRefusal>, reply: W },
    /// A control `record_static` request.
    RecordStatic { request: StaticRequest, reply: W },
    /// A control `cancel`: the running survey and every queued one.
    Cancel { reply: W },
    /// The loop's turn between wakes: `link_ready` (identified, no status poll in flight) and
    /// `awaiting_link` (the running survey lost its attempt to the link and waits for it).
    Turn { link_ready: bool, awaiting_link: bool },
    /// The job just started could not run after all (its clients are told `code` and `why`).
    StartRefused { code: ErrorCode, why: String },
    /// The running job ended with `status`; `record` is its latest attempt's record (the
    /// `survey --wait` answer); `not_journaled`: why its records are not all on disk, if not
    /// (then it is not accepted, whatever its status).
    SurveyEnded { status: Status, record: Option<Box<Record>>, not_journaled: Option<String> },
    /// The link went down (lost or refused).
    LinkDown,
    /// The daemon is stopping.
    Shutdown,
}

/// What the loop must do.
#[derive(Debug)]
pub(super) enum Effect<W> {
    /// Start surveying this job (the core counts it running from now).
    Start(Job),
    /// The running survey, which waited for the link, tries again.
    Resume,
    /// Put these reloaded settings in force (journal, link, survey); the core has taken its
    /// triggers already.
    Apply(Box<Settings>),
    /// Abort the running survey for this reason.
    Abort(String),
    /// Carry the running survey's outputs out now (after an abort).
    Flush,
    /// Tell the watchers.
    Publish(Published),
    /// Answer a client.
    Reply { to: W, reply: Reply },
}

/// The job being surveyed, as the core sees it.
struct RunningJob<W> {
    id: String,
    depth_m: Option<f64>,
    station: Option<StationRun>,
    waiters: Vec<W>,
}

/// The daemon's decisions: the queue, the triggers, a reload waiting for the survey, `--once`.
pub(super) struct Core<W> {
    queue: JobQueue<W>,
    running: Option<RunningJob<W>>,
    triggers: TriggerSettings,
    /// When the interval trigger fires next, host time.
    next_interval: Option<Duration>,
    /// A reloaded configuration waiting for the survey in progress to end.
    pending: Option<Settings>,
    once: bool,
    once_result: Option<Status>,
    stopping: bool,
    effects: VecDeque<Effect<W>>,
}

impl<W> Core<W> {
    /// At `now`, with the first job queued (`--once`, or `trigger.at_start`) and the first
    /// interval trigger one interval later; survey ids count on as `ids` says (the journal's,
    /// as the loop reserved them).
    pub(super) fn new(now: Now, once: bool, triggers: TriggerSettings, ids: SurveyIds) -> Self {
        let mut core = Self {
            queue: JobQueue::new(ids),
            running: None,
            triggers,
            next_interval: triggers.interval.map(|every| now.at + every),
            pending: None,
            once,
            once_result: None,
            stopping: false,
            effects: VecDeque::new(),
        };
        if once {
            if core.queue_triggered(Trigger::Once, now).is_none() {
                // Nothing will run: `--once` is over.
                core.once_result = Some(Status::Aborted);
            }
        } else if triggers.at_start {
            core.queue_triggered(Trigger::Start, now);
        }
        core
    }

    /// The counter to reserve survey ids through now, if the reservation runs low (the loop
    /// reserves it durably, then calls [`Core::ids_reserved`]).
    pub(super) fn ids_wanted(&self) -> Option<u64> {
        self.queue.ids_wanted()
    }

    /// The highest survey counter handed out.
    pub(super) fn last_serial(&self) -> u64 {
        self.queue.last_serial()
    }

    /// Survey counters up to `through` are durably reserved.
    pub(super) fn ids_reserved(&mut self, through: u64) {
        self.queue.ids_reserved(through);
    }

    /// The loop switched to another journal whose ids run up to `last` (a reload).
    pub(super) fn ids_of_another_journal(&mut self, last: u64) {
        self.queue.ids_of_another_journal(last);
    }

    /// Queues a survey of a trigger (not a client's); its id, `None` when no id is reserved.
    fn queue_triggered(&mut self, trigger: Trigger, now: Now) -> Option<String> {
        let id = self.queue.push(SurveyRequest::default(), trigger, None, now.utc);
        if id.is_none() {
            warn!(trigger = trigger.as_str(), "survey not queued: {NO_ID}");
        }
        id
    }

    /// What the loop must do next, if anything.
    pub(super) fn poll(&mut self) -> Option<Effect<W>> {
        self.effects.pop_front()
    }

    /// When the core wants [`Core::handle_timeout`] (the interval trigger).
    pub(super) fn poll_timeout(&self) -> Option<Duration> {
        self.next_interval
    }

    /// The interval trigger: a survey when it is due and nothing runs or waits, else skipped.
    pub(super) fn handle_timeout(&mut self, now: Now) {
        let every = self.triggers.interval.unwrap_or(NO_INTERVAL);
        match self.next_interval {
            Some(t) if now.at >= t => self.next_interval = Some(now.at + every),
            _ => return,
        }
        if self.queue.is_empty() && self.running.is_none() {
            info!(interval_s = every.as_secs_f64(), "interval trigger: survey");
            self.queue_triggered(Trigger::Interval, now);
        } else {
            debug!("interval trigger skipped: a survey is running or queued");
        }
    }

    /// Decides on `event`.
    pub(super) fn handle(&mut self, now: Now, event: Event<W>) {
        match event {
            Event::SurveySignal if self.triggers.on_sigusr1 => {
                info!("SIGUSR1: survey requested");
                self.queue_triggered(Trigger::Sigusr1, now);
            }
            Event::SurveySignal => info!("SIGUSR1 ignored (trigger.on_sigusr1 = false)"),
            Event::Survey { reply, .. } if self.queue.len() >= MAX_QUEUED_SURVEYS => {
                // Many clients are welcome, an unbounded backlog is not: a script stuck in a
                // loop must not queue a week of surveys or grow the daemon without limit.
                warn!(queued = self.queue.len(), "survey refused: the queue is full");
                let text = format!(
                    "survey queue full: {} surveys are already queued; wait for them or `cancel`",
                    self.queue.len()
                );
                self.reply(reply, Reply::error(ErrorCode::QueueFull, text));
            }
            Event::Survey { station: Err(refusal), reply, .. } => {
                warn!("station refused: {refusal}");
                self.reply(reply, Reply::error(refusal.code(), refusal.to_string()));
            }
            Event::Survey { request, station: Ok(station), reply } => {
                let wait = request.wait;
                let ahead = self.ahead();
                let Some(id) = self.queue.push(request, Trigger::Control, station, now.utc) else {
                    warn!("survey refused: {NO_ID}");
                    let text = format!("survey refused: {NO_ID}");
                    return self.reply(reply, Reply::error(ErrorCode::JournalWrite, text));
                };
                info!(survey_id = %id, ahead, "survey requested over the control socket");
                self.answer_queued(wait, reply, id, ahead);
            }
            Event::RecordStatic { reply, .. } if self.queue.len() >= MAX_QUEUED_SURVEYS => {
                let text = format!("queue full: {} surveys are already queued", self.queue.len());
                self.reply(reply, Reply::error(ErrorCode::QueueFull, text));
            }
            Event::RecordStatic { request, reply } => {
                let wait = request.wait;
                let ahead = self.ahead();
                let (position, duration_s) = (request.position, request.duration_s);
                let Some(id) = self.queue.push_static(request, now.utc) else {
                    warn!("static recording refused: {NO_ID}");
                    let text = format!("static recording refused: {NO_ID}");
                    return self.reply(reply, Reply::error(ErrorCode::JournalWrite, text));
                };
                info!(survey_id = %id, ahead, position, duration_s, "static recording requested");
                self.answer_queued(wait, reply, id, ahead);
            }
            Event::Cancel { reply } => {
                let mut ids = Vec::new();
                if let Some(running) = &self.running {
                    ids.push(running.id.clone());
                    self.effects.push_back(Effect::Abort("cancelled by the operator".into()));
                }
                ids.extend(self.drop_queued(ErrorCode::Cancelled, |id| {
                    format!("survey {id} cancelled before it started")
                }));
                info!(survey_ids = ?ids, "cancel requested");
                self.reply(reply, Reply::Ok(ReplyBody::Cancelled { survey_ids: ids }));
                self.effects.push_back(Effect::Flush);
            }
            Event::Turn { link_ready, awaiting_link } => self.turn(now, link_ready, awaiting_link),
            Event::StartRefused { code, why } => {
                if let Some(running) = self.running.take() {
                    // A live `survey --wait` follows the events: it must see the end.
                    self.effects.push_back(Effect::Publish(Published::SurveyEnded {
                        survey_id: running.id.clone(),
                        status: Status::Aborted,
                        attempts: 0,
                        error: Some(why.clone()),
                        journaled: true,
                    }));
                    for waiter in running.waiters {
                        self.reply(waiter, Reply::error(code, why.clone()));
                    }
                }
            }
            Event::SurveyEnded { status, record, not_journaled } => {
                let Some(running) = self.running.take() else { return };
                for waiter in running.waiters {
                    let reply = match &not_journaled {
                        None => Reply::Ok(ReplyBody::Survey {
                            survey_id: running.id.clone(),
                            record: record.clone(),
                        }),
                        // Never "accepted" for a record that is not durable.
                        Some(why) => Reply::error(
                            ErrorCode::NotJournaled,
                            format!(
                                "survey {} ended {status} but is not journaled, so not accepted: \
                                 {why}; the daemon keeps its record and writes it when the \
                                 journal can take it (`ctl status`: journal.pending_records)",
                                running.id
                            ),
                        ),
                    };
                    self.reply(waiter, reply);
                }
                if self.once && self.once_result.is_none() {
                    self.once_result = Some(status);
                }
            }
            Event::LinkDown => {
                // `--once` with nothing running (not yet started, or its survey already ended
                // by the loss): nothing will come of waiting.
                if self.once && self.once_result.is_none() && self.running.is_none() {
                    self.once_result = Some(Status::Aborted);
                }
            }
            Event::Shutdown => {
                self.stopping = true;
                if self.running.is_some() {
                    self.effects.push_back(Effect::Abort("daemon shutting down".into()));
                }
                self.effects.push_back(Effect::Flush);
                self.drop_queued(ErrorCode::ShuttingDown, |id| {
                    format!("daemon shutting down: survey {id} not started")
                });
            }
        }
    }

    /// A reloaded configuration: in force at once when no survey runs, else when it ends.
    /// Returns whether it was deferred.
    pub(super) fn reload(&mut self, now: Now, settings: Settings) -> bool {
        let deferred = self.running.is_some();
        if deferred {
            info!("the new configuration takes effect after the survey in progress");
            self.pending = Some(settings);
        } else {
            self.apply(now, settings);
        }
        deferred
    }

    /// `--once` is over: the status of its survey (or `Aborted`, lost before one ran).
    pub(super) fn once_over(&self) -> Option<Status> {
        if self.once { self.once_result } else { None }
    }

    /// `--once` is ending before its survey started (the link lost or refused, the port not
    /// opened, a stop): its job, taken out of the queue so the loop journals it as never
    /// started. `None` otherwise.
    pub(super) fn take_unstarted_once(&mut self) -> Option<Job> {
        if !self.once || self.running.is_some() {
            return None;
        }
        self.queue.pop_front().map(|queued| queued.job)
    }

    /// Whether this is a `--once` run.
    pub(super) fn is_once(&self) -> bool {
        self.once
    }

    /// Whether the daemon is stopping (nothing starts, the port is not reopened).
    pub(super) fn is_stopping(&self) -> bool {
        self.stopping
    }

    /// Jobs waiting behind the running one.
    pub(super) fn queued(&self) -> usize {
        self.queue.len()
    }

    /// Depths of the stations of run `run_id` of hole `hole_id` queued or running (they count
    /// as taken).
    pub(super) fn station_depths(&self, hole_id: &str, run_id: &str) -> Vec<f64> {
        let ours = |station: Option<&StationRun>| {
            station.is_some_and(|s| s.hole_id == hole_id && s.run_id == run_id)
        };
        let running = self.running.iter().filter(|r| ours(r.station.as_ref())).map(|r| r.depth_m);
        let queued = self.queue.iter().filter(|j| ours(j.station.as_ref())).map(|j| j.depth_m);
        running.chain(queued).flatten().collect()
    }

    fn ahead(&self) -> usize {
        self.queue.len() + usize::from(self.running.is_some())
    }

    fn reply(&mut self, to: W, reply: Reply) {
        self.effects.push_back(Effect::Reply { to, reply });
    }

    /// A job just queued: its client waits for the end (`--wait`) or is told it is queued.
    fn answer_queued(&mut self, wait: bool, reply: W, survey_id: String, ahead: usize) {
        if wait {
            if let Some(waiters) = self.queue.back_waiters() {
                waiters.push(reply);
            }
        } else {
            self.reply(reply, Reply::Ok(ReplyBody::Queued { survey_id, ahead }));
        }
    }

    /// Drops every queued job: watchers are told it ended unstarted, its clients why.
    fn drop_queued(&mut self, code: ErrorCode, why: impl Fn(&str) -> String) -> Vec<String> {
        let dropped: Vec<_> = self.queue.drain().collect();
        let mut ids = Vec::with_capacity(dropped.len());
        for queued in dropped {
            let text = why(&queued.job.id);
            self.effects.push_back(Effect::Publish(Published::SurveyEnded {
                survey_id: queued.job.id.clone(),
                status: Status::Aborted,
                attempts: 0,
                error: Some(text.clone()),
                journaled: true,
            }));
            for waiter in queued.waiters {
                self.reply(waiter, Reply::error(code, text.clone()));
            }
            ids.push(queued.job.id);
        }
        ids
    }

    /// Between wakes: the survey waiting for the link resumes once it is back; with nothing
    /// running, a deferred reload is applied, then the next job starts if the link is ready.
    fn turn(&mut self, now: Now, link_ready: bool, awaiting_link: bool) {
        if self.stopping {
            return;
        }
        if let Some(running) = &self.running {
            // A survey whose attempt the link lost tries again once the link is back.
            if awaiting_link && link_ready {
                info!(survey_id = %running.id, "link back: trying the survey again");
                self.effects.push_back(Effect::Resume);
            }
            return;
        }
        if let Some(settings) = self.pending.take() {
            // New settings may restart the link: the job waits for the loop's next turn,
            // whose `link_ready` is the link's under them.
            self.apply(now, settings);
            return;
        }
        if !link_ready {
            return;
        }
        let Some(queued) = self.queue.pop_front() else { return };
        self.running = Some(RunningJob {
            id: queued.job.id.clone(),
            depth_m: queued.job.depth_m,
            station: queued.job.station.clone(),
            waiters: queued.waiters,
        });
        self.effects.push_back(Effect::Start(queued.job));
    }

    /// Takes the new triggers (a new interval restarts its timer) and hands the rest out.
    fn apply(&mut self, now: Now, settings: Settings) {
        if settings.triggers.interval != self.triggers.interval {
            self.next_interval = settings.triggers.interval.map(|every| now.at + every);
        }
        self.triggers = settings.triggers;
        self.effects.push_back(Effect::Apply(Box::new(settings)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    type Core = super::Core<&'static str>;
    type Effect = super::Effect<&'static str>;

    fn at(s: u64) -> Now {
        Now { at: Duration::from_secs(s), utc: OffsetDateTime::UNIX_EPOCH }
    }

    fn settings() -> Settings {
        Settings::from_config(&Config::for_latitude_deg(45.0).unwrap()).unwrap()
    }

    fn triggers(at_start: bool, interval_s: Option<u64>) -> TriggerSettings {
        TriggerSettings {
            at_start,
            interval: interval_s.map(Duration::from_secs),
            on_sigusr1: true,
        }
    }

    /// Ids counting on above `last`, plenty reserved.
    fn ids(last: u64) -> SurveyIds {
        SurveyIds { last, reserved_through: last + 100 }
    }

    fn effects(core: &mut Core) -> Vec<Effect> {
        std::iter::from_fn(|| core.poll()).collect()
    }

    fn survey(wait: bool) -> SurveyRequest {
        SurveyRequest { wait, ..SurveyRequest::default() }
    }

    fn request(core: &mut Core, wait: bool, client: &'static str) {
        core.handle(
            at(0),
            Event::Survey { request: survey(wait), station: Ok(None), reply: client },
        );
    }

    fn turn(core: &mut Core, link_ready: bool) -> Vec<Effect> {
        core.handle(at(1), Event::Turn { link_ready, awaiting_link: false });
        effects(core)
    }

    fn started(effects: &[Effect]) -> Vec<&str> {
        effects
            .iter()
            .filter_map(|e| if let Effect::Start(job) = e { Some(job.id.as_str()) } else { None })
            .collect()
    }

    fn replies(effects: &[Effect]) -> Vec<(&'static str, &Reply)> {
        effects
            .iter()
            .filter_map(
                |e| if let Effect::Reply { to, reply } = e { Some((*to, reply)) } else { None },
            )
            .collect()
    }

    fn ended(core: &mut Core, status: Status) -> Vec<Effect> {
        core.handle(at(2), Event::SurveyEnded { status, record: None, not_journaled: None });
        effects(core)
    }

    #[test]
    fn a_full_queue_refuses_the_next_survey_and_static_recording() {
        let mut core = Core::new(at(0), false, triggers(false, None), ids(0));
        for _ in 0..MAX_QUEUED_SURVEYS {
            request(&mut core, false, "ok");
        }
        let answers = effects(&mut core);
        assert_eq!(replies(&answers).len(), MAX_QUEUED_SURVEYS);
        assert!(
            replies(&answers).iter().all(|(_, r)| matches!(r, Reply::Ok(ReplyBody::Queued { .. })))
        );
        // The queued ids count on from the journal's newest.
        let Reply::Ok(ReplyBody::Queued { survey_id, ahead }) = replies(&answers)[1].1 else {
            panic!()
        };
        assert_eq!((survey_id.as_str(), *ahead), ("19700101T000000Z-0002", 1));

        request(&mut core, true, "late");
        let static_request = StaticRequest { position: 0, duration_s: 1.0, wait: false };
        core.handle(at(0), Event::RecordStatic { request: static_request, reply: "static" });
        let refused = effects(&mut core);
        let [
            (late, Reply::Error { code: ErrorCode::QueueFull, error: late_text }),
            (stat, Reply::Error { code: ErrorCode::QueueFull, error: static_text }),
        ] = replies(&refused)[..]
        else {
            panic!("{refused:?}")
        };
        assert_eq!((late, stat), ("late", "static"));
        assert!(late_text.starts_with("survey queue full: 16 surveys"), "{late_text}");
        assert_eq!(static_text, "queue full: 16 surveys are already queued");
        assert_eq!(core.queued(), MAX_QUEUED_SURVEYS);
    }

    #[test]
    fn a_refused_station_is_answered_and_not_queued() {
        let mut core = Core::new(at(0), false, triggers(false, None), ids(0));
        let refusal = RunRefusal::NoneOpen;
        core.handle(
            at(0),
            Event::Survey { request: survey(false), station: Err(refusal), reply: "c" },
        );
        let answers = effects(&mut core);
        let code = |reply: &Reply| reply.error_code();
        assert!(
            matches!(replies(&answers)[..], [("c", r)] if code(r) == Some(ErrorCode::NoOpenRun)),
            "{answers:?}"
        );
        assert_eq!(core.queued(), 0);
    }

    #[test]
    fn a_job_starts_only_when_the_link_is_ready_and_one_at_a_time() {
        let mut core = Core::new(at(0), false, triggers(true, None), ids(7));
        assert!(turn(&mut core, false).is_empty(), "no start while the link is down");
        let first = turn(&mut core, true);
        assert_eq!(started(&first), ["19700101T000000Z-0008"]);
        request(&mut core, true, "waiter");
        assert!(effects(&mut core).is_empty(), "a --wait client is answered at the end");
        assert!(started(&turn(&mut core, true)).is_empty(), "the first still runs");
        assert!(ended(&mut core, Status::Accepted).is_empty(), "nobody waited for the first");
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        let answers = ended(&mut core, Status::Rejected);
        let [("waiter", Reply::Ok(ReplyBody::Survey { survey_id, .. }))] = replies(&answers)[..]
        else {
            panic!("{answers:?}")
        };
        assert_eq!(survey_id, "19700101T000000Z-0009");
    }

    #[test]
    fn a_reload_during_a_survey_waits_for_its_end_then_applies_before_the_next_job() {
        let mut core = Core::new(at(0), false, triggers(true, None), ids(0));
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        request(&mut core, false, "next");
        effects(&mut core);
        let mut new = settings();
        new.triggers.interval = Some(Duration::from_secs(60));
        assert!(core.reload(at(1), new.clone()), "deferred while the survey runs");
        assert!(effects(&mut core).is_empty());
        assert!(turn(&mut core, true).is_empty(), "still running: still deferred");
        assert_eq!(core.poll_timeout(), None);
        ended(&mut core, Status::Accepted);
        // The turn after the end applies it, and nothing else: the next job waits for the
        // next turn, with the link as the new settings make it.
        let applied = turn(&mut core, true);
        assert!(matches!(&applied[..], [Effect::Apply(s)] if **s == new), "{applied:?}");
        assert_eq!(core.poll_timeout(), Some(Duration::from_secs(61)), "the new interval");
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        // Idle: a reload applies at once.
        ended(&mut core, Status::Accepted);
        assert!(!core.reload(at(3), settings()));
        assert!(matches!(&effects(&mut core)[..], [Effect::Apply(_)]));
    }

    #[test]
    fn once_mode_ends_with_its_surveys_status_or_aborted_when_the_link_fails_first() {
        let mut core = Core::new(at(0), true, triggers(true, Some(10)), ids(0));
        assert_eq!(core.queued(), 1, "--once queues one survey, at_start or not");
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        core.handle(at(1), Event::LinkDown);
        assert_eq!(core.once_over(), None, "the survey running decides");
        ended(&mut core, Status::Rejected);
        assert_eq!(core.once_over(), Some(Status::Rejected));

        let mut core = Core::new(at(0), true, triggers(false, None), ids(0));
        core.handle(at(1), Event::LinkDown);
        assert_eq!(core.once_over(), Some(Status::Aborted), "lost before the survey started");
        let mut daemon = Core::new(at(0), false, triggers(false, None), ids(0));
        daemon.handle(at(1), Event::LinkDown);
        assert_eq!(daemon.once_over(), None, "a daemon waits for the link");
    }

    #[test]
    fn a_survey_that_lost_the_link_resumes_when_it_is_back() {
        let mut core = Core::new(at(0), false, triggers(true, None), ids(0));
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        core.handle(at(1), Event::LinkDown);
        core.handle(at(1), Event::Turn { link_ready: false, awaiting_link: true });
        assert!(effects(&mut core).is_empty(), "waits while the link is down");
        core.handle(at(2), Event::Turn { link_ready: true, awaiting_link: true });
        assert!(matches!(&effects(&mut core)[..], [Effect::Resume]));
        core.handle(at(2), Event::Turn { link_ready: true, awaiting_link: false });
        assert!(effects(&mut core).is_empty(), "a survey not waiting is left alone");
    }

    #[test]
    fn the_interval_trigger_is_skipped_while_a_survey_runs_or_waits() {
        let mut core = Core::new(at(0), false, triggers(false, Some(10)), ids(0));
        assert_eq!(core.poll_timeout(), Some(Duration::from_secs(10)));
        core.handle_timeout(at(9));
        assert_eq!(core.queued(), 0, "not yet due");
        core.handle_timeout(at(10));
        assert_eq!(core.queued(), 1);
        assert_eq!(core.poll_timeout(), Some(Duration::from_secs(20)));
        core.handle_timeout(at(20));
        assert_eq!(core.queued(), 1, "skipped: one is queued");
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        core.handle_timeout(at(30));
        assert_eq!(core.queued(), 0, "skipped: one is running");
        assert_eq!(core.poll_timeout(), Some(Duration::from_secs(40)));
        ended(&mut core, Status::Accepted);
        core.handle_timeout(at(40));
        assert_eq!(core.queued(), 1);
    }

    #[test]
    fn sigusr1_queues_a_survey_only_when_configured() {
        let mut core = Core::new(at(0), false, triggers(false, None), ids(0));
        core.handle(at(0), Event::SurveySignal);
        assert_eq!(core.queued(), 1);
        let mut core = Core::new(
            at(0),
            false,
            TriggerSettings { on_sigusr1: false, ..triggers(false, None) },
            ids(0),
        );
        core.handle(at(0), Event::SurveySignal);
        assert_eq!(core.queued(), 0);
    }

    #[test]
    fn cancel_aborts_the_running_survey_and_drops_the_queue_with_its_clients_told() {
        let mut core = Core::new(at(0), false, triggers(true, None), ids(0));
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        request(&mut core, true, "waiter");
        core.handle(at(1), Event::Cancel { reply: "cancel" });
        let done = effects(&mut core);
        assert!(matches!(&done[0], Effect::Abort(reason) if reason == "cancelled by the operator"));
        assert!(matches!(&done[1], Effect::Publish(Published::SurveyEnded { attempts: 0, .. })));
        let [
            (waiter, Reply::Error { code: ErrorCode::Cancelled, error: text }),
            (canceller, Reply::Ok(ReplyBody::Cancelled { survey_ids })),
        ] = replies(&done)[..]
        else {
            panic!("{done:?}")
        };
        assert_eq!((waiter, canceller), ("waiter", "cancel"));
        assert_eq!(text, "survey 19700101T000000Z-0002 cancelled before it started");
        assert_eq!(survey_ids.len(), 2);
        assert!(matches!(done.last(), Some(Effect::Flush)));
        assert_eq!(core.queued(), 0);
    }

    #[test]
    fn shutdown_aborts_the_survey_then_drops_the_queued_jobs_and_starts_nothing() {
        let mut core = Core::new(at(0), false, triggers(true, None), ids(0));
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        request(&mut core, true, "waiter");
        core.handle(at(1), Event::Shutdown);
        assert!(core.is_stopping());
        let done = effects(&mut core);
        assert!(matches!(&done[0], Effect::Abort(reason) if reason == "daemon shutting down"));
        assert!(matches!(&done[1], Effect::Flush), "the survey's end is carried out first");
        let [("waiter", Reply::Error { code: ErrorCode::ShuttingDown, error: text })] =
            replies(&done)[..]
        else {
            panic!("{done:?}")
        };
        assert_eq!(text, "daemon shutting down: survey 19700101T000000Z-0002 not started");
        request(&mut core, false, "after");
        effects(&mut core);
        assert!(turn(&mut core, true).is_empty(), "nothing starts once stopping");
    }

    #[test]
    fn a_refused_start_answers_its_waiters_and_frees_the_daemon() {
        let mut core = Core::new(at(0), false, triggers(false, None), ids(0));
        request(&mut core, true, "waiter");
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        core.handle(
            at(1),
            Event::StartRefused { code: ErrorCode::Internal, why: "refused".into() },
        );
        let done = effects(&mut core);
        let refused = replies(&done);
        assert!(
            matches!(refused[..], [("waiter", Reply::Error { error, .. })] if error == "refused")
        );
        core.handle_timeout(at(1));
        assert_eq!(core.station_depths("A", "r"), Vec::<f64>::new());
    }

    #[test]
    fn queued_and_running_stations_of_the_open_run_count_as_taken() {
        let mut core = Core::new(at(0), false, triggers(false, None), ids(0));
        let station = |run_id: &str| StationRun {
            hole_id: "A".into(),
            run_id: run_id.into(),
            direction: crate::hole::RunDirection::In,
            repeat: false,
            stillness_limit: None,
        };
        for (depth_m, run) in [(10.0, "r1"), (20.0, "r1"), (30.0, "r0")] {
            let request = SurveyRequest { depth_m: Some(depth_m), ..survey(false) };
            core.handle(
                at(0),
                Event::Survey { request, station: Ok(Some(station(run))), reply: "c" },
            );
        }
        assert_eq!(started(&turn(&mut core, true)).len(), 1);
        assert_eq!(core.station_depths("A", "r1"), [10.0, 20.0]);
        assert_eq!(core.station_depths("B", "r1"), Vec::<f64>::new());
    }

    /// No id is handed out beyond the durable reservation: the client is told why, a trigger
    /// is skipped, `--once` is over; once reserved again, ids count on without a gap.
    #[test]
    fn no_survey_id_is_handed_out_beyond_the_reservation() {
        let mut core = Core::new(
            at(0),
            false,
            triggers(false, None),
            SurveyIds { last: 5, reserved_through: 6 },
        );
        assert_eq!(core.ids_wanted(), Some(5 + crate::daemon::jobs::IDS_RESERVED_AHEAD));
        request(&mut core, false, "first");
        request(&mut core, false, "second");
        core.handle(at(0), Event::SurveySignal);
        let answers = effects(&mut core);
        let [
            ("first", Reply::Ok(ReplyBody::Queued { survey_id, .. })),
            ("second", Reply::Error { code: ErrorCode::JournalWrite, error }),
        ] = replies(&answers)[..]
        else {
            panic!("{answers:?}")
        };
        assert_eq!(survey_id, "19700101T000000Z-0006");
        assert!(error.contains("no survey id is reserved"), "{error}");
        assert_eq!(core.queued(), 1, "the signal's survey was not queued");
        core.ids_reserved(20);
        assert_eq!(core.ids_wanted(), None);
        request(&mut core, false, "third");
        let answers = effects(&mut core);
        let [("third", Reply::Ok(ReplyBody::Queued { survey_id, .. }))] = replies(&answers)[..]
        else {
            panic!("{answers:?}")
        };
        assert_eq!(survey_id, "19700101T000000Z-0007");
        let once = Core::new(
            at(0),
            true,
            triggers(false, None),
            SurveyIds { last: 3, reserved_through: 3 },
        );
        assert_eq!(once.once_over(), Some(Status::Aborted), "--once with no id runs nothing");
    }
}
