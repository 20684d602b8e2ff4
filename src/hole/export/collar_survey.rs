//! The collar + survey CSV pair mining software imports (definitive run): the collar file
//! holds the hole's start (id, east, north, elevation = −TVD of the tie-on, total depth,
//! azimuth, dip), the survey file one row per station (id, depth, azimuth, dip). Dip is the
//! mining dip, hole inclination − 90 (−90 = vertically down).

use std::fmt::Write;

use super::csv::field;
use crate::hole::angles::dip_deg;
use crate::hole::survey::HoleSurvey;

/// The two files' text: (collar, survey).
pub fn collar_survey(s: &HoleSurvey) -> (String, String) {
    let run = s.definitive_run();
    let id = field(&s.hole.id);
    let t = &run.tie_on;
    let total_depth = run.stations.last().map_or(t.md_m, |s| s.trajectory.md_m);
    let mut collar =
        String::from("hole_id,east_m,north_m,elevation_m,total_depth_m,azimuth_deg,dip_deg\n");
    let _ = writeln!(
        collar,
        "{id},{},{},{},{},{},{}",
        t.position.east_m,
        t.position.north_m,
        -t.position.tvd_m + 0.0,
        total_depth,
        t.azimuth_deg,
        dip_deg(t.inclination_deg)
    );
    let mut survey = String::with_capacity(48 * (run.stations.len() + 1));
    survey.push_str("hole_id,depth_m,azimuth_deg,dip_deg\n");
    for st in &run.stations {
        let r = &st.trajectory;
        let _ =
            writeln!(survey, "{id},{},{},{}", r.md_m, r.azimuth_deg, dip_deg(r.inclination_deg));
    }
    (collar, survey)
}
