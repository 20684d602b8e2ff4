//! Closed-form start: bias-free body-frame f_x, f_y, ω_x, ω_y from the dwells, then the two
//! mirror-related attitudes by TRIAD.
//!
//! With the nominal 0/90/180/270° positions this is exactly the opposite-index differences
//! (f_x = (a_x0 − a_x2)/2, ω_y = (g_0 − g_2)/2, …); for any other set of board angles it is the
//! linear least squares of the same model with the biases as unknowns, which reduces to those
//! differences in the nominal case. The unmeasured z components follow from |f| = g, |ω| = Ω and
//! f·ω = gΩ·sin λ up to the mirror sign.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

use super::SolveError;
use super::model::Problem;

/// Bias-free horizontal (board-plane) components and the biases, from linear least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PlaneComponents {
    /// Body-frame specific force x, y, m/s².
    pub(crate) f_xy: [f64; 2],
    /// Body-frame Earth rate x, y, rad/s.
    pub(crate) w_xy: [f64; 2],
    /// Gyro, accel x, accel y biases.
    pub(crate) biases: Vector3<f64>,
    /// Variances of f_x, f_y (m²/s⁴) and ω_x, ω_y (rad²/s²) from the least squares.
    pub(crate) variances: [f64; 4],
}

/// Solves for f_x, f_y, ω_x, ω_y and the biases, ignoring any z coupling of the sensing rows
/// (zero with the default calibration; Gauss-Newton accounts for it afterwards).
pub(crate) fn plane_components(problem: &Problem) -> Result<PlaneComponents, SolveError> {
    // Gyro: g_k = u_x ω_x + u_y ω_y + b.
    let mut ng = Matrix3::zeros();
    let mut rg = Vector3::zeros();
    // Accel: a_xk = u_x f_x + u_y f_y + b_x, a_yk likewise with b_y.
    let mut na = Matrix4::zeros();
    let mut ra = Vector4::zeros();
    for d in &problem.dwells {
        let jg = Vector3::new(d.rows[0].x, d.rows[0].y, 1.0);
        ng.ger(1.0, &jg, &jg, 1.0);
        rg.axpy(d.measured[0], &jg, 1.0);
        for k in 1..3 {
            let mut ja = Vector4::new(d.rows[k].x, d.rows[k].y, 0.0, 0.0);
            ja[1 + k] = 1.0;
            na.ger(1.0, &ja, &ja, 1.0);
            ra.axpy(d.measured[k], &ja, 1.0);
        }
    }
    let singular = || SolveError::Singular { rcond: 0.0 };
    let ng_inv =
        ng.try_inverse().filter(|m| m.iter().all(|v| v.is_finite())).ok_or_else(singular)?;
    let na_inv =
        na.try_inverse().filter(|m| m.iter().all(|v| v.is_finite())).ok_or_else(singular)?;
    // Guard against near-singular designs (e.g. only two opposite positions).
    if ng_inv.diagonal().max() > 1e6 || na_inv.diagonal().max() > 1e6 {
        return Err(SolveError::Singular {
            rcond: 1.0 / ng_inv.diagonal().max().max(na_inv.diagonal().max()),
        });
    }
    let xg = ng_inv * rg;
    let xa = na_inv * ra;
    let sg2 = problem.sigmas[0].powi(2);
    let sa2 = problem.sigmas[1].powi(2);
    Ok(PlaneComponents {
        f_xy: [xa[0], xa[1]],
        w_xy: [xg[0], xg[1]],
        biases: Vector3::new(xg[2], xa[2], xa[3]),
        variances: [
            na_inv[(0, 0)] * sa2,
            na_inv[(1, 1)] * sa2,
            ng_inv[(0, 0)] * sg2,
            ng_inv[(1, 1)] * sg2,
        ],
    })
}

/// Completes the body vectors from their plane components: the candidate with f_z ≥ 0.
///
/// f_z = √(g² − f_x² − f_y²); ω_z from f·ω = gΩ sin λ where f_z is well away from zero, else from
/// |ω| = Ω with the sign that best satisfies the dot product.
pub(crate) fn complete_vectors(
    problem: &Problem,
    plane: &PlaneComponents,
) -> (Vector3<f64>, Vector3<f64>) {
    let g = problem.gravity_local.norm();
    let omega = problem.earth_rate_local.norm();
    let dot_target = problem.gravity_local.dot(&problem.earth_rate_local);
    let [fx, fy] = plane.f_xy;
    let [wx, wy] = plane.w_xy;
    // Floors keep the start off the unobservable set f_z = ω_z = 0 when noise pushes |f_xy| past
    // g or |ω_xy| past Ω near a horizontal tool axis: the start need not be exact (the iteration
    // corrects it), but it must not sit where the normal matrix is singular.
    let fz = (g * g - fx * fx - fy * fy).max(0.0).sqrt().max(1e-3 * g);
    let dot_rest = dot_target - fx * wx - fy * wy;
    let wz = if fz > 0.3 * g {
        dot_rest / fz
    } else {
        let m = (omega * omega - wx * wx - wy * wy).max(0.0).sqrt().max(0.05 * omega);
        if (fz * m - dot_rest).abs() <= (-fz * m - dot_rest).abs() { m } else { -m }
    };
    (Vector3::new(fx, fy, fz), Vector3::new(wx, wy, wz))
}

/// TRIAD: the rotation C with C·f_L ∥ f_B exactly and C·ω_L in the plane of (f_B, ω_B).
pub(crate) fn triad(
    f_body: &Vector3<f64>,
    w_body: &Vector3<f64>,
    f_local: &Vector3<f64>,
    w_local: &Vector3<f64>,
) -> Result<Matrix3<f64>, SolveError> {
    let frame = |a: &Vector3<f64>, b: &Vector3<f64>| -> Option<Matrix3<f64>> {
        let t1 = a.try_normalize(1e-300)?;
        let t2 = a.cross(b).try_normalize(1e-300)?;
        let t3 = t1.cross(&t2);
        let m = Matrix3::from_columns(&[t1, t2, t3]);
        m.iter().all(|v| v.is_finite()).then_some(m)
    };
    let singular = || SolveError::Singular { rcond: 0.0 };
    let b = frame(f_body, w_body).ok_or_else(singular)?;
    let l = frame(f_local, w_local).ok_or_else(singular)?;
    Ok(b * l.transpose())
}

/// The closed-form start: the f_z ≥ 0 candidate attitude and the biases.
pub(crate) fn start(problem: &Problem) -> Result<(Matrix3<f64>, Vector3<f64>), SolveError> {
    let plane = plane_components(problem)?;
    let (f_b, w_b) = complete_vectors(problem, &plane);
    let c = triad(&f_b, &w_b, &problem.gravity_local, &problem.earth_rate_local)?;
    Ok((c, plane.biases))
}

/// A start with f_z = `fraction`·g (f_x, f_y rescaled onto the sphere |f| = g) and ω_z from the
/// dot product f·ω = gΩ sin λ: the extra starts used near a horizontal tool axis.
pub(crate) fn start_with_fz(
    problem: &Problem,
    plane: &PlaneComponents,
    fraction: f64,
) -> Result<Matrix3<f64>, SolveError> {
    let g = problem.gravity_local.norm();
    let omega = problem.earth_rate_local.norm();
    let [fx, fy] = plane.f_xy;
    let [wx, wy] = plane.w_xy;
    let fz = fraction * g;
    let scale = (g * g - fz * fz).sqrt() / fx.hypot(fy).max(1e-300);
    let (fx, fy) = (fx * scale, fy * scale);
    let dot_target = problem.gravity_local.dot(&problem.earth_rate_local);
    let wz = ((dot_target - fx * wx - fy * wy) / fz).clamp(-omega, omega);
    triad(
        &Vector3::new(fx, fy, fz),
        &Vector3::new(wx, wy, wz),
        &problem.gravity_local,
        &problem.earth_rate_local,
    )
}
