//! Quality-control checks: each one a name, a number, the threshold it was judged against and
//! pass/warn/fail. Per station: S against its χ² threshold, stillness, biases against the
//! run's median and the calibration, board temperature against the calibration's range, the
//! depth sequence, dogleg severity; comparisons of two surveys of the same depth (repeat
//! stations, in-run against out-run) normalised by their combined sigma, beside the
//! industry's absolute tolerances.

use serde::Serialize;

use super::angles::wrap_180;
use super::model::{BiasEstimate, RunDirection, Station};
use crate::flat_serde::flat_serde;

/// Pass, warn or fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QcResult {
    /// Within the threshold.
    Pass,
    /// Beyond the warning threshold (or beyond a second-opinion tolerance).
    Warn,
    /// Beyond the failure threshold.
    Fail,
}

impl QcResult {
    /// `pass`, `warn` or `fail`.
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            QcResult::Pass => "pass",
            QcResult::Warn => "warn",
            QcResult::Fail => "fail",
        }
    }
}

/// One check's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QcCheck {
    /// What was checked (units in the name).
    pub name: String,
    /// The number judged.
    pub value: f64,
    /// The threshold that decided: the warning threshold for pass and warn, the failure
    /// threshold for fail.
    pub(crate) threshold: f64,
    /// The verdict.
    pub result: QcResult,
}

/// A warning and a failure threshold on a value that should be small: value ≤ warn passes,
/// ≤ fail warns, beyond fails (and NaN fails). warn = fail makes a pass/fail check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Above this: warn.
    pub warn: f64,
    /// Above this: fail.
    pub fail: f64,
}

impl Limits {
    /// A pass/fail check at `t`.
    pub(crate) const fn pass_fail(t: f64) -> Self {
        Self { warn: t, fail: t }
    }

    /// A second-opinion tolerance: beyond it only warns.
    pub(crate) const fn warn_only(t: f64) -> Self {
        Self { warn: t, fail: f64::INFINITY }
    }

    /// Judges `value` under check `name`.
    pub(crate) fn judge(&self, name: impl Into<String>, value: f64) -> QcCheck {
        let (result, threshold) = if value <= self.warn {
            (QcResult::Pass, self.warn)
        } else if value <= self.fail {
            (QcResult::Warn, self.warn)
        } else if self.fail.is_finite() || value.is_nan() {
            (QcResult::Fail, self.fail)
        } else {
            (QcResult::Fail, self.warn)
        };
        QcCheck { name: name.into(), value, threshold, result }
    }
}

/// The calibration's expected sensor biases (values and 1-sigma spread from turn-on to
/// turn-on) and its temperature range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationExpectation {
    /// Expected biases and their sigmas.
    pub biases: Option<BiasEstimate>,
    /// Board temperature range the calibration covers, °C (min, max).
    pub temperature_range_c: Option<(f64, f64)>,
}

/// Every QC threshold (defaults documented in `docs/HOLE.md`). Also the daemon config's
/// `[qc]` section and the `qc` object journaled with each run: the keys below, flat (each
/// warn/fail pair as two keys); the S and stillness fallbacks and the calibration's
/// expectation are no keys (each station and `hole --calibration` bring their own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QcThresholds {
    /// S threshold where a station does not carry its own (99 % of χ²(9)).
    pub(crate) s_threshold: f64,
    /// Stillness limit (scatter over expected) where a station does not carry its own.
    pub(crate) stillness_limit: f64,
    /// Bias against the run's median, in sigmas of the station's bias.
    pub(crate) bias_run_sigma: Limits,
    /// Bias against the calibration, in combined sigmas.
    pub(crate) bias_calibration_sigma: Limits,
    /// What the calibration expects.
    pub calibration: CalibrationExpectation,
    /// Degrees °C beyond the calibrated range that only warn.
    pub(crate) temperature_margin_c: f64,
    /// Depth step between consecutive stations of a run, m (gaps).
    pub(crate) station_spacing_m: Limits,
    /// Two depths closer than this are the same depth (duplicates, repeats), m.
    pub(crate) same_depth_m: f64,
    /// Dogleg severity, °/30 m.
    pub dls_deg_per_30m: Limits,
    /// A difference between two surveys of one depth over their combined sigma.
    pub(crate) compare_sigma: Limits,
    /// Industry tolerance on an inclination difference, degrees (second opinion).
    pub(crate) inclination_tolerance_deg: f64,
    /// Industry tolerance on an azimuth difference at inclination ≥ `steep_below_deg` from
    /// vertical, degrees.
    pub(crate) azimuth_tolerance_deg: f64,
    /// The same nearer vertical than `steep_below_deg`.
    pub(crate) azimuth_tolerance_near_vertical_deg: f64,
    /// Inclination from vertical below which the near-vertical azimuth tolerance applies.
    pub(crate) steep_below_deg: f64,
}

impl Default for QcThresholds {
    fn default() -> Self {
        Self {
            s_threshold: 21.67,
            stillness_limit: 3.0,
            bias_run_sigma: Limits { warn: 3.0, fail: 5.0 },
            bias_calibration_sigma: Limits { warn: 3.0, fail: 5.0 },
            calibration: CalibrationExpectation { biases: None, temperature_range_c: None },
            temperature_margin_c: 5.0,
            station_spacing_m: Limits { warn: 30.0, fail: 100.0 },
            same_depth_m: 0.05,
            dls_deg_per_30m: Limits { warn: 3.0, fail: 6.0 },
            compare_sigma: Limits { warn: 3.0, fail: 5.0 },
            inclination_tolerance_deg: 0.23,
            azimuth_tolerance_deg: 1.0,
            azimuth_tolerance_near_vertical_deg: 5.0,
            steep_below_deg: 10.0,
        }
    }
}

// The `[qc]` keys in their order of old (the journal's `qc` objects and the config digest keep
// it); "QcConfig" is the name serde's messages gave the section when it was a type of its own.
flat_serde! {
    QcThresholds as "QcConfig" {
        bias_run_warn_sigma: f64 => bias_run_sigma.warn;
        bias_run_fail_sigma: f64 => bias_run_sigma.fail;
        bias_calibration_warn_sigma: f64 => bias_calibration_sigma.warn;
        bias_calibration_fail_sigma: f64 => bias_calibration_sigma.fail;
        temperature_margin_c: f64 => temperature_margin_c;
        station_spacing_warn_m: f64 => station_spacing_m.warn;
        station_spacing_fail_m: f64 => station_spacing_m.fail;
        same_depth_m: f64 => same_depth_m;
        dls_warn_deg_per_30m: f64 => dls_deg_per_30m.warn;
        dls_fail_deg_per_30m: f64 => dls_deg_per_30m.fail;
        compare_warn_sigma: f64 => compare_sigma.warn;
        compare_fail_sigma: f64 => compare_sigma.fail;
        inclination_tolerance_deg: f64 => inclination_tolerance_deg;
        azimuth_tolerance_deg: f64 => azimuth_tolerance_deg;
        azimuth_tolerance_near_vertical_deg: f64 => azimuth_tolerance_near_vertical_deg;
        near_vertical_below_deg: f64 => steep_below_deg;
    }
}

/// S and stillness of one station.
pub(crate) fn survey_checks(s: &Station, t: &QcThresholds) -> Vec<QcCheck> {
    let mut out = Vec::new();
    if let Some(value) = s.qc.s {
        let limit = s.qc.s_threshold.unwrap_or(t.s_threshold);
        out.push(Limits::pass_fail(limit).judge("s_chi2", value));
    }
    if let Some(ratio) = s.qc.stillness_ratio {
        let limit = s.qc.stillness_limit.unwrap_or(t.stillness_limit);
        out.push(Limits::pass_fail(limit).judge("stillness_ratio", ratio));
    }
    out
}

/// Board temperature against the calibration's range: inside passes, within the margin
/// outside warns, beyond fails. The threshold reported is the bound crossed (or the nearer).
pub(crate) fn temperature_check(s: &Station, t: &QcThresholds) -> Option<QcCheck> {
    let temperature = s.qc.board_temperature_c?;
    let (min, max) = t.calibration.temperature_range_c?;
    let (bound, outside) = if (temperature - min).abs() <= (temperature - max).abs() {
        (min, min - temperature)
    } else {
        (max, temperature - max)
    };
    let result = if outside <= 0.0 {
        QcResult::Pass
    } else if outside <= t.temperature_margin_c {
        QcResult::Warn
    } else {
        QcResult::Fail
    };
    let result = if temperature.is_nan() { QcResult::Fail } else { result };
    Some(QcCheck {
        name: "board_temperature_c".into(),
        value: temperature,
        threshold: bound,
        result,
    })
}

/// The median of a non-empty slice.
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

/// Bias consistency of every station of a run (time order), one list per station: against
/// the run's median (runs of 3 or more stations with biases) in sigmas of the station's
/// bias, and against the calibration's expected value in combined sigmas.
pub(crate) fn bias_checks(stations: &[Station], t: &QcThresholds) -> Vec<Vec<QcCheck>> {
    let with: Vec<&BiasEstimate> = stations.iter().filter_map(|s| s.qc.biases.as_ref()).collect();
    let medians = (with.len() >= 3).then(|| {
        [0, 1, 2].map(|k| median(&mut with.iter().map(|b| b.channels()[k].1).collect::<Vec<_>>()))
    });
    stations
        .iter()
        .map(|s| {
            let mut out = Vec::new();
            let Some(b) = &s.qc.biases else { return out };
            for (k, (stem, value, sigma)) in b.channels().into_iter().enumerate() {
                if let Some(m) = &medians {
                    let z = (value - m[k]).abs() / sigma;
                    out.push(t.bias_run_sigma.judge(format!("{stem}_run_sigma"), z));
                }
                if let Some(cal) = &t.calibration.biases {
                    let (_, expected, spread) = cal.channels()[k];
                    let z = (value - expected).abs() / sigma.hypot(spread);
                    out.push(
                        t.bias_calibration_sigma.judge(format!("{stem}_calibration_sigma"), z),
                    );
                }
            }
            out
        })
        .collect()
}

/// Depth sequence of a run (time order), one list per station: the step from the previous
/// station in the run's direction (backwards fails; the same depth warns unless the
/// station is an explicit repeat) and its size (gaps).
pub(crate) fn depth_checks(
    stations: &[Station],
    direction: RunDirection,
    t: &QcThresholds,
) -> Vec<Vec<QcCheck>> {
    let sign = match direction {
        RunDirection::In => 1.0,
        RunDirection::Out => -1.0,
    };
    let mut out = vec![Vec::new()];
    for w in stations.windows(2) {
        let step = sign * (w[1].md_m - w[0].md_m);
        let result = if step.is_nan() || step < -t.same_depth_m {
            QcResult::Fail
        } else if step.abs() <= t.same_depth_m && !w[1].repeat {
            QcResult::Warn
        } else {
            QcResult::Pass
        };
        let order = QcCheck { name: "depth_step_m".into(), value: step, threshold: 0.0, result };
        let mut checks = vec![order];
        if step > t.same_depth_m {
            checks.push(t.station_spacing_m.judge("depth_gap_m", step));
        }
        out.push(checks);
    }
    out.truncate(stations.len());
    out
}

/// Dogleg severity of the interval ending at a station (none for a zero-length interval).
pub(crate) fn dls_check(
    dls_deg_per_30m: f64,
    interval_m: f64,
    t: &QcThresholds,
) -> Option<QcCheck> {
    (interval_m > 0.0).then(|| t.dls_deg_per_30m.judge("dls_deg_per_30m", dls_deg_per_30m))
}

/// Angles of a survey to compare: hole inclination, azimuth (if defined) and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Survey {
    /// Hole inclination, degrees.
    pub(crate) inclination_deg: f64,
    /// Hole azimuth, degrees, `None` where undefined.
    pub(crate) azimuth_deg: Option<f64>,
    /// Covariance of (inclination, azimuth), deg².
    pub(crate) covariance_deg2: [[f64; 2]; 2],
}

impl From<&Station> for Survey {
    fn from(s: &Station) -> Self {
        Self {
            inclination_deg: s.inclination_deg,
            azimuth_deg: s.azimuth_deg,
            covariance_deg2: s.covariance_deg2,
        }
    }
}

/// Two surveys of the same depth compared (`prefix`: `repeat` or `in_out`): each difference
/// over its combined sigma (where that sigma is known), and its absolute size against the
/// industry tolerance (inclination 0.23°; azimuth 1.0° at ≥ 10° from vertical, 5.0° nearer
/// vertical), which only warns.
pub(crate) fn compare(prefix: &str, a: &Survey, b: &Survey, t: &QcThresholds) -> Vec<QcCheck> {
    let mut out = Vec::new();
    let d_incl = (a.inclination_deg - b.inclination_deg).abs();
    let var_incl = a.covariance_deg2[0][0] + b.covariance_deg2[0][0];
    if var_incl > 0.0 {
        out.push(
            t.compare_sigma.judge(format!("{prefix}_inclination_sigma"), d_incl / var_incl.sqrt()),
        );
    }
    out.push(
        Limits::warn_only(t.inclination_tolerance_deg)
            .judge(format!("{prefix}_inclination_deg"), d_incl),
    );
    if let (Some(az_a), Some(az_b)) = (a.azimuth_deg, b.azimuth_deg) {
        let d_azi = wrap_180(az_a - az_b).abs();
        let var_azi = a.covariance_deg2[1][1] + b.covariance_deg2[1][1];
        if var_azi > 0.0 {
            out.push(
                t.compare_sigma.judge(format!("{prefix}_azimuth_sigma"), d_azi / var_azi.sqrt()),
            );
        }
        let mean_incl = 0.5 * (a.inclination_deg + b.inclination_deg);
        let from_vertical = mean_incl.min(180.0 - mean_incl);
        let tolerance = if from_vertical >= t.steep_below_deg {
            t.azimuth_tolerance_deg
        } else {
            t.azimuth_tolerance_near_vertical_deg
        };
        out.push(Limits::warn_only(tolerance).judge(format!("{prefix}_azimuth_deg"), d_azi));
    }
    out
}

/// The worst verdict of a list (pass when empty).
pub(crate) fn worst(checks: &[QcCheck]) -> QcResult {
    checks.iter().map(|c| c.result).max().unwrap_or(QcResult::Pass)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hole::model::StationQcInputs;

    fn at(md_m: f64) -> Station {
        Station { md_m, inclination_deg: 30.0, azimuth_deg: Some(90.0), ..Station::default() }
    }

    fn result_of(checks: &[QcCheck], name: &str) -> QcResult {
        checks
            .iter()
            .find(|c| c.name == name)
            .unwrap_or_else(|| panic!("no {name}: {checks:?}"))
            .result
    }

    #[test]
    fn limits_judge_with_the_deciding_threshold() {
        let l = Limits { warn: 3.0, fail: 5.0 };
        assert_eq!((l.judge("x", 2.9).result, l.judge("x", 2.9).threshold), (QcResult::Pass, 3.0));
        assert_eq!((l.judge("x", 4.0).result, l.judge("x", 4.0).threshold), (QcResult::Warn, 3.0));
        assert_eq!((l.judge("x", 6.0).result, l.judge("x", 6.0).threshold), (QcResult::Fail, 5.0));
        assert_eq!(l.judge("x", f64::NAN).result, QcResult::Fail);
        assert_eq!(Limits::warn_only(1.0).judge("x", 1e9).result, QcResult::Warn);
        assert_eq!(Limits::pass_fail(1.0).judge("x", 1.0 + 1e-9).result, QcResult::Fail);
    }

    #[test]
    fn s_and_stillness_trip_above_their_thresholds() {
        let t = QcThresholds::default();
        let mut s = at(10.0);
        s.qc = StationQcInputs { s: Some(8.0), stillness_ratio: Some(1.2), ..Default::default() };
        assert!(survey_checks(&s, &t).iter().all(|c| c.result == QcResult::Pass));
        s.qc.s = Some(25.0);
        s.qc.stillness_ratio = Some(3.5);
        let c = survey_checks(&s, &t);
        assert_eq!(result_of(&c, "s_chi2"), QcResult::Fail);
        assert_eq!(result_of(&c, "stillness_ratio"), QcResult::Fail);
        // The station's own threshold wins over the default.
        s.qc.s_threshold = Some(30.0);
        assert_eq!(result_of(&survey_checks(&s, &t), "s_chi2"), QcResult::Pass);
    }

    #[test]
    fn temperature_against_the_calibrated_range() {
        let t = QcThresholds {
            calibration: CalibrationExpectation {
                biases: None,
                temperature_range_c: Some((0.0, 60.0)),
            },
            ..QcThresholds::default()
        };
        let mut s = at(10.0);
        for (temp, want, bound) in [
            (25.0, QcResult::Pass, 0.0),
            (63.0, QcResult::Warn, 60.0),
            (70.0, QcResult::Fail, 60.0),
            (-9.0, QcResult::Fail, 0.0),
        ] {
            s.qc.board_temperature_c = Some(temp);
            let c = temperature_check(&s, &t).unwrap();
            assert_eq!((c.result, c.threshold), (want, bound), "{temp}");
        }
        assert!(temperature_check(&s, &QcThresholds::default()).is_none());
    }

    /// Five stations with the same bias (sigma 1e-7) and one 6 sigma away: only that one
    /// fails against the run's median; against a calibration 4 combined sigmas off, all warn.
    #[test]
    fn a_bias_jump_is_caught() {
        let bias = |g: f64| BiasEstimate {
            gyro_rad_s: g,
            accel_x_m_s2: 1e-3,
            accel_y_m_s2: -1e-3,
            sigma_gyro_rad_s: 1e-7,
            sigma_accel_x_m_s2: 1e-5,
            sigma_accel_y_m_s2: 1e-5,
        };
        let mut run: Vec<Station> = (0..6).map(|k| at(10.0 * k as f64)).collect();
        for (k, s) in run.iter_mut().enumerate() {
            s.qc.biases = Some(bias(if k == 4 { 2e-6 + 6e-7 } else { 2e-6 }));
        }
        let t = QcThresholds::default();
        let c = bias_checks(&run, &t);
        for (k, checks) in c.iter().enumerate() {
            let want = if k == 4 { QcResult::Fail } else { QcResult::Pass };
            assert_eq!(result_of(checks, "gyro_bias_run_sigma"), want, "station {k}");
            assert_eq!(result_of(checks, "accel_x_bias_run_sigma"), QcResult::Pass);
        }
        let mut expected = bias(2e-6);
        expected.gyro_rad_s = 2e-6 - 4.0 * 1e-7 * 2f64.sqrt();
        let t = QcThresholds {
            calibration: CalibrationExpectation {
                biases: Some(expected),
                temperature_range_c: None,
            },
            ..t
        };
        let c = bias_checks(&run, &t);
        assert_eq!(result_of(&c[0], "gyro_bias_calibration_sigma"), QcResult::Warn);
        assert!(
            (c[0].iter().find(|c| c.name == "gyro_bias_calibration_sigma").unwrap().value - 4.0)
                .abs()
                < 1e-9
        );
        assert_eq!(result_of(&c[0], "accel_y_bias_calibration_sigma"), QcResult::Pass);
    }

    #[test]
    fn depth_sequence_backwards_duplicates_and_gaps() {
        let t = QcThresholds::default();
        let mut run = vec![at(10.0), at(20.0), at(20.0), at(15.0), at(150.0)];
        let c = depth_checks(&run, RunDirection::In, &t);
        assert!(c[0].is_empty());
        assert_eq!(result_of(&c[1], "depth_step_m"), QcResult::Pass);
        assert_eq!(result_of(&c[1], "depth_gap_m"), QcResult::Pass);
        assert_eq!(result_of(&c[2], "depth_step_m"), QcResult::Warn);
        assert_eq!(result_of(&c[3], "depth_step_m"), QcResult::Fail);
        assert_eq!(result_of(&c[4], "depth_gap_m"), QcResult::Fail);
        run[2].repeat = true;
        assert_eq!(
            result_of(&depth_checks(&run, RunDirection::In, &t)[2], "depth_step_m"),
            QcResult::Pass
        );
        // The same depths read as an out-run: 10 → 20 is backwards.
        let c = depth_checks(&run, RunDirection::Out, &t);
        assert_eq!(result_of(&c[1], "depth_step_m"), QcResult::Fail);
        assert_eq!(result_of(&c[3], "depth_step_m"), QcResult::Pass);
    }

    #[test]
    fn dogleg_severity_limit() {
        let t = QcThresholds::default();
        assert_eq!(dls_check(1.0, 30.0, &t).unwrap().result, QcResult::Pass);
        assert_eq!(dls_check(4.0, 30.0, &t).unwrap().result, QcResult::Warn);
        assert_eq!(dls_check(7.0, 30.0, &t).unwrap().result, QcResult::Fail);
        assert!(dls_check(7.0, 0.0, &t).is_none());
    }

    /// Two surveys 0.1° apart in inclination with sigmas 0.02° each: 0.1/√(0.0008) = 3.54σ,
    /// a warning, though within the 0.23° tolerance; 1.5° of azimuth at 30° inclination
    /// exceeds the 1.0° tolerance, but not at 5° (5.0° tolerance there).
    #[test]
    fn comparisons_normalise_by_the_combined_sigma() {
        let t = QcThresholds::default();
        let a = Survey {
            inclination_deg: 30.0,
            azimuth_deg: Some(359.5),
            covariance_deg2: [[4e-4, 0.0], [0.0, 1.0]],
        };
        let b = Survey { inclination_deg: 30.1, azimuth_deg: Some(1.0), ..a };
        let c = compare("in_out", &a, &b, &t);
        let incl = c.iter().find(|c| c.name == "in_out_inclination_sigma").unwrap();
        assert!((incl.value - 0.1 / 8e-4f64.sqrt()).abs() < 1e-9);
        assert_eq!(incl.result, QcResult::Warn);
        assert_eq!(result_of(&c, "in_out_inclination_deg"), QcResult::Pass);
        let azi = c.iter().find(|c| c.name == "in_out_azimuth_deg").unwrap();
        assert!((azi.value - 1.5).abs() < 1e-9, "wrapped across north");
        assert_eq!(azi.result, QcResult::Warn);
        assert_eq!(result_of(&c, "in_out_azimuth_sigma"), QcResult::Pass);
        let near_vertical = Survey { inclination_deg: 5.0, ..a };
        let c = compare("repeat", &near_vertical, &Survey { inclination_deg: 5.0, ..b }, &t);
        assert_eq!(result_of(&c, "repeat_azimuth_deg"), QcResult::Pass);
        let far = Survey { inclination_deg: 30.5, ..b };
        assert_eq!(
            result_of(&compare("in_out", &a, &far, &t), "in_out_inclination_sigma"),
            QcResult::Fail
        );
        // No azimuth at a vertical station: no azimuth checks.
        let v = Survey { azimuth_deg: None, ..a };
        assert!(compare("repeat", &v, &b, &t).iter().all(|c| !c.name.contains("azimuth")));
    }
}
