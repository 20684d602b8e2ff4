//! The mirror ambiguity: the second candidate attitude and the prior that chooses between them.
//!
//! The data fix f_x, f_y, ω_x, ω_y of the body vectors but not the sign of the unmeasured body-z
//! components: (f_z, ω_z) → (−f_z, −ω_z) fits every observation equally. The proper rotation
//! doing that is C' = diag(1, 1, −1)·C·diag(1, −1, 1): it negates body z of both reference
//! vectors and, because diag(1,1,−1) alone would be a reflection, also the local axis
//! f_L × ω_L (West). For the tool axis it maps (inclination I, azimuth A) to (180° − I, 180° − A).

use nalgebra::Matrix3;

use super::angles::{Accuracy, angle_diff_deg, rotation_angle_deg, tool_angles};
use super::model::Fit;
use super::{Prior, ZAxis};

/// A prior decides only if the two candidates differ by more than this in the quantity it
/// judges (inclination from horizontal for the z-axis prior, azimuth distance, rotation angle),
/// and by more than 3 sigma of that quantity.
pub(crate) const DECISIVE_MARGIN_DEG: f64 = 5.0;

/// The mirror image of an attitude.
pub(crate) fn mirror_dcm(c: &Matrix3<f64>) -> Matrix3<f64> {
    let mut m = *c;
    // diag(1,1,−1)·C negates row 2; ·diag(1,−1,1) negates column 1.
    for j in 0..3 {
        m[(2, j)] = -m[(2, j)];
    }
    for i in 0..3 {
        m[(i, 1)] = -m[(i, 1)];
    }
    m
}

/// Outcome of applying the prior.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Choice {
    /// The first candidate was chosen.
    pub(crate) first: bool,
    /// The prior clearly separates the candidates.
    pub(crate) decisive: bool,
}

/// Chooses between candidates `a` and `b` by `prior`.
pub(crate) fn choose(
    prior: &Prior,
    a: &Fit,
    acc_a: &Accuracy,
    b: &Fit,
    acc_b: &Accuracy,
) -> Choice {
    match *prior {
        Prior::ZAxis(dir) => {
            // Body z's Up component is C[2][2] (third row: body z in local coordinates).
            let sign = match dir {
                ZAxis::Up => 1.0,
                ZAxis::Down => -1.0,
            };
            let first = sign * a.dcm[(2, 2)] >= sign * b.dcm[(2, 2)];
            let (chosen, acc) = if first { (a, acc_a) } else { (b, acc_b) };
            let from_horizontal = (tool_angles(&chosen.dcm).inclination_deg - 90.0).abs();
            let decisive =
                from_horizontal > DECISIVE_MARGIN_DEG && from_horizontal > 3.0 * acc.sigma.tilt_deg;
            Choice { first, decisive }
        }
        Prior::Azimuth { azimuth_rad } => {
            let expected = azimuth_rad.to_degrees();
            let da = angle_diff_deg(tool_angles(&a.dcm).azimuth_deg, expected).abs();
            let db = angle_diff_deg(tool_angles(&b.dcm).azimuth_deg, expected).abs();
            let first = da <= db;
            let sigma = acc_a.sigma.azimuth_deg.max(acc_b.sigma.azimuth_deg);
            let gap = (da - db).abs();
            Choice { first, decisive: gap > DECISIVE_MARGIN_DEG && gap > 3.0 * sigma }
        }
        Prior::Attitude { dcm_local_to_body } => {
            let da = rotation_angle_deg(&a.dcm, &dcm_local_to_body);
            let db = rotation_angle_deg(&b.dcm, &dcm_local_to_body);
            let first = da <= db;
            let sigma = acc_a
                .sigma
                .heading_deg
                .max(acc_a.sigma.tilt_deg)
                .max(acc_b.sigma.heading_deg)
                .max(acc_b.sigma.tilt_deg);
            let gap = (da - db).abs();
            Choice { first, decisive: gap > DECISIVE_MARGIN_DEG && gap > 3.0 * sigma }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::model::{dcm_from_euler, earth_rate_local};
    use nalgebra::Vector3;

    #[test]
    fn mirror_negates_body_z_of_both_reference_vectors_and_is_proper() {
        let c = dcm_from_euler(0.3, -0.7, 1.9);
        let m = mirror_dcm(&c);
        assert!((m.determinant() - 1.0).abs() < 1e-14);
        assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-14);
        let w = earth_rate_local(0.8);
        let f = Vector3::new(0.0, 0.0, 9.8);
        let flip = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!((m * w - flip * (c * w)).abs().max() < 1e-18);
        assert!((m * f - flip * (c * f)).abs().max() < 1e-14);
    }

    #[test]
    fn mirror_maps_inclination_and_azimuth_as_the_reference_says() {
        let c = dcm_from_euler(0.2, 0.5, -2.2);
        let a = tool_angles(&c);
        let b = tool_angles(&mirror_dcm(&c));
        assert!((b.inclination_deg - (180.0 - a.inclination_deg)).abs() < 1e-9);
        assert!(angle_diff_deg(b.azimuth_deg, 180.0 - a.azimuth_deg).abs() < 1e-9);
    }
}
