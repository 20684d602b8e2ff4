//! Sensor characterisation from a static recording: the overlapping Allan deviation of the
//! gyro and of each accelerometer axis, and the noise model fitted to it (white noise, bias
//! instability, bias random walk, each with a 95 % interval) in the datasheet units of the
//! simulator's and the daemon's `[sensors]` keys. Pure: lines or samples in, numbers out.
//!
//! - [`samples`]: the raw samples CSV, line by line;
//! - [`allan`]: the one-pass, bounded-memory overlapping Allan variance;
//! - [`edf`]: the equivalent degrees of freedom of each Allan variance;
//! - [`fit`]: the maximum-likelihood noise fit and its profile-likelihood intervals;
//! - [`plot`]: the log-log Allan deviation plot (SVG text).
//!
//! See `docs/CHARACTERIZE.md` for the workflow, the reading of the curve and the limits.

pub(crate) mod allan;
pub mod edf;
pub(crate) mod fit;
pub(crate) mod plot;
pub(crate) mod samples;

use statrs::distribution::{ChiSquared, ContinuousCDF};

pub(crate) use allan::{AllanAccumulator, AllanPoint, DEFAULT_FULL_OVERLAP_LAG};
pub(crate) use fit::{Estimate, FitError, NoiseFit};
pub use samples::SampleRow;
pub(crate) use samples::{SampleColumns, SamplesError};

use crate::units;

/// Why a recording could not be characterised.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CharacterizeError {
    /// A line of the input is bad.
    #[error(transparent)]
    Samples(#[from] SamplesError),
    /// Device time does not increase.
    #[error("line {line}: device_time_us {got_us} does not follow {previous_us}")]
    TimeNotIncreasing {
        /// Line number.
        line: usize,
        /// The previous sample's time, µs.
        previous_us: u64,
        /// This sample's time, µs.
        got_us: u64,
    },
    /// The sampling is not even (a dropped sample, a pause): the Allan deviation needs an
    /// unbroken, evenly spaced series.
    #[error(
        "line {line}: {interval_us} µs since the previous sample, the recording's interval is {expected_us} µs (a gap or uneven sampling: characterize needs an unbroken series)"
    )]
    UnevenSampling {
        /// Line number.
        line: usize,
        /// This interval, µs.
        interval_us: u64,
        /// The first interval of the recording, µs.
        expected_us: u64,
    },
    /// The fit of one sensor failed.
    #[error("{sensor}: {source}")]
    Fit {
        /// The sensor (`gyro`, `accel_x`, `accel_y`).
        sensor: &'static str,
        /// Why.
        source: FitError,
    },
}

/// The three sensors of the sonde.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// The FOG about board y; datasheet unit °/h.
    Gyro,
    /// The accelerometer along board x; datasheet unit µg.
    AccelX,
    /// The accelerometer along board y; datasheet unit µg.
    AccelY,
}

impl Sensor {
    /// The name in the JSON output and the error messages.
    pub fn name(self) -> &'static str {
        match self {
            Sensor::Gyro => "gyro",
            Sensor::AccelX => "accel_x",
            Sensor::AccelY => "accel_y",
        }
    }

    /// One datasheet unit (°/h or µg) in SI (rad/s or m/s²).
    pub(crate) fn unit_si(self) -> f64 {
        match self {
            Sensor::Gyro => units::DEG_PER_HOUR_RAD_S,
            Sensor::AccelX | Sensor::AccelY => units::MICRO_G_M_S2,
        }
    }

    /// SI white density (u·√s) to the datasheet's: °/√h for the gyro (°/h·√s ÷ √3600 s/√h),
    /// µg/√Hz for the accelerometers (the one-second-average convention of
    /// `units::white_noise_sample_sigma`, which the simulator uses).
    pub(crate) fn white_factor(self) -> f64 {
        match self {
            Sensor::Gyro => 1.0 / (self.unit_si() * 60.0),
            Sensor::AccelX | Sensor::AccelY => 1.0 / self.unit_si(),
        }
    }

    /// SI random-walk density (u/√s) to the datasheet's per √h (√h = 60 √s).
    pub(crate) fn random_walk_factor(self) -> f64 {
        60.0 / self.unit_si()
    }
}

/// One sensor's Allan deviation and fitted noise model.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorReport {
    /// Which sensor.
    pub sensor: Sensor,
    /// Overlapping Allan variances, SI.
    pub points: Vec<AllanPoint>,
    /// The fit, SI.
    pub(crate) fit: NoiseFit,
}

impl SensorReport {
    /// White noise: angle random walk °/√h (gyro) or noise density µg/√Hz (accelerometer).
    pub fn white(&self) -> Estimate {
        scale(self.fit.white_density, self.sensor.white_factor())
    }

    /// Bias instability, the 1-sigma of the Gauss-Markov bias: °/h or µg.
    pub fn instability(&self) -> Estimate {
        scale(self.fit.instability_sigma, 1.0 / self.sensor.unit_si())
    }

    /// Correlation time of the bias instability, s.
    pub fn correlation_time_s(&self) -> Estimate {
        self.fit.correlation_time_s
    }

    /// Bias random walk: °/h/√h (rate random walk) or µg/√h.
    pub fn random_walk(&self) -> Estimate {
        scale(self.fit.random_walk_density, self.sensor.random_walk_factor())
    }

    /// IEEE 952 flat-region reading of a flicker bias instability (min ADEV / 0.664): °/h or µg.
    pub(crate) fn flicker_floor(&self) -> f64 {
        self.fit.flicker_floor / self.sensor.unit_si()
    }

    /// Averaging times, s.
    pub(crate) fn tau_s(&self) -> Vec<f64> {
        self.points.iter().map(|p| p.tau_s).collect()
    }

    /// Allan deviation at each τ: °/h or µg.
    pub fn adev(&self) -> Vec<f64> {
        self.points.iter().map(|p| p.adev() / self.sensor.unit_si()).collect()
    }

    /// 95 % chi-square interval of each Allan deviation (ν from the fit): °/h or µg.
    pub(crate) fn adev_intervals(&self) -> Vec<(f64, f64)> {
        self.adev()
            .iter()
            .zip(&self.fit.edf)
            .map(|(adev, &nu)| match ChiSquared::new(nu) {
                Ok(chi) => (
                    adev * (nu / chi.inverse_cdf(0.975)).sqrt(),
                    adev * (nu / chi.inverse_cdf(0.025)).sqrt(),
                ),
                Err(_) => (*adev, *adev),
            })
            .collect()
    }
}

/// `x` with `digits` significant digits, in a form TOML reads back.
pub(crate) fn significant(x: f64, digits: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x:?}");
    }
    let magnitude = x.abs().log10().floor() as i32;
    if (-4..6).contains(&magnitude) {
        let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.prec$e}", prec = digits - 1)
    }
}

fn scale(e: Estimate, factor: f64) -> Estimate {
    Estimate { value: e.value * factor, low: e.low * factor, high: e.high * factor }
}

/// The characterisation of one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Characterisation {
    /// Samples used.
    pub(crate) samples: u64,
    /// Mean sample interval, s.
    pub(crate) sample_interval_s: f64,
    /// Gyro, accel x, accel y.
    pub sensors: [SensorReport; 3],
}

impl Characterisation {
    /// The report of one sensor.
    pub(crate) fn sensor(&self, sensor: Sensor) -> &SensorReport {
        &self.sensors[sensor as usize]
    }
}

/// Streams a static recording in, line by line or sample by sample, with memory bounded by the
/// number of octaves (not the record length).
#[derive(Debug, Clone)]
pub struct Characterizer {
    columns: Option<SampleColumns>,
    accumulators: [AllanAccumulator; 3],
    first_time_us: Option<u64>,
    last_time_us: u64,
    interval_us: Option<u64>,
}

impl Default for Characterizer {
    fn default() -> Self {
        Self::new(DEFAULT_FULL_OVERLAP_LAG)
    }
}

impl Characterizer {
    /// An empty characterizer (`full_overlap_lag`: see [`AllanAccumulator::new`]).
    pub(crate) fn new(full_overlap_lag: u64) -> Self {
        Self {
            columns: None,
            accumulators: std::array::from_fn(|_| AllanAccumulator::new(full_overlap_lag)),
            first_time_us: None,
            last_time_us: 0,
            interval_us: None,
        }
    }

    /// Takes line `line_no` (1-based) of a samples CSV: the header first, then rows; blank and
    /// `#` lines are skipped.
    pub fn line(&mut self, line_no: usize, text: &str) -> Result<(), CharacterizeError> {
        // A UTF-8 byte-order mark on the first line is not part of the header.
        let text = if line_no == 1 { text.trim_start_matches('\u{feff}') } else { text };
        if samples::is_skippable(text) {
            return Ok(());
        }
        match &mut self.columns {
            None => {
                self.columns = Some(SampleColumns::from_header(text, line_no)?);
                Ok(())
            }
            Some(columns) => {
                let row = columns.row(text, line_no)?;
                self.push(row, line_no)
            }
        }
    }

    /// Takes one sample (`line_no` names it in errors).
    pub fn push(&mut self, row: SampleRow, line_no: usize) -> Result<(), CharacterizeError> {
        let t = row.device_time_us;
        if self.first_time_us.is_some() {
            let previous_us = self.last_time_us;
            if t <= previous_us {
                return Err(CharacterizeError::TimeNotIncreasing {
                    line: line_no,
                    previous_us,
                    got_us: t,
                });
            }
            let interval_us = t - previous_us;
            let expected_us = *self.interval_us.get_or_insert(interval_us);
            // 1 µs for the integer rounding of rates that do not divide 1 MHz, 0.1 % for
            // clock jitter; a single dropped sample doubles the interval.
            if interval_us.abs_diff(expected_us) > 1 + expected_us / 1000 {
                return Err(CharacterizeError::UnevenSampling {
                    line: line_no,
                    interval_us,
                    expected_us,
                });
            }
        } else {
            self.first_time_us = Some(t);
        }
        self.last_time_us = t;
        let values = [row.gyro_rad_s, row.accel_x_m_s2, row.accel_y_m_s2];
        for (acc, v) in self.accumulators.iter_mut().zip(values) {
            acc.push(v);
        }
        Ok(())
    }

    /// Whether a header has been read.
    pub(crate) fn has_header(&self) -> bool {
        self.columns.is_some()
    }

    /// Samples taken so far.
    pub fn samples(&self) -> u64 {
        self.accumulators[0].samples()
    }

    /// Computes the Allan deviations and fits the three sensors.
    pub fn finish(&self) -> Result<Characterisation, CharacterizeError> {
        let samples = self.samples();
        let span_us = self.last_time_us - self.first_time_us.unwrap_or(self.last_time_us);
        let sample_interval_s =
            if samples > 1 { span_us as f64 * 1e-6 / (samples - 1) as f64 } else { 0.0 };
        let report = |sensor: Sensor| -> Result<SensorReport, CharacterizeError> {
            let points = self.accumulators[sensor as usize].points(sample_interval_s);
            let fit = fit::fit(&points)
                .map_err(|source| CharacterizeError::Fit { sensor: sensor.name(), source })?;
            Ok(SensorReport { sensor, points, fit })
        };
        Ok(Characterisation {
            samples,
            sample_interval_s,
            sensors: [report(Sensor::Gyro)?, report(Sensor::AccelX)?, report(Sensor::AccelY)?],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datasheet_conversions_invert_the_simulators() {
        // The simulator turns °/√h into rad/√s with units::arw_deg_rt_h_to_rad_rt_s and µg/√Hz
        // with units::ug_rt_hz_to_m_s2_rt_hz; random walks per √h with /60 (physics.rs).
        let gyro = Sensor::Gyro;
        assert!(
            (units::arw_deg_rt_h_to_rad_rt_s(0.002) * gyro.white_factor() - 0.002).abs() < 1e-15
        );
        let accel = Sensor::AccelX;
        assert!(
            (units::ug_rt_hz_to_m_s2_rt_hz(134.0) * accel.white_factor() - 134.0).abs() < 1e-10
        );
        let k_si = 0.01 * units::DEG_PER_HOUR_RAD_S / 60.0;
        assert!((k_si * gyro.random_walk_factor() - 0.01).abs() < 1e-15);
    }

    #[test]
    fn gaps_backwards_time_and_bad_rows_are_errors_with_lines() {
        let mut c = Characterizer::default();
        c.line(1, "device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2").unwrap();
        c.line(2, "0,0,0,0").unwrap();
        c.line(3, "10000,0,0,0").unwrap();
        c.line(4, "# a comment").unwrap();
        c.line(5, "20001,0,0,0").unwrap();
        let err = c.line(6, "40001,0,0,0").unwrap_err();
        assert_eq!(
            err,
            CharacterizeError::UnevenSampling { line: 6, interval_us: 20000, expected_us: 10000 }
        );
        let err = c.line(7, "20001,0,0,0").unwrap_err().to_string();
        assert!(err.starts_with("line 7: device_time_us 20001 does not follow 20001"), "{err}");
        let err = c.line(8, "30001,x,0,0").unwrap_err().to_string();
        assert!(err.starts_with("line 8: column `gyro_rad_s`"), "{err}");
        // Far too short to fit: a typed error naming the sensor, not a panic.
        let err = c.finish().unwrap_err().to_string();
        assert!(err.starts_with("gyro: only 0 averaging times"), "{err}");
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_lines_never_panic(lines in proptest::collection::vec(
            proptest::prop_oneof![
                ".{0,80}",
                "[0-9]{1,7},[-+0-9.eE]{1,12},[-+0-9.eE]{1,12},[-+0-9.eE]{1,12},[0-3]",
            ],
            0..200,
        )) {
            // Untrusted input: any text gives rows, skips or typed errors, and finish() a
            // result or a typed error, never a panic.
            let mut c = Characterizer::default();
            let _ = c.line(1, "device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2,index");
            for (i, line) in lines.iter().enumerate() {
                let _ = c.line(i + 2, line);
            }
            let _ = c.finish();
        }
    }
}
