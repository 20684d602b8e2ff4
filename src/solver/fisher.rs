//! Fisher information and the Cramér-Rao bound of any survey: position sequence (repeats
//! allowed), dwell and motor timing, drift model, correlated noise and calibration
//! uncertainties.
//!
//! The model is linear in the biases and drift rates and the Jacobian does not depend on the
//! noise realisation, so the Fisher information of (rotation, biases, drift) is J̃ᵀJ̃ = JᵀΣ⁻¹J
//! at the true attitude, and its inverse is the covariance the generalised least squares
//! ([`super::gls`]) reports for a noise-free capture there.

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::angles::Accuracy;
use super::gls::{self, GlsFit, GlsProblem, SurveyModel};
use super::model::{self, earth_rate_local, predict_rows, sensing_rows};
use super::{Capture, DwellTiming, IndexAverage, SolveError, SolverConfig};

/// How a survey spends its time: the dwell at each position, the settling after each index
/// command and the motor's travel time (proportional to the angle turned, as the simulator's
/// motor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurveyTiming {
    /// Dwell (averaging time) at each position, s.
    pub dwell_s: f64,
    /// Settling time after each index command, s: the sequencer commands every position of the
    /// sequence and settles after its lock, a repeat of the same position included (no travel).
    pub settle_s: f64,
    /// Motor travel time per 90° of board rotation, s.
    pub travel_time_per_90_deg_s: f64,
}

impl SurveyTiming {
    /// Dwell mid-times of `positions` from the first dwell's start, s, and the total survey
    /// time (first dwell start to last dwell end).
    pub(crate) fn mid_times_s(
        &self,
        positions: &[u8],
        board_angles_rad: &[f64],
    ) -> (Vec<f64>, f64) {
        let mut t = 0.0;
        let mut mids = Vec::with_capacity(positions.len());
        for (i, _) in positions.iter().enumerate() {
            if i > 0 {
                let turned = (board_angles_rad[i] - board_angles_rad[i - 1]).abs();
                t += turned / std::f64::consts::FRAC_PI_2 * self.travel_time_per_90_deg_s
                    + self.settle_s;
            }
            mids.push(t + 0.5 * self.dwell_s);
            t += self.dwell_s;
        }
        (mids, t)
    }
}

/// The predicted accuracy of a survey.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// 1-sigma of every reported angle (the Cramér-Rao bound).
    pub accuracy: Accuracy,
    /// The Fisher information of (δ, biases[, drift]) in SI.
    pub(crate) information: DMatrix<f64>,
    /// Degrees of freedom of S.
    pub dof: u32,
    /// Total survey time, first dwell start to last dwell end (motor and settling included), s.
    pub survey_s: f64,
    /// The attitude is only weakly observable here (see `Solution::weakly_observable`).
    pub(crate) weakly_observable: bool,
}

/// The noise-free capture of a sonde at `dcm` with zero biases dwelling at `positions` with
/// `timing` (calibrated board angles of `config`).
pub fn noise_free_capture(
    dcm: &Matrix3<f64>,
    config: &SolverConfig,
    positions: &[u8],
    timing: &SurveyTiming,
) -> Result<(Capture, f64), SolveError> {
    let cal = &config.calibration;
    let angles: Vec<f64> = positions
        .iter()
        .map(|&p| model::calibrated_board_angle_rad(cal, p))
        .collect::<Result<_, _>>()?;
    let (mids, survey_s) = timing.mid_times_s(positions, &angles);
    let w_b = dcm * earth_rate_local(config.site.latitude_rad);
    let f_b = dcm * Vector3::new(0.0, 0.0, config.site.gravity_m_s2);
    let averages = positions
        .iter()
        .zip(&angles)
        .zip(&mids)
        .map(|((&index, &angle), &mid)| {
            let m = predict_rows(&sensing_rows(cal, angle), &w_b, &f_b, &Vector3::zeros());
            IndexAverage {
                index,
                board_angle_rad: None,
                gyro_rad_s: m[0],
                accel_x_m_s2: m[1],
                accel_y_m_s2: m[2],
                timing: Some(DwellTiming {
                    mid_time_s: mid,
                    duration_s: Some(timing.dwell_s),
                    temperature_c: None,
                }),
            }
        })
        .collect();
    Ok((Capture { positions: averages }, survey_s))
}

/// The Cramér-Rao bound of a survey at true attitude `dcm`: `positions` in order with `timing`,
/// under `model` (its `dwell_s` is replaced by the timing's) and the site and calibration of
/// `config`.
pub fn predict(
    dcm: &Matrix3<f64>,
    config: &SolverConfig,
    model: &SurveyModel,
    positions: &[u8],
    timing: &SurveyTiming,
) -> Result<Prediction, SolveError> {
    let (capture, survey_s) = noise_free_capture(dcm, config, positions, timing)?;
    let model = SurveyModel { dwell_s: timing.dwell_s, ..*model };
    let mut problem = GlsProblem::new(&capture, config, &model)?;
    problem.set_systematics_at(dcm)?;
    let fit = GlsFit {
        dcm: *dcm,
        params: nalgebra::DVector::zeros(problem.n_params() - 3),
        s: 0.0,
        iterations: 0,
    };
    let information = problem.normal_equations(dcm, &fit.params).n;
    // Noise-free: the residuals vanish, so the covariance is N⁻¹ (the curvature term is 0).
    let cov = gls::accuracy(&problem, &fit)?;
    Ok(Prediction {
        accuracy: cov.accuracy,
        information,
        dof: problem.dof(),
        survey_s,
        weakly_observable: cov.weak,
    })
}

/// The fewest cycles of a sequence that reach a target heading sigma.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CyclesToTarget {
    /// Cycles: the first count whose bound meets the target, else the most that fit the cap.
    pub(crate) cycles: u32,
    /// The prediction for that many cycles back to back.
    pub(crate) prediction: Prediction,
    /// Whether the target is met within the cap.
    pub(crate) reaches_target: bool,
}

/// Most cycles [`cycles_to_target`] considers.
pub(crate) const MAX_CYCLES: u32 = 256;

/// The fewest back-to-back cycles of `positions` (each cycle the whole sequence, the next one
/// starting where the last ended) whose Cramér-Rao heading sigma at `dcm` meets `target_deg`,
/// among those whose survey time is within `max_survey_s` (at least one cycle is always
/// considered). With correlated noise or drift the sigma need not fall as 1/√cycles, so every
/// count is evaluated in turn rather than extrapolated.
pub(crate) fn cycles_to_target(
    dcm: &Matrix3<f64>,
    config: &SolverConfig,
    model: &SurveyModel,
    positions: &[u8],
    timing: &SurveyTiming,
    target_deg: f64,
    max_survey_s: f64,
) -> Result<CyclesToTarget, SolveError> {
    let mut sequence = positions.to_vec();
    let mut best = CyclesToTarget {
        cycles: 1,
        prediction: predict(dcm, config, model, &sequence, timing)?,
        reaches_target: false,
    };
    for cycles in 1..=MAX_CYCLES {
        if cycles > 1 {
            sequence.extend_from_slice(positions);
            let prediction = predict(dcm, config, model, &sequence, timing)?;
            if prediction.survey_s > max_survey_s {
                break;
            }
            best = CyclesToTarget { cycles, prediction, reaches_target: false };
        }
        if best.prediction.accuracy.sigma.heading_deg <= target_deg {
            best.reaches_target = true;
            break;
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::model::dcm_from_euler;
    use crate::solver::{Calibration, Method, Noise, Prior, Site, Threshold, ZAxis, plan};
    use crate::units;

    fn config(latitude_deg: f64) -> SolverConfig {
        SolverConfig {
            site: Site::at_latitude(latitude_deg.to_radians()),
            noise: Noise { gyro_sigma_rad_s: 1.0, accel_sigma_m_s2: 1.0 },
            calibration: Calibration::default(),
            prior: Prior::ZAxis(ZAxis::Up),
            threshold: Threshold::default(),
            method: Method::GaussNewton,
        }
    }

    #[test]
    fn white_four_position_bound_equals_the_white_solvers() {
        // Same model two ways: the GLS Fisher information with a diagonal Σ and the white
        // solver's (JᵀWJ)⁻¹ (`plan::predict`) must agree to rounding.
        let arw = units::arw_deg_rt_h_to_rad_rt_s(0.0373);
        let accel = units::ug_rt_hz_to_m_s2_rt_hz(134.0);
        let timing = SurveyTiming { dwell_s: 20.0, settle_s: 2.0, travel_time_per_90_deg_s: 1.5 };
        let model = SurveyModel::white(arw, accel, 20.0);
        for (r, p, y) in [(0.0, 0.0, 30.0), (20.0, 60.0, 100.0), (-50.0, 10.0, -120.0)] {
            let c = dcm_from_euler(f64::to_radians(r), f64::to_radians(p), f64::to_radians(y));
            let mut cfg = config(60.5);
            cfg.noise = Noise::from_densities(arw, accel, 20.0);
            let white = plan::predict(&c, &cfg).unwrap();
            let gls = predict(&c, &cfg, &model, &[0, 1, 2, 3], &timing).unwrap();
            let rel = (gls.accuracy.sigma.heading_deg / white.sigma.heading_deg - 1.0).abs();
            // Same model, different arithmetic (whitened residuals vs weights): rounding only.
            assert!(
                rel < 1e-7,
                "{r} {p} {y}: {} vs {}",
                gls.accuracy.sigma.heading_deg,
                white.sigma.heading_deg
            );
            assert_eq!(gls.dof, 6);
        }
    }

    #[test]
    fn survey_time_counts_moves_and_the_settling_after_every_index_repeats_included() {
        let timing = SurveyTiming { dwell_s: 10.0, settle_s: 2.0, travel_time_per_90_deg_s: 1.5 };
        let q = std::f64::consts::FRAC_PI_2;
        let angles = [0.0, q, 2.0 * q, 3.0 * q, 3.0 * q, 2.0 * q, q, 0.0];
        let (mids, total) = timing.mid_times_s(&[0, 1, 2, 3, 3, 2, 1, 0], &angles);
        // 8 dwells of 10 s, 6 moves of 90° (1.5 s), 7 settlings of 2 s (the repeat's too).
        assert!((total - (80.0 + 6.0 * 1.5 + 7.0 * 2.0)).abs() < 1e-12);
        // Fourth dwell: three dwells and three moves before it, then half its own dwell.
        assert!((mids[3] - (30.0 + 3.0 * 3.5 + 5.0)).abs() < 1e-12);
        // The repeat at index 3 follows without a move, after its settling.
        assert!((mids[4] - mids[3] - 12.0).abs() < 1e-12);
        // Symmetric about the middle.
        for i in 0..4 {
            assert!((mids[i] + mids[7 - i] - total).abs() < 1e-12);
        }
    }
}
