//! What the daemon loop needs, in plain types: the port, the survey plan, the solver, the
//! journal and raw paths, the triggers. Derived from the validated [`crate::config::Config`].

use std::path::PathBuf;
use std::time::Duration;

use crate::device::PortSettings;
use crate::sequencer::SurveyPlan;
use crate::solver::SolverConfig;

/// Everything the daemon loop runs by.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The serial port.
    pub port: PortSettings,
    /// Longest wait for the sonde's identity after opening the port.
    pub identify_timeout: Duration,
    /// First pause before reopening a lost port; doubles up to `reconnect_max`.
    pub reconnect_min: Duration,
    /// Longest pause between reopening attempts.
    pub reconnect_max: Duration,
    /// The capture pass.
    pub plan: SurveyPlan,
    /// Pass the motor's measured board angles to the solver (else the calibration's).
    pub use_measured_board_angles: bool,
    /// Samples a full dwell holds at the nominal rate (for the short-dwell QC flag).
    pub expected_samples_per_dwell: u64,
    /// Capture passes per survey while S exceeds the threshold.
    pub max_attempts: u32,
    /// The solver.
    pub solver: SolverConfig,
    /// Journal file.
    pub journal_path: PathBuf,
    /// Raw recording directory, if raw recording is on.
    pub raw_directory: Option<PathBuf>,
    /// Survey once at start.
    pub trigger_at_start: bool,
    /// Survey every this often.
    pub trigger_interval: Option<Duration>,
    /// Digest of the config in force (journaled with every record).
    pub config_digest: String,
}

impl Settings {
    /// Raw sample file of one attempt.
    pub fn raw_samples_path(&self, survey_id: &str, attempt: u32) -> Option<PathBuf> {
        let dir = self.raw_directory.as_ref()?;
        Some(dir.join(format!("{survey_id}-{attempt}.samples.csv")))
    }

    /// Capture file (`northfinder solve --input` format) of one attempt.
    pub fn raw_capture_path(&self, survey_id: &str, attempt: u32) -> Option<PathBuf> {
        let dir = self.raw_directory.as_ref()?;
        Some(dir.join(format!("{survey_id}-{attempt}.capture.csv")))
    }
}
