//! Borehole surveys: stations along a hole in hole angles, the minimum-curvature trajectory
//! and its position uncertainty, quality control across stations and runs, and the exports
//! (table, CSV, collar + survey, LAS 2.0, WITSML 1.4.1.1, JSON, HTML report). Pure: no IO,
//! no clock. Conventions: `docs/HOLE.md`.

pub mod angles;
pub mod export;
pub mod from_journal;
pub mod hole_file;
pub(crate) mod interpolate;
pub mod model;
pub mod qc;
pub mod stations_csv;
pub mod survey;
pub mod trajectory;
pub mod uncertainty;

pub use angles::{HoleAngles, ToolAngles, ToolAxis, hole_angles};
pub use model::{BiasEstimate, Hole, Position, Run, RunDirection, Station, StationQcInputs, TieOn};
pub use qc::{QcCheck, QcResult, QcThresholds};
pub use survey::{HoleSurvey, RunSurvey, SurveyError, SurveyStation, survey_hole};
pub use trajectory::{Trajectory, TrajectoryError, TrajectoryStation, minimum_curvature};
pub use uncertainty::{HorizontalEllipse, PositionUncertainty, position_uncertainty};
