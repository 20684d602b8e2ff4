//! Predicted accuracy before going to site: the Cramér-Rao bound (JᵀWJ)⁻¹ of the Gauss-Newton
//! estimator at a given true attitude, sensor noise and calibration.
//!
//! The Jacobian does not depend on the biases or on the noise realisation, so the bound is the
//! covariance the solver reports for a noise-free capture at that attitude.

use nalgebra::{Matrix3, Vector3};

use super::angles::Accuracy;
use super::model::{Fit, Problem, earth_rate_local, predict_rows, sensing_rows};
use super::{Calibration, Capture, IndexAverage, SolveError, SolverConfig, gauss_newton, model};

/// The noise-free capture a sonde at attitude `dcm` with `biases` (gyro rad/s, accel x, y m/s²)
/// would record at index positions `indexes`, using the calibration's board angles.
pub fn noise_free_capture(
    dcm: &Matrix3<f64>,
    biases: &Vector3<f64>,
    latitude_rad: f64,
    gravity_m_s2: f64,
    calibration: &Calibration,
    indexes: &[u8],
) -> Result<Capture, SolveError> {
    let w_b = dcm * earth_rate_local(latitude_rad);
    let f_b = dcm * Vector3::new(0.0, 0.0, gravity_m_s2);
    let positions = indexes
        .iter()
        .map(|&index| {
            let angle = model::calibrated_board_angle_rad(calibration, index)?;
            let m = predict_rows(&sensing_rows(calibration, angle), &w_b, &f_b, biases);
            Ok(IndexAverage {
                index,
                board_angle_rad: None,
                gyro_rad_s: m[0],
                accel_x_m_s2: m[1],
                accel_y_m_s2: m[2],
                timing: None,
            })
        })
        .collect::<Result<_, SolveError>>()?;
    Ok(Capture { positions })
}

/// Predicted 1-sigma of every reported angle for a survey at true attitude `dcm`, with the
/// site, noise and calibration of `config`, dwelling once at each calibrated index position.
pub fn predict(dcm: &Matrix3<f64>, config: &SolverConfig) -> Result<Accuracy, SolveError> {
    let n = u8::try_from(config.calibration.index_angles_rad.len())
        .map_err(|_| SolveError::InvalidInput { reason: "more than 255 index positions".into() })?;
    let indexes: Vec<u8> = (0..n).collect();
    let capture = noise_free_capture(
        dcm,
        &Vector3::zeros(),
        config.site.latitude_rad,
        config.site.gravity_m_s2,
        &config.calibration,
        &indexes,
    )?;
    let problem = Problem::new(&capture, config)?;
    let fit = Fit { dcm: *dcm, biases: Vector3::zeros(), s: 0.0, iterations: 0 };
    gauss_newton::accuracy(&problem, &fit)
}
