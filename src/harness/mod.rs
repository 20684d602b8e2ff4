//! The real daemon run in-process against the simulated sonde, judged against the simulator's
//! truth: the demo, the end-to-end tests and the survey benchmark (a bench cannot see
//! `tests/`).
//!
//! It sits above both the simulator and the daemon; nothing below imports it, so the
//! simulator stays independent truth (it never sees the daemon or the solver).
//!
//! - `survey.rs`: one `--once` survey, its journal read back, a solution against the truth;
//! - [`hole`]: the hole demo, a run of stations through a known hole, the hole rebuilt from
//!   the journal and judged against a Monte Carlo of the truth.

pub(crate) mod hole;
mod survey;

pub use survey::{Comparison, HarnessError, SimulatedSurvey, survey_against_simulator};
