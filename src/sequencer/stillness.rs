//! The stillness check: was the sonde still during a dwell, judged by its sample scatter.

use std::fmt;

use serde::Serialize;

use super::accumulate::DwellStats;
use super::plan::StillnessLimits;

/// Which sensor channel a stillness verdict is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// The gyro.
    Gyro,
    /// Accelerometer x.
    AccelX,
    /// Accelerometer y.
    AccelY,
}

impl Channel {
    /// The unit of its readings (and of their scatter).
    pub(crate) fn unit(self) -> &'static str {
        match self {
            Channel::Gyro => "rad/s",
            Channel::AccelX | Channel::AccelY => "m/s²",
        }
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Channel::Gyro => "gyro",
            Channel::AccelX => "accel x",
            Channel::AccelY => "accel y",
        })
    }
}

/// Why a dwell was not averaged in.
#[derive(Debug, Clone, PartialEq, Serialize, thiserror::Error)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DwellRejection {
    /// The scatter of one channel is too large for a still sonde.
    #[error(
        "{channel} scatter {std:.3e} {unit} is {ratio:.1}x the expected {expected:.3e} {unit} of a still sonde (limit {limit:.1}x): the sonde moved during the dwell", unit = channel.unit()
    )]
    Shaken {
        /// The worst channel.
        channel: Channel,
        /// Its sample standard deviation (SI).
        std: f64,
        /// The expected per-sample sigma (SI).
        expected: f64,
        /// `std / expected`.
        ratio: f64,
        /// The configured factor.
        limit: f64,
    },
    /// Too few samples arrived within the dwell's device time.
    #[error("only {samples} samples in the dwell, at least {required} needed")]
    TooFewSamples {
        /// Samples received.
        samples: u64,
        /// Samples required.
        required: u64,
    },
}

/// Judges one dwell: `Ok` if it may be averaged in, else the reason (the worst channel).
pub(crate) fn check(
    stats: &DwellStats,
    limits: &StillnessLimits,
    min_samples: u64,
) -> Result<(), DwellRejection> {
    let required = min_samples.max(2);
    if stats.samples < required {
        return Err(DwellRejection::TooFewSamples { samples: stats.samples, required });
    }
    let channels = [
        (Channel::Gyro, stats.gyro_std_rad_s, limits.gyro_sample_sigma_rad_s),
        (Channel::AccelX, stats.accel_x_std_m_s2, limits.accel_sample_sigma_m_s2),
        (Channel::AccelY, stats.accel_y_std_m_s2, limits.accel_sample_sigma_m_s2),
    ];
    let (channel, std, expected) = channels
        .into_iter()
        .max_by(|a, b| (a.1 / a.2).total_cmp(&(b.1 / b.2)))
        .expect("three channels");
    let ratio = std / expected;
    // A NaN scatter (non-finite samples) is rejected too.
    if ratio.is_nan() || ratio > limits.factor {
        return Err(DwellRejection::Shaken { channel, std, expected, ratio, limit: limits.factor });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> StillnessLimits {
        StillnessLimits {
            gyro_sample_sigma_rad_s: 1e-4,
            accel_sample_sigma_m_s2: 1e-2,
            factor: 3.0,
        }
    }

    fn stats(gyro: f64, ax: f64, ay: f64) -> DwellStats {
        DwellStats {
            samples: 100,
            gyro_std_rad_s: gyro,
            accel_x_std_m_s2: ax,
            accel_y_std_m_s2: ay,
            ..DwellStats::default()
        }
    }

    #[test]
    fn still_dwell_passes_and_the_worst_channel_is_named() {
        assert_eq!(check(&stats(1e-4, 1e-2, 1e-2), &limits(), 10), Ok(()));
        match check(&stats(2e-4, 1e-2, 5e-2), &limits(), 10) {
            Err(DwellRejection::Shaken { channel, ratio, .. }) => {
                assert_eq!(channel, Channel::AccelY);
                assert!((ratio - 5.0).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn nan_and_short_dwells_are_rejected() {
        assert!(check(&stats(f64::NAN, 1e-2, 1e-2), &limits(), 10).is_err());
        let short = DwellStats { samples: 3, ..stats(1e-4, 1e-2, 1e-2) };
        assert_eq!(
            check(&short, &limits(), 10),
            Err(DwellRejection::TooFewSamples { samples: 3, required: 10 })
        );
    }
}
