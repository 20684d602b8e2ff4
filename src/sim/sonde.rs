//! The sans-IO sonde: commands and device time in, protocol messages out. No IO, no clock.
//!
//! [`Sonde::handle`] takes a command received at a device time and returns what the sonde sends
//! (everything due up to that time first, then the reply); [`Sonde::advance`] runs device time
//! forward and returns the samples, motor reports and fault effects due. The output is a pure
//! function of the config (with its seed) and the timed command sequence.

use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::config::{SimConfig, SimConfigError};
use super::faults::{self, FrameDropper, MotorStaller, VibrationBursts, Window};
use super::motor::Motor;
use super::physics::{self, SensorModel};
use super::truth::Truth;
use crate::protocol::codec::DecodeError;
use crate::protocol::{Command, CommandKind, DeviceStatus, Identity, Message, MotorState, Sample};

/// `NFERR` code for a command line the sonde could not decode (`docs/PROTOCOL.md` §7).
pub(crate) fn error_code(error: &DecodeError) -> u16 {
    match error {
        DecodeError::BadChecksum { .. } => 1,
        DecodeError::Overlong => 2,
        DecodeError::Truncated | DecodeError::Malformed { .. } => 3,
        DecodeError::UnknownSentence { .. } => 4,
    }
}

/// RNG stream numbers: one per random subsystem, so each draws independently of the others.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
pub enum RngStream {
    /// Sensor noise and bias processes.
    Sensors = 1,
    /// Motor stop and encoder errors.
    Motor = 2,
    /// Vibration bursts.
    Vibration = 3,
    /// Dropped frames.
    Drop = 4,
    /// Corrupted bytes (used by the pty front).
    Corruption = 5,
    /// Temperature sensor noise.
    Temperature = 6,
}

/// The seeded RNG of one subsystem.
pub fn rng_for(seed: u64, stream: RngStream) -> ChaCha8Rng {
    rng_for_station(seed, stream, 0)
}

/// The seeded RNG of one subsystem at the `station`-th station the sonde was moved to (0: as
/// powered up): each station its own stream, so a repeat station draws fresh noise and the
/// same seed still gives the same numbers station by station.
pub(crate) fn rng_for_station(seed: u64, stream: RngStream, station: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64 | (station << 8));
    rng
}

/// Counters of what the sonde did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SondeStats {
    /// Samples put out.
    pub samples_sent: u64,
    /// Samples lost to the dropped-frames fault.
    pub samples_dropped: u64,
    /// Samples and reports muted by the silence fault.
    pub muted: u64,
    /// Commands handled.
    pub(crate) commands: u64,
    /// Commands ignored during silence.
    pub(crate) commands_ignored: u64,
}

#[derive(Debug, Clone, Copy)]
struct Stream {
    rate_hz: u32,
    start_us: u64,
    /// Index of the next sample: it is due at start + next·1e6/rate.
    next: u64,
}

impl Stream {
    fn next_us(&self) -> u64 {
        self.start_us + self.next * 1_000_000 / u64::from(self.rate_hz)
    }
}

/// The simulated sonde.
#[derive(Debug, Clone)]
pub struct Sonde {
    config: SimConfig,
    truth: Truth,
    earth_rate_body: Vector3<f64>,
    force_body: Vector3<f64>,
    sensors: SensorModel,
    motor: Motor,
    bursts: VibrationBursts,
    dropper: FrameDropper,
    staller: MotorStaller,
    silence: Option<Window>,
    /// Index commands still carried out before the reset fault, until it has happened.
    index_commands_before_reset: Option<u32>,
    clock: faults::StalledClock,
    temperature_rng: ChaCha8Rng,
    now_us: u64,
    stream: Option<Stream>,
    seq: u32,
    /// The unsolicited power-up report (`NFIDN` then `NFMOT`) is still to be sent.
    power_up_pending: bool,
    stats: SondeStats,
}

impl Sonde {
    /// A sonde powered up at device time 0, locked at index 0, not streaming.
    pub fn new(config: &SimConfig) -> Result<Self, SimConfigError> {
        config.validate()?;
        let seed = config.seed;
        let sensors = SensorModel::new(config, rng_for(seed, RngStream::Sensors));
        let truth = Truth::new(config, sensors.turn_on_bias());
        let c = Matrix3::from_fn(|r, k| truth.attitude.dcm_local_to_body[r][k]);
        Ok(Self {
            earth_rate_body: c * physics::earth_rate_local_rad_s(
                config.site.latitude_deg.to_radians(),
            ),
            force_body: c * physics::specific_force_local_m_s2(config.gravity_m_s2()),
            sensors,
            motor: Motor::new(config, rng_for(seed, RngStream::Motor)),
            bursts: VibrationBursts::new(&config.faults, rng_for(seed, RngStream::Vibration)),
            dropper: FrameDropper::new(&config.faults, rng_for(seed, RngStream::Drop)),
            staller: MotorStaller::new(&config.faults),
            silence: faults::silence_window(config),
            index_commands_before_reset: config
                .faults
                .reset
                .enabled
                .then_some(config.faults.reset.after_index_commands),
            clock: faults::StalledClock::new(&config.faults),
            temperature_rng: rng_for(seed, RngStream::Temperature),
            now_us: 0,
            stream: None,
            seq: 0,
            power_up_pending: true,
            stats: SondeStats::default(),
            truth,
            config: config.clone(),
        })
    }

    /// The truth this sonde plays.
    pub(crate) fn truth(&self) -> &Truth {
        &self.truth
    }

    /// Turns the sonde to a new true attitude, its `station`-th move (a sonde moved to the
    /// next station of a hole): the Earth rate and specific force in the body frame follow,
    /// and [`Self::truth`] tells the new attitude. The sensors' biases go on as they were (the
    /// same turn-on); their noise is drawn from the station's own stream from here on
    /// ([`rng_for_station`]), so two stations never share a noise sequence.
    pub(crate) fn set_attitude(&mut self, attitude: super::config::AttitudeConfig, station: u64) {
        self.sensors.reseed(rng_for_station(self.config.seed, RngStream::Sensors, station));
        self.config.attitude = attitude;
        let truth = Truth::new(&self.config, self.sensors.turn_on_bias());
        let c = Matrix3::from_fn(|r, k| truth.attitude.dcm_local_to_body[r][k]);
        let latitude_rad = self.config.site.latitude_deg.to_radians();
        self.earth_rate_body = c * physics::earth_rate_local_rad_s(latitude_rad);
        self.force_body = c * physics::specific_force_local_m_s2(self.config.gravity_m_s2());
        self.truth = truth;
    }

    /// Device time reached so far, µs.
    pub(crate) fn now_us(&self) -> u64 {
        self.now_us
    }

    /// Counters so far.
    pub(crate) fn stats(&self) -> SondeStats {
        self.stats
    }

    /// Current stream rate, Hz (0 when not streaming).
    pub(crate) fn stream_rate_hz(&self) -> u32 {
        self.stream.map_or(0, |s| s.rate_hz)
    }

    /// Device time of the next thing the sonde will do on its own (a sample, a motor report),
    /// or `None` when it is idle until a command arrives.
    #[must_use]
    pub(crate) fn next_event_us(&self) -> Option<u64> {
        if self.power_up_pending {
            return Some(self.now_us);
        }
        let sample = self.stream.map(|s| s.next_us());
        match (sample, self.motor.next_event_us()) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// If the sonde is silent at the current device time, the end of the silence, µs.
    pub(crate) fn silent_until_us(&self) -> Option<u64> {
        self.silence.filter(|w| w.contains(self.now_us)).map(|w| w.end_us)
    }

    fn is_silent(&self, t_us: u64) -> bool {
        self.silence.is_some_and(|w| w.contains(t_us))
    }

    /// Handles `command` received at device time `now_us` (not before [`Self::now_us`]; an
    /// earlier time is taken as the current one). Returns everything due up to `now_us`, then
    /// the reply. During a silence the command is ignored.
    #[must_use]
    pub fn handle(&mut self, command: &Command, now_us: u64) -> Vec<Message> {
        let mut out = self.advance(now_us);
        self.handle_into(command, &mut out);
        out
    }

    /// Like [`Self::handle`] at the current device time, appending to `out`.
    pub(crate) fn handle_into(&mut self, command: &Command, out: &mut Vec<Message>) {
        let now = self.now_us;
        if self.is_silent(now) {
            self.stats.commands_ignored += 1;
            return;
        }
        self.stats.commands += 1;
        match *command {
            Command::Identify => out.push(Message::Identity(Identity {
                model: self.config.identity.model.clone(),
                serial: self.config.identity.serial.clone(),
                firmware: self.config.identity.firmware.clone(),
                protocol_version: self.config.identity.protocol_version,
            })),
            Command::Status => {
                let temperature_c = self.reported_temperature_c(now);
                out.push(Message::Status(DeviceStatus {
                    motor: self.motor.state(),
                    stream_rate_hz: self.stream_rate_hz(),
                    temperature_c,
                    device_time_us: self.clock.stamp(now),
                }));
            }
            Command::Index { position } => {
                let positions = self.motor.positions();
                if usize::from(position) >= positions {
                    out.push(Message::Nak {
                        command: CommandKind::Index,
                        reason: format!(
                            "no index position {position}: this sonde has 0..={}",
                            positions - 1
                        ),
                    });
                    return;
                }
                if matches!(self.motor.state(), MotorState::Moving { .. }) {
                    out.push(Message::Nak {
                        command: CommandKind::Index,
                        reason: "motor busy: still moving".into(),
                    });
                    return;
                }
                match &mut self.index_commands_before_reset {
                    Some(0) => {
                        self.index_commands_before_reset = None;
                        self.reset();
                        return;
                    }
                    Some(n) => *n -= 1,
                    None => {}
                }
                out.push(Message::Ack(CommandKind::Index));
                let stall = self.staller.next_index();
                let state = self.motor.command_index(position, now, stall);
                out.push(Message::Motor(state));
            }
            Command::Stream { rate_hz } => {
                let max = self.config.stream.max_rate_hz;
                if rate_hz > max {
                    out.push(Message::Nak {
                        command: CommandKind::Stream,
                        reason: format!("rate {rate_hz} Hz above the maximum {max} Hz"),
                    });
                    return;
                }
                if rate_hz > 0 && self.stream.is_none() {
                    // A stream started from the stopped state restarts seq (PROTOCOL.md §5); a
                    // rate change of a running stream keeps counting.
                    self.seq = 0;
                }
                self.stream = (rate_hz > 0).then_some(Stream { rate_hz, start_us: now, next: 1 });
                out.push(Message::Ack(CommandKind::Stream));
            }
        }
    }

    /// The `NFERR` report of a command line the sonde could not decode, at the current device
    /// time; nothing during a silence.
    #[must_use]
    pub(crate) fn bad_command(&mut self, error: &DecodeError) -> Option<Message> {
        if self.is_silent(self.now_us) {
            self.stats.commands_ignored += 1;
            return None;
        }
        Some(Message::Error { code: error_code(error), text: format!("command ignored: {error}") })
    }

    /// Runs device time forward to `until_us` and returns what the sonde sends meanwhile.
    #[must_use]
    pub(crate) fn advance(&mut self, until_us: u64) -> Vec<Message> {
        let mut out = Vec::new();
        self.advance_into(until_us, &mut out);
        out
    }

    /// Like [`Self::advance`], appending to `out`.
    pub fn advance_into(&mut self, until_us: u64, out: &mut Vec<Message>) {
        self.advance_bounded_into(until_us, usize::MAX, out);
    }

    /// Like [`Self::advance_into`] but processes at most `max_events` events; returns whether
    /// `until_us` was reached (if not, device time stands at the last event processed).
    pub(crate) fn advance_bounded_into(
        &mut self,
        until_us: u64,
        max_events: usize,
        out: &mut Vec<Message>,
    ) -> bool {
        let mut events = 0usize;
        if self.power_up_pending {
            // PROTOCOL.md §6: an unsolicited identity on power-up, then the motor state.
            self.power_up_pending = false;
            let mut report = Vec::with_capacity(2);
            self.handle_into(&Command::Identify, &mut report);
            report.push(Message::Motor(self.motor.state()));
            for message in report {
                self.emit(self.now_us, message, out);
            }
        }
        loop {
            let sample_us = self.stream.map_or(u64::MAX, |s| s.next_us());
            let motor_us = self.motor.next_event_us().unwrap_or(u64::MAX);
            let t = sample_us.min(motor_us);
            if t > until_us {
                break;
            }
            if events == max_events {
                return false;
            }
            events += 1;
            // A motor report due at the same time as a sample goes first.
            if motor_us <= sample_us {
                if let Some((at, state)) = self.motor.poll(t) {
                    self.emit(at, Message::Motor(state), out);
                }
            } else {
                let sample = self.sample(t);
                if self.dropper.drop_next() {
                    self.stats.samples_dropped += 1;
                } else {
                    self.emit(t, Message::Sample(sample), out);
                }
            }
        }
        self.now_us = self.now_us.max(until_us);
        true
    }

    /// The reset fault: as at power-up, the stream stopped and the unsolicited report due
    /// (the motor stays where it is).
    fn reset(&mut self) {
        self.stream = None;
        let firmware = &self.config.faults.reset.firmware;
        if !firmware.is_empty() {
            self.config.identity.firmware = firmware.clone();
        }
        self.power_up_pending = true;
    }

    fn emit(&mut self, t_us: u64, message: Message, out: &mut Vec<Message>) {
        self.now_us = self.now_us.max(t_us);
        if self.is_silent(t_us) {
            self.stats.muted += 1;
            return;
        }
        if matches!(message, Message::Sample(_)) {
            self.stats.samples_sent += 1;
        }
        out.push(message);
    }

    fn reported_temperature_c(&mut self, t_us: u64) -> f64 {
        let t = &self.config.temperature;
        let noise: f64 = StandardNormal.sample(&mut self.temperature_rng);
        let true_c = physics::board_temperature_c(&self.config, t_us as f64 * 1e-6);
        physics::quantise(true_c + t.noise_c * noise, t.lsb_c)
    }

    /// The sample due at `t_us`; consumes its sequence number and its random draws whether or
    /// not it is then dropped or muted, so faults do not change the other samples.
    fn sample(&mut self, t_us: u64) -> Sample {
        let stream = self.stream.as_mut().expect("sample only while streaming");
        stream.next += 1;
        let rate_hz = f64::from(stream.rate_hz);
        let t_s = t_us as f64 * 1e-6;
        let to_board = physics::body_to_board(self.motor.angle_at(t_us));
        let disturbance = self.motor.vibration_at(t_us) + self.bursts.disturbance(t_us);
        let temperature = physics::board_temperature_c(&self.config, t_s);
        let r = self.sensors.measure(
            t_s,
            rate_hz,
            &(to_board * self.earth_rate_body),
            &(to_board * self.force_body),
            temperature,
            disturbance,
        );
        let seq = self.seq;
        self.seq = self.seq.wrapping_add(1);
        Sample {
            seq,
            device_time_us: self.clock.stamp_sample(t_us),
            gyro_rad_s: r.gyro_rad_s,
            accel_x_m_s2: r.accel_x_m_s2,
            accel_y_m_s2: r.accel_y_m_s2,
            temperature_c: self.reported_temperature_c(t_us),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units;

    fn quiet_config() -> SimConfig {
        let mut c = SimConfig::default();
        c.motor.settle_accel_amplitude_ug = 0.0;
        c.motor.settle_gyro_amplitude_dph = 0.0;
        c
    }

    fn samples(messages: &[Message]) -> Vec<Sample> {
        messages
            .iter()
            .filter_map(|m| if let Message::Sample(s) = m { Some(*s) } else { None })
            .collect()
    }

    #[test]
    fn each_station_draws_its_own_noise_and_the_same_seed_replays_it() {
        let attitude = super::super::config::AttitudeConfig {
            roll_deg: 0.0,
            pitch_deg: 20.0,
            yaw_deg: -170.0,
        };
        let at_station = |station: u64| {
            let mut sonde = Sonde::new(&quiet_config()).unwrap();
            sonde.set_attitude(attitude.clone(), station);
            dwell(&mut sonde, 0, 100, 50)
        };
        let gyro = |samples: &[Sample]| samples.iter().map(|s| s.gyro_rad_s).collect::<Vec<_>>();
        // The same station of the same seed: the same numbers (reproducible)...
        assert_eq!(gyro(&at_station(1)), gyro(&at_station(1)));
        // ... another station at the same place (a repeat): other numbers.
        let (first, repeat) = (gyro(&at_station(1)), gyro(&at_station(3)));
        assert!(first.iter().zip(&repeat).all(|(a, b)| a != b), "{first:?} {repeat:?}");
    }

    /// Indexes to `position`, waits for the lock, streams `n` samples at `rate_hz`, stops.
    fn dwell(sonde: &mut Sonde, position: u8, rate_hz: u32, n: u64) -> Vec<Sample> {
        let now = sonde.now_us();
        let _power_up_report = sonde.advance(now);
        let reply = sonde.handle(&Command::Index { position }, now);
        assert_eq!(reply[0], Message::Ack(CommandKind::Index));
        if let Some(lock) = sonde.next_event_us() {
            let out = sonde.advance(lock);
            assert!(matches!(out.last(), Some(Message::Motor(MotorState::Locked { .. }))));
        }
        let now = sonde.now_us();
        let _ = sonde.handle(&Command::Stream { rate_hz }, now);
        let out = sonde.advance(now + n * 1_000_000 / u64::from(rate_hz));
        let now = sonde.now_us();
        let _ = sonde.handle(&Command::Stream { rate_hz: 0 }, now);
        samples(&out)
    }

    #[test]
    fn identifies_acks_and_naks() {
        let mut s = Sonde::new(&SimConfig::default()).unwrap();
        // Power-up report first (PROTOCOL.md §6), once.
        let out = s.advance(0);
        assert!(
            matches!(&out[..], [Message::Identity(i), Message::Motor(MotorState::Locked { position: 0, .. })]
            if i.model == "NF-SIM" && i.protocol_version == crate::protocol::codec::PROTOCOL_VERSION),
            "{out:?}"
        );
        let out = s.handle(&Command::Identify, 0);
        assert!(matches!(&out[..], [Message::Identity(i)] if i.model == "NF-SIM"));
        let out = s.handle(&Command::Index { position: 4 }, 0);
        assert!(matches!(&out[..], [Message::Nak { command: CommandKind::Index, .. }]));
        let out = s.handle(&Command::Stream { rate_hz: 20_000 }, 0);
        assert!(matches!(&out[..], [Message::Nak { command: CommandKind::Stream, .. }]));
        let out = s.handle(&Command::Status, 5);
        let [Message::Status(st)] = &out[..] else { panic!("{out:?}") };
        assert_eq!(st.device_time_us, 5);
        assert_eq!(st.motor, MotorState::Locked { position: 0, angle_rad: 0.0 });
    }

    #[test]
    fn index_while_moving_is_refused_and_the_same_index_relocks() {
        let mut s = Sonde::new(&SimConfig::default()).unwrap();
        let _ = s.advance(0);
        let out = s.handle(&Command::Index { position: 1 }, 0);
        assert_eq!(
            out,
            [Message::Ack(CommandKind::Index), Message::Motor(MotorState::Moving { target: 1 })]
        );
        let out = s.handle(&Command::Index { position: 2 }, 10);
        assert!(matches!(&out[..], [Message::Nak { command: CommandKind::Index, .. }]), "{out:?}");
        let lock = s.next_event_us().unwrap();
        let _ = s.advance(lock);
        let out = s.handle(&Command::Index { position: 1 }, lock);
        assert_eq!(out[1], Message::Motor(MotorState::Moving { target: 1 }), "{out:?}");
        let relock = s.next_event_us().unwrap();
        let out = s.advance(relock);
        assert!(
            matches!(&out[..], [Message::Motor(MotorState::Locked { position: 1, .. })]),
            "{out:?}"
        );
    }

    #[test]
    fn restarting_a_stream_restarts_seq_but_a_rate_change_does_not() {
        let mut s = Sonde::new(&SimConfig::default()).unwrap();
        let _ = s.handle(&Command::Stream { rate_hz: 10 }, 0);
        let first = samples(&s.advance(1_000_000));
        let _ = s.handle(&Command::Stream { rate_hz: 20 }, 1_000_000);
        let changed = samples(&s.advance(2_000_000));
        assert_eq!(changed[0].seq, first.len() as u32);
        let _ = s.handle(&Command::Stream { rate_hz: 0 }, 2_000_000);
        let _ = s.handle(&Command::Stream { rate_hz: 20 }, 3_000_000);
        let restarted = samples(&s.advance(4_000_000));
        assert_eq!(restarted[0].seq, 0);
        assert_eq!(restarted[0].device_time_us, 3_050_000);
    }

    #[test]
    fn samples_are_on_a_time_grid_with_consecutive_seq() {
        let mut s = Sonde::new(&SimConfig::default()).unwrap();
        let _ = s.handle(&Command::Stream { rate_hz: 3 }, 1000);
        let out = samples(&s.advance(1000 + 2_000_000));
        let times: Vec<u64> = out.iter().map(|s| s.device_time_us).collect();
        assert_eq!(times, [334_333, 667_666, 1_001_000, 1_334_333, 1_667_666, 2_001_000]);
        assert!(out.iter().enumerate().all(|(i, s)| s.seq == i as u32));
    }

    #[test]
    fn noise_free_dwell_means_follow_the_reference_sign_table() {
        // With noise off every sample equals ideal + bias (to the LSB): check the per-index
        // sign table end to end through the motor and the stream.
        let mut config = quiet_config();
        config.gyro.arw_deg_rt_h = 0.0;
        config.accel.noise_ug_rt_hz = 0.0;
        config.motor.stop_angle_sigma_deg = 0.0;
        config.attitude = super::super::config::AttitudeConfig {
            roll_deg: 20.0,
            pitch_deg: -35.0,
            yaw_deg: 123.0,
        };
        let mut s = Sonde::new(&config).unwrap();
        let w = s.truth().earth_rate_body_rad_s;
        let f = s.truth().specific_force_body_m_s2;
        let b = s.truth().biases.clone();
        let expected =
            [(w[1], f[0], f[1]), (w[0], -f[1], f[0]), (-w[1], -f[0], -f[1]), (-w[0], f[1], -f[0])];
        for (n, (g, ax, ay)) in expected.into_iter().enumerate() {
            for sample in dwell(&mut s, n as u8, 100, 10) {
                let lsb_g = 0.001 * units::DEG_PER_HOUR_RAD_S;
                assert!((sample.gyro_rad_s - g - b.gyro_rad_s).abs() <= lsb_g, "index {n}");
                let lsb_a = units::MICRO_G_M_S2;
                assert!((sample.accel_x_m_s2 - ax - b.accel_x_m_s2).abs() <= lsb_a, "index {n}");
                assert!((sample.accel_y_m_s2 - ay - b.accel_y_m_s2).abs() <= lsb_a, "index {n}");
            }
        }
    }

    #[test]
    fn same_seed_same_output_different_seed_different_noise() {
        let run = |seed| {
            let config = SimConfig { seed, ..SimConfig::default() };
            let mut s = Sonde::new(&config).unwrap();
            dwell(&mut s, 1, 100, 50)
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn dropped_frames_leave_seq_gaps_without_changing_the_other_samples() {
        let mut config = SimConfig::default();
        let clean = dwell(&mut Sonde::new(&config).unwrap(), 0, 1000, 5000);
        config.faults.drop.enabled = true;
        config.faults.drop.frame_rate = 0.01;
        let mut sonde = Sonde::new(&config).unwrap();
        let dropped = dwell(&mut sonde, 0, 1000, 5000);
        let lost = clean.len() - dropped.len();
        assert_eq!(lost as u64, sonde.stats().samples_dropped);
        // Binomial(5000, 0.01): mean 50, sigma 7; 20..80 is over 4 sigma.
        assert!((20..80).contains(&lost), "{lost}");
        // Every surviving sample is bit-identical to the clean run's sample of the same seq.
        for s in &dropped {
            assert_eq!(*s, clean[s.seq as usize]);
        }
    }

    #[test]
    fn silence_mutes_output_and_ignores_commands_then_resumes_with_a_gap() {
        let mut config = SimConfig::default();
        config.faults.silence.enabled = true;
        config.faults.silence.start_s = 1.0;
        config.faults.silence.duration_s = 2.0;
        let mut s = Sonde::new(&config).unwrap();
        let _ = s.handle(&Command::Stream { rate_hz: 10 }, 0);
        let out = samples(&s.advance(1_500_000));
        assert_eq!(out.last().unwrap().device_time_us, 900_000);
        assert_eq!(s.silent_until_us(), Some(3_000_000));
        assert!(s.handle(&Command::Identify, 1_600_000).is_empty());
        let out = samples(&s.advance(3_500_000));
        assert_eq!(out[0].device_time_us, 3_000_000);
        // 20 samples (1.0 s .. 2.9 s) were muted but their seq numbers consumed.
        assert_eq!(out[0].seq, 29);
        assert_eq!(s.stats().muted, 20);
        assert_eq!(s.stats().commands_ignored, 1);
    }

    #[test]
    fn the_reset_fault_stops_the_stream_and_identifies_anew_unasked() {
        let mut config = SimConfig::default();
        config.identity.protocol_version = 7;
        config.faults.reset.enabled = true;
        config.faults.reset.after_index_commands = 1;
        config.faults.reset.firmware = "9.9.9".into();
        let mut s = Sonde::new(&config).unwrap();
        dwell(&mut s, 1, 10, 1);
        let now = s.now_us();
        let _ = s.handle(&Command::Stream { rate_hz: 10 }, now);
        // The second index command resets the sonde instead of moving the board.
        assert!(s.handle(&Command::Index { position: 2 }, now).is_empty());
        assert_eq!(s.stream_rate_hz(), 0);
        let out = s.advance(now + 1_000_000);
        assert!(
            matches!(&out[..], [Message::Identity(i), Message::Motor(MotorState::Locked { position: 1, .. })]
                if i.firmware == "9.9.9" && i.protocol_version == 7),
            "{out:?}"
        );
        // Once only: the next index command works, and a new stream starts at seq 0.
        let out = s.handle(&Command::Index { position: 2 }, now + 1_000_000);
        assert_eq!(out[0], Message::Ack(CommandKind::Index));
        let _ = s.advance(s.next_event_us().unwrap());
        let now = s.now_us();
        let _ = s.handle(&Command::Stream { rate_hz: 10 }, now);
        assert_eq!(samples(&s.advance(now + 1_000_000))[0].seq, 0);
    }

    #[test]
    fn a_stalled_clock_freezes_or_creeps_the_stamps_while_frames_keep_coming() {
        use super::super::config::ClockStallMode;
        for (mode, step_us) in [(ClockStallMode::Frozen, 0), (ClockStallMode::Creep, 1)] {
            let mut config = SimConfig::default();
            config.faults.clock.enabled = true;
            config.faults.clock.start_s = 1.0;
            config.faults.clock.mode = mode;
            let clean = {
                let mut s = Sonde::new(&SimConfig::default()).unwrap();
                let _ = s.handle(&Command::Stream { rate_hz: 10 }, 0);
                samples(&s.advance(3_000_000))
            };
            let mut s = Sonde::new(&config).unwrap();
            let _ = s.handle(&Command::Stream { rate_hz: 10 }, 0);
            let out = samples(&s.advance(3_000_000));
            // Same frames at the same rate, consecutive seqs, same readings: only the stamps.
            assert_eq!(out.len(), clean.len());
            for (k, (got, want)) in out.iter().zip(&clean).enumerate() {
                assert_eq!((got.seq, got.gyro_rad_s), (want.seq, want.gyro_rad_s));
                let expected = if want.device_time_us < 1_000_000 {
                    want.device_time_us
                } else {
                    1_000_000 + step_us * (k as u64 - 9)
                };
                assert_eq!(got.device_time_us, expected, "{mode:?} sample {k}");
            }
            let now = s.now_us();
            let status = s.handle(&Command::Status, now);
            let Some(Message::Status(status)) = status.first() else { panic!("{status:?}") };
            assert_eq!(status.device_time_us, 1_000_000 + step_us * 21, "{mode:?}");
        }
    }

    #[test]
    fn never_locking_motor_reports_moving_then_a_fault() {
        let mut config = SimConfig::default();
        config.faults.motor.enabled = true;
        config.faults.motor.after_index_commands = 1;
        config.faults.motor.mode = super::super::config::NeverLockMode::Fault;
        config.faults.motor.fault_after_s = 4.0;
        let mut s = Sonde::new(&config).unwrap();
        dwell(&mut s, 1, 10, 1);
        let now = s.now_us();
        let out = s.handle(&Command::Index { position: 2 }, now);
        assert_eq!(out.last(), Some(&Message::Motor(MotorState::Moving { target: 2 })));
        assert_eq!(s.next_event_us(), Some(now + 4_000_000));
        let out = s.advance(now + 10_000_000);
        assert!(matches!(&out[..], [Message::Motor(MotorState::Fault { .. })]), "{out:?}");
    }

    #[test]
    fn vibration_burst_inflates_the_scatter_inside_its_window() {
        let mut config = quiet_config();
        config.faults.vibration.enabled = true;
        config.faults.vibration.start_times_s = vec![2.0];
        config.faults.vibration.duration_s = 1.0;
        let mut s = Sonde::new(&config).unwrap();
        let _ = s.handle(&Command::Stream { rate_hz: 100 }, 0);
        let out = samples(&s.advance(4_000_000));
        let spread = |from: u64, to: u64| {
            let xs: Vec<f64> = out
                .iter()
                .filter(|s| (from..to).contains(&s.device_time_us))
                .map(|s| s.accel_x_m_s2)
                .collect();
            let m = xs.iter().sum::<f64>() / xs.len() as f64;
            (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
        };
        let quiet = spread(0, 2_000_000) / units::MICRO_G_M_S2;
        let shaken = spread(2_000_000, 3_000_000) / units::MICRO_G_M_S2;
        // Quiet: 134 µg/√Hz·√100 = 1342 µg; shaken: √(1342² + 20000²) ≈ 20045 µg. 100 samples
        // give the sample sigma to ~7 %: the thresholds are far outside that.
        assert!((quiet / 1342.0 - 1.0).abs() < 0.25, "{quiet}");
        assert!(shaken > 15_000.0, "{shaken}");
    }
}
