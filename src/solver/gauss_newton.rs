//! Weighted Gauss-Newton on SO(3) × R³: the attitude (small left rotation update) and the gyro,
//! accel x and accel y biases, with a near-singularity check of the normal matrix.
//!
//! Iterating on a rotation instead of Euler angles has no gimbal lock (pitch ±90° is an ordinary
//! point). The singularity test is the role of the paper's t1. The normal matrix is scaled so
//! that a unit of each unknown carries unit information when its sensor sees it with full
//! sensitivity: a rotation by the gyro (n·Ω²/σ_ω²), a bias by its own sensor (n/σ²). The
//! smallest eigenvalue λ_min of the scaled matrix is then the fraction of the gyro's full
//! sensitivity left in the worst-determined direction, a property of the geometry, not of the
//! noise level. It is estimated as 1/trace(N_s⁻¹), within a factor 6 of λ_min. (Scaling to unit
//! diagonal instead would hide exactly the failure to detect: a whole column going to zero, as
//! at a horizontal tool axis pointing East-West where ω_z = f_z = 0.)

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::SolveError;
use super::angles::{self, Accuracy};
use super::closed_form;
use super::mirror;
use super::model::{Fit, Problem, exp_so3};

/// Below this estimated smallest eigenvalue of the scaled normal matrix the attitude is declared
/// unobservable: the worst direction keeps less than 10⁻⁵ of the gyro's full sensitivity (in
/// amplitude), so its 1-sigma would exceed 10⁵ times the gyro's best (some 10⁴ rad with the
/// paper's sensors): a number, but not an answer.
pub const MIN_RCOND: f64 = 1e-10;

/// Iteration cap; from the closed-form start Gauss-Newton needs 2-5 iterations.
pub const MAX_ITERATIONS: u32 = 50;

/// Convergence: the rotation step is below this, rad (far below any sensor's resolution).
pub const STEP_TOLERANCE_RAD: f64 = 1e-10;

/// Result of factoring a scaled normal matrix.
struct Factored {
    /// Inverse of N (unscaled), i.e. the covariance of the unknowns.
    inverse: Matrix6<f64>,
    /// Estimated reciprocal condition number of the scaled matrix.
    rcond: f64,
}

fn factor(problem: &Problem, n: &Matrix6<f64>) -> Result<Factored, SolveError> {
    if n.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::Singular { rcond: 0.0 });
    }
    let scale = problem.column_scales();
    let scaled = Matrix6::from_fn(|i, j| n[(i, j)] * scale[i] * scale[j]);
    let chol = nalgebra::Cholesky::new(scaled).ok_or(SolveError::Singular { rcond: 0.0 })?;
    let inv_scaled = chol.inverse();
    let rcond = 1.0 / inv_scaled.trace();
    if rcond.is_nan() || rcond < MIN_RCOND {
        return Err(SolveError::Singular { rcond: if rcond.is_finite() { rcond } else { 0.0 } });
    }
    let inverse = Matrix6::from_fn(|i, j| inv_scaled[(i, j)] * scale[i] * scale[j]);
    Ok(Factored { inverse, rcond })
}

/// Refines (dcm, biases) to the weighted least-squares minimum.
pub fn refine(
    problem: &Problem,
    dcm: Matrix3<f64>,
    biases: Vector3<f64>,
) -> Result<Fit, SolveError> {
    let mut c = dcm;
    let mut b = biases;
    let mut last_step = f64::INFINITY;
    for iteration in 1..=MAX_ITERATIONS {
        let (n, g, _) = problem.normal_equations(&c, &b);
        let f = factor(problem, &n)?;
        let dx: Vector6<f64> = f.inverse * g;
        let delta = Vector3::new(dx[0], dx[1], dx[2]);
        c = exp_so3(&delta) * c;
        b += Vector3::new(dx[3], dx[4], dx[5]);
        last_step = delta.norm();
        if !last_step.is_finite() {
            break;
        }
        if last_step < STEP_TOLERANCE_RAD {
            // Biases are linear: after a negligible rotation step they are at their optimum too.
            let s = problem.s(&c, &b);
            return Ok(Fit { dcm: orthonormalize(&c), biases: b, s, iterations: iteration });
        }
    }
    Err(SolveError::NotConverged { iterations: MAX_ITERATIONS, step_rad: last_step })
}

/// Removes the rounding drift of repeated products (keeps C a rotation to machine precision).
fn orthonormalize(c: &Matrix3<f64>) -> Matrix3<f64> {
    // One Newton step of the polar decomposition: C ← (C + C⁻ᵀ)/2; C is already orthonormal to
    // ~1e-15 so a single step is exact to rounding.
    match c.try_inverse() {
        Some(inv) => 0.5 * (c + inv.transpose()),
        None => *c,
    }
}

/// Both mirror candidates, each refined by Gauss-Newton: first the closed-form f_z ≥ 0 one, then
/// the mirror image of its solution.
pub fn fit_both(problem: &Problem) -> Result<(Fit, Fit), SolveError> {
    let (c0, b0) = closed_form::start(problem)?;
    let a = refine(problem, c0, b0)?;
    let b = refine(problem, mirror::mirror_dcm(&a.dcm), a.biases)?;
    Ok((a, b))
}

/// Covariance (JᵀWJ)⁻¹ of (δ, biases) at a fit.
pub fn covariance(problem: &Problem, fit: &Fit) -> Result<Matrix6<f64>, SolveError> {
    let (n, _, _) = problem.normal_equations(&fit.dcm, &fit.biases);
    Ok(factor(problem, &n)?.inverse)
}

/// Estimated reciprocal condition number of the scaled normal matrix at a fit (diagnostics).
pub fn rcond(problem: &Problem, fit: &Fit) -> f64 {
    let (n, _, _) = problem.normal_equations(&fit.dcm, &fit.biases);
    factor(problem, &n).map(|f| f.rcond).unwrap_or(0.0)
}

/// 1-sigma of every reported angle and bias at a fit, from (JᵀWJ)⁻¹.
pub fn accuracy(problem: &Problem, fit: &Fit) -> Result<Accuracy, SolveError> {
    let p = covariance(problem, fit)?;
    let p_rot = p.fixed_view::<3, 3>(0, 0).into_owned();
    let mut acc = angles::rotation_accuracy(&fit.dcm, &p_rot);
    acc.sigma_biases = [p[(3, 3)].sqrt(), p[(4, 4)].sqrt(), p[(5, 5)].sqrt()];
    Ok(acc)
}
