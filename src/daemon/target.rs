//! Surveying to a target heading sigma: the prediction, after a survey's first cycle, of the
//! cycles still needed, from the solved attitude and the Fisher information of the survey model
//! (`solver::fisher`). Pure: the motor's travel time is read off the first cycle's dwell times.

use nalgebra::Matrix3;

use super::attempts::{CyclePrediction, PredictFn, Target};
use crate::solver::fisher::{self, SurveyTiming};
use crate::solver::gls::SurveyModel;
use crate::solver::model::calibrated_board_angle_rad;
use crate::solver::{Capture, Solution, SolverConfig};

/// A predictor for surveys of `positions` with `settle_s` of settling after each move.
pub(crate) fn predictor(
    config: SolverConfig,
    model: SurveyModel,
    positions: Vec<u8>,
    settle_s: f64,
) -> PredictFn {
    Box::new(move |solution: &Solution, capture: &Capture, target: &Target| {
        let rows = solution.dcm_local_to_body;
        let dcm = Matrix3::from_fn(|i, j| rows[i][j]);
        let timing = SurveyTiming {
            dwell_s: model.dwell_s,
            settle_s,
            travel_time_per_90_deg_s: travel_time_per_90_deg_s(capture, &config, settle_s),
        };
        let found = fisher::cycles_to_target(
            &dcm,
            &config,
            &model,
            &positions,
            &timing,
            target.sigma_heading_deg,
            target.max_survey_s,
        )
        .ok()?;
        Some(CyclePrediction {
            cycles: found.cycles,
            sigma_heading_deg: found.prediction.accuracy.sigma.heading_deg,
            survey_s: found.prediction.survey_s,
            reaches_target: found.reaches_target,
        })
    })
}

/// The motor's travel time per 90° as the capture shows it: the device time between one
/// dwell's end and the next one's start, less the settling, over the angle turned (moves
/// between distinct positions only; 0 when there are none).
fn travel_time_per_90_deg_s(capture: &Capture, config: &SolverConfig, settle_s: f64) -> f64 {
    let (mut travel_s, mut quarters) = (0.0, 0.0);
    for pair in capture.positions.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let (Some(ta), Some(tb)) = (a.timing, b.timing) else { continue };
        if a.index == b.index {
            continue;
        }
        let angle = |p: &crate::solver::IndexAverage| {
            p.board_angle_rad
                .or_else(|| calibrated_board_angle_rad(&config.calibration, p.index).ok())
        };
        let (Some(from), Some(to)) = (angle(a), angle(b)) else { continue };
        let end = ta.mid_time_s + 0.5 * ta.duration_s.unwrap_or(0.0);
        let start = tb.mid_time_s - 0.5 * tb.duration_s.unwrap_or(0.0);
        travel_s += (start - end - settle_s).max(0.0);
        quarters += (to - from).abs() / std::f64::consts::FRAC_PI_2;
    }
    if quarters > 0.0 { travel_s / quarters } else { 0.0 }
}
