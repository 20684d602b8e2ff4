//! The journal's run records: the start and the end of a run of the sonde in a hole (`ctl run
//! start`, `ctl run end`), one JSON line each beside the survey records, so the journal alone
//! rebuilds every hole (`northfinder hole --journal`) and the daemon reopens a run left open.
//! A run line is told from a survey line by its `run_event` key, which no [`super::Record`]
//! has (field by field in `docs/JOURNAL.md`).

use serde::{Deserialize, Serialize};

use crate::hole::{Hole, RunDirection};
use crate::protocol::Identity;

/// Which end of a run a [`RunRecord`] marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunEvent {
    /// `ctl run start`: the run is open; stations taken until its end belong to it.
    Start,
    /// `ctl run end`.
    End,
}

/// One run line of the journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// [`super::RECORD_VERSION`] of the writer.
    pub record_version: u32,
    /// Start or end.
    pub run_event: RunEvent,
    /// When, UTC, RFC 3339.
    pub time_utc: String,
    /// The hole.
    pub hole_id: String,
    /// The run: `1`, `2`, ... in the order the hole's runs were started.
    pub run_id: String,
    /// In-run (depths increasing) or out-run (decreasing).
    pub direction: RunDirection,
    /// The hole as defined at the start (id, tie-on, grid convergence, vertical-section
    /// azimuth): from `--hole-file`, else the hole's newest definition in the journal.
    pub hole: Hole,
    /// `Config::digest()` of the configuration in force.
    pub config_digest: String,
    /// `Config::calibration_digest()` of the calibration in force.
    pub calibration_digest: String,
    /// The sonde connected at the time (`null` if none was identified).
    pub device: Option<Identity>,
    /// The config's `[qc]` thresholds in force at the start, so the journal alone rebuilds the
    /// QC of every output (`hole --journal`; absent in records written before it was added).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qc: Option<crate::hole::QcThresholds>,
    /// The end record: accepted stations the run holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stations: Option<u64>,
}

impl RunRecord {
    /// The record as one JSON line, newline included.
    pub fn to_line(&self) -> Result<String, serde_json::Error> {
        let mut line = serde_json::to_string(self)?;
        line.push('\n');
        Ok(line)
    }
}
