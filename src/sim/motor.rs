//! The indexing motor: travel between index positions, stop-angle and encoder errors, the
//! vibration of moving and settling, lock reports, and the stalled motor of the never-lock fault.
//!
//! Pure: device time (µs) is a parameter.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, TAU};

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::config::{MotorDirection, NeverLockMode, SimConfig};
use super::physics::Reading;
use crate::protocol::MotorState;
use crate::units;

/// How an index command that stalls behaves (the never-lock fault).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Stall {
    /// What the stalled motor reports.
    pub(crate) mode: NeverLockMode,
    /// In fault mode: time from the command to the fault report, µs.
    pub(crate) fault_after_us: u64,
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Locked { position: u8, angle_rad: f64, reported_rad: f64, settle_from_us: Option<u64> },
    Moving { target: u8, from_rad: f64, to_rad: f64, start_us: u64, end_us: u64 },
    Stalled { target: u8, angle_rad: f64, start_us: u64, fault_at_us: Option<u64> },
    Faulted { angle_rad: f64, text: String },
}

/// The motor and its board angle over device time.
#[derive(Debug, Clone)]
pub(crate) struct Motor {
    nominal_rad: Vec<f64>,
    travel_s_per_rad: f64,
    stop_sigma_rad: f64,
    encoder_sigma_rad: f64,
    accel_amplitude_m_s2: f64,
    gyro_amplitude_rad_s: f64,
    frequency_hz: f64,
    decay_s: f64,
    phase: Phase,
    rng: ChaCha8Rng,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

impl Motor {
    /// A motor homed and locked at index 0 at power-up (no settling vibration).
    pub(crate) fn new(config: &SimConfig, rng: ChaCha8Rng) -> Self {
        let m = &config.motor;
        let sign = match m.direction {
            MotorDirection::Positive => 1.0,
            MotorDirection::Negative => -1.0,
        };
        let nominal_rad: Vec<f64> =
            m.index_angles_deg.iter().map(|a| sign * a.to_radians()).collect();
        let home = nominal_rad[0];
        Self {
            nominal_rad,
            travel_s_per_rad: m.travel_time_per_90_deg_s / FRAC_PI_2,
            stop_sigma_rad: m.stop_angle_sigma_deg.to_radians(),
            encoder_sigma_rad: m.encoder_noise_sigma_deg.to_radians(),
            accel_amplitude_m_s2: m.settle_accel_amplitude_ug * units::MICRO_G_M_S2,
            gyro_amplitude_rad_s: m.settle_gyro_amplitude_dph * units::DEG_PER_HOUR_RAD_S,
            frequency_hz: m.settle_frequency_hz,
            decay_s: m.settle_decay_time_s,
            phase: Phase::Locked {
                position: 0,
                angle_rad: home,
                reported_rad: home,
                settle_from_us: None,
            },
            rng,
        }
    }

    /// Number of index positions.
    pub(crate) fn positions(&self) -> usize {
        self.nominal_rad.len()
    }

    /// The state as the sonde reports it.
    pub(crate) fn state(&self) -> MotorState {
        match &self.phase {
            Phase::Locked { position, reported_rad, .. } => MotorState::Locked {
                position: *position,
                // PROTOCOL.md §5: reported in [−π/4, 2π − π/4), i.e. near n·π/2.
                angle_rad: (reported_rad + FRAC_PI_4).rem_euclid(TAU) - FRAC_PI_4,
            },
            Phase::Moving { target, .. } | Phase::Stalled { target, .. } => {
                MotorState::Moving { target: *target }
            }
            Phase::Faulted { text, .. } => MotorState::Fault { text: text.clone() },
        }
    }

    /// True board angle at `t_us`, rad (continuous, not wrapped: the shaft turns back rather
    /// than through a full turn).
    pub(crate) fn angle_at(&self, t_us: u64) -> f64 {
        match &self.phase {
            Phase::Locked { angle_rad, .. }
            | Phase::Stalled { angle_rad, .. }
            | Phase::Faulted { angle_rad, .. } => *angle_rad,
            Phase::Moving { from_rad, to_rad, start_us, end_us, .. } => {
                let span = (end_us - start_us) as f64;
                let tau = if span > 0.0 {
                    (t_us.saturating_sub(*start_us) as f64 / span).min(1.0)
                } else {
                    1.0
                };
                // A smooth (raised-cosine) velocity profile: zero speed at both ends.
                from_rad + (to_rad - from_rad) * 0.5 * (1.0 - (PI * tau).cos())
            }
        }
    }

    /// Vibration the motor adds to the sensors at `t_us`: a steady oscillation while it runs,
    /// decaying exponentially after a stop.
    pub(crate) fn vibration_at(&self, t_us: u64) -> Reading {
        let (since_us, envelope) = match &self.phase {
            Phase::Moving { start_us, .. } | Phase::Stalled { start_us, .. } => (*start_us, 1.0),
            Phase::Locked { settle_from_us: Some(from), .. } => {
                let dt = t_us.saturating_sub(*from) as f64 * 1e-6;
                (*from, (-dt / self.decay_s).exp())
            }
            _ => return Reading::default(),
        };
        if envelope < 1e-9 {
            return Reading::default();
        }
        let arg = TAU * self.frequency_hz * (t_us.saturating_sub(since_us) as f64 * 1e-6);
        Reading {
            gyro_rad_s: envelope * self.gyro_amplitude_rad_s * arg.sin(),
            accel_x_m_s2: envelope * self.accel_amplitude_m_s2 * (arg + PI / 3.0).sin(),
            accel_y_m_s2: envelope * self.accel_amplitude_m_s2 * (arg + 2.0 * PI / 3.0).sin(),
        }
    }

    /// Starts a move to `position` at `now_us` (the caller has checked the position exists and
    /// that the motor is not moving). Returns the state to report now, `Moving`; a command to
    /// the position it is locked at re-locks (a short move with a fresh stop error).
    pub(crate) fn command_index(
        &mut self,
        position: u8,
        now_us: u64,
        stall: Option<Stall>,
    ) -> MotorState {
        let from_rad = self.angle_at(now_us);
        self.phase = match stall {
            Some(stall) => Phase::Stalled {
                target: position,
                angle_rad: from_rad,
                start_us: now_us,
                fault_at_us: match stall.mode {
                    NeverLockMode::MovingForever => None,
                    NeverLockMode::Fault => Some(now_us + stall.fault_after_us),
                },
            },
            None => {
                let to_rad = self.nominal_rad[position as usize]
                    + self.stop_sigma_rad * normal(&mut self.rng);
                let travel_us = ((to_rad - from_rad).abs() * self.travel_s_per_rad * 1e6).round();
                Phase::Moving {
                    target: position,
                    from_rad,
                    to_rad,
                    start_us: now_us,
                    end_us: now_us + travel_us as u64,
                }
            }
        };
        self.state()
    }

    /// Device time of the next state change, if one is pending.
    #[must_use]
    pub(crate) fn next_event_us(&self) -> Option<u64> {
        match &self.phase {
            Phase::Moving { end_us, .. } => Some(*end_us),
            Phase::Stalled { fault_at_us, .. } => *fault_at_us,
            _ => None,
        }
    }

    /// Applies the pending state change if it is due by `until_us`; returns its time and the
    /// new state to report.
    #[must_use]
    pub(crate) fn poll(&mut self, until_us: u64) -> Option<(u64, MotorState)> {
        let due = self.next_event_us().filter(|t| *t <= until_us)?;
        self.phase = match &self.phase {
            Phase::Moving { target, to_rad, .. } => Phase::Locked {
                position: *target,
                angle_rad: *to_rad,
                reported_rad: to_rad + self.encoder_sigma_rad * normal(&mut self.rng),
                settle_from_us: Some(due),
            },
            Phase::Stalled { target, angle_rad, start_us, .. } => Phase::Faulted {
                angle_rad: *angle_rad,
                text: format!(
                    "motor stalled: no lock at index {target} {:.1} s after the command",
                    (due - start_us) as f64 * 1e-6
                ),
            },
            other => other.clone(),
        };
        Some((due, self.state()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn motor(config: &SimConfig) -> Motor {
        Motor::new(config, ChaCha8Rng::seed_from_u64(3))
    }

    #[test]
    fn travel_time_is_proportional_to_the_angle_and_locks_near_the_index() {
        let config = SimConfig::default();
        let mut m = motor(&config);
        assert_eq!(m.command_index(2, 1_000_000, None), MotorState::Moving { target: 2 });
        let end = m.next_event_us().unwrap();
        // 180° at 1.5 s per 90° = 3 s, give or take the stop error (0.02° ⇒ ~0.3 ms).
        assert!((end as f64 - 4_000_000.0).abs() < 5_000.0, "end {end}");
        assert!(m.poll(end - 1).is_none());
        let (t, state) = m.poll(end).unwrap();
        assert_eq!(t, end);
        let MotorState::Locked { position: 2, angle_rad } = state else { panic!("{state:?}") };
        // Stop 0.02° and encoder 0.0001° sigma: 0.2° is far beyond 5 sigma of either.
        assert!((angle_rad.to_degrees() - 180.0).abs() < 0.2);
        assert!((m.angle_at(end + 10).to_degrees() - 180.0).abs() < 0.2);
    }

    #[test]
    fn negative_direction_turns_the_other_way() {
        let mut config = SimConfig::default();
        config.motor.direction = MotorDirection::Negative;
        let mut m = motor(&config);
        m.command_index(1, 0, None);
        let end = m.next_event_us().unwrap();
        let (_, state) = m.poll(end).unwrap();
        let MotorState::Locked { angle_rad, .. } = state else { panic!() };
        // −90° reported in [−45°, 315°) as 270°; the true (continuous) angle stays −90°.
        assert!((angle_rad.to_degrees() - 270.0).abs() < 0.2);
        assert!((m.angle_at(end).to_degrees() + 90.0).abs() < 0.2);
    }

    #[test]
    fn settling_vibration_decays_after_the_stop() {
        let config = SimConfig::default();
        let mut m = motor(&config);
        m.command_index(1, 0, None);
        let end = m.next_event_us().unwrap();
        let _ = m.poll(end);
        let peak = |from_us: u64| {
            (0..1000)
                .map(|k| m.vibration_at(from_us + k * 100).accel_x_m_s2.abs())
                .fold(0.0, f64::max)
        };
        let amplitude = 2000.0 * units::MICRO_G_M_S2;
        // Over the first 0.1 s (> one 12 Hz period) the peak is near the full amplitude; 2 s
        // (8 decay times) later it is below e^-8 of it.
        assert!(peak(end) > 0.6 * amplitude);
        assert!(peak(end + 2_000_000) < amplitude * (-7.5_f64).exp());
    }

    #[test]
    fn stalled_motor_reports_moving_forever_or_a_fault() {
        let config = SimConfig::default();
        let mut m = motor(&config);
        let forever = Stall { mode: NeverLockMode::MovingForever, fault_after_us: 0 };
        assert_eq!(m.command_index(1, 0, Some(forever)), MotorState::Moving { target: 1 });
        assert_eq!(m.next_event_us(), None);
        assert!(m.poll(u64::MAX).is_none());
        let fault = Stall { mode: NeverLockMode::Fault, fault_after_us: 5_000_000 };
        m.command_index(1, 10, Some(fault));
        let (t, state) = m.poll(u64::MAX).unwrap();
        assert_eq!(t, 5_000_010);
        assert!(matches!(state, MotorState::Fault { .. }), "{state:?}");
    }
}
