//! Integrity: the re-measure threshold on S and the degrees of freedom of S.
//!
//! With the three biases estimated beside the three angles, S of a clean capture of n dwells is
//! χ²(3n − 6): χ²(6) for the standard four positions (mean 6). The product's default threshold is
//! nevertheless the 99 % quantile of χ²(9) (21.67), as specified; against the true χ²(6) that
//! threshold has a false-alarm rate of about 0.14 % (see `docs/ACCURACY.md`).

use std::cell::Cell;

use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::{SolveError, Threshold};

/// Default false-alarm probability of the threshold (against χ²(9)): 1 %.
pub(crate) const DEFAULT_FALSE_ALARM: f64 = 0.01;

/// The 99 % quantile of χ²(9), the product's default threshold on S.
pub const CHI2_9_QUANTILE_99: f64 = 21.665_994_333_461_924;

/// Degrees of freedom of the reference distribution the false-alarm form of the threshold uses.
pub(crate) const REFERENCE_DOF: f64 = 9.0;

/// Unknowns estimated per capture: three angles and three biases.
pub(crate) const UNKNOWNS: usize = 6;

/// The smallest false-alarm probability accepted: below about 1.1e-16, `1 - p` rounds to 1 in
/// f64 and the χ² quantile is infinite (integrity off); 1e-12 keeps well clear of that.
pub(crate) const MIN_FALSE_ALARM: f64 = 1e-12;

/// The threshold value in force.
pub(crate) fn threshold_value(threshold: Threshold) -> Result<f64, SolveError> {
    match threshold {
        Threshold::Value(v) if v.is_finite() && v > 0.0 => Ok(v),
        Threshold::Value(v) => Err(SolveError::InvalidInput {
            reason: format!("S threshold must be finite and > 0, got {v}"),
        }),
        Threshold::FalseAlarm(p) if p == DEFAULT_FALSE_ALARM => Ok(CHI2_9_QUANTILE_99),
        Threshold::FalseAlarm(p) if (MIN_FALSE_ALARM..1.0).contains(&p) => {
            let value = quantile(REFERENCE_DOF, 1.0 - p)?;
            if value.is_finite() && value > 0.0 {
                Ok(value)
            } else {
                Err(SolveError::InvalidInput {
                    reason: format!(
                        "false-alarm probability {p} gives no usable threshold ({value})"
                    ),
                })
            }
        }
        Threshold::FalseAlarm(p) => Err(SolveError::InvalidInput {
            reason: format!(
                "false-alarm probability must be in (0, 1) and at least {MIN_FALSE_ALARM:e}, got {p}"
            ),
        }),
    }
}

thread_local! {
    /// The last quantile computed on this thread, keyed by the bits of (dof, q): a survey
    /// solves capture after capture under one model, and the inverse CDF (a root search) costs
    /// more than the rest of a generalised least squares solve.
    static LAST_QUANTILE: Cell<Option<(u64, u64, f64)>> = const { Cell::new(None) };
}

/// The `q` quantile of χ²(`dof`).
pub fn quantile(dof: f64, q: f64) -> Result<f64, SolveError> {
    let key = (dof.to_bits(), q.to_bits());
    if let Some((d, p, value)) = LAST_QUANTILE.get() {
        if (d, p) == key {
            return Ok(value);
        }
    }
    let d = ChiSquared::new(dof)
        .map_err(|e| SolveError::InvalidInput { reason: format!("chi-square({dof}): {e}") })?;
    let value = d.inverse_cdf(q);
    LAST_QUANTILE.set(Some((key.0, key.1, value)));
    Ok(value)
}

/// P(χ²(`dof`) > `s`): the false-alarm rate of threshold `s` if S really has `dof` degrees of
/// freedom.
pub fn exceedance(dof: f64, s: f64) -> f64 {
    ChiSquared::new(dof).map(|d| 1.0 - d.cdf(s)).unwrap_or(f64::NAN)
}

/// Degrees of freedom of S for `n_obs` observations.
pub(crate) fn dof(n_obs: usize) -> u32 {
    u32::try_from(n_obs.saturating_sub(UNKNOWNS)).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_threshold_is_the_chi2_9_quantile() {
        let q = quantile(9.0, 0.99).unwrap();
        assert!((q - CHI2_9_QUANTILE_99).abs() < 1e-6, "{q}");
        assert_eq!(threshold_value(Threshold::default()).unwrap(), CHI2_9_QUANTILE_99);
        // A different false-alarm rate goes through statrs: 5 % of χ²(9) is 16.919.
        assert!(
            (threshold_value(Threshold::FalseAlarm(0.05)).unwrap() - 16.918_977_6).abs() < 1e-5
        );
    }

    #[test]
    fn the_remembered_quantile_is_the_one_asked_for() {
        // The per-thread memo must answer for its own (dof, q) only: alternate two keys and
        // compare with statrs directly.
        let direct = |dof: f64, q: f64| ChiSquared::new(dof).unwrap().inverse_cdf(q);
        for _ in 0..2 {
            for (dof, q) in [(15.0, 0.99), (15.0, 0.95), (9.0, 0.99), (15.0, 0.99)] {
                assert_eq!(quantile(dof, q).unwrap(), direct(dof, q));
            }
        }
        // 99 % of χ²(15) = 30.578.
        assert!((quantile(15.0, 0.99).unwrap() - 30.577_914).abs() < 1e-5);
    }

    #[test]
    fn the_specified_threshold_against_the_true_chi2_6() {
        // P(χ²(6) > 21.67) ≈ 0.14 %: the consequence of the specified χ²(9) reference.
        let p = exceedance(6.0, CHI2_9_QUANTILE_99);
        assert!((p - 0.001_39).abs() < 0.000_05, "{p}");
    }

    #[test]
    fn bad_thresholds_are_errors() {
        for t in [
            Threshold::Value(-1.0),
            Threshold::Value(f64::NAN),
            Threshold::FalseAlarm(0.0),
            Threshold::FalseAlarm(1.5),
        ] {
            assert!(threshold_value(t).is_err(), "{t:?}");
        }
    }
}
