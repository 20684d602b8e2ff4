//! LAS 2.0 (Canadian Well Logging Society), depth-indexed like a wireline log: the
//! definitive run's stations, one data line per depth, unwrapped. Depths must increase, so
//! a repeat station at an already listed depth is left out of the LAS (it is in the CSV
//! and JSON).

use std::fmt::Write;

use super::ExportOptions;
use crate::hole::angles::dip_deg;
use crate::hole::survey::{HoleSurvey, SurveyStation};

/// The null value of the file.
const NULL: f64 = -999.25;

/// A curve: mnemonic, unit, description, and its value at a station.
type Curve = (&'static str, &'static str, &'static str, fn(&SurveyStation) -> f64);

/// The curves, in column order.
const CURVES: [Curve; 12] = [
    ("DEPT", "M", "Measured depth", |st| st.trajectory.md_m),
    ("INCL", "DEG", "Hole inclination (0 = vertically down)", |st| st.trajectory.inclination_deg),
    ("AZIM", "DEG", "Hole azimuth from true north", |st| {
        let r = &st.trajectory;
        if r.azimuth_defined { r.azimuth_deg } else { NULL }
    }),
    ("DIP", "DEG", "Mining dip (inclination - 90)", |st| dip_deg(st.trajectory.inclination_deg)),
    ("TVD", "M", "True vertical depth", |st| st.trajectory.tvd_m),
    ("NORTH", "M", "North displacement", |st| st.trajectory.north_m),
    ("EAST", "M", "East displacement", |st| st.trajectory.east_m),
    ("VSEC", "M", "Vertical section", |st| st.trajectory.vertical_section_m),
    ("DLS", "DEG/30M", "Dogleg severity", |st| st.trajectory.dls_deg_per_30m),
    ("SDINC", "DEG", "1-sigma hole inclination", |st| st.station.sigma_inclination_deg()),
    ("SDAZI", "DEG", "1-sigma hole azimuth", |st| st.station.sigma_azimuth_deg()),
    ("SDHOR", "M", "1-sigma horizontal ellipse semi-major axis", |st| {
        st.uncertainty.ellipse.semi_major_m
    }),
];

/// LAS header values may not contain the section separators.
fn clean(text: &str) -> String {
    text.chars().map(|c| if c == ':' || c == '~' || c.is_control() { '_' } else { c }).collect()
}

/// The file's text. Values are written with 6 decimals.
pub fn las(s: &HoleSurvey, options: &ExportOptions) -> String {
    let run = s.definitive_run();
    let mut rows = Vec::with_capacity(run.stations.len());
    for st in &run.stations {
        let r = &st.trajectory;
        if rows.last().is_some_and(|last: &[f64; 12]| r.md_m <= last[0]) {
            continue;
        }
        rows.push(CURVES.map(|curve| (curve.3)(st)));
    }
    let start = rows.first().map_or(0.0, |r| r[0]);
    let stop = rows.last().map_or(0.0, |r| r[0]);
    let mut out = String::with_capacity(160 * (rows.len() + 40));
    out.push_str("~VERSION INFORMATION\n");
    out.push_str(" VERS.                 2.0 : CWLS LOG ASCII STANDARD - VERSION 2.0\n");
    out.push_str(" WRAP.                  NO : ONE LINE PER DEPTH STEP\n");
    out.push_str("~WELL INFORMATION\n");
    let _ = writeln!(out, " STRT.M      {start:.6} : START DEPTH");
    let _ = writeln!(out, " STOP.M      {stop:.6} : STOP DEPTH");
    out.push_str(" STEP.M      0.000000 : STEP (0 = irregular station spacing)\n");
    let _ = writeln!(out, " NULL.       {NULL} : NULL VALUE");
    out.push_str(" COMP.       : COMPANY\n");
    let _ = writeln!(out, " WELL.       {} : WELL", clean(&s.hole.id));
    out.push_str(" FLD .       : FIELD\n");
    out.push_str(" LOC .       : LOCATION\n");
    out.push_str(" SRVC.       northfinder : SERVICE COMPANY\n");
    // The date only: a time's colons would read as the value/description delimiter.
    let date: String = options
        .meta
        .generated_utc
        .as_deref()
        .map(clean)
        .unwrap_or_default()
        .chars()
        .take(10)
        .collect();
    let _ = writeln!(out, " DATE.       {date} : DATE");
    out.push_str(" UWI .       : UNIQUE WELL ID\n");
    out.push_str("~CURVE INFORMATION\n");
    for (mnemonic, unit, description, _) in CURVES {
        let _ = writeln!(out, " {mnemonic:<5}.{unit:<8} : {description}");
    }
    out.push_str("~PARAMETER INFORMATION\n");
    let _ = writeln!(out, " RUN .       {} : DEFINITIVE RUN", clean(&run.id));
    let _ = writeln!(
        out,
        " VSAZ.DEG    {:.6} : VERTICAL SECTION AZIMUTH",
        s.vertical_section_azimuth_deg
    );
    let _ = writeln!(out, " TIMD.M      {:.6} : TIE-ON MEASURED DEPTH", run.tie_on.md_m);
    out.push_str(" AZRF.       TRUE NORTH : AZIMUTH REFERENCE\n");
    out.push_str("~OTHER\n");
    out.push_str(
        " Hole angles: inclination and azimuth of the down-hole direction. Minimum curvature.\n",
    );
    out.push_str("~ASCII\n");
    for row in &rows {
        for v in row {
            let _ = write!(out, " {v:>14.6}");
        }
        out.push('\n');
    }
    out
}
