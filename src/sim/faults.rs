//! The injectable faults: vibration bursts, dropped frames, a stalling motor, silence, unplug
//! windows, corrupted bytes and a stalling clock. Each is off unless switched on in the config; each random one
//! draws from its own RNG stream, so switching one on does not change the others' numbers.
//!
//! Pure: device time (µs) is a parameter.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::config::{ClockStallMode, FaultsConfig, SimConfig};
use super::motor::Stall;
use super::physics::Reading;
use crate::units;

fn seconds_to_us(s: f64) -> u64 {
    (s * 1e6).round() as u64
}

/// Vibration bursts at configured and at random (Poisson) times.
#[derive(Debug, Clone)]
pub(crate) struct VibrationBursts {
    enabled: bool,
    duration_us: u64,
    accel_sigma_m_s2: f64,
    gyro_sigma_rad_s: f64,
    /// Configured starts not yet reached, sorted descending (pop from the end).
    fixed_starts_us: Vec<u64>,
    mean_gap_s: Option<f64>,
    next_random_us: u64,
    /// End of the latest burst started so far.
    active_until_us: u64,
    /// Bursts started so far, as (start, end) µs, for the record.
    started: Vec<(u64, u64)>,
    rng: ChaCha8Rng,
}

impl VibrationBursts {
    /// Schedule from the config; random starts are drawn from `rng`.
    pub(crate) fn new(config: &FaultsConfig, mut rng: ChaCha8Rng) -> Self {
        let v = &config.vibration;
        let mut fixed_starts_us: Vec<u64> =
            v.start_times_s.iter().map(|s| seconds_to_us(*s)).collect();
        fixed_starts_us.sort_unstable_by(|a, b| b.cmp(a));
        let mean_gap_s = (v.random_rate_per_h > 0.0).then(|| 3600.0 / v.random_rate_per_h);
        let next_random_us = match mean_gap_s {
            Some(gap) => seconds_to_us(exponential(&mut rng, gap)),
            None => u64::MAX,
        };
        Self {
            enabled: v.enabled,
            duration_us: seconds_to_us(v.duration_s),
            accel_sigma_m_s2: v.accel_sigma_ug * units::MICRO_G_M_S2,
            gyro_sigma_rad_s: v.gyro_sigma_dph * units::DEG_PER_HOUR_RAD_S,
            fixed_starts_us,
            mean_gap_s,
            next_random_us,
            active_until_us: 0,
            started: Vec::new(),
            rng,
        }
    }

    /// The shaking added to a sample at `t_us` (zero outside bursts). Times must not decrease.
    pub(crate) fn disturbance(&mut self, t_us: u64) -> Reading {
        if !self.enabled {
            return Reading::default();
        }
        loop {
            let fixed = self.fixed_starts_us.last().copied().unwrap_or(u64::MAX);
            let next = fixed.min(self.next_random_us);
            if next > t_us {
                break;
            }
            if fixed <= self.next_random_us {
                self.fixed_starts_us.pop();
            } else {
                let gap = self.mean_gap_s.unwrap_or(f64::INFINITY);
                self.next_random_us = next + seconds_to_us(exponential(&mut self.rng, gap)).max(1);
            }
            let end = next + self.duration_us;
            self.active_until_us = self.active_until_us.max(end);
            self.started.push((next, end));
        }
        if t_us >= self.active_until_us {
            return Reading::default();
        }
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        Reading {
            gyro_rad_s: self.gyro_sigma_rad_s * n(),
            accel_x_m_s2: self.accel_sigma_m_s2 * n(),
            accel_y_m_s2: self.accel_sigma_m_s2 * n(),
        }
    }

    #[cfg(test)]
    /// Bursts started so far, (start, end) in µs of device time.
    pub(crate) fn started(&self) -> &[(u64, u64)] {
        &self.started
    }
}

fn exponential(rng: &mut ChaCha8Rng, mean: f64) -> f64 {
    // 1 − U is in (0, 1], so the logarithm is finite.
    let u: f64 = rng.random();
    -mean * (1.0 - u).ln()
}

/// Drops sample frames at random with the configured rate.
#[derive(Debug, Clone)]
pub(crate) struct FrameDropper {
    rate: f64,
    rng: ChaCha8Rng,
}

impl FrameDropper {
    /// From the config (rate 0 when switched off).
    pub(crate) fn new(config: &FaultsConfig, rng: ChaCha8Rng) -> Self {
        let rate = if config.drop.enabled { config.drop.frame_rate } else { 0.0 };
        Self { rate, rng }
    }

    /// Whether the next sample frame is lost.
    pub(crate) fn drop_next(&mut self) -> bool {
        self.rate > 0.0 && self.rng.random::<f64>() < self.rate
    }
}

/// Decides which index commands stall (the never-lock fault).
#[derive(Debug, Clone)]
pub(crate) struct MotorStaller {
    stall: Option<(u32, Stall)>,
    index_commands: u32,
}

impl MotorStaller {
    /// From the config.
    pub(crate) fn new(config: &FaultsConfig) -> Self {
        let m = &config.motor;
        let stall = m.enabled.then_some((
            m.after_index_commands,
            Stall { mode: m.mode, fault_after_us: seconds_to_us(m.fault_after_s) },
        ));
        Self { stall, index_commands: 0 }
    }

    /// Called once per accepted index command: whether this one stalls.
    pub(crate) fn next_index(&mut self) -> Option<Stall> {
        let n = self.index_commands;
        self.index_commands = self.index_commands.saturating_add(1);
        self.stall.filter(|(after, _)| n >= *after).map(|(_, stall)| stall)
    }
}

/// A window of device time, µs: `start <= t < end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Window {
    /// First µs inside.
    pub(crate) start_us: u64,
    /// First µs after.
    pub(crate) end_us: u64,
}

impl Window {
    /// Whether `t_us` is inside.
    pub(crate) fn contains(&self, t_us: u64) -> bool {
        (self.start_us..self.end_us).contains(&t_us)
    }
}

/// The timestamps a sonde with a stalling clock reports.
#[derive(Debug, Clone)]
pub(crate) struct StalledClock {
    /// When it stalls and how, if switched on.
    stall: Option<(u64, ClockStallMode)>,
    /// Samples stamped since the stall (the creep's microseconds).
    stamped: u64,
}

impl StalledClock {
    /// From the config.
    pub(crate) fn new(config: &FaultsConfig) -> Self {
        let c = &config.clock;
        Self { stall: c.enabled.then_some((seconds_to_us(c.start_s), c.mode)), stamped: 0 }
    }

    /// The timestamp of a sample taken at the true device time `t_us`.
    pub(crate) fn stamp_sample(&mut self, t_us: u64) -> u64 {
        let stamp = self.stamp(t_us);
        if self.stall.is_some_and(|(start, _)| t_us >= start) {
            self.stamped += 1;
        }
        stamp
    }

    /// The timestamp of a report (status) at `t_us`; it does not move the creep.
    pub(crate) fn stamp(&self, t_us: u64) -> u64 {
        match self.stall {
            Some((start, mode)) if t_us >= start => match mode {
                ClockStallMode::Frozen => start,
                ClockStallMode::Creep => start.saturating_add(self.stamped),
            },
            _ => t_us,
        }
    }
}

/// The silence window, if switched on.
pub(crate) fn silence_window(config: &SimConfig) -> Option<Window> {
    let s = &config.faults.silence;
    s.enabled.then(|| {
        let start_us = seconds_to_us(s.start_s);
        Window { start_us, end_us: start_us + seconds_to_us(s.duration_s) }
    })
}

/// The unplug window, if switched on.
pub(crate) fn unplug_window(config: &SimConfig) -> Option<Window> {
    let u = &config.faults.unplug;
    u.enabled.then(|| {
        let start_us = seconds_to_us(u.start_s);
        Window { start_us, end_us: start_us + seconds_to_us(u.duration_s) }
    })
}

/// Flips one random bit in bytes chosen at random with the configured rate. The choice depends
/// only on the seed and the byte count, so the same byte stream is corrupted the same way.
#[derive(Debug, Clone)]
pub(crate) struct ByteCorruptor {
    rate: f64,
    /// Bytes to pass before the next corrupted one.
    skip: u64,
    corrupted: u64,
    rng: ChaCha8Rng,
}

impl ByteCorruptor {
    /// From the config (rate 0 when switched off).
    pub(crate) fn new(config: &FaultsConfig, rng: ChaCha8Rng) -> Self {
        let rate = if config.corruption.enabled { config.corruption.byte_rate } else { 0.0 };
        let mut c = Self { rate, skip: 0, corrupted: 0, rng };
        c.skip = c.draw_skip();
        c
    }

    fn draw_skip(&mut self) -> u64 {
        if self.rate <= 0.0 {
            return u64::MAX;
        }
        if self.rate >= 1.0 {
            return 0;
        }
        // Geometric gap between corrupted bytes: one draw per corruption, not per byte.
        let u: f64 = self.rng.random();
        let gap = (1.0 - u).ln() / (1.0 - self.rate).ln();
        if gap.is_finite() { gap.floor().min(u64::MAX as f64) as u64 } else { u64::MAX }
    }

    /// Corrupts `bytes` in place (a continuation of all bytes passed before).
    pub(crate) fn apply(&mut self, bytes: &mut [u8]) {
        let mut i = 0usize;
        while i < bytes.len() {
            let remaining = (bytes.len() - i) as u64;
            if self.skip >= remaining {
                self.skip -= remaining;
                return;
            }
            i += self.skip as usize;
            let bit = self.rng.random_range(0..8u32);
            bytes[i] ^= 1 << bit;
            self.corrupted += 1;
            i += 1;
            self.skip = self.draw_skip();
        }
    }

    /// Bytes corrupted so far.
    pub(crate) fn corrupted(&self) -> u64 {
        self.corrupted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rng(stream: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(stream)
    }

    #[test]
    fn corruption_rate_matches_and_is_deterministic() {
        let mut config = FaultsConfig::default();
        config.corruption.enabled = true;
        config.corruption.byte_rate = 0.01;
        let clean = vec![b'A'; 200_000];
        let mut a = clean.clone();
        let mut c = ByteCorruptor::new(&config, rng(1));
        // Chunking must not matter.
        for chunk in a.chunks_mut(777) {
            c.apply(chunk);
        }
        let mut b = clean.clone();
        ByteCorruptor::new(&config, rng(1)).apply(&mut b);
        assert_eq!(a, b);
        let changed = a.iter().zip(&clean).filter(|(x, y)| x != y).count() as f64;
        assert_eq!(changed as u64, c.corrupted());
        // Binomial(200000, 0.01): mean 2000, sigma 44.5; ±250 is over 5 sigma.
        assert!((changed - 2000.0).abs() < 250.0, "{changed}");
        // Exactly one bit flipped in every corrupted byte.
        assert!(a.iter().zip(&clean).all(|(x, y)| (x ^ y).count_ones() <= 1));
    }

    #[test]
    fn switched_off_faults_do_nothing() {
        let config = FaultsConfig::default();
        let mut bytes = vec![7u8; 10_000];
        ByteCorruptor::new(&config, rng(1)).apply(&mut bytes);
        assert!(bytes.iter().all(|b| *b == 7));
        let mut d = FrameDropper::new(&config, rng(2));
        assert!((0..10_000).all(|_| !d.drop_next()));
        let mut v = VibrationBursts::new(&config, rng(3));
        assert_eq!(v.disturbance(1_000_000), Reading::default());
        assert_eq!(MotorStaller::new(&config).next_index(), None);
    }

    #[test]
    fn configured_bursts_shake_only_inside_their_window() {
        let mut config = FaultsConfig::default();
        config.vibration.enabled = true;
        config.vibration.start_times_s = vec![2.0];
        config.vibration.duration_s = 1.0;
        let mut v = VibrationBursts::new(&config, rng(3));
        assert_eq!(v.disturbance(1_999_999), Reading::default());
        assert_ne!(v.disturbance(2_000_000), Reading::default());
        assert_ne!(v.disturbance(2_999_999), Reading::default());
        assert_eq!(v.disturbance(3_000_000), Reading::default());
        assert_eq!(v.started(), &[(2_000_000, 3_000_000)]);
    }

    #[test]
    fn random_bursts_arrive_at_the_configured_rate() {
        let mut config = FaultsConfig::default();
        config.vibration.enabled = true;
        config.vibration.random_rate_per_h = 60.0;
        config.vibration.duration_s = 0.0;
        let mut v = VibrationBursts::new(&config, rng(4));
        v.disturbance(100 * 3_600_000_000);
        // Poisson with mean 6000 in 100 h: sigma 77; ±400 is over 5 sigma.
        let n = v.started().len() as f64;
        assert!((n - 6000.0).abs() < 400.0, "{n}");
    }

    #[test]
    fn motor_stalls_from_the_configured_command_on() {
        let mut config = FaultsConfig::default();
        config.motor.enabled = true;
        config.motor.after_index_commands = 2;
        let mut s = MotorStaller::new(&config);
        assert_eq!(s.next_index(), None);
        assert_eq!(s.next_index(), None);
        assert!(s.next_index().is_some());
        assert!(s.next_index().is_some());
    }
}
