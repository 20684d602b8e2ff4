//! Range and consistency checks of a parsed config, each failure tied to its dotted key.

use std::path::Path;

use super::{Config, ConfigWarning, parse_octal_mode};
use crate::hole::qc::Limits;

/// One problem found in a config.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Issue {
    /// Dotted key path.
    pub(crate) key: String,
    /// What is wrong.
    pub(crate) reason: String,
}

/// The latitude range the solver is specified for; beyond it the heading sigma (∝ sec φ) grows
/// past any useful figure.
const RATED_LATITUDE_DEG: f64 = 85.0;

/// Upper bound of dwell, settle and timeout values: longer is a typo (and keeps every value
/// representable as a `Duration`).
const HOUR_S: f64 = 3600.0;
/// Upper bound of the survey interval.
const YEAR_S: f64 = 366.0 * 86_400.0;
/// Upper bound of a survey's time cap.
const DAY_S: f64 = 86_400.0;

/// What a number of the config must be, besides finite ([`Checks::number`]).
#[derive(Debug, Clone, Copy)]
enum Bound {
    /// Greater than 0.
    Positive,
    /// A time greater than 0 and at most this many seconds (so it always fits a `Duration`).
    Seconds(f64),
    /// A time of 0 up to this many seconds.
    SecondsOrZero(f64),
    /// A datasheet figure, 0 (absent) up to this plausible maximum.
    Figure(f64),
    /// Greater than 0 and within the plausible `min..=max` of the unit named.
    Plausible(f64, f64, &'static str),
    /// Within `lo..=hi` of the unit given (written after the number); the message names what a
    /// value outside is not ("a height on Earth"), or just says outside when that is empty.
    Within(f64, f64, &'static str, &'static str),
}
use Bound::*;

/// Any angle in degrees, one turn either way.
const ANGLE: Bound = Within(-360.0, 360.0, "°", "");

/// Every problem in `config`, in file order (an empty list means valid).
pub(crate) fn check(config: &Config) -> Vec<Issue> {
    let mut checks = Checks::default();
    let c = &mut checks;

    let serial = &config.serial;
    c.path("serial.device", &serial.device);
    c.require("serial.baud_rate", serial.baud_rate > 0, "must be positive, bit/s");
    c.require(
        "serial.data_bits",
        (5..=8).contains(&serial.data_bits),
        &format!("{} is not a character size: use 5, 6, 7 or 8", serial.data_bits),
    );
    c.require(
        "serial.stop_bits",
        matches!(serial.stop_bits, 1 | 2),
        &format!("{} is not a stop-bit count: use 1 or 2", serial.stop_bits),
    );
    c.numbers(&[
        ("serial.reply_timeout_s", serial.reply_timeout_s, Seconds(HOUR_S)),
        ("serial.idle_probe_interval_s", serial.idle_probe_interval_s, Seconds(HOUR_S)),
        ("serial.reconnect_min_s", serial.reconnect_min_s, Seconds(HOUR_S)),
    ]);
    if c.number("serial.reconnect_max_s", serial.reconnect_max_s, Seconds(HOUR_S)) {
        c.require(
            "serial.reconnect_max_s",
            serial.reconnect_max_s >= serial.reconnect_min_s,
            &format!(
                "{} s is below serial.reconnect_min_s = {} s",
                serial.reconnect_max_s, serial.reconnect_min_s
            ),
        );
    }

    let site = &config.site;
    if c.finite("site.latitude_deg", site.latitude_deg) {
        c.require(
            "site.latitude_deg",
            site.latitude_deg.abs() <= 90.0,
            &format!(
                "{}° is not a latitude: it must lie within -90..=90° (the rated range is \
                 ±{RATED_LATITUDE_DEG}°)",
                number(site.latitude_deg)
            ),
        );
    }
    c.number(
        "site.height_m",
        site.height_m,
        Within(-12_000.0, 10_000.0, " m", "a height on Earth"),
    );
    if let Some(gravity) = site.gravity_m_s2 {
        c.number("site.gravity_m_s2", gravity, Within(9.7, 9.9, " m/s²", "Earth surface gravity"));
    }

    let sensors = &config.sensors;
    let sheet = &sensors.datasheet;
    c.require(
        "sensors.sample_rate_hz",
        (1..=100_000).contains(&sensors.sample_rate_hz),
        &format!("{} Hz is outside 1..=100000 Hz", sensors.sample_rate_hz),
    );
    // Plausible ranges, far wider than any real sensor (a navigation FOG is ~0.001 °/√h, a
    // MEMS gyro ~1 °/√h; accelerometers 1..1000 µg/√Hz): a value outside is a typo or a unit
    // mix-up, which would otherwise surface as every survey failing for another reason.
    c.numbers(&[
        ("sensors.gyro_arw_deg_rt_h", sheet.gyro_arw_deg_rt_h, Plausible(1e-6, 1e3, "°/√h")),
        (
            "sensors.accel_noise_ug_rt_hz",
            sheet.accel_noise_ug_rt_hz,
            Plausible(1e-3, 1e6, "µg/√Hz"),
        ),
    ]);
    if let Some(sigma) = sensors.gyro_average_sigma_rad_s {
        c.number("sensors.gyro_average_sigma_rad_s", sigma, Plausible(1e-15, 1.0, "rad/s"));
    }
    if let Some(sigma) = sensors.accel_average_sigma_m_s2 {
        c.number("sensors.accel_average_sigma_m_s2", sigma, Plausible(1e-12, 10.0, "m/s²"));
    }
    // The correlated-noise datasheet: every figure >= 0 (0 = absent, the paper's white model),
    // bounded far beyond any real sensor so a unit mix-up is caught.
    let (dph, ug) = (Figure(1e3), Figure(1e6));
    c.numbers(&[
        ("sensors.gyro_bias_instability_dph", sheet.gyro_bias_instability_dph, dph),
        ("sensors.gyro_bias_random_walk_dph_rt_h", sheet.gyro_bias_random_walk_dph_rt_h, dph),
        ("sensors.gyro_bias_drift_dph_per_h", sheet.gyro_bias_drift_dph_per_h, dph),
        ("sensors.gyro_bias_temp_coeff_dph_per_c", sheet.gyro_bias_temp_coeff_dph_per_c, dph),
        ("sensors.gyro_lsb_dph", sheet.gyro_lsb_dph, dph),
        ("sensors.accel_bias_instability_ug", sheet.accel_bias_instability_ug, ug),
        ("sensors.accel_bias_random_walk_ug_rt_h", sheet.accel_bias_random_walk_ug_rt_h, ug),
        ("sensors.accel_bias_drift_ug_per_h", sheet.accel_bias_drift_ug_per_h, ug),
        ("sensors.accel_bias_temp_coeff_ug_per_c", sheet.accel_bias_temp_coeff_ug_per_c, ug),
        ("sensors.accel_lsb_ug", sheet.accel_lsb_ug, ug),
    ]);
    for (instability, key, tau) in [
        (
            sheet.gyro_bias_instability_dph,
            "sensors.gyro_bias_instability_correlation_time_s",
            sheet.gyro_bias_instability_correlation_time_s,
        ),
        (
            sheet.accel_bias_instability_ug,
            "sensors.accel_bias_instability_correlation_time_s",
            sheet.accel_bias_instability_correlation_time_s,
        ),
    ] {
        if c.number(key, tau, Figure(YEAR_S)) && instability > 0.0 {
            c.require(
                key,
                tau > 0.0,
                "must be > 0 when the bias instability is set: it is the Gauss-Markov \
                 process's correlation time (the Allan deviation's minimum lies near 1.9 × it)",
            );
        }
    }
    if c.finite("sensors.stillness_factor", sensors.stillness_factor) {
        c.require(
            "sensors.stillness_factor",
            sensors.stillness_factor > 1.0,
            &format!(
                "{} must exceed 1: at or below 1 every still dwell would be rejected about \
                 half the time",
                sensors.stillness_factor
            ),
        );
    }

    let calibration = &config.calibration;
    let survey = &config.survey;
    for (n, angle) in calibration.index_angles_deg.iter().enumerate() {
        let key = format!("calibration.index_angles_deg[{n}]");
        c.number(&key, *angle, ANGLE);
    }
    c.matrix("calibration.gyro_matrix", &calibration.gyro_matrix);
    c.matrix("calibration.accel_matrix", &calibration.accel_matrix);
    let (deg, ppm) = (Figure(10.0), Figure(1e5));
    c.numbers(&[
        ("calibration.index_angle_sigma_deg", calibration.index_angle_sigma_deg, deg),
        ("calibration.stop_angle_sigma_deg", calibration.stop_angle_sigma_deg, deg),
        ("calibration.encoder_angle_sigma_deg", calibration.encoder_angle_sigma_deg, deg),
        ("calibration.gyro_scale_factor_sigma_ppm", calibration.gyro_scale_factor_sigma_ppm, ppm),
        ("calibration.gyro_misalignment_sigma_deg", calibration.gyro_misalignment_sigma_deg, deg),
        ("calibration.accel_scale_factor_sigma_ppm", calibration.accel_scale_factor_sigma_ppm, ppm),
        ("calibration.accel_misalignment_sigma_deg", calibration.accel_misalignment_sigma_deg, deg),
    ]);

    c.require(
        "survey.positions",
        survey.positions.len() >= 3,
        &format!(
            "{} position(s) given: at least 3 distinct ones are needed to separate attitude \
             from the three sensor biases",
            survey.positions.len()
        ),
    );
    for (n, position) in survey.positions.iter().enumerate() {
        let key = format!("survey.positions[{n}]");
        c.require(&key, *position <= 3, &format!("{position} is not an index position (0..=3)"));
    }
    // Repeats are allowed (the mirrored 0-1-2-3-3-2-1-0 makes linear drift free), but three
    // distinct board angles are what separates the attitude from the biases.
    let mut distinct = survey.positions.clone();
    distinct.sort_unstable();
    distinct.dedup();
    if survey.positions.len() >= 3 {
        c.require(
            "survey.positions",
            distinct.len() >= 3,
            &format!(
                "{:?} visits only {} distinct position(s): at least 3 distinct ones are needed                  to separate attitude from the three sensor biases",
                survey.positions,
                distinct.len()
            ),
        );
    }
    // Only once every position is valid is the highest one a meaningful index.
    let highest = survey.positions.iter().max().filter(|&&p| p <= 3);
    if let Some(&highest) = highest {
        c.require(
            "calibration.index_angles_deg",
            usize::from(highest) < calibration.index_angles_deg.len(),
            &format!(
                "has {} entries but survey.positions uses index {highest}: give one angle per \
                 index number 0..={highest}",
                calibration.index_angles_deg.len()
            ),
        );
    }
    c.number("survey.settle_s", survey.settle_s, SecondsOrZero(HOUR_S));
    if c.number("survey.dwell_s", survey.dwell_s, Seconds(HOUR_S)) {
        let samples = survey.dwell_s * f64::from(sensors.sample_rate_hz);
        c.require(
            "survey.dwell_s",
            samples >= 10.0,
            &format!(
                "{} s at sensors.sample_rate_hz = {} gives {samples:.1} samples; at least 10 are \
                 needed to judge a dwell's scatter",
                survey.dwell_s, sensors.sample_rate_hz
            ),
        );
    }
    c.number("survey.lock_timeout_s", survey.lock_timeout_s, Seconds(HOUR_S));
    if c.number("survey.silence_timeout_s", survey.silence_timeout_s, Seconds(HOUR_S)) {
        let sample_period_s = 1.0 / f64::from(sensors.sample_rate_hz.max(1));
        c.require(
            "survey.silence_timeout_s",
            survey.silence_timeout_s >= 5.0 * sample_period_s,
            &format!(
                "{} s is under 5 sample periods at {} Hz: normal jitter would end surveys",
                survey.silence_timeout_s, sensors.sample_rate_hz
            ),
        );
    }
    c.require("survey.max_attempts", survey.max_attempts >= 1, "must be at least 1");
    if let Some(target) = survey.target_sigma_heading_deg {
        if c.number("survey.target_sigma_heading_deg", target, Positive) {
            c.require(
                "survey.target_sigma_heading_deg",
                target <= 180.0,
                &format!("{}° is not a heading sigma (0 < target <= 180°)", number(target)),
            );
        }
    }
    c.number("survey.max_survey_s", survey.max_survey_s, Seconds(DAY_S));

    let solver = &config.solver;
    if let Some(azimuth) = solver.expected_azimuth_deg {
        c.number("solver.expected_azimuth_deg", azimuth, ANGLE);
    }
    if let Some(threshold) = solver.s_threshold {
        c.number("solver.s_threshold", threshold, Positive);
    }
    if let Some(p) = solver.false_alarm_probability {
        c.require(
            "solver.false_alarm_probability",
            (crate::solver::integrity::MIN_FALSE_ALARM..1.0).contains(&p),
            &format!(
                "{p} is not a probability strictly between 0 and 1 and at least {:e} (a smaller \
                 one gives no finite threshold)",
                crate::solver::integrity::MIN_FALSE_ALARM
            ),
        );
    }
    if config.estimate_drift() {
        // Three more unknowns: 3n observations must exceed the 9, or S has no degree of freedom.
        c.require(
            "solver.estimate_drift",
            survey.positions.len() >= 4,
            &format!(
                "drift rates need at least 4 dwells ({} in survey.positions): 3 per dwell must \
                 exceed the 9 unknowns",
                survey.positions.len()
            ),
        );
    }
    c.require(
        "solver.s_threshold",
        solver.s_threshold.is_none() || solver.false_alarm_probability.is_none(),
        "give either solver.s_threshold or solver.false_alarm_probability, not both",
    );

    c.path("journal.path", &config.journal.path);
    c.path("raw.directory", &config.raw.directory);

    if let Err(error) = crate::logging::parse_filter(&config.log.level) {
        c.fail("log.level", &format!("{:?} is not a log filter: {error}", config.log.level));
    }

    if let Some(interval) = config.trigger.interval_s {
        c.number("trigger.interval_s", interval, Seconds(YEAR_S));
    }

    let control = &config.control;
    c.path("control.socket_path", &control.socket_path);
    if let Some(group) = &control.socket_group {
        c.require("control.socket_group", !group.trim().is_empty(), "must not be empty");
    }
    c.require(
        "control.socket_mode",
        parse_octal_mode(&control.socket_mode).is_some(),
        &format!(
            "{:?} is not an octal permission mode such as \"0660\" (at most \"0777\")",
            control.socket_mode
        ),
    );

    let qc = &config.qc;
    let pairs = [
        ("bias_run", qc.bias_run_sigma, "_sigma"),
        ("bias_calibration", qc.bias_calibration_sigma, "_sigma"),
        ("station_spacing", qc.station_spacing_m, "_m"),
        ("dls", qc.dls_deg_per_30m, "_deg_per_30m"),
        ("compare", qc.compare_sigma, "_sigma"),
        ("offset", qc.offset_sigma, "_sigma"),
    ];
    for (name, Limits { warn, fail }, unit) in pairs {
        let warn_key = format!("qc.{name}_warn{unit}");
        let fail_key = format!("qc.{name}_fail{unit}");
        if c.number(&warn_key, warn, Positive) && c.number(&fail_key, fail, Positive) {
            c.require(
                &fail_key,
                fail >= warn,
                &format!(
                    "{} is below {warn_key} = {}: fail must not be stricter than warn",
                    number(fail),
                    number(warn)
                ),
            );
        }
    }
    if c.finite("qc.temperature_margin_c", qc.temperature_margin_c) {
        c.require(
            "qc.temperature_margin_c",
            qc.temperature_margin_c >= 0.0,
            &format!("{} °C is negative", number(qc.temperature_margin_c)),
        );
    }
    c.numbers(&[
        ("qc.same_depth_m", qc.same_depth_m, Positive),
        ("qc.inclination_tolerance_deg", qc.inclination_tolerance_deg, Positive),
        ("qc.azimuth_tolerance_deg", qc.azimuth_tolerance_deg, Positive),
        (
            "qc.azimuth_tolerance_near_vertical_deg",
            qc.azimuth_tolerance_near_vertical_deg,
            Positive,
        ),
        ("qc.near_vertical_below_deg", qc.steep_below_deg, Within(0.0, 90.0, "°", "")),
    ]);
    if c.finite("qc.dls_noise_false_alarm", qc.dls_noise_false_alarm) {
        c.require(
            "qc.dls_noise_false_alarm",
            qc.dls_noise_false_alarm > 0.0 && qc.dls_noise_false_alarm < 1.0,
            &format!("{} is not a probability in (0, 1)", number(qc.dls_noise_false_alarm)),
        );
    }
    for (key, value) in [
        ("qc.depth_sigma_m", qc.depth_sigma_m),
        ("qc.depth_scale_sigma_ppm", qc.depth_scale_sigma_ppm),
    ] {
        if c.finite(key, value) {
            c.require(key, value >= 0.0, &format!("{} is negative", number(value)));
        }
    }
    let cal = &qc.calibration;
    match (cal.temperature_min_c, cal.temperature_max_c) {
        (Some(min), Some(max)) => {
            if c.finite("qc.calibrated_temperature_min_c", min)
                && c.finite("qc.calibrated_temperature_max_c", max)
            {
                c.require(
                    "qc.calibrated_temperature_max_c",
                    max > min,
                    &format!(
                        "{} °C is not above qc.calibrated_temperature_min_c = {} °C",
                        number(max),
                        number(min)
                    ),
                );
            }
        }
        (None, None) => {}
        (Some(_), None) => c.fail(
            "qc.calibrated_temperature_min_c",
            "give qc.calibrated_temperature_max_c too (the range needs both bounds)",
        ),
        (None, Some(_)) => c.fail(
            "qc.calibrated_temperature_max_c",
            "give qc.calibrated_temperature_min_c too (the range needs both bounds)",
        ),
    }
    for (value_key, value, sigma_key, sigma) in [
        (
            "qc.expected_gyro_bias_dph",
            cal.gyro_bias_dph,
            "qc.expected_gyro_bias_sigma_dph",
            cal.gyro_bias_sigma_dph,
        ),
        (
            "qc.expected_accel_x_bias_ug",
            cal.accel_x_bias_ug,
            "qc.expected_accel_x_bias_sigma_ug",
            cal.accel_x_bias_sigma_ug,
        ),
        (
            "qc.expected_accel_y_bias_ug",
            cal.accel_y_bias_ug,
            "qc.expected_accel_y_bias_sigma_ug",
            cal.accel_y_bias_sigma_ug,
        ),
    ] {
        match (value, sigma) {
            (Some(v), Some(s)) => {
                c.finite(value_key, v);
                if c.finite(sigma_key, s) {
                    c.require(sigma_key, s >= 0.0, &format!("{} is negative", number(s)));
                }
            }
            (None, None) => {}
            (Some(_), None) => c.fail(
                value_key,
                &format!("give {sigma_key} too (a bias is checked against its sigma)"),
            ),
            (None, Some(_)) => c.fail(sigma_key, &format!("give {value_key} too")),
        }
    }

    checks.issues
}

/// Accepted values worth a warning at start.
pub(crate) fn warnings(config: &Config) -> Vec<ConfigWarning> {
    let mut warnings = Vec::new();
    let latitude = config.site.latitude_deg;
    if latitude.abs() > RATED_LATITUDE_DEG {
        warnings.push(ConfigWarning {
            key: "site.latitude_deg".to_owned(),
            message: format!(
                "{latitude}° is outside the rated range ±{RATED_LATITUDE_DEG}°: the horizontal \
                 Earth rate is small there and heading accuracy degrades as sec(latitude)"
            ),
        });
    }
    if let Some(interval) = config.trigger.interval_s {
        let survey = &config.survey;
        let dwell_time_s = survey.positions.len() as f64 * (survey.settle_s + survey.dwell_s);
        if interval < dwell_time_s {
            warnings.push(ConfigWarning {
                key: "trigger.interval_s".to_owned(),
                message: format!(
                    "{interval} s is shorter than one survey's settle and dwell time \
                     ({dwell_time_s} s): surveys will run back to back"
                ),
            });
        }
    }
    if parse_octal_mode(&config.control.socket_mode).is_some_and(|mode| mode & 0o002 != 0) {
        warnings.push(ConfigWarning {
            key: "control.socket_mode".to_owned(),
            message: format!(
                "{:?} lets every local user command the daemon",
                config.control.socket_mode
            ),
        });
    }
    warnings
}

/// A user's number for a message ([`crate::readable::Readable`]).
fn number(value: f64) -> String {
    crate::readable::Readable(value).to_string()
}

/// Collects issues; the helpers return whether their own check passed so dependent checks can
/// be skipped (no "negative" complaint after a "not a number" one).
#[derive(Default)]
struct Checks {
    issues: Vec<Issue>,
}

impl Checks {
    fn fail(&mut self, key: &str, reason: &str) {
        self.issues.push(Issue { key: key.to_owned(), reason: reason.to_owned() });
    }

    fn require(&mut self, key: &str, ok: bool, reason: &str) -> bool {
        if !ok {
            self.fail(key, reason);
        }
        ok
    }

    fn finite(&mut self, key: &str, value: f64) -> bool {
        self.require(key, value.is_finite(), &format!("{} is not a finite number", number(value)))
    }

    /// Checks `value` against `bound`: finite first, then each of the bound's conditions in
    /// turn, stopping at the first that fails (no "negative" complaint after a "not a number"
    /// one).
    fn number(&mut self, key: &str, value: f64, bound: Bound) -> bool {
        let v = number(value);
        let positive = || (value > 0.0, format!("{v} must be > 0"));
        let at_most_s =
            |max_s: f64| (value <= max_s, format!("{v} s exceeds the limit of {max_s} s"));
        let conditions = match bound {
            Positive => vec![positive()],
            Seconds(max_s) => vec![positive(), at_most_s(max_s)],
            SecondsOrZero(max_s) => {
                vec![(value >= 0.0, format!("{v} s is negative")), at_most_s(max_s)]
            }
            Figure(max) => vec![
                (value >= 0.0, format!("{v} is negative")),
                (value <= max, format!("{v} is outside the plausible 0..={max:e}")),
            ],
            Plausible(min, max, unit) => vec![
                positive(),
                (
                    (min..=max).contains(&value),
                    format!("{v} {unit} is outside the plausible {min:e}..={max:e} {unit}"),
                ),
            ],
            Within(lo, hi, unit, what) => {
                let reason = if what.is_empty() {
                    format!("{v}{unit} is outside {lo}..={hi}{unit}")
                } else {
                    format!("{v}{unit} is not {what} ({lo}..={hi}{unit})")
                };
                vec![((lo..=hi).contains(&value), reason)]
            }
        };
        self.finite(key, value)
            && conditions.into_iter().all(|(ok, reason)| self.require(key, ok, &reason))
    }

    /// [`Checks::number`] over a table of `(key, value, bound)`, in order.
    fn numbers(&mut self, table: &[(&str, f64, Bound)]) {
        for &(key, value, bound) in table {
            self.number(key, value, bound);
        }
    }

    fn path(&mut self, key: &str, path: &Path) -> bool {
        self.require(key, !path.as_os_str().is_empty(), "must not be an empty path")
    }

    fn matrix(&mut self, key: &str, rows: &[[f64; 3]; 3]) {
        if !rows.iter().flatten().all(|x| x.is_finite()) {
            self.fail(key, "every element must be a finite number");
            return;
        }
        let m = nalgebra::Matrix3::from_fn(|r, col| rows[r][col]);
        let determinant = m.determinant();
        // A scale-factor/misalignment matrix is near identity; one this far from it is a typo
        // (a missing row, a zero scale) and would make the model singular.
        self.require(
            key,
            (0.5..=2.0).contains(&determinant),
            &format!(
                "determinant {determinant:.4} is far from 1: a scale-factor/misalignment matrix \
                 is close to identity"
            ),
        );
    }
}
