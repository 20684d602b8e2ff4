//! What the solver and the survey sequencer need, derived from a validated [`Config`]: the
//! [`SolverConfig`] and the plain numbers of [`SurveySettings`].

use std::time::Duration;

use nalgebra::Matrix3;

use super::{Config, DEFAULT_FALSE_ALARM_PROBABILITY};
use crate::solver::{Calibration, Noise, Prior, Site, SolverConfig, Threshold};
use crate::units;

/// Free-air gravity gradient, (m/s²)/m: normal gravity falls by 0.3086 mGal per metre of height.
pub const FREE_AIR_GRADIENT_S2: f64 = 3.086e-6;

/// A 1-sigma figure for each sensor (the accelerometer figure holds for each axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSigmas {
    /// Gyro, rad/s.
    pub gyro_rad_s: f64,
    /// Each accelerometer axis, m/s².
    pub accel_m_s2: f64,
}

/// The survey plan and its quality limits, in plain numbers for the sequencer.
///
/// Times the sequencer measures in *device* time (settle, dwell) come as seconds and as
/// microseconds of the sonde's sample clock (`Sample::device_time_us`); timeouts it measures in
/// *wall* time come as [`Duration`]s.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveySettings {
    /// Index positions to dwell at, in order (distinct, each 0..=3, at least 3).
    pub positions: Vec<u8>,
    /// Put the board angle the motor reports with each lock into
    /// `IndexAverage::board_angle_rad` (else leave it `None` so the calibration's angles hold).
    pub use_measured_board_angles: bool,
    /// Stream rate to request from the sonde (`Command::Stream { rate_hz }`), Hz.
    pub sample_rate_hz: u32,
    /// Device time to discard after each lock, s.
    pub settle_s: f64,
    /// `settle_s` in device microseconds (rounded).
    pub settle_us: u64,
    /// Device time to average at each position, s.
    pub dwell_s: f64,
    /// `dwell_s` in device microseconds (rounded): a dwell is complete once its samples span
    /// this much device time.
    pub dwell_us: u64,
    /// Number of samples a complete dwell holds at the nominal rate (`dwell_s × rate`, rounded);
    /// fewer received means lost frames.
    pub expected_samples_per_dwell: u64,
    /// Wall time allowed from an index command to the motor's lock report.
    pub lock_timeout: Duration,
    /// Wall time without any frame after which the link counts as dead.
    pub silence_timeout: Duration,
    /// Captures of the whole position set while S exceeds the threshold (>= 1).
    pub max_attempts: u32,
    /// Re-captures allowed of one position's dwell rejected as not still, per attempt.
    pub max_dwell_retries: u32,
    /// Standard deviation of single samples that white sensor noise alone gives
    /// (`units::white_noise_sample_sigma` of the configured densities at `sample_rate_hz`).
    pub expected_sample_sigma: SensorSigmas,
    /// 1-sigma of one dwell's mean (the noise the solver weights by).
    pub expected_average_sigma: SensorSigmas,
    /// Ratio of measured to expected sample scatter beyond which a dwell was not still.
    pub stillness_factor: f64,
    /// The stillness limit itself: a dwell whose sample standard deviation on the gyro or on
    /// either accelerometer axis exceeds this (`stillness_factor × expected_sample_sigma`) is
    /// rejected and captured again.
    pub max_sample_std: SensorSigmas,
}

impl Config {
    /// The site: latitude, and gravity (configured, or WGS-84 normal gravity at the latitude
    /// less the free-air gradient times the height).
    pub fn site(&self) -> Site {
        let latitude_rad = self.site.latitude_deg.to_radians();
        let gravity_m_s2 = self.site.gravity_m_s2.unwrap_or_else(|| {
            units::normal_gravity_m_s2(latitude_rad) - FREE_AIR_GRADIENT_S2 * self.site.height_m
        });
        Site { latitude_rad, gravity_m_s2 }
    }

    /// White-noise densities in SI (rad/s/√Hz, m/s²/√Hz): from the per-average sigma overrides
    /// when set (density = σ·√dwell, the inverse of `units::white_noise_mean_sigma`), else from
    /// the datasheet figures.
    fn noise_densities(&self) -> SensorSigmas {
        let sensors = &self.sensors;
        let dwell_rt_s = self.survey.dwell_s.sqrt();
        SensorSigmas {
            gyro_rad_s: sensors.gyro_average_sigma_rad_s.map_or_else(
                || units::arw_deg_rt_h_to_rad_rt_s(sensors.gyro_arw_deg_rt_h),
                |sigma| sigma * dwell_rt_s,
            ),
            accel_m_s2: sensors.accel_average_sigma_m_s2.map_or_else(
                || units::ug_rt_hz_to_m_s2_rt_hz(sensors.accel_noise_ug_rt_hz),
                |sigma| sigma * dwell_rt_s,
            ),
        }
    }

    /// 1-sigma of one dwell average per sensor.
    pub fn average_noise(&self) -> Noise {
        let density = self.noise_densities();
        let dwell_s = self.survey.dwell_s;
        Noise {
            gyro_sigma_rad_s: units::white_noise_mean_sigma(density.gyro_rad_s, dwell_s),
            accel_sigma_m_s2: units::white_noise_mean_sigma(density.accel_m_s2, dwell_s),
        }
    }

    /// Everything the solver needs besides the capture.
    pub fn solver_config(&self) -> SolverConfig {
        let calibration = &self.calibration;
        let solver = &self.solver;
        let rows = |m: &[[f64; 3]; 3]| Matrix3::from_fn(|r, c| m[r][c]);
        SolverConfig {
            site: self.site(),
            noise: self.average_noise(),
            calibration: Calibration {
                index_angles_rad: calibration
                    .index_angles_deg
                    .iter()
                    .map(|a| a.to_radians())
                    .collect(),
                direction: calibration.motor_direction,
                gyro_matrix: rows(&calibration.gyro_matrix),
                accel_matrix: rows(&calibration.accel_matrix),
            },
            prior: match solver.expected_azimuth_deg {
                Some(azimuth_deg) => Prior::Azimuth { azimuth_rad: azimuth_deg.to_radians() },
                None => Prior::ZAxis(solver.z_axis),
            },
            threshold: match (solver.s_threshold, solver.false_alarm_probability) {
                (Some(value), _) => Threshold::Value(value),
                (None, p) => Threshold::FalseAlarm(p.unwrap_or(DEFAULT_FALSE_ALARM_PROBABILITY)),
            },
            method: solver.method,
        }
    }

    /// The survey plan and quality limits for the sequencer.
    pub fn survey_settings(&self) -> SurveySettings {
        let survey = &self.survey;
        let rate_hz = f64::from(self.sensors.sample_rate_hz);
        let density = self.noise_densities();
        let average = self.average_noise();
        let expected_sample_sigma = SensorSigmas {
            gyro_rad_s: units::white_noise_sample_sigma(density.gyro_rad_s, rate_hz),
            accel_m_s2: units::white_noise_sample_sigma(density.accel_m_s2, rate_hz),
        };
        let factor = self.sensors.stillness_factor;
        let micros = |seconds: f64| (seconds * 1e6).round() as u64;
        SurveySettings {
            positions: survey.positions.clone(),
            use_measured_board_angles: self.calibration.use_measured_board_angles,
            sample_rate_hz: self.sensors.sample_rate_hz,
            settle_s: survey.settle_s,
            settle_us: micros(survey.settle_s),
            dwell_s: survey.dwell_s,
            dwell_us: micros(survey.dwell_s),
            expected_samples_per_dwell: (survey.dwell_s * rate_hz).round() as u64,
            lock_timeout: Duration::from_secs_f64(survey.lock_timeout_s),
            silence_timeout: Duration::from_secs_f64(survey.silence_timeout_s),
            max_attempts: survey.max_attempts,
            max_dwell_retries: survey.max_dwell_retries,
            expected_sample_sigma,
            expected_average_sigma: SensorSigmas {
                gyro_rad_s: average.gyro_sigma_rad_s,
                accel_m_s2: average.accel_sigma_m_s2,
            },
            stillness_factor: factor,
            max_sample_std: SensorSigmas {
                gyro_rad_s: factor * expected_sample_sigma.gyro_rad_s,
                accel_m_s2: factor * expected_sample_sigma.accel_m_s2,
            },
        }
    }
}
