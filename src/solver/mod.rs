//! Orientation solver: attitude, biases, accuracy and integrity from indexed dwell averages.
//!
//! Pure: no IO, no clock. STUB laid down with the crate skeleton; the types below are the
//! contract the sequencer, daemon and CLI build against. The solver issue fills in the bodies and
//! may add fields (config structs keep a `Default`).

use nalgebra::Matrix3;
use serde::Serialize;

/// Dwell averages at one board index position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IndexAverage {
    /// Index position number (0..=3 on the standard sonde).
    pub index: u8,
    /// Measured board angle of this dwell, if the motor reported one; overrides calibration.
    pub board_angle_rad: Option<f64>,
    /// Mean gyro rate about board y, rad/s.
    pub gyro_rad_s: f64,
    /// Mean specific force along board x, m/s².
    pub accel_x_m_s2: f64,
    /// Mean specific force along board y, m/s².
    pub accel_y_m_s2: f64,
}

/// One capture: the dwell averages of a full index sequence (usually 4 positions).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Capture {
    /// One entry per dwell, in the order measured.
    pub positions: Vec<IndexAverage>,
}

/// Where the survey is taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    /// Geodetic latitude, rad.
    pub latitude_rad: f64,
    /// Local gravity magnitude, m/s².
    pub gravity_m_s2: f64,
}

impl Site {
    /// A site at `latitude_rad` with WGS-84 normal gravity.
    pub fn at_latitude(latitude_rad: f64) -> Self {
        Self { latitude_rad, gravity_m_s2: crate::units::normal_gravity_m_s2(latitude_rad) }
    }
}

/// 1-sigma noise of one dwell average, per sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Gyro, rad/s.
    pub gyro_sigma_rad_s: f64,
    /// Each accelerometer axis, m/s².
    pub accel_sigma_m_s2: f64,
}

/// Which way the indexing motor turns the board for increasing index numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotorDirection {
    /// Index n is the board turned by +n·90° about body z (the paper's C_n).
    #[default]
    Positive,
    /// Index n is the board turned by −n·90°.
    Negative,
}

/// Sensor and indexing calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// True board angle of each index number (entry n for index n), rad, before `direction`.
    pub index_angles_rad: Vec<f64>,
    /// Turning direction of the motor.
    pub direction: MotorDirection,
    /// Gyro scale-factor and misalignment matrix M_ω (paper eq. 1), board frame.
    pub gyro_matrix: Matrix3<f64>,
    /// Accelerometer scale-factor and misalignment matrix M_a (paper eq. 2), board frame.
    pub accel_matrix: Matrix3<f64>,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            index_angles_rad: (0..4).map(|n| f64::from(n) * std::f64::consts::FRAC_PI_2).collect(),
            direction: MotorDirection::Positive,
            gyro_matrix: Matrix3::identity(),
            accel_matrix: Matrix3::identity(),
        }
    }
}

/// Which way the tool (body z) axis points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZAxis {
    /// Body z has a positive component along local Up.
    Up,
    /// Body z has a positive component along local Down.
    Down,
}

/// What resolves the mirror ambiguity between the two candidate attitudes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prior {
    /// Which way the tool axis points.
    ZAxis(ZAxis),
    /// An expected azimuth of the tool axis (well plan or previous survey), rad clockwise from N.
    Azimuth {
        /// Expected azimuth, rad.
        azimuth_rad: f64,
    },
    /// An expected attitude (e.g. the previous survey's).
    Attitude {
        /// Expected local-to-body DCM.
        dcm_local_to_body: Matrix3<f64>,
    },
}

/// The re-measure threshold on S.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// A fixed value of S.
    Value(f64),
    /// The (1 − p) quantile of χ²(9), the product's specified reference distribution.
    FalseAlarm(f64),
}

/// Estimation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Weighted Gauss-Newton on SO(3) with the three biases estimated (the paper's method).
    #[default]
    GaussNewton,
    /// The classic level-assumption 4-position method (the paper's reference [10]).
    Classic,
}

/// Everything the solver needs besides the capture.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverConfig {
    /// The site.
    pub site: Site,
    /// Noise of one dwell average.
    pub noise: Noise,
    /// Calibration.
    pub calibration: Calibration,
    /// Mirror-ambiguity prior.
    pub prior: Prior,
    /// Re-measure threshold on S.
    pub threshold: Threshold,
    /// Estimation method.
    pub method: Method,
}

/// A solved capture. Serialises to the fields of `northfinder solve`'s output (but `capture`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Solution {
    /// Local (NWU) to body DCM, rows.
    pub dcm_local_to_body: [[f64; 3]; 3],
    /// Inclination of the tool axis from the upward vertical, degrees.
    pub inclination_deg: f64,
    /// Azimuth of the tool axis, degrees clockwise from true North, 0..360.
    pub azimuth_deg: f64,
    /// Gravity toolface, degrees.
    pub toolface_deg: f64,
    /// 1-sigma heading error about the local vertical, degrees.
    pub sigma_heading_deg: f64,
    /// 1-sigma tilt error, degrees.
    pub sigma_tilt_deg: f64,
    /// Weighted residual square sum S = v'Wv.
    pub s: f64,
    /// Degrees of freedom of S.
    pub dof: u32,
    /// Threshold in force.
    pub s_threshold: f64,
    /// `s <= s_threshold`.
    pub accepted: bool,
}

/// Why a capture could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Placeholder until the solver is written.
    #[error("solver not implemented")]
    Unimplemented,
}

/// Solves one capture.
pub fn solve(_capture: &Capture, _config: &SolverConfig) -> Result<Solution, SolveError> {
    Err(SolveError::Unimplemented)
}
