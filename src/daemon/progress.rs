//! Logging of survey progress: every stage at info with its timings, retries and rejected
//! dwells at warn with their reason.

use tracing::{error, info, warn};

use super::attempts::AttemptReport;
use crate::journal::Status;
use crate::sequencer::Action;

/// Logs one sequencer report.
pub(crate) fn log_action(survey_id: &str, action: &Action) {
    match action {
        Action::Locked { slot, index, angle_rad, wait_s } => info!(
            survey_id,
            slot,
            index,
            board_angle_deg = angle_rad.to_degrees(),
            lock_wait_s = wait_s,
            "motor locked"
        ),
        Action::DwellStarted { index, device_time_us, .. } => {
            info!(survey_id, index, device_time_us, "settled, dwell started")
        }
        Action::DwellRejected { index, retry, reason, stats, .. } => warn!(
            survey_id,
            index,
            retry,
            samples = stats.samples,
            "dwell rejected, capturing it again: {reason}"
        ),
        Action::PositionDone(p) => info!(
            survey_id,
            index = p.index,
            samples = p.dwell.samples,
            device_span_s = p.dwell.device_span_s,
            wall_s = p.wall_s,
            seq_gaps = p.seq_gaps,
            out_of_order = p.out_of_order,
            rejected_frames = p.rejected_frames,
            dwell_retries = p.dwell_retries,
            "position done"
        ),
        Action::Send(_)
        | Action::CaptureReady(_)
        | Action::Failed { .. }
        | Action::Cancelled { .. } => {}
    }
}

/// Logs the end of one attempt.
pub(crate) fn log_attempt(survey_id: &str, report: &AttemptReport, wall_s: f64) {
    let attempt = report.attempt;
    let error = report.error.as_deref().unwrap_or("");
    match (report.status, &report.solution) {
        (Status::Accepted, Some(s)) => info!(
            survey_id,
            attempt,
            azimuth_deg = s.angles.azimuth_deg,
            inclination_deg = s.angles.inclination_deg,
            toolface_deg = s.angles.toolface_deg,
            sigma_heading_deg = s.sigma.heading_deg,
            s = s.s,
            s_threshold = s.s_threshold,
            wall_s,
            "attempt accepted"
        ),
        (Status::Rejected, Some(s)) => warn!(
            survey_id,
            attempt,
            s = s.s,
            s_threshold = s.s_threshold,
            retrying = report.retrying,
            wall_s,
            "attempt rejected: {error}"
        ),
        (Status::Aborted, _) => {
            warn!(survey_id, attempt, wall_s, "attempt aborted: {error}")
        }
        _ => error!(survey_id, attempt, wall_s, "attempt failed: {error}"),
    }
}
