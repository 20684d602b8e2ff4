//! The CSV station listing: one row per station of every run, every computed column, values
//! in Rust's shortest round-trip format (so a reader gets back exactly the computed numbers).

use std::fmt::Write;

use super::ExportOptions;
use crate::hole::qc::worst;
use crate::hole::survey::HoleSurvey;

/// The header of the listing.
pub(crate) const HEADER: &str = "hole_id,run_id,direction,md_m,inclination_deg,azimuth_deg,azimuth_defined,grid_azimuth_deg,dip_deg,toolface_deg,north_m,east_m,tvd_m,vertical_section_m,closure_distance_m,closure_direction_deg,dogleg_deg,dls_deg_per_30m,sigma_inclination_deg,sigma_azimuth_deg,sigma_north_m,sigma_east_m,sigma_tvd_m,ellipse_semi_major_m,ellipse_semi_minor_m,ellipse_major_azimuth_deg,qc";

/// Quotes a text field when it needs it (RFC 4180).
pub(crate) fn field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

fn optional(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// The listing as CSV text (a `dls_deg_per_100ft` column is appended on request).
pub fn station_listing(s: &HoleSurvey, options: &ExportOptions) -> String {
    let mut out = String::with_capacity(400 * (super::station_count(s) + 1));
    out.push_str(HEADER);
    out.push_str(if options.dls_per_100ft { ",dls_deg_per_100ft\n" } else { "\n" });
    let hole = field(&s.hole.id);
    for (run, st) in s.all_stations() {
        let r = &st.trajectory;
        let u = &st.uncertainty;
        let _ = write!(
            out,
            "{hole},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            field(&run.id),
            run.direction,
            r.md_m,
            r.inclination_deg,
            r.azimuth_deg,
            r.azimuth_defined,
            optional(r.grid_azimuth_deg),
            crate::hole::angles::dip_deg(r.inclination_deg),
            optional(r.toolface_deg),
            r.north_m,
            r.east_m,
            r.tvd_m,
            r.vertical_section_m,
            r.closure_distance_m,
            r.closure_direction_deg,
            r.dogleg_deg,
            r.dls_deg_per_30m,
            st.station.sigma_inclination_deg(),
            st.station.sigma_azimuth_deg(),
            u.sigma_north_m,
            u.sigma_east_m,
            u.sigma_tvd_m,
            u.ellipse.semi_major_m,
            u.ellipse.semi_minor_m,
            u.ellipse.major_azimuth_deg,
            worst(&st.qc).as_str()
        );
        if options.dls_per_100ft {
            let _ = write!(out, ",{}", r.dls_deg_per_100ft());
        }
        out.push('\n');
    }
    out
}
