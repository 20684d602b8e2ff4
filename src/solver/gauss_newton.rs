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
pub(crate) const MIN_RCOND: f64 = 1e-10;

/// Iteration cap; from the closed-form start 2-5 iterations are typical, tens near a horizontal
/// tool axis (a weakly determined, strongly curved minimum).
pub(crate) const MAX_ITERATIONS: u32 = 100;

/// Convergence by stall: S fell by less than 1e-6 over this many iterations.
pub(crate) const STALL_ITERATIONS: usize = 5;

/// Convergence: the rotation step is below this, rad (far below any sensor's resolution).
pub(crate) const STEP_TOLERANCE_RAD: f64 = 1e-10;

/// The inverse of the normal matrix N (unscaled), i.e. the covariance of the unknowns; an error
/// if N, scaled by its columns, has a reciprocal condition number below [`MIN_RCOND`].
fn inverse(problem: &Problem, n: &Matrix6<f64>) -> Result<Matrix6<f64>, SolveError> {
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
    Ok(Matrix6::from_fn(|i, j| inv_scaled[(i, j)] * scale[i] * scale[j]))
}

/// Refines (dcm, biases) to the weighted least-squares minimum.
///
/// Each step is the first of these that lowers S: the Newton step H·dx = JᵀW·r, with
/// H = N − Σ w·r·∇²h (N = JᵀWJ; Gauss-Newton drops the curvature term), if H is positive
/// definite; the Gauss-Newton step N·dx = JᵀW·r, halved up to ten times; a Levenberg-Marquardt
/// step (H + μN)·dx = JᵀW·r with growing μ. Plain Gauss-Newton converges only linearly, at rates near 1 where the
/// heading is weakly determined and the model strongly curved (tilts of 70° and more, a
/// horizontal tool axis). The reported covariance stays (JᵀWJ)⁻¹.
pub(crate) fn refine(
    problem: &Problem,
    dcm: Matrix3<f64>,
    biases: Vector3<f64>,
) -> Result<Fit, SolveError> {
    let mut c = dcm;
    let mut b = biases;
    let mut last_step = f64::INFINITY;
    // S after each iteration, for the stall test below.
    let mut history = [f64::INFINITY; STALL_ITERATIONS];
    for iteration in 1..=MAX_ITERATIONS {
        let ne = problem.normal_equations(&c, &b);
        let gn_step: Vector6<f64> = inverse(problem, &ne.n)? * ne.g;
        let mut hessian = ne.n;
        {
            let mut block = hessian.fixed_view_mut::<3, 3>(0, 0);
            block -= ne.curvature;
        }
        let try_step = |dx: &Vector6<f64>| {
            let delta = Vector3::new(dx[0], dx[1], dx[2]);
            let c_new = exp_so3(&delta) * c;
            let b_new = b + Vector3::new(dx[3], dx[4], dx[5]);
            let s_new = problem.s(&c_new, &b_new);
            // Accept any step that does not raise S beyond rounding.
            (s_new <= ne.s * (1.0 + 1e-12) + 1e-300).then_some((c_new, b_new, delta.norm(), s_new))
        };
        // 1. The Newton step, if its Hessian is positive definite.
        let mut accepted = nalgebra::Cholesky::new(hessian)
            .and_then(|ch| try_step(&ch.solve(&ne.g)))
            .map(|(c1, b1, st, s1)| (c1, b1, st, s1, true));
        // 2. The Gauss-Newton step, halved until S decreases.
        let mut scale = 1.0;
        while accepted.is_none() && scale > 1e-3 {
            accepted = try_step(&(gn_step * scale)).map(|(c1, b1, st, s1)| (c1, b1, st, s1, false));
            scale *= 0.5;
        }
        // 3. Levenberg-Marquardt damping of the Newton Hessian.
        let mut mu = 1e-3;
        while accepted.is_none() && mu < 1e12 {
            accepted = nalgebra::Cholesky::new(hessian + ne.n * mu)
                .and_then(|ch| try_step(&ch.solve(&ne.g)))
                .map(|(c1, b1, st, s1)| (c1, b1, st, s1, false));
            mu *= 10.0;
        }
        let Some((c_new, b_new, step, s_new, undamped)) = accepted else {
            // No step lowers S: we are at the minimum to rounding.
            return Ok(Fit { dcm: orthonormalize(&c), biases: b, s: ne.s, iterations: iteration });
        };
        c = c_new;
        b = b_new;
        last_step = step;
        if !last_step.is_finite() {
            break;
        }
        // Converged: a negligible rotation step; or a Gauss-Newton step whose whitened size (in
        // units of its own sigma) is below 1e-6; or an undamped Newton step that lowered S by
        // less than 1e-10 (relative to S when S < 1, so that noise-free data, S → 0, iterate
        // to rounding), i.e. moved the estimate by about 1e-5 of its sigma: far inside the
        // noise.
        let whitened = gn_step.dot(&ne.g);
        let negligible_decrease = undamped && ne.s - s_new < 1e-10 * s_new.min(1.0) + 1e-24;
        // At a degenerate minimum (a horizontal tool axis near East-West, where the two mirror
        // candidates merge) Newton converges only linearly along the flat direction: stop when
        // S has fallen by less than 1e-6 (relative when S < 1) over the last STALL_ITERATIONS
        // iterations (the estimate is then within ~1e-3 of its sigma of the minimum). The flat
        // direction is exactly the one with the huge reported sigma.
        let slot = iteration as usize % STALL_ITERATIONS;
        let stalled = history[slot] - s_new < 1e-6 * s_new.min(1.0) + 1e-24;
        history[slot] = s_new;
        if last_step < STEP_TOLERANCE_RAD || whitened < 1e-12 || negligible_decrease || stalled {
            return Ok(Fit { dcm: orthonormalize(&c), biases: b, s: s_new, iterations: iteration });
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
pub(crate) fn fit_both(problem: &Problem) -> Result<(Fit, Fit), SolveError> {
    let (c0, b0) = closed_form::start(problem)?;
    let mut best = refine(problem, c0, b0);
    // Near a horizontal tool axis f_z is only second-order observable, so the closed form's f_z
    // (and with it ω_z) can be far off and the minimum is weakly determined: also start from a
    // few tilts off horizontal and keep the lowest S.
    let f_z = (c0 * problem.gravity_local).z;
    if f_z.abs() < 0.3 * problem.gravity_local.norm() {
        if let Ok(plane) = closed_form::plane_components(problem) {
            for fraction in [0.03, 0.1, 0.25] {
                let Ok(start) = closed_form::start_with_fz(problem, &plane, fraction) else {
                    continue;
                };
                if let Ok(fit) = refine(problem, start, plane.biases) {
                    if best.as_ref().map_or(true, |b| fit.s < b.s) {
                        best = Ok(fit);
                    }
                }
            }
        }
    }
    let a = best?;
    let b = refine(problem, mirror::mirror_dcm(&a.dcm), a.biases)?;
    Ok((a, b))
}

/// Covariance (JᵀWJ)⁻¹ of (δ, biases) at a fit.
pub(crate) fn covariance(problem: &Problem, fit: &Fit) -> Result<Matrix6<f64>, SolveError> {
    let n = problem.normal_equations(&fit.dcm, &fit.biases).n;
    inverse(problem, &n)
}

/// 1-sigma of every reported angle and bias at a fit, from (JᵀWJ)⁻¹.
pub(crate) fn accuracy(problem: &Problem, fit: &Fit) -> Result<Accuracy, SolveError> {
    let p = covariance(problem, fit)?;
    let p_rot = p.fixed_view::<3, 3>(0, 0).into_owned();
    let mut acc = angles::rotation_accuracy(&fit.dcm, &p_rot);
    acc.sigma_biases = [p[(3, 3)].sqrt(), p[(4, 4)].sqrt(), p[(5, 5)].sqrt()];
    Ok(acc)
}
