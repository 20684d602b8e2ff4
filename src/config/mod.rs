//! The daemon's configuration: the TOML file of `northfinder run --config FILE`, its defaults,
//! validation, command-line overrides and the values derived from it.
//!
//! Every key is documented in `config/northfinder.toml` (the shipped example, which a test keeps
//! equal to the defaults below). Units are in the key names. The file is parsed with unknown keys
//! rejected, then every value is range-checked; each error names the file, the dotted key and
//! the reason, with the line and column where the file has one (see [`ConfigError`]).
//!
//! Layout of this module, one job per file:
//! - `mod.rs` (here): the section types, their defaults, loading and the digest;
//! - [`error`]: [`ConfigError`] and [`ConfigWarning`];
//! - `parse`: TOML text to a raw (not yet validated) config, locating errors by key;
//! - `validate`: the range and consistency checks;
//! - [`overrides`]: the `run` command-line flags that replace file values;
//! - [`settings`]: what the solver and the sequencer need, derived from the config.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::device::{FlowControl, Parity};
use crate::flat_serde::flat_serde;
use crate::hole::{QcThresholds, ToolAxis};
use crate::solver::noise_model::Datasheet;
use crate::solver::{Method, MotorDirection, ZAxis};

pub(crate) mod error;
pub(crate) mod overrides;
mod parse;
pub(crate) mod settings;
mod validate;

pub use crate::logging::LogConfig;
pub(crate) use crate::logging::LogFormat;
pub use error::ConfigError;
pub(crate) use error::ConfigWarning;
pub use overrides::Overrides;

/// The whole daemon configuration, validated: every value is in range and consistent.
///
/// Build it with [`Config::load`], [`Config::from_toml_str`] or [`Config::for_latitude_deg`];
/// if you change fields by hand, re-check them with [`Config::validate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    /// Serial port and line settings, reconnect backoff.
    pub serial: SerialConfig,
    /// Where the survey is taken.
    pub site: SiteConfig,
    /// Sensor sampling and noise.
    pub sensors: SensorsConfig,
    /// Index geometry and sensor calibration.
    pub calibration: CalibrationConfig,
    /// Survey sequencing: positions, settle/dwell times, timeouts and retries.
    pub survey: SurveyConfig,
    /// Solver prior, threshold and method.
    pub solver: SolverSection,
    /// The survey journal.
    pub journal: JournalConfig,
    /// Optional raw sample recording.
    pub raw: RawConfig,
    /// Logging.
    pub log: LogConfig,
    /// When surveys start without being asked over the control socket.
    pub trigger: TriggerConfig,
    /// The control socket.
    pub control: ControlConfig,
    /// Thresholds of the hole quality-control checks (`northfinder hole`), the hole's own type.
    pub qc: QcThresholds,
}

/// `[serial]`: the port the sonde is on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialConfig {
    /// Serial device path, e.g. `/dev/ttyUSB0` or a stable udev name.
    pub device: PathBuf,
    /// Line speed, bit/s.
    pub(crate) baud_rate: u32,
    /// Data bits per character (5..=8).
    pub(crate) data_bits: u8,
    pub(crate) parity: Parity,
    /// Stop bits (1 or 2).
    pub(crate) stop_bits: u8,
    /// Flow control.
    pub(crate) flow_control: FlowControl,
    /// How long to wait for the sonde's answer to identify or to a status poll, s (lock and
    /// silence timeouts are `survey.lock_timeout_s` and `survey.silence_timeout_s`).
    pub(crate) reply_timeout_s: f64,
    /// Between surveys, how often the link is probed with a status poll, s; a sonde that does
    /// not answer within `reply_timeout_s` counts as lost.
    pub(crate) idle_probe_interval_s: f64,
    /// First delay before reopening a port that failed, s; doubled after each failure.
    pub(crate) reconnect_min_s: f64,
    /// Upper bound of the reopen delay, s.
    pub(crate) reconnect_max_s: f64,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/ttyUSB0"),
            baud_rate: 115_200,
            data_bits: 8,
            parity: Parity::None,
            stop_bits: 1,
            flow_control: FlowControl::None,
            reply_timeout_s: 2.0,
            idle_probe_interval_s: 10.0,
            reconnect_min_s: 0.5,
            reconnect_max_s: 30.0,
        }
    }
}

/// `[site]`: where the survey is taken.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SiteConfig {
    /// Geodetic latitude, degrees north positive. Required (file or `--latitude-deg`).
    pub latitude_deg: f64,
    /// Height above the WGS-84 ellipsoid, m (for the free-air gravity correction).
    pub height_m: f64,
    /// Local gravity, m/s²; `None` = WGS-84 normal gravity at the latitude and height.
    pub gravity_m_s2: Option<f64>,
}

/// `[sensors]`: sampling, the sensors' datasheet and the stillness check.
///
/// The section is flat: the datasheet's keys (the solver's [`Datasheet`], the simulator's
/// `[gyro]`/`[accel]` names with the sensor as prefix) sit beside the others.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorsConfig {
    /// Sample stream rate requested from the sonde, Hz.
    pub sample_rate_hz: u32,
    /// The sensors' noise and bias figures (white densities, quantisation, bias instability,
    /// random walk, drift, temperature coefficient): what the survey model is built from.
    pub datasheet: Datasheet,
    /// 1-sigma of one dwell's gyro mean, rad/s; overrides the figure from `gyro_arw_deg_rt_h`.
    pub gyro_average_sigma_rad_s: Option<f64>,
    /// 1-sigma of one dwell's accelerometer mean, m/s²; overrides `accel_noise_ug_rt_hz`.
    pub(crate) accel_average_sigma_m_s2: Option<f64>,
    /// A dwell whose sample standard deviation exceeds the expected one by more than this
    /// factor (on any sensor) was not still, and is captured again.
    pub(crate) stillness_factor: f64,
}

// The keys in their order of old: the config digest (compact JSON in this order) of a file is
// unchanged, and the unknown-key error lists them so.
flat_serde! {
    SensorsConfig as "SensorsConfig" {
        sample_rate_hz: u32 => sample_rate_hz;
        gyro_arw_deg_rt_h: f64 => datasheet.gyro_arw_deg_rt_h;
        accel_noise_ug_rt_hz: f64 => datasheet.accel_noise_ug_rt_hz;
        gyro_average_sigma_rad_s: Option<f64> => gyro_average_sigma_rad_s, skip_if Option::is_none;
        accel_average_sigma_m_s2: Option<f64> => accel_average_sigma_m_s2, skip_if Option::is_none;
        stillness_factor: f64 => stillness_factor;
        gyro_bias_instability_dph: f64 => datasheet.gyro_bias_instability_dph;
        gyro_bias_instability_correlation_time_s: f64 =>
            datasheet.gyro_bias_instability_correlation_time_s;
        gyro_bias_random_walk_dph_rt_h: f64 => datasheet.gyro_bias_random_walk_dph_rt_h;
        gyro_bias_drift_dph_per_h: f64 => datasheet.gyro_bias_drift_dph_per_h;
        gyro_bias_temp_coeff_dph_per_c: f64 => datasheet.gyro_bias_temp_coeff_dph_per_c;
        gyro_lsb_dph: f64 => datasheet.gyro_lsb_dph;
        accel_bias_instability_ug: f64 => datasheet.accel_bias_instability_ug;
        accel_bias_instability_correlation_time_s: f64 =>
            datasheet.accel_bias_instability_correlation_time_s;
        accel_bias_random_walk_ug_rt_h: f64 => datasheet.accel_bias_random_walk_ug_rt_h;
        accel_bias_drift_ug_per_h: f64 => datasheet.accel_bias_drift_ug_per_h;
        accel_bias_temp_coeff_ug_per_c: f64 => datasheet.accel_bias_temp_coeff_ug_per_c;
        accel_lsb_ug: f64 => datasheet.accel_lsb_ug;
    }
}

/// The paper's FOG: 0.5 °/h 1-sigma per 20 s average, as an angle random walk in °/√h.
const PAPER_GYRO_ARW_DEG_RT_H: f64 = 0.037_267_799_624_996_5;

impl Default for SensorsConfig {
    fn default() -> Self {
        Self {
            sample_rate_hz: 100,
            datasheet: Datasheet {
                // The shipped example's figure (one ulp from `Datasheet::default()`'s).
                gyro_arw_deg_rt_h: PAPER_GYRO_ARW_DEG_RT_H,
                // Unset instabilities need no correlation time; validation asks for one once
                // an instability is set.
                gyro_bias_instability_correlation_time_s: 0.0,
                accel_bias_instability_correlation_time_s: 0.0,
                ..Datasheet::default()
            },
            gyro_average_sigma_rad_s: None,
            accel_average_sigma_m_s2: None,
            stillness_factor: 3.0,
        }
    }
}

/// `[calibration]`: index geometry and sensor scale-factor/misalignment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    /// True board angle of each index number (entry n for index n), degrees.
    pub(crate) index_angles_deg: Vec<f64>,
    /// Which way the motor turns the board for increasing index numbers.
    pub(crate) motor_direction: MotorDirection,
    /// Use the board angle the motor reports with each lock instead of `index_angles_deg`.
    ///
    /// On by default: a motor stops within a few hundredths of a degree of its nominal angle,
    /// which at 30° tilt moves an accelerometer average by several of its sigmas, while the
    /// lock report's encoder reading is good to ~0.0001°.
    pub use_measured_board_angles: bool,
    /// Gyro scale-factor and misalignment matrix (paper eq. 1), rows.
    pub(crate) gyro_matrix: [[f64; 3]; 3],
    /// Accelerometer scale-factor and misalignment matrix (paper eq. 2), rows.
    pub(crate) accel_matrix: [[f64; 3]; 3],
    /// Which way +body z points in the hole: turns the solver's tool angles into hole angles.
    pub tool_axis: ToolAxis,
    /// 1-sigma of each index number's calibrated stop angle, degrees (one error shared by every
    /// dwell at that index whose board angle is not measured).
    pub(crate) index_angle_sigma_deg: f64,
    /// 1-sigma repeatability of a stop about its calibrated angle, degrees (per dwell).
    pub(crate) stop_angle_sigma_deg: f64,
    /// 1-sigma of each measured (encoder) board angle, degrees (per dwell).
    pub(crate) encoder_angle_sigma_deg: f64,
    /// 1-sigma of the gyro scale factor, ppm.
    pub(crate) gyro_scale_factor_sigma_ppm: f64,
    /// 1-sigma of each gyro cross-axis misalignment term, degrees.
    pub(crate) gyro_misalignment_sigma_deg: f64,
    /// 1-sigma of each accelerometer axis's scale factor, ppm.
    pub(crate) accel_scale_factor_sigma_ppm: f64,
    /// 1-sigma of each accelerometer cross-axis misalignment term, degrees.
    pub(crate) accel_misalignment_sigma_deg: f64,
}

const IDENTITY_3: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            index_angles_deg: vec![0.0, 90.0, 180.0, 270.0],
            motor_direction: MotorDirection::Positive,
            use_measured_board_angles: true,
            gyro_matrix: IDENTITY_3,
            accel_matrix: IDENTITY_3,
            tool_axis: ToolAxis::UpHole,
            index_angle_sigma_deg: 0.0,
            stop_angle_sigma_deg: 0.0,
            encoder_angle_sigma_deg: 0.0,
            gyro_scale_factor_sigma_ppm: 0.0,
            gyro_misalignment_sigma_deg: 0.0,
            accel_scale_factor_sigma_ppm: 0.0,
            accel_misalignment_sigma_deg: 0.0,
        }
    }
}

/// `[survey]`: how one survey is sequenced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurveyConfig {
    /// Index positions to dwell at, in order (each 0..=3, at least 3, at least 3 distinct;
    /// repeats allowed, e.g. the mirrored `[0, 1, 2, 3, 3, 2, 1, 0]`).
    pub positions: Vec<u8>,
    /// Device time discarded after each lock while the board settles, s.
    pub settle_s: f64,
    /// Device time averaged at each position, s.
    pub dwell_s: f64,
    /// Wall time allowed for the motor to report a lock after an index command, s.
    pub lock_timeout_s: f64,
    /// Wall time without any frame from the sonde after which the link counts as dead, s.
    pub silence_timeout_s: f64,
    /// Captures of the whole position set per survey while S exceeds the threshold (>= 1).
    pub max_attempts: u32,
    /// Re-captures of one position's dwell rejected as not still, per attempt.
    pub(crate) max_dwell_retries: u32,
    /// Survey to this 1-sigma heading: cycles of `positions` are run, solved after each, until
    /// the solved heading sigma meets it or `max_survey_s` is reached. Unset: one cycle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_sigma_heading_deg: Option<f64>,
    /// Cap on one attempt's survey time (device time from the first dwell's start to the last
    /// one's end), s, when surveying to a target: no cycle is begun that would end after it.
    pub max_survey_s: f64,
}

impl Default for SurveyConfig {
    fn default() -> Self {
        Self {
            positions: vec![0, 1, 2, 3],
            settle_s: 2.0,
            dwell_s: 20.0,
            lock_timeout_s: 15.0,
            silence_timeout_s: 3.0,
            max_attempts: 3,
            max_dwell_retries: 2,
            target_sigma_heading_deg: None,
            max_survey_s: 1800.0,
        }
    }
}

/// `[solver]`: the mirror-ambiguity prior, the re-measure threshold and the method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSection {
    /// Which way the tool (body z) axis points; the prior unless `expected_azimuth_deg` is set.
    pub z_axis: ZAxis,
    /// Expected azimuth of the tool axis, degrees clockwise from true North; when set it is the
    /// prior (needed where the tool axis is near horizontal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected_azimuth_deg: Option<f64>,
    /// Re-measure when S exceeds this value. Exclusive with `false_alarm_probability`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) s_threshold: Option<f64>,
    /// Re-measure when S exceeds the (1 − p) quantile of χ²(9). Exclusive with `s_threshold`;
    /// when neither is set, p = [`DEFAULT_FALSE_ALARM_PROBABILITY`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub false_alarm_probability: Option<f64>,
    /// Estimation method.
    pub(crate) method: Method,
    /// Estimate a linear bias rate per sensor (three more unknowns). Unset: on when
    /// `survey.positions` revisits a position (the mirrored sequence makes linear drift free).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) estimate_drift: Option<bool>,
}

/// False-alarm probability of the default threshold: 1 % gives S > 21.67 with χ²(9).
pub(crate) const DEFAULT_FALSE_ALARM_PROBABILITY: f64 = 0.01;

impl Default for SolverSection {
    fn default() -> Self {
        Self {
            z_axis: ZAxis::Up,
            expected_azimuth_deg: None,
            s_threshold: None,
            false_alarm_probability: None,
            method: Method::GaussNewton,
            estimate_drift: None,
        }
    }
}

/// `[journal]`: the durable record of every survey attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JournalConfig {
    /// JSON-lines journal file (created with its directories if missing).
    pub path: PathBuf,
}

impl Default for JournalConfig {
    fn default() -> Self {
        Self { path: PathBuf::from("/var/lib/northfinder/journal.jsonl") }
    }
}

/// `[raw]`: optional recording of every sample of each survey.
///
/// Per survey attempt the daemon writes, in `directory`, `<survey_id>-<attempt>.samples.csv`
/// (every sample with its board position) and `<survey_id>-<attempt>.capture.csv` (the dwell
/// averages in `northfinder solve --input` format); see
/// [`crate::daemon::settings::JournalSettings::raw_samples_path`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawConfig {
    /// Record raw samples.
    pub enabled: bool,
    /// Directory of the raw files (created if missing).
    pub directory: PathBuf,
}

impl Default for RawConfig {
    fn default() -> Self {
        Self { enabled: false, directory: PathBuf::from("/var/lib/northfinder/raw") }
    }
}

/// `[trigger]`: surveys started by the daemon itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TriggerConfig {
    /// Survey once as soon as the sonde is connected and identified at start.
    pub(crate) at_start: bool,
    /// Survey every this many seconds (wall time, from the start of the previous survey).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interval_s: Option<f64>,
    /// Survey on SIGUSR1.
    pub(crate) on_sigusr1: bool,
}

impl Default for TriggerConfig {
    fn default() -> Self {
        Self { at_start: false, interval_s: None, on_sigusr1: true }
    }
}

/// `[control]`: the Unix-domain control socket of `northfinder ctl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Listen on the control socket.
    pub(crate) enabled: bool,
    /// Socket path (its directory must exist; systemd's `RuntimeDirectory=` makes it).
    pub socket_path: PathBuf,
    /// Group to give the socket; `None` keeps the daemon's own group.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub socket_group: Option<String>,
    /// Permission bits of the socket, octal text (e.g. `"0660"`).
    pub(crate) socket_mode: String,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            socket_path: PathBuf::from("/run/northfinder/control.sock"),
            socket_group: None,
            socket_mode: "0660".to_owned(),
        }
    }
}

impl ControlConfig {
    /// `socket_mode` as permission bits (validated: octal, at most `0o777`).
    pub(crate) fn socket_mode_bits(&self) -> u32 {
        parse_octal_mode(&self.socket_mode).unwrap_or(0o660)
    }
}

/// Parses an octal permission text such as `"0660"` or `"660"`; `None` if not octal or > 0o777.
pub(crate) fn parse_octal_mode(text: &str) -> Option<u32> {
    let digits = text.strip_prefix("0o").unwrap_or(text);
    if digits.is_empty() || digits.len() > 4 {
        return None;
    }
    u32::from_str_radix(digits, 8).ok().filter(|bits| *bits <= 0o777)
}

impl Config {
    /// Every default, at the given latitude (the one key without a default), validated.
    pub fn for_latitude_deg(latitude_deg: f64) -> Result<Config, ConfigError> {
        let config = Config {
            serial: SerialConfig::default(),
            site: SiteConfig { latitude_deg, height_m: 0.0, gravity_m_s2: None },
            sensors: SensorsConfig::default(),
            calibration: CalibrationConfig::default(),
            survey: SurveyConfig::default(),
            solver: SolverSection::default(),
            journal: JournalConfig::default(),
            raw: RawConfig::default(),
            log: LogConfig::default(),
            trigger: TriggerConfig::default(),
            control: ControlConfig::default(),
            qc: QcThresholds::default(),
        };
        config.validate("built-in defaults")?;
        Ok(config)
    }

    /// Reads, parses and validates the config file at `path`.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Config::load_with(path, &Overrides::default())
    }

    /// Reads the config file at `path`, applies the command-line `overrides` (which may supply
    /// a key the file lacks, such as the latitude) and validates the result.
    pub fn load_with(path: &Path, overrides: &Overrides) -> Result<Config, ConfigError> {
        use std::io::Read;
        let read_error = |source| ConfigError::Read { path: path.to_owned(), source };
        // Never blocks: the daemon's one thread reloads it, and a FIFO put in its place froze it.
        let mut file = crate::file_kind::open_regular(path).map_err(|err| match err {
            crate::file_kind::OpenRegularError::NotAFile(kind) => {
                ConfigError::NotAFile { path: path.to_owned(), kind }
            }
            crate::file_kind::OpenRegularError::Io(source) => read_error(source),
        })?;
        let mut text = String::new();
        file.read_to_string(&mut text).map_err(read_error)?;
        Config::from_toml_str_with(&text, &path.display().to_string(), overrides)
    }

    /// Parses and validates config text; `origin` (usually the file path) names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
        Config::from_toml_str_with(text, origin, &Overrides::default())
    }

    /// Parses config text, applies `overrides` and validates the result.
    pub fn from_toml_str_with(
        text: &str,
        origin: &str,
        overrides: &Overrides,
    ) -> Result<Config, ConfigError> {
        parse::parse(text, origin, overrides)
    }

    /// Replaces values by the command-line `overrides` and re-validates. On error `self` is
    /// unchanged.
    pub fn apply_overrides(&mut self, overrides: &Overrides) -> Result<(), ConfigError> {
        let mut candidate = self.clone();
        overrides.apply_to(&mut candidate);
        if let Some(error) = validate::check(&candidate).into_iter().next() {
            return Err(overrides.attribute(error, "configuration", |_| None));
        }
        *self = candidate;
        Ok(())
    }

    /// Checks every range and consistency rule; `origin` names the config in the error.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        match validate::check(self).into_iter().next() {
            None => Ok(()),
            Some(issue) => Err(ConfigError::Invalid {
                origin: origin.to_owned(),
                key: issue.key,
                location: None,
                reason: issue.reason,
            }),
        }
    }

    /// Things that are allowed but worth a log line at start (e.g. latitude beyond ±85°).
    pub fn warnings(&self) -> Vec<ConfigWarning> {
        validate::warnings(self)
    }

    /// SHA-256 (lower-case hex) of the canonical serialisation of this config: compact JSON of
    /// the resolved values (defaults and overrides applied), fields in declaration order, unset
    /// optional keys omitted. Recorded in every journal record, so two records with the same
    /// digest were taken with the same settings.
    pub fn digest(&self) -> String {
        // Serialising plain structs of numbers, strings and paths cannot fail; fall back to the
        // Debug text rather than panic if that ever changes.
        let canonical = serde_json::to_string(self).unwrap_or_else(|_| format!("{self:?}"));
        let hash = Sha256::digest(canonical.as_bytes());
        hash.iter().map(|byte| format!("{byte:02x}")).collect()
    }

    /// SHA-256 (lower-case hex) of the `[calibration]` section alone, serialised as
    /// [`Config::digest`] serialises the whole: two stations with the same calibration digest
    /// were turned into hole angles by the same index angles, matrices and tool axis, whatever
    /// else changed (journaled with every solved record and every run, `docs/JOURNAL.md`).
    pub fn calibration_digest(&self) -> String {
        let canonical =
            serde_json::to_string(&self.calibration).unwrap_or_else(|_| format!("{self:?}"));
        let hash = Sha256::digest(canonical.as_bytes());
        hash.iter().map(|byte| format!("{byte:02x}")).collect()
    }
}
