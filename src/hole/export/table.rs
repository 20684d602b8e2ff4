//! The terminal station table: one line per station, every run, with its worst QC verdict.

use std::fmt::Write;

use super::ExportOptions;
use crate::hole::qc::{QcResult, worst};
use crate::hole::survey::HoleSurvey;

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
    let _ = writeln!(
        out,
        "{:>6} {:>3} {:>9} {:>7} {:>7} {:>7} {:>10} {:>10} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7}  qc",
        "run",
        "dir",
        "md_m",
        "incl°",
        "azi°",
        "dip°",
        "north_m",
        "east_m",
        "tvd_m",
        "vs_m",
        dls_unit,
        "σN_m",
        "σE_m",
        "σTVD_m",
        "σazi°"
    );
    for (run, st) in s.all_stations() {
        let r = &st.trajectory;
        let u = &st.uncertainty;
        let dls = if options.dls_per_100ft { r.dls_deg_per_100ft() } else { r.dls_deg_per_30m };
        let verdict = worst(&st.qc);
        let flagged: Vec<&str> =
            st.qc.iter().filter(|c| c.result != QcResult::Pass).map(|c| c.name.as_str()).collect();
        let azimuth = if r.azimuth_defined {
            format!("{:7.2}", r.azimuth_deg)
        } else {
            format!("{:>7}", "—")
        };
        let _ = writeln!(
            out,
            "{:>6} {:>3} {:9.2} {:7.2} {} {:7.2} {:10.3} {:10.3} {:9.3} {:9.3} {:7.2} {:7.3} {:7.3} {:7.3} {:7.2}  {}{}",
            truncate(&run.id, 6),
            run.direction.as_str(),
            r.md_m,
            r.inclination_deg,
            azimuth,
            crate::hole::angles::dip_deg(r.inclination_deg),
            r.north_m,
            r.east_m,
            r.tvd_m,
            r.vertical_section_m,
            dls,
            u.sigma_north_m,
            u.sigma_east_m,
            u.sigma_tvd_m,
            st.station.sigma_azimuth_deg(),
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
