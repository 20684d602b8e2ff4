//! Equivalent degrees of freedom of an overlapping Allan variance estimate: the estimate is
//! distributed as σ²·χ²_ν/ν, and ν depends on the noise type, the record length and m.
//!
//! The simple approximations of Howe, Allan and Barnes (1981), as tabulated in Riley, NIST
//! Special Publication 1065 "Handbook of Frequency Stability Analysis" (2008), §5.3.3, with
//! N the number of phase points (samples + 1) and m the averaging factor.

/// The power-law noise type that dominates the Allan variance at one averaging time, named by
/// the slope of σ²(τ) (frequency-noise names of the time-and-frequency literature; for a gyro
/// "frequency" is the rate, so white FM is angle random walk and random-walk FM is rate
/// random walk).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseType {
    /// σ² ∝ 1/τ: white rate noise (angle random walk, accelerometer noise density).
    WhiteFm,
    /// σ² flat: flicker rate noise (bias instability).
    FlickerFm,
    /// σ² ∝ τ: random walk of the rate (rate random walk).
    RandomWalkFm,
}

impl NoiseType {
    /// The type whose σ²(τ) slope is nearest `log_slope` = d ln σ² / d ln τ (−1, 0, +1).
    pub(crate) fn nearest(log_slope: f64) -> Self {
        if log_slope < -0.5 {
            Self::WhiteFm
        } else if log_slope <= 0.5 {
            Self::FlickerFm
        } else {
            Self::RandomWalkFm
        }
    }
}

/// Equivalent degrees of freedom of the overlapping Allan variance at averaging factor `m`
/// from `samples` samples, at least 1.
pub fn overlapping_edf(noise: NoiseType, samples: u64, m: u64) -> f64 {
    let n = samples as f64 + 1.0;
    let m = m as f64;
    let edf = match noise {
        NoiseType::WhiteFm => {
            (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * (4.0 * m * m)
                / (4.0 * m * m + 5.0)
        }
        NoiseType::FlickerFm if m <= 1.0 => 2.0 * (n - 2.0) / (2.3 * n - 4.9),
        NoiseType::FlickerFm => 5.0 * n * n / (4.0 * m * (n + 3.0 * m)),
        NoiseType::RandomWalkFm => {
            (n - 2.0) / m * ((n - 1.0).powi(2) - 3.0 * m * (n - 1.0) + 4.0 * m * m)
                / (n - 3.0).powi(2)
        }
    };
    if edf.is_finite() { edf.max(1.0) } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_edf_matches_the_handbook_limit() {
        // For large m and N the white-FM formula tends to 3N/(2m): overlapping clusters give
        // 1.5× the N/m of non-overlapping ones (Riley, Table 5.3.3 discussion).
        let edf = overlapping_edf(NoiseType::WhiteFm, 1_000_000, 100);
        assert!((edf / 15_000.0 - 1.0).abs() < 1e-3, "{edf}");
    }

    #[test]
    fn random_walk_edf_at_the_longest_tau_is_a_handful() {
        // m = N/4: (N/m)·(1 − 3/4 + 4/16) = 4·0.5 = 2 degrees of freedom.
        let edf = overlapping_edf(NoiseType::RandomWalkFm, 4_000_000, 1_000_000);
        assert!((edf - 2.0).abs() < 1e-3, "{edf}");
    }

    #[test]
    fn slopes_pick_the_nearest_type() {
        assert_eq!(NoiseType::nearest(-0.9), NoiseType::WhiteFm);
        assert_eq!(NoiseType::nearest(0.1), NoiseType::FlickerFm);
        assert_eq!(NoiseType::nearest(0.8), NoiseType::RandomWalkFm);
    }
}
