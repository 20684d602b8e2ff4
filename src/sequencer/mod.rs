//! Survey sequencer: a pure state machine (events in, commands and reports out).
//!
//! [`Sequencer`] runs one capture pass: for each position of the [`SurveyPlan`] it commands the
//! motor, waits for the lock (host-time timeout), discards the settling period and averages the
//! dwell (both in device time), rejects and re-captures shaken dwells, and counts lost and
//! rejected frames. It does no IO and reads no clock; the daemon drives it.

pub mod accumulate;
pub mod machine;
pub mod plan;
pub mod static_pass;
pub mod stillness;

#[cfg(test)]
mod tests;

pub use accumulate::{DwellStats, Welford};
pub use machine::{
    Action, CaptureResult, Event, Failure, Phase, PositionStats, Sequencer, Silence, StepProgress,
};
pub use plan::{PlanError, StillnessLimits, SurveyPlan, ValidPlan};
pub use static_pass::{MAX_STATIC_DURATION_S, static_plan};
pub use stillness::DwellRejection;
