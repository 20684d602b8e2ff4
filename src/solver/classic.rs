//! The classic level-assumption 4-position north finder (the paper's reference [10], its Table I
//! peer), kept as a side-by-side baseline.
//!
//! Tilt from the bias-free accelerometer differences, yaw from the gyro differences alone as if
//! the tool were level: ω_x = (g_1 − g_3)/2, ω_y = (g_0 − g_2)/2, yaw = atan2(−ω_y, ω_x). The
//! neglected tilt coupling of the vertical Earth rate makes its yaw wrong by about
//! atan(tan λ·sin φ) at roll φ (3.5° at 2° roll and latitude 60.5°).

use nalgebra::{Matrix3, Matrix4, Vector3};

use super::SolveError;
use super::angles::{self, Accuracy};
use super::closed_form::{PlaneComponents, plane_components};
use super::mirror::mirror_dcm;
use super::model::{Fit, Problem, dcm_from_euler};

/// The classic attitude from the plane components (z axis up).
pub(crate) fn dcm_from_plane(g: f64, f_xy: [f64; 2], w_xy: [f64; 2]) -> Matrix3<f64> {
    let [fx, fy] = f_xy;
    let [wx, wy] = w_xy;
    let fz = (g * g - fx * fx - fy * fy).max(0.0).sqrt();
    let pitch = (-fx).atan2(fy.hypot(fz));
    let roll = fy.atan2(fz);
    let yaw = (-wy).atan2(wx);
    dcm_from_euler(roll, pitch, yaw)
}

/// Biases that minimise S for a fixed attitude (each bias enters every dwell with weight 1).
fn fit_biases(problem: &Problem, dcm: &Matrix3<f64>) -> Vector3<f64> {
    let n = problem.dwells.len() as f64;
    let mean: Vector3<f64> =
        problem.residuals(dcm, &Vector3::zeros()).map(|(_, r)| r).sum::<Vector3<f64>>() / n;
    mean
}

fn fit_at(problem: &Problem, dcm: Matrix3<f64>) -> Fit {
    let biases = fit_biases(problem, &dcm);
    let s = problem.s(&dcm, &biases);
    Fit { dcm, biases, s, iterations: 0 }
}

/// The classic attitude (z up) and its mirror image.
pub(crate) fn fit_both(problem: &Problem) -> Result<(Fit, Fit), SolveError> {
    let plane = plane_components(problem)?;
    let c = dcm_from_plane(problem.gravity_local.norm(), plane.f_xy, plane.w_xy);
    Ok((fit_at(problem, c), fit_at(problem, mirror_dcm(&c))))
}

/// Noise-propagated 1-sigma of the classic formulas (the noise part of its error only; its
/// model error at tilt is not in here, which is exactly why it is a baseline).
pub(crate) fn accuracy(problem: &Problem, fit: &Fit) -> Result<Accuracy, SolveError> {
    let plane: PlaneComponents = plane_components(problem)?;
    let g = problem.gravity_local.norm();
    let omega = problem.earth_rate_local.norm();
    let mirrored =
        (fit.dcm[(2, 2)] < 0.0) != (dcm_from_plane(g, plane.f_xy, plane.w_xy)[(2, 2)] < 0.0);
    let q0 = [plane.f_xy[0], plane.f_xy[1], plane.w_xy[0], plane.w_xy[1]];
    let cov = Matrix4::from_diagonal(&nalgebra::Vector4::from(plane.variances));
    let steps = [1e-6 * g, 1e-6 * g, 1e-6 * omega, 1e-6 * omega];
    let mut acc = angles::propagate(
        &fit.dcm,
        |i, h| {
            let mut q = q0;
            q[i] += h;
            let c = dcm_from_plane(g, [q[0], q[1]], [q[2], q[3]]);
            if mirrored { mirror_dcm(&c) } else { c }
        },
        &steps,
        &cov,
    );
    let n = problem.dwells.len() as f64;
    acc.sigma_biases =
        [problem.sigmas[0] / n.sqrt(), problem.sigmas[1] / n.sqrt(), problem.sigmas[2] / n.sqrt()];
    Ok(acc)
}
