//! A surveyed station as an operator reads it, shared by every human display of one (`ctl
//! survey --wait`'s summary, `ctl last`, `ctl watch`, `journal list` and `show`, `demo`): the
//! hole's inclination, azimuth and dip first, with the hole, run and depth; the tool's own
//! angles, where shown, labelled as the tool's (a driller who copies the tool's azimuth down is
//! 180° off for the usual up-hole mounting). Pure text building.

use crate::control::events::HoleAngles;
use crate::journal::Record;

/// Where a station was taken: the hole and run of the open run, the depth, the repeat flag.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Place {
    /// The hole's id (inside a run).
    pub(crate) hole_id: Option<String>,
    /// The run's id.
    pub(crate) run_id: Option<String>,
    /// Measured depth, m.
    pub(crate) depth_m: Option<f64>,
    /// An intended repeat station.
    pub(crate) repeat: bool,
}

impl Place {
    /// Where the survey of `record` was taken.
    pub(crate) fn of(record: &Record) -> Self {
        let station = record.station.as_ref();
        Self {
            hole_id: station.map(|s| s.hole_id.clone()),
            run_id: station.map(|s| s.run_id.clone()),
            depth_m: record.depth_m,
            repeat: station.is_some_and(|s| s.repeat),
        }
    }

    /// `hole H-1, run 2, depth 30 m, repeat` (the parts there are; empty for none).
    pub(crate) fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(hole) = &self.hole_id {
            parts.push(format!("hole {hole}"));
        }
        if let Some(run) = &self.run_id {
            parts.push(format!("run {run}"));
        }
        if let Some(depth_m) = self.depth_m {
            parts.push(format!("depth {depth_m} m"));
        }
        if self.repeat {
            parts.push("repeat".to_owned());
        }
        parts.join(", ")
    }
}

/// The hole angles as a small table with their 1-sigma, headed by the mounting they are for.
pub(crate) fn hole_table(hole: &HoleAngles, indent: &str) -> String {
    let undefined = hole.sigma_azimuth_deg >= 180.0;
    let mut out = format!(
        "{indent}{:<24}{:>10}{:>10}\n",
        format!("hole ({} mounting)", hole.tool_axis),
        "value",
        "1-sigma"
    );
    let azimuth_note =
        if undefined { "undefined (vertical)" } else { "down-hole, clockwise from true North" };
    for (name, value, sigma, what) in [
        ("inclination", hole.inclination_deg, hole.sigma_inclination_deg, "from vertically down"),
        ("azimuth", hole.azimuth_deg, hole.sigma_azimuth_deg, azimuth_note),
        ("dip", hole.dip_deg, hole.sigma_inclination_deg, "inclination − 90°"),
    ] {
        out.push_str(&format!("{indent}{name:<24}{value:>9.3}°{sigma:>9.3}°  {what}\n"));
    }
    out
}

/// One line for the hole angles (`ctl watch`): `hole inclination 25.003°, azimuth 40.120°,
/// dip -64.997°`.
pub(crate) fn hole_line(hole: &HoleAngles) -> String {
    format!(
        "hole inclination {:.3}°, azimuth {:.3}°, dip {:.3}°",
        hole.inclination_deg, hole.azimuth_deg, hole.dip_deg
    )
}

/// The tool's own angles on one line, labelled as the tool's.
pub(crate) fn tool_line(inclination_deg: f64, azimuth_deg: f64, toolface_deg: f64) -> String {
    format!(
        "tool axis (the sonde's +z, not the hole): inclination {inclination_deg:.3}° from up, \
         azimuth {azimuth_deg:.3}°, toolface {toolface_deg:.3}°"
    )
}

/// A record's hole angles in the event's form (`None` for an unsolved record, or one written
/// before records carried them).
pub(crate) fn hole_of(record: &Record) -> Option<HoleAngles> {
    record.hole_angles.as_ref().map(HoleAngles::of)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hole::ToolAxis;

    #[test]
    fn the_table_leads_with_the_mounting_and_names_each_angle() {
        let hole = HoleAngles {
            tool_axis: ToolAxis::UpHole,
            inclination_deg: 25.0031,
            azimuth_deg: 42.7,
            dip_deg: -64.9969,
            sigma_inclination_deg: 0.0021,
            sigma_azimuth_deg: 1.234,
        };
        let text = hole_table(&hole, "");
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].starts_with("hole (up-hole mounting)"), "{text}");
        assert!(lines[1].starts_with("inclination") && lines[1].contains("25.003°"), "{text}");
        assert!(lines[2].starts_with("azimuth") && lines[2].contains("42.700°"), "{text}");
        assert!(lines[2].contains("1.234°"), "{text}");
        assert!(lines[3].starts_with("dip") && lines[3].contains("-64.997°"), "{text}");
        let vertical = HoleAngles { sigma_azimuth_deg: 180.0, ..hole };
        assert!(hole_table(&vertical, "").contains("undefined (vertical)"));
        let place = Place {
            hole_id: Some("H-1".into()),
            run_id: Some("2".into()),
            depth_m: Some(30.0),
            repeat: true,
        };
        assert_eq!(place.describe(), "hole H-1, run 2, depth 30 m, repeat");
        assert_eq!(Place::default().describe(), "");
        assert!(
            tool_line(155.0, 222.7, 1.0).starts_with("tool axis (the sonde's +z, not the hole)")
        );
    }
}
