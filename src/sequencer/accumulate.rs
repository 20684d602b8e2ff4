//! Running mean and variance of the dwell samples (Welford), so no sample needs storing.

use serde::Serialize;

/// Welford's running mean and variance of one channel.
///
/// Welford rather than sums of squares because accelerometer channels sit near ±g with a scatter
/// of ~1e-3 m/s²: Σx² − (Σx)²/n would lose most of the variance's digits to cancellation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Welford {
    count: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    /// Adds one value.
    pub(crate) fn push(&mut self, value: f64) {
        self.count += 1;
        let delta = value - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (value - self.mean);
    }

    /// Number of values pushed.
    pub(crate) fn count(&self) -> u64 {
        self.count
    }

    /// Mean of the values (0 when empty).
    pub(crate) fn mean(&self) -> f64 {
        self.mean
    }

    /// Unbiased sample variance (0 with fewer than two values).
    pub(crate) fn variance(&self) -> f64 {
        if self.count < 2 { 0.0 } else { self.m2 / (self.count - 1) as f64 }
    }

    /// Sample standard deviation (0 with fewer than two values).
    pub(crate) fn std_dev(&self) -> f64 {
        self.variance().sqrt()
    }
}

/// Running statistics of every channel of one dwell, plus its device-time span and seq gaps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct DwellAccumulator {
    gyro: Welford,
    accel_x: Welford,
    accel_y: Welford,
    temperature: Welford,
    first_device_time_us: Option<u64>,
    last_device_time_us: u64,
    seq_gaps: u64,
}

impl DwellAccumulator {
    /// Adds one sample; `missing_before` is the number of samples lost (by seq number) since
    /// the previous one.
    pub(crate) fn push(&mut self, sample: &crate::protocol::Sample, missing_before: u64) {
        if self.first_device_time_us.is_none() {
            self.first_device_time_us = Some(sample.device_time_us);
        } else {
            // A gap before the dwell's first sample belongs to the settling period, not here.
            self.seq_gaps += missing_before;
        }
        self.last_device_time_us = sample.device_time_us;
        self.gyro.push(sample.gyro_rad_s);
        self.accel_x.push(sample.accel_x_m_s2);
        self.accel_y.push(sample.accel_y_m_s2);
        self.temperature.push(sample.temperature_c);
    }

    /// Number of samples so far.
    pub(crate) fn count(&self) -> u64 {
        self.gyro.count()
    }

    /// The summary of the dwell so far.
    pub(crate) fn stats(&self) -> DwellStats {
        let first = self.first_device_time_us.unwrap_or(0);
        DwellStats {
            samples: self.count(),
            seq_gaps: self.seq_gaps,
            device_start_us: first,
            device_span_s: self.last_device_time_us.saturating_sub(first) as f64 * 1e-6,
            gyro_mean_rad_s: self.gyro.mean(),
            gyro_std_rad_s: self.gyro.std_dev(),
            accel_x_mean_m_s2: self.accel_x.mean(),
            accel_x_std_m_s2: self.accel_x.std_dev(),
            accel_y_mean_m_s2: self.accel_y.mean(),
            accel_y_std_m_s2: self.accel_y.std_dev(),
            temperature_mean_c: self.temperature.mean(),
        }
    }
}

/// Summary of one dwell: per-channel means and sample scatter, in SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DwellStats {
    /// Samples averaged.
    pub samples: u64,
    /// Samples missing inside the dwell, by sequence number.
    pub seq_gaps: u64,
    /// Device time of the first sample of the dwell, µs.
    pub device_start_us: u64,
    /// Device time from the first to the last sample averaged, s.
    pub device_span_s: f64,
    /// Mean gyro rate, rad/s.
    pub gyro_mean_rad_s: f64,
    /// Sample standard deviation of the gyro, rad/s.
    pub gyro_std_rad_s: f64,
    /// Mean accelerometer x, m/s².
    pub accel_x_mean_m_s2: f64,
    /// Sample standard deviation of accelerometer x, m/s².
    pub accel_x_std_m_s2: f64,
    /// Mean accelerometer y, m/s².
    pub accel_y_mean_m_s2: f64,
    /// Sample standard deviation of accelerometer y, m/s².
    pub accel_y_std_m_s2: f64,
    /// Mean board temperature, °C.
    pub temperature_mean_c: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_matches_two_pass_formulas() {
        // Values near g with a small scatter: the case that breaks the naive formula.
        let values: Vec<f64> =
            (0..1000).map(|i| 9.81 + 1e-3 * ((i * 37 % 101) as f64 - 50.0)).collect();
        let mut w = Welford::default();
        values.iter().for_each(|&v| w.push(v));
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        assert_eq!(w.count(), 1000);
        assert!((w.mean() - mean).abs() < 1e-12);
        assert!((w.variance() - var).abs() / var < 1e-9);
    }

    #[test]
    fn welford_degenerate_counts() {
        let mut w = Welford::default();
        assert_eq!(w.variance(), 0.0);
        w.push(3.0);
        assert_eq!(w.mean(), 3.0);
        assert_eq!(w.variance(), 0.0);
        w.push(5.0);
        assert_eq!(w.mean(), 4.0);
        assert_eq!(w.variance(), 2.0);
    }
}
