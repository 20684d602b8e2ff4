//! Scripted-event tests of the sequencer: a fake sonde written as a list of frames and times.

use std::time::Duration;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::machine::{CaptureResult, Failure, Period, Unusable};
use super::*;
use crate::protocol::{Command, CommandKind, DeviceStatus, Message, MotorState, Sample};

const GYRO_SIGMA: f64 = 1e-4;
const ACCEL_SIGMA: f64 = 3e-3;

/// A short plan: 1 s settle and 2 s dwell at 100 Hz (200 samples per dwell).
fn plan() -> SurveyPlan {
    SurveyPlan::scripted(1.0, 2.0, (GYRO_SIGMA, ACCEL_SIGMA))
}

/// The true means the fake sonde shows at each index (distinct per index and channel).
fn truth(index: u8) -> (f64, f64, f64) {
    let n = f64::from(index);
    (1e-5 * (n + 1.0), 0.5 - 0.25 * n, -0.3 + 0.2 * n)
}

/// A scripted sonde: keeps host time, device time and the sequence counter.
struct Sonde {
    seq: Sequencer,
    host: Duration,
    device_us: u64,
    next_seq: u32,
    rng: ChaCha8Rng,
    actions: Vec<Action>,
}

impl Sonde {
    fn new(plan: SurveyPlan) -> Self {
        plan.validate().unwrap();
        Self {
            seq: Sequencer::new(ValidPlan::new(plan).unwrap()),
            host: Duration::from_secs(100),
            device_us: 5_000_000,
            next_seq: 7,
            rng: ChaCha8Rng::seed_from_u64(42),
            actions: Vec::new(),
        }
    }

    /// A sonde on `plan` whose survey has been started.
    fn started_with(plan: SurveyPlan) -> Self {
        let mut sonde = Sonde::new(plan);
        sonde.start();
        sonde
    }

    /// A sonde on the default plan whose survey has been started.
    fn started() -> Self {
        Sonde::started_with(plan())
    }

    /// A sonde on the default plan, started, its motor locked at index 0.
    fn locked_at_0() -> Self {
        let mut sonde = Sonde::started();
        sonde.lock(0);
        sonde
    }

    fn event(&mut self, event: Event) {
        self.seq.handle(event);
        while let Some(action) = self.seq.poll_action() {
            self.actions.push(action);
        }
    }

    fn start(&mut self) {
        self.event(Event::Start { at: self.host });
    }

    fn message(&mut self, message: Message) {
        self.event(Event::Message { message, at: self.host });
    }

    fn lock(&mut self, index: u8) {
        self.message(Message::Motor(MotorState::Locked {
            position: index,
            angle_rad: f64::from(index) * std::f64::consts::FRAC_PI_2 + 1e-3,
        }));
    }

    /// `count` samples of index `index`'s truth with `noise` × the nominal sigma, spaced
    /// `period_us` in device time and 10 ms in host time.
    fn samples(&mut self, index: u8, count: usize, noise: f64, period_us: u64) {
        let (g, ax, ay) = truth(index);
        let gyro = Normal::new(0.0, GYRO_SIGMA * noise).unwrap();
        let accel = Normal::new(0.0, ACCEL_SIGMA * noise).unwrap();
        for _ in 0..count {
            let sample = Sample {
                seq: self.next_seq,
                device_time_us: self.device_us,
                gyro_rad_s: g + gyro.sample(&mut self.rng),
                accel_x_m_s2: ax + accel.sample(&mut self.rng),
                accel_y_m_s2: ay + accel.sample(&mut self.rng),
                temperature_c: 25.0,
            };
            self.next_seq = self.next_seq.wrapping_add(1);
            self.device_us += period_us;
            self.host += Duration::from_millis(10);
            self.message(Message::Sample(sample));
        }
    }

    /// Lock at `index` and stream enough still samples to settle and dwell there.
    fn still_position(&mut self, index: u8) {
        self.lock(index);
        self.samples(index, 100 + 200 + 1, 1.0, 10_000);
    }

    fn sent(&self) -> Vec<Command> {
        self.actions
            .iter()
            .filter_map(|a| if let Action::Send(c) = a { Some(c.clone()) } else { None })
            .collect()
    }

    fn capture(&self) -> Option<&CaptureResult> {
        self.actions
            .iter()
            .find_map(|a| if let Action::CaptureReady(c) = a { Some(c) } else { None })
    }

    /// Every position finished so far, in order.
    fn positions_done(&self) -> Vec<PositionStats> {
        self.actions
            .iter()
            .filter_map(|a| if let Action::PositionDone(p) = a { Some(p.clone()) } else { None })
            .collect()
    }

    fn failure(&self) -> Option<&Failure> {
        self.actions
            .iter()
            .find_map(|a| if let Action::Failed { failure, .. } = a { Some(failure) } else { None })
    }
}

#[test]
fn a_clean_pass_averages_every_position_in_order() {
    let mut sonde = Sonde::started();
    assert_eq!(sonde.seq.phase(), Phase::Moving { slot: 0, index: 0 });
    for index in 0..4 {
        // Samples while the motor moves are not averaged (they carry another index's truth).
        sonde.samples(3 - index, 50, 1.0, 10_000);
        sonde.still_position(index);
    }
    assert!(sonde.seq.is_idle());
    assert_eq!(
        sonde.sent(),
        vec![
            Command::Stream { rate_hz: 100 },
            Command::Index { position: 0 },
            Command::Index { position: 1 },
            Command::Index { position: 2 },
            Command::Index { position: 3 },
            Command::Stream { rate_hz: 0 },
        ]
    );
    let capture = sonde.capture().expect("capture ready");
    assert_eq!(capture.capture.positions.len(), 4);
    for (n, (avg, stats)) in capture.capture.positions.iter().zip(&capture.positions).enumerate() {
        let (g, ax, ay) = truth(n as u8);
        assert_eq!(avg.index, n as u8);
        assert_eq!(avg.board_angle_rad, Some(n as f64 * std::f64::consts::FRAC_PI_2 + 1e-3));
        // 200 samples: the mean's sigma is sigma/√200 ≈ 0.07 sigma; 5 of those bound it.
        let tol = 5.0 / 200f64.sqrt();
        assert!((avg.gyro_rad_s - g).abs() < tol * GYRO_SIGMA, "{avg:?}");
        assert!((avg.accel_x_m_s2 - ax).abs() < tol * ACCEL_SIGMA, "{avg:?}");
        assert!((avg.accel_y_m_s2 - ay).abs() < tol * ACCEL_SIGMA, "{avg:?}");
        // Settle 1 s at 100 Hz = 100 samples discarded; a 2 s dwell holds 200.
        assert_eq!(stats.settle_discarded, 100);
        assert_eq!(stats.dwell.samples, 200);
        assert_eq!(stats.seq_gaps, 0);
        assert_eq!(stats.dwell_retries, 0);
        // The sample scatter estimates the per-sample sigma (±5/√(2·200) relative).
        assert!((stats.dwell.accel_x_std_m_s2 / ACCEL_SIGMA - 1.0).abs() < 0.25);
    }
}

#[test]
fn the_dwell_is_measured_in_device_time_not_host_time() {
    // Samples 0.5 s apart in device time (but 10 ms apart in host time): a 2 s dwell holds
    // 4 of them and the 1 s settle discards 2, whatever the host clock did.
    let mut sonde = Sonde::started_with(SurveyPlan { min_dwell_samples: 2, ..plan() });
    sonde.lock(0);
    sonde.samples(0, 2, 1.0, 500_000);
    assert!(matches!(sonde.seq.phase(), Phase::Settling { .. }));
    sonde.samples(0, 1, 1.0, 500_000);
    assert!(matches!(sonde.seq.phase(), Phase::Dwelling { .. }));
    sonde.samples(0, 4, 1.0, 500_000);
    let done = sonde.positions_done().into_iter().next().expect("position 0 done");
    assert_eq!(done.settle_discarded, 2);
    assert_eq!(done.dwell.samples, 4);
    assert!((done.dwell.device_span_s - 1.5).abs() < 1e-9);
    // Host time of the whole position: 7 samples × 10 ms, far shorter than the dwell.
    assert!(done.wall_s < 0.1);
}

#[test]
fn a_motor_that_never_locks_times_out_in_host_time() {
    let mut sonde = Sonde::started_with(SurveyPlan { silence_timeout_s: 30.0, ..plan() });
    let deadline = sonde.host + Duration::from_secs(10);
    let status_poll = sonde.host + Duration::from_secs(5);
    // The sonde keeps streaming (so it is not silent) but never reports the lock.
    for _ in 0..9 {
        sonde.samples(0, 100, 1.0, 10_000);
        let polled = sonde.sent().contains(&Command::Status);
        // It wakes once at half the lock timeout to ask for the status, then at the deadline.
        let wake = if polled { deadline } else { status_poll };
        assert_eq!(sonde.seq.poll_timeout(), Some(wake));
        assert_eq!(polled, sonde.host > status_poll);
        let now = sonde.host;
        sonde.event(Event::Tick { at: now });
        assert!(sonde.failure().is_none());
    }
    assert_eq!(sonde.sent().iter().filter(|c| **c == Command::Status).count(), 1);
    sonde.event(Event::Tick { at: deadline });
    let failure = sonde.failure().expect("lock timeout");
    assert_eq!(failure, &Failure::LockTimeout { index: 0, timeout_s: 10.0 });
    assert!(!failure.is_link_loss());
    assert_eq!(failure.to_string(), "motor did not lock at index 0 within 10.0 s");
    assert_eq!(sonde.sent().last(), Some(&Command::Stream { rate_hz: 0 }));
    assert!(sonde.seq.is_idle());
}

#[test]
fn a_lost_lock_report_is_recovered_by_asking_for_the_status() {
    let mut sonde = Sonde::started_with(SurveyPlan { silence_timeout_s: 30.0, ..plan() });
    // The Locked report was lost on the line: at half the lock timeout the sequencer asks.
    sonde.host += Duration::from_secs(5);
    let now = sonde.host;
    sonde.event(Event::Tick { at: now });
    assert_eq!(sonde.sent().last(), Some(&Command::Status));
    assert_eq!(sonde.seq.phase(), Phase::Moving { slot: 0, index: 0 });
    // A status that says "locked at another index" is not ours either.
    let device_time_us = sonde.device_us;
    let status = |position: u8| {
        Message::Status(DeviceStatus {
            motor: MotorState::Locked {
                position,
                angle_rad: f64::from(position) * std::f64::consts::FRAC_PI_2 + 1e-3,
            },
            stream_rate_hz: 100,
            temperature_c: 25.0,
            device_time_us,
        })
    };
    sonde.message(status(3));
    assert_eq!(sonde.seq.phase(), Phase::Moving { slot: 0, index: 0 });
    sonde.message(status(0));
    assert_eq!(sonde.seq.phase(), Phase::Settling { slot: 0, index: 0 });
    sonde.samples(0, 100 + 200 + 1, 1.0, 10_000);
    for index in 1..4 {
        sonde.still_position(index);
    }
    let capture = sonde.capture().expect("the pass completes");
    assert_eq!(capture.capture.positions.len(), 4);
    assert!(sonde.failure().is_none());
}

#[test]
fn a_lock_at_another_index_is_not_taken_for_ours() {
    let mut sonde = Sonde::started();
    sonde.lock(2);
    assert_eq!(sonde.seq.phase(), Phase::Moving { slot: 0, index: 0 });
}

#[test]
fn a_shaken_dwell_is_recaptured_not_averaged_in() {
    let mut sonde = Sonde::started();
    sonde.still_position(0);
    sonde.lock(1);
    sonde.samples(1, 100, 1.0, 10_000); // settle
    // A dwell shaken at 10× the noise, with its mean offset to show it is not averaged in.
    let shaken_start = sonde.actions.len();
    sonde.samples(1, 200, 10.0, 10_000);
    sonde.samples(1, 301, 1.0, 10_000); // the closing sample, a new settle, a still dwell
    let rejected: Vec<_> = sonde.actions[shaken_start..]
        .iter()
        .filter_map(|a| {
            if let Action::DwellRejected { retry, reason, .. } = a {
                Some((*retry, reason.clone()))
            } else {
                None
            }
        })
        .collect();
    assert_eq!(rejected.len(), 1, "{:?}", sonde.actions);
    assert_eq!(rejected[0].0, 1);
    match &rejected[0].1 {
        DwellRejection::Shaken { ratio, .. } => assert!(*ratio > 5.0, "{ratio}"),
        other => panic!("{other:?}"),
    }
    let done = sonde.positions_done();
    assert_eq!(done.len(), 2);
    let p1 = &done[1];
    assert_eq!(p1.dwell_retries, 1);
    assert_eq!(p1.rejections.len(), 1);
    assert_eq!(p1.dwell.samples, 200);
    // The averaged dwell is the still one: its scatter is the nominal sigma, not 10×.
    assert!(p1.dwell.accel_x_std_m_s2 < 1.3 * ACCEL_SIGMA);
    assert!(p1.dwell.gyro_std_rad_s < 1.3 * GYRO_SIGMA);
}

#[test]
fn a_sonde_that_never_holds_still_fails_the_pass() {
    let mut sonde = Sonde::locked_at_0();
    // Settle, then 3 shaken dwells (1 + max_dwell_retries = 2) each with its own settle.
    sonde.samples(0, 100, 1.0, 10_000);
    for _ in 0..3 {
        sonde.samples(0, 200 + 100, 10.0, 10_000);
    }
    sonde.samples(0, 1, 10.0, 10_000);
    match sonde.failure() {
        Some(Failure::NotStill { index: 0, dwells: 3, .. }) => {}
        other => panic!("{other:?} {:?}", sonde.actions),
    }
    assert!(sonde.seq.is_idle());
}

#[test]
fn sequence_gaps_and_rejected_frames_are_counted() {
    let mut sonde = Sonde::locked_at_0();
    sonde.samples(0, 150, 1.0, 10_000); // settle, 50 into the dwell
    sonde.next_seq += 3; // 3 frames lost inside the dwell
    sonde.device_us += 30_000;
    sonde.event(Event::DecodeError { at: sonde.host });
    sonde.event(Event::DecodeError { at: sonde.host });
    sonde.samples(0, 200, 1.0, 10_000);
    let done = sonde.positions_done().into_iter().next().expect("done");
    assert_eq!(done.seq_gaps, 3);
    assert_eq!(done.dwell.seq_gaps, 3);
    assert_eq!(done.rejected_frames, 2);
    // The dwell spans 2 s of device time: 200 slots, 3 of them lost.
    assert_eq!(done.dwell.samples, 197);
}

#[test]
fn duplicated_and_stale_samples_are_dropped_and_seq_wraps_cleanly() {
    let mut sonde = Sonde::new(plan());
    sonde.next_seq = u32::MAX - 50; // wraps inside the settle
    sonde.start();
    sonde.lock(0);
    sonde.samples(0, 120, 1.0, 10_000);
    // Replay the last sample (duplicate) and an older one.
    for back in [1u32, 5] {
        sonde.message(Message::Sample(Sample {
            seq: sonde.next_seq.wrapping_sub(back),
            device_time_us: sonde.device_us - 10_000 * u64::from(back),
            gyro_rad_s: 1.0,
            accel_x_m_s2: 1.0,
            accel_y_m_s2: 1.0,
            temperature_c: 25.0,
        }));
    }
    sonde.samples(0, 200, 1.0, 10_000);
    let done = sonde.positions_done().into_iter().next().expect("done");
    assert_eq!(done.seq_gaps, 0);
    assert_eq!(done.out_of_order, 2);
    assert!(done.dwell.gyro_std_rad_s < 1.3 * GYRO_SIGMA);
}

#[test]
fn silence_is_a_link_loss() {
    let mut sonde = Sonde::locked_at_0();
    sonde.samples(0, 10, 1.0, 10_000);
    let deadline = sonde.host + Duration::from_secs(3);
    assert_eq!(sonde.seq.poll_timeout(), Some(deadline));
    sonde.event(Event::Tick { at: deadline - Duration::from_millis(1) });
    assert!(sonde.failure().is_none());
    sonde.event(Event::Tick { at: deadline });
    let failure = sonde.failure().expect("silent");
    assert!(failure.is_link_loss());
    assert!(failure.to_string().contains("no sample from the sonde for 3.0 s"), "{failure}");
}

#[test]
fn motor_faults_refusals_and_motion_during_a_dwell_fail_the_pass() {
    type Expect = fn(&Failure) -> bool;
    let cases: Vec<(Message, Expect)> = vec![
        (
            Message::Motor(MotorState::Fault { text: "stall".into() }),
            |f| matches!(f, Failure::MotorFault { index: 0, text } if text == "stall"),
        ),
        (Message::Nak { command: CommandKind::Index, reason: "busy".into() }, |f| {
            matches!(f, Failure::Refused { command: CommandKind::Index, .. })
        }),
        (Message::Motor(MotorState::Moving { target: 2 }), |f| {
            matches!(f, Failure::UnexpectedMotion { index: 0, target: 2 })
        }),
    ];
    for (message, expected) in cases {
        let mut sonde = Sonde::new(plan());
        sonde.start();
        sonde.lock(0);
        sonde.samples(0, 120, 1.0, 10_000);
        sonde.message(message.clone());
        let failure = sonde.failure().unwrap_or_else(|| panic!("{message:?} did not fail"));
        assert!(expected(failure), "{message:?} gave {failure:?}");
        assert!(sonde.seq.is_idle());
    }
}

#[test]
fn cancel_stops_the_stream_and_reports_finished_positions() {
    let mut sonde = Sonde::started();
    sonde.still_position(0);
    sonde.lock(1);
    sonde.event(Event::Cancel { at: sonde.host });
    match sonde.actions.last() {
        Some(Action::Cancelled { positions }) => assert_eq!(positions.len(), 1),
        other => panic!("{other:?}"),
    }
    assert_eq!(sonde.sent().last(), Some(&Command::Stream { rate_hz: 0 }));
    // Idle: nothing more happens, and a new pass can start.
    sonde.samples(1, 10, 1.0, 10_000);
    assert!(sonde.seq.is_idle());
    assert_eq!(sonde.seq.poll_timeout(), None);
    sonde.start();
    assert_eq!(sonde.seq.phase(), Phase::Moving { slot: 0, index: 0 });
}

#[test]
fn progress_follows_the_settle_and_dwell_in_device_time() {
    // Samples 0.5 s apart in device time: the 1 s settle and 2 s dwell advance in 0.5 s
    // steps of device time whatever the host clock does.
    let mut sonde = Sonde::new(SurveyPlan { min_dwell_samples: 2, ..plan() });
    assert_eq!(sonde.seq.progress(), None);
    sonde.start();
    let moving = sonde.seq.progress().unwrap();
    assert_eq!(moving.phase, Phase::Moving { slot: 0, index: 0 });
    assert_eq!((moving.positions, moving.device_elapsed_us, moving.device_total_us), (4, 0, 0));
    sonde.lock(0);
    sonde.samples(0, 2, 1.0, 500_000);
    let settling = sonde.seq.progress().unwrap();
    assert_eq!(settling.phase, Phase::Settling { slot: 0, index: 0 });
    assert_eq!((settling.device_elapsed_us, settling.device_total_us), (500_000, 1_000_000));
    sonde.samples(0, 1, 1.0, 500_000);
    sonde.samples(0, 2, 1.0, 500_000);
    let dwelling = sonde.seq.progress().unwrap();
    assert_eq!(dwelling.phase, Phase::Dwelling { slot: 0, index: 0 });
    assert_eq!((dwelling.device_elapsed_us, dwelling.device_total_us), (1_000_000, 2_000_000));
    sonde.samples(0, 3, 1.0, 500_000);
    assert_eq!(sonde.seq.progress().unwrap().phase, Phase::Moving { slot: 1, index: 1 });
}

/// The sample after the last one sent, at device time `device_us` (the scripted clock is not
/// advanced).
fn raw_sample(seq: u32, device_us: u64) -> Sample {
    let (g, ax, ay) = truth(0);
    Sample {
        seq,
        device_time_us: device_us,
        gyro_rad_s: g,
        accel_x_m_s2: ax,
        accel_y_m_s2: ay,
        temperature_c: 25.0,
    }
}

#[test]
fn a_frozen_device_clock_ends_the_settling_period_by_its_host_bound() {
    // 1 s settle, 3 s silence timeout: the settle may take 1/0.5 + 3 = 5 s of host time.
    let mut sonde = Sonde::new(plan());
    let bound = Duration::from_secs(5);
    assert_eq!(sonde.seq.plan().settle_host_bound(), bound);
    sonde.start();
    sonde.lock(0);
    let locked_at = sonde.host;
    // Samples keep coming every 10 ms of host time, their timestamps frozen: never silent.
    sonde.samples(0, 499, 1.0, 0);
    assert!(sonde.failure().is_none(), "{:?}", sonde.failure());
    assert_eq!(sonde.seq.poll_timeout(), Some(locked_at + bound));
    sonde.samples(0, 1, 1.0, 0);
    let failure = sonde.failure().expect("the stalled clock ends the pass").clone();
    assert!(
        matches!(
            failure,
            Failure::DeviceClockStalled { index: 0, period: Period::Settle, device_elapsed_s, .. }
                if device_elapsed_s == 0.0
        ),
        "{failure:?}"
    );
    assert!(failure.is_abort() && !failure.is_link_loss());
    let text = failure.to_string();
    assert!(text.contains("the sonde's clock stalled"), "{text}");
    assert!(text.contains("settling period at index 0"), "{text}");
    assert!(sonde.seq.is_idle());
    assert_eq!(sonde.sent().last(), Some(&Command::Stream { rate_hz: 0 }));
}

#[test]
fn a_creeping_device_clock_ends_the_dwell_on_a_tick() {
    // 1 µs per sample (100 µs of device time per host second): the 2 s dwell would take
    // 5.6 hours; its bound is 2/0.5 + 3 = 7 s of host time from its first sample. The plan
    // asks for 1 kHz, so the 700 samples of those 7 s stay under the dwell's sample cap
    // (2 × 2000 + 4) and the host-time bound is what ends it.
    let mut sonde = Sonde::started_with(SurveyPlan { sample_rate_hz: 1000, ..plan() });
    sonde.lock(0);
    sonde.samples(0, 101, 1.0, 10_000);
    assert!(matches!(sonde.seq.phase(), Phase::Dwelling { .. }));
    let dwell_started = sonde.host;
    // 6 s of creeping samples: the silence timer never runs out.
    sonde.samples(0, 600, 1.0, 1);
    let deadline = dwell_started + Duration::from_secs(7);
    assert_eq!(sonde.seq.poll_timeout(), Some(deadline));
    // The link stays busy but the tick at the deadline (the daemon's timer) ends it.
    sonde.event(Event::Tick { at: deadline - Duration::from_millis(1) });
    assert!(sonde.failure().is_none());
    sonde.event(Event::Tick { at: deadline });
    match sonde.failure().expect("stalled") {
        Failure::DeviceClockStalled {
            period, device_elapsed_s, host_elapsed_s, bound_s, ..
        } => {
            assert_eq!(*period, Period::Dwell);
            // The dwell's first sample, then 10 ms to the next, then 599 × 1 µs.
            assert!((device_elapsed_s - 10_599e-6).abs() < 1e-9, "{device_elapsed_s}");
            assert!((host_elapsed_s - 7.0).abs() < 1e-9 && (bound_s - 7.0).abs() < 1e-9);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_creeping_device_clock_at_full_speed_ends_the_dwell_by_its_sample_count() {
    // The sonde streams as fast as the host reads (time-scale max) and its clock creeps 1 µs a
    // sample: the 2 s dwell at 100 Hz (200 samples) would hold 2 million, all within the
    // host-time bound. The cap, 2 × 200 + 4 = 404, stops it at sample 405.
    let mut sonde = Sonde::new(plan());
    assert_eq!(sonde.seq.plan().max_dwell_samples(), 404);
    sonde.start();
    sonde.lock(0);
    sonde.samples(0, 101, 1.0, 10_000);
    assert!(matches!(sonde.seq.phase(), Phase::Dwelling { .. }));
    for _ in 0..403 {
        sonde.samples(0, 1, 1.0, 1);
        sonde.host -= Duration::from_micros(9_990); // 10 µs of host time a sample
    }
    assert!(sonde.failure().is_none(), "404 samples are allowed: {:?}", sonde.failure());
    sonde.samples(0, 1, 1.0, 1);
    let failure = sonde.failure().expect("the 405th sample ends the dwell").clone();
    match &failure {
        Failure::DeviceClockSlow { index, samples, expected, max, rate_hz, .. } => {
            assert_eq!((*index, *samples, *expected, *max, *rate_hz), (0, 405, 200, 404, 100));
        }
        other => panic!("{other:?}"),
    }
    assert!(failure.is_abort() && !failure.is_link_loss());
    let text = failure.to_string();
    assert!(text.contains("405 samples") && text.contains("holds 200"), "{text}");
    assert!(sonde.seq.is_idle());
    assert_eq!(sonde.sent().last(), Some(&Command::Stream { rate_hz: 0 }));
    assert!(sonde.capture().is_none());
}

/// A survey of every position with `count` samples `period_us` of device time apart after
/// each lock completes with a capture.
fn assert_surveys_with(count: usize, period_us: u64) {
    let mut sonde = Sonde::started();
    for index in 0..4 {
        sonde.lock(index);
        sonde.samples(index, count, 1.0, period_us);
    }
    assert!(sonde.failure().is_none(), "{:?}", sonde.failure());
    assert!(sonde.capture().is_some());
}

#[test]
fn a_sonde_streaming_a_little_fast_still_surveys() {
    // 5 % more samples than asked (a 105 Hz oscillator against a 100 Hz request): under the
    // cap at every position.
    assert_surveys_with(105 + 210 + 1, 9_524);
}

#[test]
fn a_device_clock_at_a_fraction_of_the_host_rate_above_the_bound_still_surveys() {
    // 6 ms of device time per 10 ms of host time (0.6 × the host's rate, above the 0.5 the
    // bound allows): slow, but every position completes.
    assert_surveys_with(520, 6_000);
}

#[test]
fn a_device_time_near_u64_max_is_an_error_not_a_wrap() {
    let mut sonde = Sonde::new(plan());
    sonde.device_us = u64::MAX - 1_500_000; // settles, then the 2 s dwell's end overflows
    sonde.start();
    sonde.lock(0);
    sonde.samples(0, 101, 1.0, 10_000);
    let failure = sonde.failure().expect("overflow reported").clone();
    assert!(
        matches!(failure, Failure::DeviceTimeOverflow { index: 0, device_time_us, .. }
            if device_time_us == u64::MAX - 500_000),
        "{failure:?}"
    );
    assert!(failure.is_abort());
    assert!(failure.to_string().contains("too near the end of its range"), "{failure}");
    assert!(sonde.seq.is_idle());
}

#[test]
fn a_stream_of_duplicate_sequence_numbers_is_named_not_called_silence() {
    let mut sonde = Sonde::locked_at_0();
    sonde.samples(0, 10, 1.0, 10_000);
    let last_used = sonde.host;
    let seq = sonde.next_seq.wrapping_sub(1);
    let device_us = sonde.device_us - 10_000;
    // The sonde repeats its last frame every 10 ms; a few older seqs and times mixed in.
    for k in 0..300u64 {
        sonde.host += Duration::from_millis(10);
        let sample = match k % 100 {
            0 => raw_sample(seq.wrapping_sub(3), device_us),
            1 => raw_sample(seq.wrapping_add(1), device_us - 1),
            _ => raw_sample(seq, device_us),
        };
        sonde.message(Message::Sample(sample));
    }
    let deadline = last_used + Duration::from_secs(3);
    sonde.event(Event::Tick { at: deadline });
    let failure = sonde.failure().expect("ends at the silence timeout").clone();
    match &failure {
        Failure::NoUsableSample { index: 0, dropped, unusable, .. } => {
            assert_eq!(*dropped, 300);
            assert_eq!(
                *unusable,
                Unusable { duplicate_seq: 294, older_seq: 3, device_time_backwards: 3 }
            );
        }
        other => panic!("{other:?}"),
    }
    let text = failure.to_string();
    assert!(!text.contains("no sample from the sonde"), "{text}");
    assert!(text.contains("300 samples arrived with non-increasing sequence numbers"), "{text}");
    assert!(text.contains("294 duplicate sequence numbers"), "{text}");
    // As a silence would be: the link is dropped and the sonde identified again.
    assert!(failure.is_abort() && failure.is_link_loss());
}
