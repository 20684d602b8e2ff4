//! The terminal station table: one line per station, every run, with its worst QC verdict.

use std::fmt::Write;

use super::{Column, ExportOptions, Row, header};
use crate::hole::angles::dip_deg;
use crate::hole::qc::{QcResult, worst};
use crate::hole::survey::HoleSurvey;

/// The table's columns, each right-aligned in its width, before the QC verdict.
const COLUMNS: [(usize, Column); 15] = [
    (6, ("run", |r| truncate(&r.run.id, 6))),
    (3, ("dir", |r| r.run.direction.as_str().to_string())),
    (9, ("md_m", |r| format!("{:.2}", r.st.trajectory.md_m))),
    (7, ("incl°", |r| format!("{:.2}", r.st.trajectory.inclination_deg))),
    (
        7,
        ("azi°", |r| {
            let t = &r.st.trajectory;
            if t.azimuth_defined { format!("{:.2}", t.azimuth_deg) } else { "—".into() }
        }),
    ),
    (7, ("dip°", |r| format!("{:.2}", dip_deg(r.st.trajectory.inclination_deg)))),
    (10, ("north_m", |r| format!("{:.3}", r.st.trajectory.north_m))),
    (10, ("east_m", |r| format!("{:.3}", r.st.trajectory.east_m))),
    (9, ("tvd_m", |r| format!("{:.3}", r.st.trajectory.tvd_m))),
    (9, ("vs_m", |r| format!("{:.3}", r.st.trajectory.vertical_section_m))),
    (7, ("{dls}", |r| format!("{:.2}", r.dls()))),
    (7, ("σN_m", |r| format!("{:.3}", r.st.uncertainty.sigma_north_m))),
    (7, ("σE_m", |r| format!("{:.3}", r.st.uncertainty.sigma_east_m))),
    (7, ("σTVD_m", |r| format!("{:.3}", r.st.uncertainty.sigma_tvd_m))),
    (7, ("σazi°", |r| format!("{:.2}", r.st.station.sigma_azimuth_deg()))),
];

/// The table as text (hole angles; azimuth from true North).
pub fn table(s: &HoleSurvey, options: &ExportOptions) -> String {
    let mut out = String::with_capacity(160 * (super::station_count(s) + 8));
    let t = &s.definitive_run().tie_on;
    let _ = writeln!(
        out,
        "hole {}: {} run(s), definitive run {}; tie-on MD {:.2} m, inclination {:.2}°, azimuth {:.2}°, N {:.2} E {:.2} TVD {:.2} m; vertical section {:.2}°",
        s.hole.id,
        s.runs.len(),
        s.definitive_run().id,
        t.md_m,
        t.inclination_deg,
        t.azimuth_deg,
        t.position.north_m,
        t.position.east_m,
        t.position.tvd_m,
        s.vertical_section_azimuth_deg
    );
    let dls_unit = if options.dls_per_100ft { "°/100ft" } else { "°/30m" };
    let heads: Vec<String> =
        COLUMNS.iter().map(|(width, c)| format!("{:>width$}", header(c, dls_unit))).collect();
    let _ = writeln!(out, "{}  qc", heads.join(" "));
    for row in Row::all(s, options) {
        let st = row.st;
        let verdict = worst(&st.qc);
        let flagged: Vec<&str> =
            st.qc.iter().filter(|c| c.result != QcResult::Pass).map(|c| c.name.as_str()).collect();
        let cells: Vec<String> =
            COLUMNS.iter().map(|(width, c)| format!("{:>width$}", (c.1)(&row))).collect();
        let _ = writeln!(
            out,
            "{}  {}{}",
            cells.join(" "),
            verdict.as_str(),
            if flagged.is_empty() { String::new() } else { format!(" ({})", flagged.join(", ")) }
        );
    }
    for c in &s.qc {
        let _ = writeln!(
            out,
            "hole qc {}: {:.3} (threshold {:.3}) {}",
            c.name,
            c.value,
            c.threshold,
            c.result.as_str()
        );
    }
    out
}

fn truncate(s: &str, n: usize) -> String {
    s.chars().take(n).collect()
}
