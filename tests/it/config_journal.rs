//! Integration tests of the daemon's config file and survey journal: bad configs are reported
//! by file, key and reason (never a panic), the shipped example equals the defaults, and the
//! journal keeps every good record through torn writes and write failures.

use std::path::{Path, PathBuf};

use northfinder::config::{Config, ConfigError, Overrides};
use northfinder::solver::{Prior, Threshold, ZAxis};

const EXAMPLE: &str = include_str!("../../config/northfinder.toml");

fn example_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/northfinder.toml")
}

/// Parses `text` as `site.toml`, expecting failure, and returns the error and its message.
fn rejected(text: &str) -> (ConfigError, String) {
    match Config::from_toml_str(text, "site.toml") {
        Ok(config) => panic!("accepted a bad config: {config:?}"),
        Err(error) => {
            let message = error.to_string();
            (error, message)
        }
    }
}

/// Asserts the message names the file, the key and contains every fragment of the reason.
fn assert_names(message: &str, key: &str, reason_fragments: &[&str]) {
    assert!(message.starts_with("site.toml"), "no file in {message:?}");
    assert!(message.contains(&format!(" {key}: ")), "no key {key} in {message:?}");
    for fragment in reason_fragments {
        assert!(message.contains(fragment), "no {fragment:?} in {message:?}");
    }
}

#[test]
fn shipped_example_equals_the_defaults() {
    // The example leaves only the latitude unset; with it given the result must be exactly the
    // built-in defaults, so a default changed in code without the example (or vice versa)
    // fails here.
    let overrides = Overrides { latitude_deg: Some(12.5), ..Overrides::default() };
    let from_example = Config::load_with(&example_path(), &overrides).expect("example parses");
    let defaults = Config::for_latitude_deg(12.5).expect("defaults are valid");
    assert_eq!(from_example, defaults);
    assert_eq!(from_example.digest(), defaults.digest());
    // And an empty file is the same config.
    let empty = Config::from_toml_str("[site]\nlatitude_deg = 12.5\n", "empty.toml").unwrap();
    assert_eq!(empty, defaults);
}

#[test]
fn every_key_of_the_example_is_written_out_or_commented() {
    // Every optional key appears commented out (`# key = value`), so uncommenting each of them
    // must still parse: the example documents no key the parser does not know.
    let uncommented: String = EXAMPLE
        .lines()
        // The two threshold keys are exclusive: keep only the probability.
        .filter(|line| !line.starts_with("# s_threshold"))
        .map(|line| match line.strip_prefix("# ") {
            Some(rest) if rest.split_once(" = ").is_some_and(|(k, _)| !k.contains(' ')) => rest,
            _ => line,
        })
        .map(|line| format!("{line}\n"))
        .collect();
    let config = Config::from_toml_str(&uncommented, "uncommented.toml").expect("parses");
    assert_eq!(config.site.latitude_deg, 60.5);
    assert_eq!(config.site.gravity_m_s2, Some(9.819));
    assert_eq!(config.solver.expected_azimuth_deg, Some(45.0));
    assert_eq!(config.solver.false_alarm_probability, Some(0.01));
    assert_eq!(config.trigger.interval_s, Some(3600.0));
    assert_eq!(config.control.socket_group.as_deref(), Some("northfinder"));
    assert_eq!(config.sensors.gyro_average_sigma_rad_s, Some(2.424e-6));
}

#[test]
fn unknown_key_is_named_with_its_section_and_line() {
    let (error, message) = rejected("[site]\nlatitude_deg = 10.0\nlatitud_deg = 10.0\n");
    assert_eq!(error.key(), Some("site.latitud_deg"));
    assert_names(&message, "site.latitud_deg", &["unknown key", "latitude_deg"]);
    assert!(message.starts_with("site.toml:3:1:"), "{message}");

    let (error, _) = rejected("[site]\nlatitude_deg = 10.0\n[surveys]\ndwell_s = 1.0\n");
    assert_eq!(error.key(), Some("surveys"));
}

#[test]
fn wrong_type_is_named_with_key_and_line() {
    let (error, message) = rejected("[site]\nlatitude_deg = 10.0\n[survey]\ndwell_s = \"20\"\n");
    assert_eq!(error.key(), Some("survey.dwell_s"));
    assert_names(&message, "survey.dwell_s", &["string", "f64"]);
    assert!(message.starts_with("site.toml:4:11:"), "{message}");

    let (error, message) =
        rejected("[site]\nlatitude_deg = 1.0\n[survey]\npositions = [0, 1, 2, 300]\n");
    assert_eq!(error.key(), Some("survey.positions[3]"));
    assert!(message.contains("300"), "{message}");

    let (error, _) = rejected("[site]\nlatitude_deg = 1.0\n[solver]\nz_axis = \"sideways\"\n");
    assert_eq!(error.key(), Some("solver.z_axis"));
}

#[test]
fn latitude_out_of_range_is_rejected_and_beyond_85_warned() {
    let (error, message) = rejected("[site]\nlatitude_deg = 123\n");
    assert_eq!(error.key(), Some("site.latitude_deg"));
    assert_names(&message, "site.latitude_deg", &["123", "-90..=90"]);
    assert!(message.starts_with("site.toml:2:16:"), "{message}");

    let polar = Config::from_toml_str("[site]\nlatitude_deg = -88.0\n", "site.toml").unwrap();
    let warnings = polar.warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(warnings[0].key, "site.latitude_deg");
    assert!(warnings[0].message.contains("rated range"));
    assert!(Config::for_latitude_deg(85.0).unwrap().warnings().is_empty());
}

#[test]
fn missing_latitude_is_required_unless_given_on_the_command_line() {
    let (error, message) = rejected("[survey]\ndwell_s = 10.0\n");
    assert_eq!(error.key(), Some("site.latitude_deg"));
    assert!(message.contains("--latitude-deg"), "{message}");

    let overrides = Overrides { latitude_deg: Some(45.0), ..Overrides::default() };
    let config = Config::from_toml_str_with("", "site.toml", &overrides).unwrap();
    assert_eq!(config.site.latitude_deg, 45.0);

    // A bad value from the flag is blamed on the flag, not on the file.
    let overrides = Overrides { latitude_deg: Some(-91.0), ..Overrides::default() };
    let error = Config::from_toml_str_with("[site]\nlatitude_deg = 1.0", "site.toml", &overrides)
        .unwrap_err();
    let message = error.to_string();
    assert!(message.starts_with("command line (--latitude-deg): site.latitude_deg: "), "{message}");
}

#[test]
fn negative_and_zero_times_are_rejected() {
    let base = "[site]\nlatitude_deg = 30.0\n[survey]\n";
    let (error, message) = rejected(&format!("{base}dwell_s = -5.0\n"));
    assert_eq!(error.key(), Some("survey.dwell_s"));
    assert_names(&message, "survey.dwell_s", &["-5", "> 0"]);
    assert!(message.starts_with("site.toml:4:11:"), "{message}");

    let (error, _) = rejected(&format!("{base}settle_s = -0.1\n"));
    assert_eq!(error.key(), Some("survey.settle_s"));
    let (error, _) = rejected(&format!("{base}lock_timeout_s = 0\n"));
    assert_eq!(error.key(), Some("survey.lock_timeout_s"));
    let (error, _) = rejected(&format!("{base}dwell_s = nan\n"));
    assert_eq!(error.key(), Some("survey.dwell_s"));
    let (error, _) = rejected(&format!("{base}dwell_s = 1e300\n"));
    assert_eq!(error.key(), Some("survey.dwell_s"));
    let (error, message) = rejected(&format!("{base}dwell_s = 0.05\n"));
    assert!(message.contains("at least 10"), "{message}");
    assert_eq!(error.key(), Some("survey.dwell_s"));
    // Zero settle is legitimate (a motor with no settling vibration).
    assert!(Config::from_toml_str(&format!("{base}settle_s = 0\n"), "site.toml").is_ok());
}

#[test]
fn toml_syntax_error_gives_line_and_column() {
    let (error, message) = rejected("[site]\nlatitude_deg = 10.0\n[survey\ndwell_s = 1\n");
    assert!(matches!(error, ConfigError::Syntax { .. }), "{error:?}");
    assert!(message.starts_with("site.toml:3:"), "{message}");
    assert!(message.contains("TOML syntax error"), "{message}");

    let (_, message) = rejected("[site]\nlatitude_deg = = 10.0\n");
    assert!(message.starts_with("site.toml:2:"), "{message}");
    // A duplicate key is a TOML error too.
    let (_, message) = rejected("[site]\nlatitude_deg = 1.0\nlatitude_deg = 2.0\n");
    assert!(message.starts_with("site.toml:3:"), "{message}");
}

#[test]
fn missing_file_names_the_path_and_the_os_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("absent.toml");
    let error = Config::load(&path).unwrap_err();
    let message = error.to_string();
    assert!(matches!(error, ConfigError::Read { .. }));
    assert!(message.contains(&path.display().to_string()), "{message}");
    assert!(message.contains("No such file"), "{message}");
    // A directory is not a file either.
    let message = Config::load(dir.path()).unwrap_err().to_string();
    assert!(message.contains(&dir.path().display().to_string()), "{message}");
}

#[test]
fn consistency_rules_name_the_key() {
    let site = "[site]\nlatitude_deg = 30.0\n";
    let cases: &[(&str, &str, &str)] = &[
        ("[survey]\npositions = [0, 1, 1, 0]\n", "survey.positions", "distinct"),
        (
            "[survey]\npositions = [0, 1, 2]\n[solver]\nestimate_drift = true\n",
            "solver.estimate_drift",
            "4 dwells",
        ),
        ("[survey]\ntarget_sigma_heading_deg = 0.0\n", "survey.target_sigma_heading_deg", "> 0"),
        ("[survey]\nmax_survey_s = -1.0\n", "survey.max_survey_s", "> 0"),
        (
            "[sensors]\ngyro_bias_instability_dph = 0.05\n",
            "sensors.gyro_bias_instability_correlation_time_s",
            "> 0 when the bias instability is set",
        ),
        (
            "[sensors]\naccel_bias_drift_ug_per_h = -1.0\n",
            "sensors.accel_bias_drift_ug_per_h",
            "negative",
        ),
        (
            "[calibration]\nencoder_angle_sigma_deg = 20.0\n",
            "calibration.encoder_angle_sigma_deg",
            "plausible",
        ),
        ("[survey]\npositions = [0, 2]\n", "survey.positions", "at least 3"),
        ("[survey]\npositions = [0, 1, 4]\n", "survey.positions[2]", "0..=3"),
        ("[survey]\nmax_attempts = 0\n", "survey.max_attempts", "at least 1"),
        ("[calibration]\nindex_angles_deg = [0, 90]\n", "calibration.index_angles_deg", "index 3"),
        (
            "[calibration]\ngyro_matrix = [[1, 0, 0], [0, 0, 0], [0, 0, 1]]\n",
            "calibration.gyro_matrix",
            "determinant",
        ),
        (
            "[solver]\ns_threshold = 20.0\nfalse_alarm_probability = 0.01\n",
            "solver.s_threshold",
            "not both",
        ),
        ("[solver]\nfalse_alarm_probability = 1.5\n", "solver.false_alarm_probability", "0 and 1"),
        // Below about 1.1e-16, 1 - p rounds to 1 and the χ² quantile is infinite.
        ("[solver]\nfalse_alarm_probability = 1e-17\n", "solver.false_alarm_probability", "1e-12"),
        // Subnormal, absurdly small or large densities: a config error naming the key, not a
        // survey failing later for an unrelated-looking reason.
        ("[sensors]\ngyro_arw_deg_rt_h = 5e-324\n", "sensors.gyro_arw_deg_rt_h", "outside"),
        ("[sensors]\ngyro_arw_deg_rt_h = 1e308\n", "sensors.gyro_arw_deg_rt_h", "outside"),
        ("[sensors]\naccel_noise_ug_rt_hz = 1e308\n", "sensors.accel_noise_ug_rt_hz", "outside"),
        ("[sensors]\naccel_noise_ug_rt_hz = 1e-300\n", "sensors.accel_noise_ug_rt_hz", "outside"),
        (
            "[sensors]\ngyro_average_sigma_rad_s = 1e308\n",
            "sensors.gyro_average_sigma_rad_s",
            "outside",
        ),
        (
            "[sensors]\naccel_average_sigma_m_s2 = 1e308\n",
            "sensors.accel_average_sigma_m_s2",
            "outside",
        ),
        // A misspelt level is not a target filter that silences everything.
        ("[log]\nlevel = \"infoo\"\n", "log.level", "trace, debug, info, warn, error, off"),
        ("[log]\nlevel = \"warn,northfinder=debugg\"\n", "log.level", "log filter"),
        ("[sensors]\nstillness_factor = 0.9\n", "sensors.stillness_factor", "exceed 1"),
        ("[sensors]\nsample_rate_hz = 0\n", "sensors.sample_rate_hz", "1..=100000"),
        ("[sensors]\ngyro_arw_deg_rt_h = -0.01\n", "sensors.gyro_arw_deg_rt_h", "> 0"),
        ("[serial]\ndevice = \"\"\n", "serial.device", "empty"),
        ("[serial]\nreconnect_max_s = 0.1\n", "serial.reconnect_max_s", "reconnect_min_s"),
        ("[serial]\nstop_bits = 3\n", "serial.stop_bits", "1 or 2"),
        ("[journal]\npath = \"\"\n", "journal.path", "empty"),
        ("[log]\nlevel = \"loud=info=x\"\n", "log.level", "log filter"),
        ("[control]\nsocket_mode = \"0999\"\n", "control.socket_mode", "octal"),
        ("[trigger]\ninterval_s = -1.0\n", "trigger.interval_s", "> 0"),
        ("[site]\nheight_m = 1e6\n", "site.height_m", "height"),
        ("[qc]\ndls_warn_deg_per_30m = 8.0\n", "qc.dls_fail_deg_per_30m", "stricter"),
        ("[qc]\ncompare_warn_sigma = 0.0\n", "qc.compare_warn_sigma", "> 0"),
        ("[qc]\nsame_depth_m = -0.1\n", "qc.same_depth_m", "> 0"),
        ("[qc]\nnear_vertical_below_deg = 95.0\n", "qc.near_vertical_below_deg", "0..=90"),
        ("[qc]\ntemperature_margin_c = -1.0\n", "qc.temperature_margin_c", "negative"),
    ];
    for (section, key, fragment) in cases {
        // Merge a second [site] table into the first by putting the latitude after it.
        let text = if section.starts_with("[site]") {
            format!("{section}latitude_deg = 30.0\n")
        } else {
            format!("{site}{section}")
        };
        let (error, message) = rejected(&text);
        assert_eq!(error.key(), Some(*key), "{text}: {message}");
        assert_names(&message, key, &[fragment]);
    }
}

#[test]
fn overrides_replace_file_values_and_are_validated() {
    let mut config = Config::load_with(
        &example_path(),
        &Overrides { latitude_deg: Some(52.0), ..Overrides::default() },
    )
    .unwrap();
    let before = config.clone();
    let bad = Overrides { device: Some(PathBuf::new()), ..Overrides::default() };
    let error = config.apply_overrides(&bad).unwrap_err();
    assert!(error.to_string().starts_with("command line (--device): serial.device: "), "{error}");
    assert_eq!(config, before, "a rejected override changes nothing");

    let good = Overrides {
        device: Some("/dev/ttyS4".into()),
        journal: Some("/tmp/j.jsonl".into()),
        latitude_deg: Some(-33.0),
        z_axis: Some(ZAxis::Down),
        control_socket: Some("/tmp/nf.sock".into()),
    };
    config.solver.expected_azimuth_deg = Some(10.0);
    config.apply_overrides(&good).unwrap();
    assert_eq!(config.serial.device, Path::new("/dev/ttyS4"));
    assert_eq!(config.journal.path, Path::new("/tmp/j.jsonl"));
    assert_eq!(config.site.latitude_deg, -33.0);
    assert_eq!(config.control.socket_path, Path::new("/tmp/nf.sock"));
    // The flag's prior wins over the file's expected azimuth.
    assert_eq!(config.solver_config().prior, Prior::ZAxis(ZAxis::Down));
    assert_ne!(config.digest(), before.digest());
}

#[test]
fn digest_is_stable_hex_and_tracks_every_value() {
    let a = Config::for_latitude_deg(40.0).unwrap();
    let digest = a.digest();
    assert_eq!(digest.len(), 64);
    assert!(digest.chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
    assert_eq!(Config::for_latitude_deg(40.0).unwrap().digest(), digest);
    let mut b = a.clone();
    b.survey.dwell_s = 20.000_001;
    assert_ne!(b.digest(), digest);
    let mut c = a.clone();
    c.log.level = "debug".into();
    assert_ne!(c.digest(), digest);
}

#[test]
fn solver_config_follows_the_unit_conventions() {
    let config = Config::for_latitude_deg(60.5).unwrap();
    let solver = config.solver_config();
    // The default sensors are the paper's: 0.5 °/h and 30 µg 1-sigma per 20 s average.
    let deg_per_hour = std::f64::consts::PI / 180.0 / 3600.0;
    assert!((solver.noise.gyro_sigma_rad_s - 0.5 * deg_per_hour).abs() < 1e-12 * deg_per_hour);
    assert!((solver.noise.accel_sigma_m_s2 - 30.0 * 9.806_65e-6).abs() < 1e-15);
    assert_eq!(solver.site.latitude_rad, 60.5_f64.to_radians());
    // The 1980 international gravity formula, 9.780327·(1 + 0.0053024 sin²φ − 0.0000058 sin²2φ),
    // gives 9.819561 m/s² at 60.5°; it agrees with WGS-84 Somigliana to about 1e-5 m/s².
    assert!((solver.site.gravity_m_s2 - 9.819_561).abs() < 2e-5, "{}", solver.site.gravity_m_s2);
    assert_eq!(solver.prior, Prior::ZAxis(ZAxis::Up));
    assert_eq!(solver.threshold, Threshold::FalseAlarm(0.01));
    assert_eq!(solver.calibration.index_angles_rad[3], 270_f64.to_radians());

    // Height lowers gravity by the free-air gradient; halving the dwell raises sigma by √2.
    let mut high = config.clone();
    high.site.height_m = 1000.0;
    high.survey.dwell_s = 10.0;
    let high_solver = high.solver_config();
    let drop = solver.site.gravity_m_s2 - high_solver.site.gravity_m_s2;
    assert!((drop - 3.086e-3).abs() < 1e-12, "{drop}");
    let ratio = high_solver.noise.gyro_sigma_rad_s / solver.noise.gyro_sigma_rad_s;
    assert!((ratio - 2f64.sqrt()).abs() < 1e-12);

    // Per-average overrides are used as given, and a fixed S threshold replaces the quantile.
    let text = "[site]\nlatitude_deg = 0\n[sensors]\ngyro_average_sigma_rad_s = 1e-6\n\
                [solver]\ns_threshold = 30\nexpected_azimuth_deg = 90\n";
    let solver = Config::from_toml_str(text, "t").unwrap().solver_config();
    assert_eq!(solver.noise.gyro_sigma_rad_s, 1e-6);
    assert_eq!(solver.threshold, Threshold::Value(30.0));
    assert_eq!(solver.prior, Prior::Azimuth { azimuth_rad: std::f64::consts::FRAC_PI_2 });
}

#[test]
fn survey_plan_gives_per_sample_limits() {
    let config = Config::for_latitude_deg(10.0).unwrap();
    let plan = config.survey_plan().unwrap();
    assert_eq!(plan.positions, vec![0, 1, 2, 3]);
    assert_eq!(plan.dwell_us(), 20_000_000);
    assert_eq!(plan.settle_us(), 2_000_000);
    assert_eq!(config.expected_samples_per_dwell(), 2000);
    assert_eq!(plan.lock_timeout(), std::time::Duration::from_secs(15));
    // The mean of N samples of sigma s has sigma s/√N: per-sample and per-average sigmas must
    // agree through the 2000 samples of a 20 s dwell at 100 Hz.
    let n = config.expected_samples_per_dwell() as f64;
    let per_sample = plan.stillness;
    let per_average = config.average_noise();
    assert!(
        (per_sample.gyro_sample_sigma_rad_s / n.sqrt() - per_average.gyro_sigma_rad_s).abs()
            < 1e-18
    );
    assert!(
        (per_sample.accel_sample_sigma_m_s2 / n.sqrt() - per_average.accel_sigma_m_s2).abs()
            < 1e-15
    );
    assert_eq!(per_sample.factor, 3.0);
    // 134 µg/√Hz at 100 Hz is 1.34 mg per sample.
    assert!((per_sample.accel_sample_sigma_m_s2 / 9.806_65e-3 - 1.341_64).abs() < 1e-5);
}

// ---------------------------------------------------------------------------------------------
// Journal

mod journal {
    use std::collections::BTreeSet;
    use std::fs;
    use std::io::Write;
    use std::os::unix::fs::PermissionsExt;
    use std::sync::{Arc, OnceLock};

    use northfinder::daemon::attempts::{AttemptReport, CycleOutcome};
    use northfinder::daemon::record::{RawFiles, SurveyMeta, build};
    use northfinder::journal::{
        Journal, JournalError, QcFlag, RECORD_VERSION, Record, Status, read_journal,
    };
    use northfinder::protocol::Identity;
    use northfinder::sequencer::{DwellRejection, DwellStats, PositionStats, StillnessLimits};
    use northfinder::solver::Solution;
    use serde_json::Value;

    /// The journal of the release before `record_version` existed, written by its daemon:
    /// accepted, rejected (twice, one survey), failed (motor fault, frames lost and rejected),
    /// aborted (`ctl cancel`), labelled, with and without raw files, a dwell re-captured.
    const JOURNAL_V1: &str = include_str!("../fixtures/journal-v1.jsonl");
    const JOURNAL_DOC: &str = include_str!("../../docs/JOURNAL.md");

    /// A real solution of a noise-free capture from the model of the reference note: level,
    /// yaw 30°, latitude 45°. Passive C_LB = Rz(yaw) gives w_body = Ω·(cos φ·cos ψ,
    /// −cos φ·sin ψ, sin φ); the gyro reads +w_y, +w_x, −w_y, −w_x at indices 0..3 and the
    /// level accelerometers read 0.
    fn level_solution() -> &'static (northfinder::config::Config, Solution) {
        static SOLVED: OnceLock<(northfinder::config::Config, Solution)> = OnceLock::new();
        SOLVED.get_or_init(|| {
            use northfinder::solver::{Capture, IndexAverage, solve};
            let config = northfinder::config::Config::for_latitude_deg(45.0).unwrap();
            let (lat, yaw) = (45_f64.to_radians(), 30_f64.to_radians());
            let omega = northfinder::units::EARTH_RATE_RAD_S;
            let (w_x, w_y) = (omega * lat.cos() * yaw.cos(), -omega * lat.cos() * yaw.sin());
            let gyro = [w_y, w_x, -w_y, -w_x];
            let capture = Capture {
                positions: (0..4u8)
                    .map(|index| IndexAverage {
                        index,
                        board_angle_rad: None,
                        gyro_rad_s: gyro[usize::from(index)],
                        accel_x_m_s2: 0.0,
                        accel_y_m_s2: 0.0,
                        timing: None,
                    })
                    .collect(),
            };
            let solution = solve(&capture, &config.solver_config()).expect("solvable");
            assert!(
                (solution.angles.yaw_deg - 30.0).abs() < 1e-4,
                "yaw {}",
                solution.angles.yaw_deg
            );
            assert!(solution.accepted);
            (config, solution)
        })
    }

    fn identity() -> Identity {
        Identity {
            model: "NF-1".into(),
            serial: "0042".into(),
            firmware: "1.2.3".into(),
            protocol_version: 1,
        }
    }

    const LIMITS: StillnessLimits = StillnessLimits {
        gyro_sample_sigma_rad_s: 1.08e-4,
        accel_sample_sigma_m_s2: 1.31e-2,
        factor: 3.0,
    };

    /// A position with every statistic non-zero and distinct (a short dwell: 1890 of 2000).
    fn position() -> PositionStats {
        PositionStats {
            slot: 1,
            index: 1,
            board_angle_rad: 90.01_f64.to_radians(),
            dwell: DwellStats {
                samples: 1890,
                seq_gaps: 2,
                device_start_us: 5,
                device_span_s: 19.99,
                gyro_mean_rad_s: 3.5e-5,
                gyro_std_rad_s: 1.1e-4,
                accel_x_mean_m_s2: 0.012,
                accel_x_std_m_s2: 1.3e-2,
                accel_y_mean_m_s2: -9.8,
                accel_y_std_m_s2: 1.25e-2,
                temperature_mean_c: 41.5,
            },
            seq_gaps: 3,
            out_of_order: 1,
            rejected_frames: 4,
            settle_discarded: 200,
            dwell_retries: 1,
            rejections: vec![DwellRejection::TooFewSamples { samples: 3, required: 10 }],
            lock_wait_s: 1.2,
            wall_s: 23.5,
        }
    }

    /// The record the daemon writes for an attempt with every kind of field filled: a real
    /// solution (rejected by a scripted S), an identified sonde, label, depth, raw files.
    pub(crate) fn record(attempt: u32) -> Record {
        let (config, solution) = level_solution();
        // Every optional solution field too: drift rates (a drift-estimating survey model).
        let drift = northfinder::solver::Drift {
            gyro_rad_s_per_s: 1e-10,
            accel_x_m_s2_per_s: 2e-9,
            accel_y_m_s2_per_s: -3e-9,
            sigma_gyro_rad_s_per_s: 4e-11,
            sigma_accel_x_m_s2_per_s: 5e-10,
            sigma_accel_y_m_s2_per_s: 6e-10,
        };
        let report = AttemptReport {
            attempt,
            status: Status::Rejected,
            error: Some("S = 40.10 exceeds the threshold 21.67".into()),
            positions: vec![position()],
            capture: None,
            solution: Some(Solution { drift: Some(drift), ..solution.clone() }),
            retrying: true,
            // A survey to a target: three cycles, met.
            cycles: CycleOutcome {
                cycles: 3,
                target_sigma_heading_deg: Some(0.1),
                target_met: Some(true),
                survey_s: Some(312.5),
            },
        };
        let identity = identity();
        let station = northfinder::journal::StationRun {
            hole_id: "DDH-001".into(),
            run_id: "1".into(),
            direction: northfinder::hole::RunDirection::In,
            repeat: false,
            stillness_limit: None,
        };
        let meta = SurveyMeta {
            survey_id: "20261214T011530Z-0001",
            label: Some("station 12"),
            depth_m: Some(1234.5),
            device: Some(&identity),
            device_path: "/dev/ttyUSB0",
            config_digest: &config.digest(),
            max_attempts: 3,
            expected_samples_per_dwell: 2000,
            stillness: &LIMITS,
            station: Some(&station),
            tool_axis: northfinder::hole::ToolAxis::UpHole,
            calibration_digest: &config.calibration_digest(),
        };
        let raw = RawFiles { samples_path: "a.samples.csv", capture_path: Some("a.capture.csv") };
        build(&meta, &report, "2026-12-14T01:15:30.25Z", Some(raw))
    }

    /// The record of an attempt with as little as the daemon ever writes: failed at the first
    /// position, never identified, no label, no raw files, no solution.
    fn minimal_record() -> Record {
        let report = AttemptReport {
            attempt: 1,
            status: Status::Failed,
            error: Some("motor fault".into()),
            positions: vec![position()],
            capture: None,
            solution: None,
            retrying: false,
            cycles: CycleOutcome::default(),
        };
        let meta = SurveyMeta {
            survey_id: "s",
            label: None,
            depth_m: None,
            device: None,
            device_path: "/dev/ttyUSB0",
            config_digest: "d",
            max_attempts: 1,
            expected_samples_per_dwell: 2000,
            stillness: &LIMITS,
            station: None,
            tool_axis: northfinder::hole::ToolAxis::UpHole,
            calibration_digest: "k",
        };
        build(&meta, &report, "2026-12-14T01:15:30Z", None)
    }

    fn json(record: &Record) -> Value {
        serde_json::from_str(&record.to_line().unwrap()).unwrap()
    }

    /// Every key path of a JSON value: `a`, `a.b` for objects, `a[].b` for arrays of objects.
    fn key_paths(value: &Value, prefix: &str, into: &mut BTreeSet<String>) {
        match value {
            Value::Object(fields) => {
                for (key, value) in fields {
                    let path = format!("{prefix}{key}");
                    into.insert(path.clone());
                    key_paths(value, &format!("{path}."), into);
                }
            }
            Value::Array(items) => {
                for item in items.iter().filter(|item| item.is_object()) {
                    key_paths(item, &format!("{}[].", prefix.trim_end_matches('.')), into);
                }
            }
            _ => {}
        }
    }

    fn keys(value: &Value) -> BTreeSet<String> {
        let mut keys = BTreeSet::new();
        key_paths(value, "", &mut keys);
        keys
    }

    /// A journal written before hole ids were restricted (a right-to-left override, a path)
    /// still reads back: only new ids are refused.
    #[test]
    fn ids_refused_today_still_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let journal = Journal::open(&path).unwrap();
        let mut old = record(1);
        let id = "DDH\u{202e}1/../<b>";
        old.station.as_mut().unwrap().hole_id = id.into();
        old.station.as_mut().unwrap().run_id = "r\u{200b}".into();
        journal.append(&old).unwrap();
        let read = northfinder::journal::read_journal(&path).unwrap();
        assert!(read.skipped.is_empty(), "{:?}", read.skipped);
        let station = read.records[0].station.as_ref().unwrap();
        assert_eq!((station.hole_id.as_str(), station.run_id.as_str()), (id, "r\u{200b}"));
    }

    #[test]
    fn appended_records_read_back_with_flattened_solution() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state/deeper/journal.jsonl");
        let journal = Journal::open(&path).unwrap();
        for n in 1..=3 {
            journal.append(&record(n)).unwrap();
        }
        // Durable means written through: another handle sees every line as soon as append
        // returns (no user-space buffer), with one record per line.
        let text = fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 3);
        let first: Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        let solution = &level_solution().1;
        assert_eq!(first["record_version"], RECORD_VERSION);
        assert_eq!(first["status"], "rejected");
        assert_eq!(first["time_utc"], "2026-12-14T01:15:30.25Z");
        assert_eq!(
            first["azimuth_deg"], solution.angles.azimuth_deg,
            "solution fields at the top level"
        );
        assert_eq!(first["alternate"]["azimuth_deg"], solution.alternate.angles.azimuth_deg);
        assert_eq!(first["positions"][0]["samples"], 1890);

        let read = read_journal(&path).unwrap();
        assert!(read.skipped.is_empty(), "{:?}", read.skipped);
        assert_eq!(read.records, (1..=3).map(record).collect::<Vec<_>>());
        assert_eq!(read.last().unwrap().attempt, 3);

        let mode = fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode & !0o640, 0, "journal mode {mode:o} grants more than 0640");
        let dir_mode = fs::metadata(path.parent().unwrap()).unwrap().permissions().mode();
        assert_eq!(dir_mode & 0o007, 0, "directory mode {dir_mode:o} open to others");
    }

    #[test]
    fn record_carries_every_field_of_a_real_solution() {
        let (config, _) = level_solution();
        let full = record(1);
        let solution = full.solution.as_ref().unwrap();
        assert!(solution.drift.is_some());
        let written = json(&full);
        let solution_json = serde_json::to_value(solution).unwrap();
        for (key, value) in solution_json.as_object().unwrap() {
            assert_eq!(&written[key], value, "solution field {key} not flattened as is");
        }
        assert_eq!(written["config_digest"], config.digest());
        let back: Record = serde_json::from_str(&written.to_string()).unwrap();
        assert_eq!(back.solution.as_ref(), Some(solution));
    }

    /// The record's own fields and the solution's share one JSON object: a name in both would
    /// be written twice (serde does not merge them), so there must be none.
    #[test]
    fn no_solution_field_has_the_name_of_a_record_field() {
        let mut own = json(&minimal_record());
        let own = own.as_object_mut().unwrap();
        let optional = [
            "raw_samples_path",
            "raw_capture_path",
            "cycles",
            "survey_s",
            "target_sigma_heading_deg",
        ];
        for key in optional.into_iter().chain(["target_met"]) {
            own.insert(key.into(), Value::Null);
        }
        // The station and hole-angle blocks (issue 9) are the record's own fields too.
        let full = record(1);
        for block in [
            serde_json::to_value(full.station.as_ref().unwrap()).unwrap(),
            serde_json::to_value(full.hole_angles.as_ref().unwrap()).unwrap(),
        ] {
            for (key, value) in block.as_object().unwrap() {
                assert!(own.insert(key.clone(), value.clone()).is_none(), "{key} twice");
            }
        }
        let solution = serde_json::to_value(full.solution.as_ref().unwrap()).unwrap();
        let solution = solution.as_object().unwrap();
        let clashes: Vec<&String> = solution.keys().filter(|k| own.contains_key(*k)).collect();
        assert!(clashes.is_empty(), "solution fields named like record fields: {clashes:?}");
        // And the line written really holds each key once, all of both.
        let line = record(1).to_line().unwrap();
        let TopLevelKeys(keys) = serde_json::from_str(&line).unwrap();
        let distinct: BTreeSet<&String> = keys.iter().collect();
        assert_eq!(distinct.len(), keys.len(), "a key written twice: {keys:?}");
        assert_eq!(keys.len(), own.len() + solution.len());
    }

    /// The top-level keys of a JSON object in file order, duplicates kept.
    struct TopLevelKeys(Vec<String>);

    impl<'de> serde::Deserialize<'de> for TopLevelKeys {
        fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
            struct Visitor;
            impl<'de> serde::de::Visitor<'de> for Visitor {
                type Value = TopLevelKeys;
                fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                    f.write_str("a JSON object")
                }
                fn visit_map<A: serde::de::MapAccess<'de>>(
                    self,
                    mut map: A,
                ) -> Result<TopLevelKeys, A::Error> {
                    let mut keys = Vec::new();
                    while let Some((key, _)) = map.next_entry::<String, serde::de::IgnoredAny>()? {
                        keys.push(key);
                    }
                    Ok(TopLevelKeys(keys))
                }
            }
            deserializer.deserialize_map(Visitor)
        }
    }

    #[test]
    fn what_the_daemon_writes_reads_back_field_by_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let journal = Journal::open(&path).unwrap();
        let written = record(1);
        journal.append(&written).unwrap();
        let read = read_journal(&path).unwrap();
        assert!(read.skipped.is_empty(), "{:?}", read.skipped);
        let record = &read.records[0];
        assert_eq!(record, &written);
        assert_eq!(record.record_version, RECORD_VERSION);
        assert_eq!(record.status, Status::Rejected);
        assert_eq!(record.device.as_ref(), Some(&identity()));
        assert_eq!((record.max_attempts, record.depth_m), (3, Some(1234.5)));
        assert_eq!(record.raw_capture_path.as_deref(), Some("a.capture.csv"));
        use QcFlag::*;
        assert_eq!(
            record.qc,
            [FramesLost, FramesRejected, OutOfOrder, DwellRecaptured, ShortDwell, SOverThreshold]
        );
        let p = &record.positions[0];
        assert_eq!(
            (p.samples, p.dwell_seq_gaps, p.seq_gaps, p.settle_discarded),
            (1890, 2, 3, 200)
        );
        assert!((p.board_angle_deg - 90.01).abs() < 1e-12);
        // The scatter a still sonde gives, which the stillness check judged against.
        assert_eq!(p.expected_gyro_std_rad_s, Some(LIMITS.gyro_sample_sigma_rad_s));
        assert_eq!(p.expected_accel_std_m_s2, Some(LIMITS.accel_sample_sigma_m_s2));
        assert_eq!(p.rejections, ["only 3 samples in the dwell, at least 10 needed"]);
        // A failed attempt has no solution fields and no raw files.
        let minimal = json(&minimal_record());
        for key in ["s", "azimuth_deg", "alternate", "raw_samples_path", "raw_capture_path"] {
            assert!(minimal.get(key).is_none(), "{key} in a record without a solution");
        }
        assert_eq!(minimal["device"], Value::Null);
        assert_eq!(minimal["label"], Value::Null);
    }

    /// A journal written by the release before this record type reads without loss: every
    /// line is a record, and each record serialises back to exactly the line's JSON (so every
    /// key of it landed in a field), but for the version it now names.
    #[test]
    fn a_journal_of_the_previous_release_reads_every_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        fs::write(&path, JOURNAL_V1).unwrap();
        let read = read_journal(&path).unwrap();
        assert!(read.skipped.is_empty(), "{:?}", read.skipped);
        assert_eq!(read.records.len(), JOURNAL_V1.lines().count());
        for (record, line) in read.records.iter().zip(JOURNAL_V1.lines()) {
            let original: Value = serde_json::from_str(line).unwrap();
            assert!(original.get("record_version").is_none());
            assert_eq!(record.record_version, 1);
            let mut again = json(record);
            assert_eq!(again.as_object_mut().unwrap().remove("record_version"), Some(1.into()));
            // Added since (issue 10): the weak-observability flag of a solution, `false` here.
            if original.get("s").is_some() {
                let flag = again.as_object_mut().unwrap().remove("weakly_observable");
                assert_eq!(flag, Some(false.into()));
            }
            assert_eq!(again, original, "{} attempt {}", record.survey_id, record.attempt);
            assert_eq!(record.solution.is_some(), original.get("s").is_some());
        }
        let statuses: Vec<Status> = read.records.iter().map(|r| r.status).collect();
        use Status::*;
        assert_eq!(
            statuses,
            [Accepted, Accepted, Failed, Accepted, Aborted, Accepted, Rejected, Rejected]
        );
        let labelled = &read.records[3];
        assert_eq!(
            (labelled.label.as_deref(), labelled.depth_m),
            (Some("station A"), Some(1234.5))
        );
        assert_eq!(read.records[2].qc, [QcFlag::FramesLost, QcFlag::FramesRejected]);
        assert_eq!(read.records[5].positions[1].dwell_retries, 1);
        // Version 1 wrote "" for the capture file of an attempt that captured nothing.
        assert_eq!(read.records[2].raw_capture_path.as_deref(), Some(""));
    }

    /// The documented fields of `docs/JOURNAL.md`: every table preceded by a
    /// `<!-- fields: PREFIX [optional] -->` line; its rows' first cell names fields in
    /// backticks, and a row whose type cell says `optional` (or a table marked so) may be
    /// absent from a record. Returns (path, optional).
    fn documented_fields() -> Vec<(String, bool)> {
        documented_fields_of("<!-- fields:")
    }

    /// The same for the tables of one kind of line (`<!-- fields:` survey records,
    /// `<!-- run-fields:` run records).
    fn documented_fields_of(marker_start: &str) -> Vec<(String, bool)> {
        let mut fields = Vec::new();
        let mut table: Option<(String, bool)> = None;
        for line in JOURNAL_DOC.lines() {
            if let Some(marker) =
                line.strip_prefix(marker_start).and_then(|m| m.strip_suffix("-->"))
            {
                let words: Vec<&str> = marker.split_whitespace().collect();
                let prefix = words.iter().find(|w| **w != "optional" && **w != "-").copied();
                table = Some((prefix.unwrap_or("").to_owned(), words.contains(&"optional")));
                continue;
            }
            let Some((prefix, table_optional)) = &table else { continue };
            if !line.starts_with('|') {
                table = None;
                continue;
            }
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let (name_cell, type_cell) = (cells[1], cells.get(2).copied().unwrap_or(""));
            let names: Vec<&str> = name_cell.split('`').skip(1).step_by(2).collect();
            let optional = *table_optional || type_cell.contains("optional");
            for name in names {
                fields.push((format!("{prefix}{name}"), optional));
            }
        }
        fields
    }

    #[test]
    fn the_documented_fields_are_exactly_the_written_ones() {
        let documented = documented_fields();
        let names: BTreeSet<String> = documented.iter().map(|(name, _)| name.clone()).collect();
        assert_eq!(names.len(), documented.len(), "a field documented twice");
        assert!(names.contains("survey_id") && names.contains("positions[].wall_s"));
        // A record with everything: nothing undocumented, nothing documented never written.
        // A survey record plus a static recording's summary (`ctl record-static`).
        let mut full = record(1);
        full.static_recording = Some(northfinder::journal::StaticProgress {
            path: "/raw/s-static0.samples.csv".into(),
            position: 0,
            duration_s: 60.0,
            recorded_s: 59.5,
            samples: 120,
            seq_gaps: 0,
        });
        let written = keys(&json(&full));
        let undocumented: Vec<_> = written.difference(&names).collect();
        let never_written: Vec<_> = names.difference(&written).collect();
        assert!(undocumented.is_empty(), "written but not in docs/JOURNAL.md: {undocumented:?}");
        assert!(
            never_written.is_empty(),
            "in docs/JOURNAL.md but never written: {never_written:?}"
        );
        // A record with as little as possible leaves out only fields documented as optional
        // (or inside an object written as `null`, like `device` of an unidentified sonde).
        let minimal = keys(&json(&minimal_record()));
        for (name, optional) in &documented {
            let parent = name.rsplit_once('.').map(|(parent, _)| parent);
            let parent_written =
                parent.is_none_or(|p| minimal.iter().any(|k| k.starts_with(&format!("{p}."))));
            if !optional && parent_written {
                assert!(minimal.contains(name), "{name} is not documented as optional");
            }
        }
    }

    /// The run records' table (and its `hole` object's) in `docs/JOURNAL.md` against what the
    /// writer writes: a start line with everything, an end line with as little as possible.
    /// `device` is a survey record's (documented there) and `qc` the config's `[qc]` section
    /// (its keys are `QcThresholds`'s, `docs/HOLE.md`); their insides are not listed again.
    #[test]
    fn the_documented_run_fields_are_exactly_the_written_ones() {
        use northfinder::hole::{Hole, Position, RunDirection, TieOn};
        use northfinder::journal::{RunEvent, RunRecord};
        let documented = documented_fields_of("<!-- run-fields:");
        let names: BTreeSet<String> = documented.iter().map(|(name, _)| name.clone()).collect();
        assert_eq!(names.len(), documented.len(), "a run field documented twice");
        let ours = |k: &String| !k.starts_with("device.") && !k.starts_with("qc.");
        let full = RunRecord {
            record_version: RECORD_VERSION,
            run_event: RunEvent::End,
            time_utc: "2026-12-14T01:15:30Z".into(),
            hole_id: "DDH-1".into(),
            run_id: "1".into(),
            direction: RunDirection::In,
            hole: Hole {
                id: "DDH-1".into(),
                tie_on: Some(TieOn {
                    md_m: 0.0,
                    inclination_deg: 10.0,
                    azimuth_deg: 20.0,
                    position: Position::default(),
                }),
                grid_convergence_deg: Some(1.0),
                vertical_section_azimuth_deg: Some(2.0),
            },
            config_digest: "c".into(),
            calibration_digest: "k".into(),
            device: Some(identity()),
            qc: Some(northfinder::hole::QcThresholds::default()),
            stations: Some(3),
        };
        let written: BTreeSet<String> =
            keys(&serde_json::from_str(&full.to_line().unwrap()).unwrap())
                .into_iter()
                .filter(ours)
                .collect();
        let undocumented: Vec<_> = written.difference(&names).collect();
        let never_written: Vec<_> = names.difference(&written).collect();
        assert!(undocumented.is_empty(), "run field not in docs/JOURNAL.md: {undocumented:?}");
        assert!(never_written.is_empty(), "in docs/JOURNAL.md, never written: {never_written:?}");
        let minimal = RunRecord {
            run_event: RunEvent::Start,
            hole: Hole { tie_on: None, grid_convergence_deg: None, ..full.hole.clone() },
            device: None,
            qc: None,
            stations: None,
            ..full
        };
        let minimal = keys(&serde_json::from_str(&minimal.to_line().unwrap()).unwrap());
        for (name, optional) in &documented {
            let parent_written = name
                .rsplit_once('.')
                .is_none_or(|(p, _)| minimal.iter().any(|k| k.starts_with(&format!("{p}."))));
            if !optional && parent_written {
                assert!(minimal.contains(name), "run field {name} is not documented as optional");
            }
        }
    }

    #[test]
    fn torn_last_line_is_skipped_reported_and_isolated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        {
            let journal = Journal::open(&path).unwrap();
            for n in 1..=3 {
                journal.append(&record(n)).unwrap();
            }
        }
        // A power cut in the middle of the 4th write: part of its line, no newline.
        let torn = record(4).to_line().unwrap();
        fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(&torn.as_bytes()[..torn.len() / 2])
            .unwrap();
        let read = read_journal(&path).unwrap();
        assert_eq!(read.records, (1..=3).map(record).collect::<Vec<_>>());
        assert_eq!(read.skipped.len(), 1);
        assert_eq!(read.skipped[0].0, 4);
        assert!(read.skipped[0].1.contains("incomplete last line"), "{:?}", read.skipped);

        // After restart the next record starts on a fresh line: it is read, and the torn line
        // is still the only one skipped (now as a corrupt complete line).
        let journal = Journal::open(&path).unwrap();
        journal.append(&record(5)).unwrap();
        let read = read_journal(&path).unwrap();
        let attempts: Vec<u32> = read.records.iter().map(|r| r.attempt).collect();
        assert_eq!(attempts, [1, 2, 3, 5]);
        assert_eq!(read.skipped.len(), 1);
        assert_eq!(read.skipped[0].0, 4);
    }

    #[test]
    fn corrupt_lines_anywhere_never_cost_a_good_record() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let mut text = String::new();
        text.push_str(&record(1).to_line().unwrap());
        text.push_str("{\"survey_id\": \"x\"}\n"); // valid JSON, not a record
        text.push_str("\n   \n"); // blank lines: ignored, not reported
        text.push_str(&record(2).to_line().unwrap());
        let mut bytes = text.into_bytes();
        bytes.extend_from_slice(b"\xff\xfe garbage\n");
        bytes.extend(std::iter::repeat_n(b'x', 1_100_000));
        bytes.push(b'\n');
        bytes.extend_from_slice(record(3).to_line().unwrap().as_bytes());
        fs::write(&path, bytes).unwrap();

        let read = read_journal(&path).unwrap();
        let attempts: Vec<u32> = read.records.iter().map(|r| r.attempt).collect();
        assert_eq!(attempts, [1, 2, 3]);
        let lines: Vec<usize> = read.skipped.iter().map(|(line, _)| *line).collect();
        assert_eq!(lines, [2, 6, 7], "{:?}", read.skipped);
        assert!(read.skipped[1].1.contains("UTF-8"));
        assert!(read.skipped[2].1.contains("longer than"));
    }

    #[test]
    fn non_finite_numbers_do_not_make_a_record_unreadable() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let mut failed = record(1);
        failed.status = Status::Failed;
        failed.positions[0].gyro_std_rad_s = f64::NAN;
        failed.positions[0].lock_wait_s = f64::INFINITY;
        Journal::open(&path).unwrap().append(&failed).unwrap();
        let read = read_journal(&path).unwrap();
        assert!(read.skipped.is_empty(), "{:?}", read.skipped);
        assert!(read.records[0].positions[0].gyro_std_rad_s.is_nan());
        assert!(read.records[0].positions[0].lock_wait_s.is_nan());
        assert_eq!(read.records[0].positions[0].samples, 1890);
    }

    #[test]
    fn concurrent_appends_are_whole_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let journal = Arc::new(Journal::open(&path).unwrap());
        // Records of ~10 kB, bigger than a page, so a write split in pieces would interleave.
        let threads: Vec<_> = (0..8u32)
            .map(|thread| {
                let journal = Arc::clone(&journal);
                std::thread::spawn(move || {
                    for n in 0..25u32 {
                        let mut r = record(thread * 1000 + n);
                        r.label = Some(format!("{thread}").repeat(10_000));
                        journal.append(&r).unwrap();
                    }
                })
            })
            .collect();
        for thread in threads {
            thread.join().unwrap();
        }
        let read = read_journal(&path).unwrap();
        assert!(read.skipped.is_empty(), "{:?}", &read.skipped[..1]);
        assert_eq!(read.records.len(), 200);
        for r in &read.records {
            let thread = r.attempt / 1000;
            assert_eq!(r.label.as_deref(), Some(format!("{thread}").repeat(10_000).as_str()));
        }
    }

    #[test]
    fn write_failure_is_typed_and_appends_resume_when_the_disk_recovers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("journal.jsonl");
        let good = dir.path().join("good.jsonl");
        {
            let journal = Journal::open(&good).unwrap();
            journal.append(&record(1)).unwrap();
        }
        // The "disk" is full: the journal path leads to /dev/full, where every write fails
        // with ENOSPC.
        std::os::unix::fs::symlink("/dev/full", &path).unwrap();
        let journal = Journal::open(&path).unwrap();
        for attempt in 2..=3 {
            match journal.append(&record(attempt)) {
                Err(JournalError::Write { source, .. }) => {
                    assert_eq!(source.raw_os_error(), Some(28), "ENOSPC expected: {source}");
                }
                other => panic!("expected a write error, got {other:?}"),
            }
        }
        let message = journal.append(&record(3)).unwrap_err().to_string();
        assert!(message.contains(&path.display().to_string()), "{message}");
        // Space comes back (here: the path leads to a real file again, the one with the
        // earlier record): the same Journal appends again, and nothing earlier is lost.
        fs::rename(&good, &path).unwrap();
        journal.append(&record(4)).unwrap();
        let read = read_journal(&path).unwrap();
        let attempts: Vec<u32> = read.records.iter().map(|r| r.attempt).collect();
        assert_eq!(attempts, [1, 4]);
        assert!(read.skipped.is_empty());
    }

    #[test]
    fn unopenable_journal_is_a_typed_error_naming_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let blocker = dir.path().join("file");
        fs::write(&blocker, "not a directory").unwrap();
        let path = blocker.join("journal.jsonl");
        let error = Journal::open(&path).unwrap_err();
        assert!(matches!(error, JournalError::CreateDir { .. } | JournalError::Open { .. }));
        assert!(error.to_string().contains(&path.display().to_string()), "{error}");
        let error = read_journal(&dir.path().join("absent.jsonl")).unwrap_err();
        assert!(matches!(error, JournalError::Read { .. }), "{error}");
    }
}

// ---------------------------------------------------------------------------------------------
// Untrusted input: properties

mod properties {
    use std::fs;

    use northfinder::config::Config;
    use northfinder::journal::{Journal, read_journal};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        /// Any text is either a valid config or an error naming the origin; never a panic.
        #[test]
        fn config_parser_never_panics_on_arbitrary_text(text in "\\PC{0,200}") {
            if let Err(error) = Config::from_toml_str(&text, "fuzz.toml") {
                prop_assert!(error.to_string().starts_with("fuzz.toml"), "{}", error);
            }
        }

        /// Damaging the shipped example anywhere (one byte replaced) gives a valid config or an
        /// error naming the file; an error about a key carries a dotted key path.
        #[test]
        fn damaged_example_is_rejected_cleanly(at in 0usize..8000, byte in any::<u8>()) {
            let mut bytes = super::EXAMPLE.as_bytes().to_vec();
            let at = at % bytes.len();
            bytes[at] = byte;
            let text = String::from_utf8_lossy(&bytes).replace("# latitude_deg", "latitude_deg");
            if let Err(error) = Config::from_toml_str(&text, "damaged.toml") {
                prop_assert!(error.to_string().starts_with("damaged.toml"), "{}", error);
                if let Some(key) = error.key() {
                    prop_assert!(!key.is_empty() && !key.contains(' '), "key {:?}", key);
                }
            }
        }

    }

    proptest! {
        // Each case creates a file and fsyncs four times: fewer cases keep this under a second.
        #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

        /// Whatever garbage precedes them (a torn line, binary junk without a newline), records
        /// appended afterwards by a reopened journal are all read back.
        #[test]
        fn records_after_any_garbage_are_kept(garbage in proptest::collection::vec(any::<u8>(), 0..300)) {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("journal.jsonl");
            fs::write(&path, &garbage).unwrap();
            let journal = Journal::open(&path).unwrap();
            for attempt in 1..=3 {
                journal.append(&super::journal::record(attempt)).unwrap();
            }
            let read = read_journal(&path).unwrap();
            let attempts: Vec<u32> = read.records.iter().map(|r| r.attempt).collect();
            prop_assert_eq!(attempts, vec![1, 2, 3]);
        }
    }
}

#[test]
fn tool_axis_and_qc_thresholds_are_read_and_a_bad_mounting_is_located() {
    use northfinder::hole::ToolAxis;
    let defaults = Config::for_latitude_deg(30.0).unwrap();
    assert_eq!(defaults.calibration.tool_axis, ToolAxis::UpHole);
    // The [qc] defaults are the hole module's own thresholds.
    assert_eq!(defaults.qc, northfinder::hole::QcThresholds::default());

    let text = "[site]\nlatitude_deg = 30.0\n[calibration]\ntool_axis = \"down-hole\"\n\
                [qc]\ndls_warn_deg_per_30m = 2.0\ndls_fail_deg_per_30m = 4.5\n";
    let config = Config::from_toml_str(text, "site.toml").unwrap();
    assert_eq!(config.calibration.tool_axis, ToolAxis::DownHole);
    let t = config.qc;
    assert_eq!((t.dls_deg_per_30m.warn, t.dls_deg_per_30m.fail), (2.0, 4.5));
    assert_ne!(config.digest(), defaults.digest());

    let (error, message) =
        rejected("[site]\nlatitude_deg = 30.0\n[calibration]\ntool_axis = \"sideways\"\n");
    assert_eq!(error.key(), Some("calibration.tool_axis"), "{message}");
    assert!(message.starts_with("site.toml:4:"), "no line in {message:?}");
    assert!(message.contains("up-hole") && message.contains("down-hole"), "{message}");
}
