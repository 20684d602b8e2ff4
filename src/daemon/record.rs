//! The journal record of one attempt: survey identity, status, per-position statistics, QC
//! flags, the config digest and every field of the solution, as one JSON object.

use serde_json::{Map, Value, json};

use super::attempts::{AttemptReport, AttemptStatus};
use crate::protocol::Identity;
use crate::sequencer::PositionStats;

/// Who and what an attempt belongs to (the parts of a record not measured by the attempt).
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyMeta<'a> {
    /// Survey id (shared by all attempts of a survey).
    pub survey_id: &'a str,
    /// Operator's label.
    pub label: Option<&'a str>,
    /// Measured depth of the station, m.
    pub depth_m: Option<f64>,
    /// The sonde, if identified.
    pub device: Option<&'a Identity>,
    /// The serial port path.
    pub device_path: &'a str,
    /// Digest of the config in force.
    pub config_digest: &'a str,
    /// Attempts allowed.
    pub max_attempts: u32,
    /// Samples a full dwell holds at the nominal rate.
    pub expected_samples_per_dwell: u64,
}

/// QC flag names (stable: journal readers match on them).
pub mod qc {
    /// Samples were lost inside a dwell (sequence gaps).
    pub const FRAMES_LOST: &str = "frames_lost";
    /// The codec rejected lines (bad checksum, malformed, overlong) during the attempt.
    pub const FRAMES_REJECTED: &str = "frames_rejected";
    /// Duplicated or out-of-order samples were dropped.
    pub const OUT_OF_ORDER: &str = "out_of_order";
    /// A dwell was shaken and captured again.
    pub const DWELL_RECAPTURED: &str = "dwell_recaptured";
    /// A dwell holds under 95 % of the samples its device time should.
    pub const SHORT_DWELL: &str = "short_dwell";
    /// S exceeded the threshold.
    pub const S_OVER_THRESHOLD: &str = "s_over_threshold";
}

/// The QC flags of an attempt, in a fixed order.
pub fn qc_flags(report: &AttemptReport, expected_samples_per_dwell: u64) -> Vec<&'static str> {
    let any = |f: &dyn Fn(&PositionStats) -> bool| report.positions.iter().any(f);
    let mut flags = Vec::new();
    if any(&|p| p.dwell.seq_gaps > 0) {
        flags.push(qc::FRAMES_LOST);
    }
    if any(&|p| p.rejected_frames > 0) {
        flags.push(qc::FRAMES_REJECTED);
    }
    if any(&|p| p.out_of_order > 0) {
        flags.push(qc::OUT_OF_ORDER);
    }
    if any(&|p| p.dwell_retries > 0) {
        flags.push(qc::DWELL_RECAPTURED);
    }
    // Integer form of samples < 0.95 × expected.
    if any(&|p| p.dwell.samples * 100 < expected_samples_per_dwell * 95) {
        flags.push(qc::SHORT_DWELL);
    }
    if report.status == AttemptStatus::Rejected {
        flags.push(qc::S_OVER_THRESHOLD);
    }
    flags
}

fn position_json(p: &PositionStats) -> Value {
    let d = &p.dwell;
    json!({
        "slot": p.slot,
        "index": p.index,
        "board_angle_deg": p.board_angle_rad.to_degrees(),
        "samples": d.samples,
        "device_span_s": d.device_span_s,
        "gyro_mean_rad_s": d.gyro_mean_rad_s,
        "gyro_std_rad_s": d.gyro_std_rad_s,
        "accel_x_mean_m_s2": d.accel_x_mean_m_s2,
        "accel_x_std_m_s2": d.accel_x_std_m_s2,
        "accel_y_mean_m_s2": d.accel_y_mean_m_s2,
        "accel_y_std_m_s2": d.accel_y_std_m_s2,
        "temperature_mean_c": d.temperature_mean_c,
        "dwell_seq_gaps": d.seq_gaps,
        "seq_gaps": p.seq_gaps,
        "out_of_order": p.out_of_order,
        "rejected_frames": p.rejected_frames,
        "settle_discarded": p.settle_discarded,
        "dwell_retries": p.dwell_retries,
        "rejections": p.rejections.iter().map(|r| r.to_string()).collect::<Vec<_>>(),
        "lock_wait_s": p.lock_wait_s,
        "wall_s": p.wall_s,
    })
}

/// Builds the journal record of `report`, stamped `time_utc` (RFC 3339).
///
/// The solution's fields (`dcm_local_to_body`, `roll_deg`, ..., `s`, `accepted`, `alternate`)
/// sit at the top level beside the survey's, as `northfinder solve` prints them.
pub fn build(
    meta: &SurveyMeta<'_>,
    report: &AttemptReport,
    time_utc: &str,
    raw_files: Option<(&str, &str)>,
) -> Value {
    let mut record = Map::new();
    let mut put = |key: &str, value: Value| {
        record.insert(key.to_owned(), value);
    };
    put("survey_id", json!(meta.survey_id));
    put("time_utc", json!(time_utc));
    put("attempt", json!(report.attempt));
    put("max_attempts", json!(meta.max_attempts));
    put("status", json!(report.status.as_str()));
    put("error", json!(report.error));
    put("label", json!(meta.label));
    put("depth_m", json!(meta.depth_m));
    put("device", json!(meta.device));
    put("device_path", json!(meta.device_path));
    put("config_digest", json!(meta.config_digest));
    put("positions", Value::Array(report.positions.iter().map(position_json).collect()));
    put("qc", json!(qc_flags(report, meta.expected_samples_per_dwell)));
    if let Some((samples, capture)) = raw_files {
        put("raw_samples_path", json!(samples));
        put("raw_capture_path", json!(capture));
    }
    if let Some(solution) = &report.solution {
        if let Ok(Value::Object(fields)) = serde_json::to_value(solution) {
            for (key, value) in fields {
                // The survey's own fields win (none collide today; this keeps it so).
                record.entry(key).or_insert(value);
            }
        }
    }
    Value::Object(record)
}
