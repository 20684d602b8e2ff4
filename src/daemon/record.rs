//! The journal record of one attempt: survey identity, status, per-position statistics, QC
//! flags, the config digest and every field of the solution.

use serde_json::json;

use super::attempts::{AttemptReport, AttemptStatus};
use crate::journal::{PositionRecord, Record, Status};
use crate::protocol::Identity;
use crate::sequencer::StillnessLimits;

/// Who and what an attempt belongs to (the parts of a record not measured by the attempt).
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyMeta<'a> {
    /// Survey id (shared by all attempts of a survey).
    pub survey_id: &'a str,
    /// What started the survey (`start`, `interval`, `sigusr1`, `control`, `once`).
    pub trigger: &'a str,
    /// Operator's label.
    pub label: Option<&'a str>,
    /// Measured depth of the station, m.
    pub depth_m: Option<f64>,
    /// The sonde, if identified.
    pub device: Option<&'a Identity>,
    /// Digest of the config in force.
    pub config_digest: &'a str,
    /// The stillness limits in force (for the expected scatter).
    pub stillness: &'a StillnessLimits,
    /// Samples a full dwell holds at the nominal rate.
    pub expected_samples_per_dwell: u64,
}

/// The journal's name of an attempt status.
pub fn status(status: AttemptStatus) -> Status {
    match status {
        AttemptStatus::Accepted => Status::Accepted,
        AttemptStatus::Rejected => Status::Rejected,
        AttemptStatus::Failed => Status::Failed,
        AttemptStatus::Aborted => Status::Aborted,
    }
}

/// The QC flags of an attempt: a short snake_case word, then the detail.
pub fn qc_flags(report: &AttemptReport, expected_samples_per_dwell: u64) -> Vec<String> {
    let mut flags = Vec::new();
    for p in &report.positions {
        let i = p.index;
        if p.dwell.seq_gaps > 0 {
            flags.push(format!(
                "frames_lost: {} samples missing in the dwell at index {i}",
                p.dwell.seq_gaps
            ));
        }
        if p.rejected_frames > 0 {
            flags.push(format!("frames_rejected: {} lines at index {i}", p.rejected_frames));
        }
        if p.out_of_order > 0 {
            flags.push(format!("out_of_order: {} samples dropped at index {i}", p.out_of_order));
        }
        if p.dwell_retries > 0 {
            flags.push(format!("dwell_recaptured: {} times at index {i}", p.dwell_retries));
        }
        // Integer form of samples < 0.95 × expected.
        if p.dwell.samples * 100 < expected_samples_per_dwell * 95 {
            flags.push(format!(
                "short_dwell: {} of {expected_samples_per_dwell} samples at index {i}",
                p.dwell.samples
            ));
        }
    }
    if let (AttemptStatus::Rejected, Some(s)) = (report.status, &report.solution) {
        flags.push(format!("s_over_threshold: S = {:.2} > {:.2}", s.s, s.s_threshold));
    }
    flags
}

/// Builds the journal record of `report`, stamped now.
pub fn build(
    meta: &SurveyMeta<'_>,
    report: &AttemptReport,
    duration_s: f64,
    raw_files: Option<(&str, Option<&str>)>,
) -> Record {
    let mut record =
        Record::new(meta.survey_id, report.attempt, status(report.status), meta.config_digest);
    record.error = report.error.clone();
    record.trigger = Some(meta.trigger.to_owned());
    record.device = meta.device.cloned();
    record.label = meta.label.map(str::to_owned);
    record.depth_m = meta.depth_m;
    record.duration_s = Some(duration_s);
    record.positions =
        report.positions.iter().map(|p| PositionRecord::from_stats(p, meta.stillness)).collect();
    record.qc_flags = qc_flags(report, meta.expected_samples_per_dwell);
    if let Some(solution) = &report.solution {
        record.set_solution(solution);
    }
    // Where the raw files went; unknown keys travel in the flattened map and read back.
    if let Some((samples, capture)) = raw_files {
        record.solution.insert("raw_samples_path".into(), json!(samples));
        if let Some(capture) = capture {
            record.solution.insert("raw_capture_path".into(), json!(capture));
        }
    }
    record
}
