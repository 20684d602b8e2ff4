//! Survey sequencer: a pure state machine (events in, commands and reports out).
//!
//! [`Sequencer`] runs one capture pass: for each position of the [`SurveyPlan`] it commands the
//! motor, waits for the lock (host-time timeout), discards the settling period and averages the
//! dwell (both in device time), rejects and re-captures shaken dwells, and counts lost and
//! rejected frames. It does no IO and reads no clock; the daemon drives it. A sonde whose clock
//! stalls (samples arriving, device time not advancing) is caught by a host-time bound on the
//! settle and the dwell ([`CLOCK_STALL_RATE`]).

pub(crate) mod accumulate;
pub(crate) mod machine;
pub(crate) mod plan;
pub(crate) mod static_pass;
pub(crate) mod stillness;

#[cfg(test)]
mod tests;

pub use accumulate::DwellStats;
pub(crate) use machine::{Action, Phase, StepProgress};
pub use machine::{Event, PositionStats, Sequencer};
pub(crate) use plan::PlanError;
pub use plan::{StillnessLimits, SurveyPlan, ValidPlan};
pub(crate) use static_pass::{MAX_STATIC_DURATION_S, static_plan};
pub use stillness::DwellRejection;
