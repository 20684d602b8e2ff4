//! The direction of a surveyed hole at a depth between two stations, on the minimum-curvature
//! arc that joins them (spherical interpolation of the two unit tangents), with the angle
//! covariance interpolated linearly: what an in-run is compared at an out-run's depths with.

use super::angles::{ned_direction, wrap_360};
use super::qc::Survey;

/// A station of a computed run as interpolation needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Node {
    /// Measured depth, m.
    pub(crate) md_m: f64,
    /// Hole inclination, degrees.
    pub(crate) inclination_deg: f64,
    /// Azimuth as used by the trajectory (carried where undefined), degrees.
    pub(crate) azimuth_deg: f64,
    /// Whether the station had its own azimuth.
    pub(crate) azimuth_defined: bool,
    /// Covariance of (inclination, azimuth), deg².
    pub(crate) covariance_deg2: [[f64; 2]; 2],
}

/// The survey at `md_m` interpolated between the nodes (sorted by depth) that bracket it;
/// `None` outside their depth range. The azimuth is defined when both ends' are, or when
/// the interpolated direction is not vertical and one end's is.
pub(crate) fn at_depth(nodes: &[Node], md_m: f64) -> Option<Survey> {
    let first = nodes.first()?;
    let last = nodes.last()?;
    if !(first.md_m..=last.md_m).contains(&md_m) {
        return None;
    }
    let upper = nodes.partition_point(|n| n.md_m <= md_m).max(1) - 1;
    let a = &nodes[upper];
    let Some(b) = nodes.get(upper + 1).filter(|b| b.md_m > a.md_m) else {
        return Some(survey_of(a));
    };
    let f = (md_m - a.md_m) / (b.md_m - a.md_m);
    let ta = ned_direction(a.inclination_deg.to_radians(), a.azimuth_deg.to_radians());
    let tb = ned_direction(b.inclination_deg.to_radians(), b.azimuth_deg.to_radians());
    let dot = (ta[0] * tb[0] + ta[1] * tb[1] + ta[2] * tb[2]).clamp(-1.0, 1.0);
    let angle = dot.acos();
    let (wa, wb) = if angle < 1e-9 {
        (1.0 - f, f)
    } else {
        (((1.0 - f) * angle).sin() / angle.sin(), (f * angle).sin() / angle.sin())
    };
    let t = [0, 1, 2].map(|k| wa * ta[k] + wb * tb[k]);
    let horizontal = t[0].hypot(t[1]);
    let inclination_deg = horizontal.atan2(t[2]).to_degrees();
    let azimuth_deg = wrap_360(t[1].atan2(t[0]).to_degrees());
    let defined = (a.azimuth_defined && b.azimuth_defined)
        || ((a.azimuth_defined || b.azimuth_defined) && horizontal > 1e-9);
    let mix =
        |r: usize, c: usize| (1.0 - f) * a.covariance_deg2[r][c] + f * b.covariance_deg2[r][c];
    Some(Survey {
        inclination_deg,
        azimuth_deg: defined.then_some(azimuth_deg),
        covariance_deg2: [[mix(0, 0), mix(0, 1)], [mix(1, 0), mix(1, 1)]],
    })
}

fn survey_of(n: &Node) -> Survey {
    Survey {
        inclination_deg: n.inclination_deg,
        azimuth_deg: n.azimuth_defined.then_some(n.azimuth_deg),
        covariance_deg2: n.covariance_deg2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(md_m: f64, inclination_deg: f64, azimuth_deg: f64) -> Node {
        Node {
            md_m,
            inclination_deg,
            azimuth_deg,
            azimuth_defined: true,
            covariance_deg2: [[0.01, 0.0], [0.0, 1.0]],
        }
    }

    /// On an arc of constant azimuth the inclination changes linearly with depth (constant
    /// curvature in a vertical plane), and across North the azimuth interpolates the short
    /// way round.
    #[test]
    fn interpolates_along_the_arc() {
        let nodes = [node(0.0, 10.0, 40.0), node(30.0, 16.0, 40.0)];
        let s = at_depth(&nodes, 10.0).unwrap();
        assert!(
            (s.inclination_deg - 12.0).abs() < 1e-9 && (s.azimuth_deg.unwrap() - 40.0).abs() < 1e-9
        );
        let across = [node(0.0, 90.0, 358.0), node(30.0, 90.0, 4.0)];
        let s = at_depth(&across, 15.0).unwrap();
        assert!((s.azimuth_deg.unwrap() - 1.0).abs() < 1e-9, "{s:?}");
        assert!(at_depth(&across, 31.0).is_none() && at_depth(&across, -1.0).is_none());
        assert_eq!(at_depth(&across, 30.0).unwrap().azimuth_deg, Some(4.0));
        assert!((at_depth(&across, 15.0).unwrap().covariance_deg2[1][1] - 1.0).abs() < 1e-12);
    }
}
