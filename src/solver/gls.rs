//! Generalised least squares on SO(3) for any position sequence (repeats allowed): the attitude,
//! the three biases and optionally a linear drift rate per sensor, weighted by the full
//! covariance of the dwell averages ([`super::noise_model`], plus the consider covariance of
//! [`super::systematics`]).
//!
//! The covariance Σ = L·Lᵀ (Cholesky) whitens the problem: r̃ = L⁻¹·r, J̃ = L⁻¹·J, so the
//! Newton / Gauss-Newton / Levenberg-Marquardt iteration of [`super::gauss_newton`] runs
//! unchanged on whitened residuals: N = J̃ᵀJ̃, g = J̃ᵀr̃, S = r̃ᵀr̃ = rᵀΣ⁻¹r, and the Newton
//! curvature term Σ_m (Σ⁻¹r)_m·∇²h_m. The covariance of the estimate is N⁻¹ at the solution
//! (the Cramér-Rao bound of the model), S is χ²(3n − p) with p = 6 or 9 unknowns, and a
//! false-alarm threshold is the (1 − p_fa) quantile of that χ².
//!
//! Drift model: bias_k(t) = b_k + d_k·(t − t̄), t the dwell's device mid-time and t̄ the mean
//! of the mid-times, so b_k is the bias at t̄. With a sequence symmetric in time about its
//! middle (0-1-2-3-3-2-1-0) the drift columns are orthogonal to the attitude's: linear drift
//! then costs no heading information at all.
//!
//! Observability (`docs/CONVENTIONS.md`, Singularity): the error `Singular` is kept for normal
//! matrices that are singular to rounding (the data cannot decide); a solution whose worst
//! direction is merely weak (near a horizontal tool axis pointing East-West) is returned with
//! its honest, large sigma and `weakly_observable` set.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::angles::{self, Accuracy};
use super::model::{Fit, Problem, exp_so3, predict_rows};
use super::noise_model::{Interval, NoiseModel, sensor_covariance};
use super::systematics::Systematics;
use super::whiten::Whitener;
use super::{
    Capture, Drift, Method, Noise, Solution, SolveError, SolverConfig, Threshold, closed_form,
};
use super::{gauss_newton, integrity, mirror};

/// How a survey is modelled beyond the dwell averages themselves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurveyModel {
    /// Sensor noise (white, Gauss-Markov, random walk, drift, temperature, quantisation).
    pub noise: NoiseModel,
    /// Dwell length, s, for dwells whose timing does not give one.
    pub dwell_s: f64,
    /// Estimate a linear bias rate per sensor (3 more unknowns).
    pub estimate_drift: bool,
    /// Calibration uncertainties.
    pub systematics: Systematics,
}

impl SurveyModel {
    /// The paper's model: white noise of these densities, no drift, exact calibration.
    pub fn white(gyro_density_rad_rt_s: f64, accel_density_m_s2_rt_hz: f64, dwell_s: f64) -> Self {
        Self {
            noise: NoiseModel::white(gyro_density_rad_rt_s, accel_density_m_s2_rt_hz),
            dwell_s,
            estimate_drift: false,
            systematics: Systematics::default(),
        }
    }

    /// The white model of the paper's per-average sigmas (dwell length 1 s, densities equal to
    /// the sigmas): what [`super::solve`] falls back on.
    pub fn per_average(noise: Noise) -> Self {
        Self::white(noise.gyro_sigma_rad_s, noise.accel_sigma_m_s2, 1.0)
    }

    /// True when the model needs each dwell's device time (correlated noise or drift).
    pub fn needs_times(&self) -> bool {
        self.estimate_drift || !self.noise.is_white()
    }
}

/// Rcond below which a solution is flagged `weakly_observable`: the worst direction keeps less
/// than 10⁻⁵ of the gyro's full sensitivity (the former error threshold).
pub const WEAK_RCOND: f64 = gauss_newton::MIN_RCOND;

/// Below this the scaled normal matrix is singular to rounding: no answer exists.
pub const SINGULAR_RCOND: f64 = 1e-15;

/// A capture prepared for generalised least squares.
#[derive(Debug, Clone, PartialEq)]
pub struct GlsProblem {
    /// Dwells and reference vectors (its white weights serve only the closed-form start).
    pub base: Problem,
    /// Dwell mid-times minus their mean, s.
    pub centred_mid_s: Vec<f64>,
    /// Whether drift rates are unknowns.
    pub estimate_drift: bool,
    intervals: Vec<Interval>,
    /// Covariance blocks of the gyro and of each accelerometer axis (n × n).
    noise_blocks: [DMatrix<f64>; 2],
    /// Whitening by the covariance in force.
    whitener: Whitener,
    measured_angle: Vec<bool>,
    systematics: Systematics,
    gyro_matrix: Matrix3<f64>,
    accel_matrix: Matrix3<f64>,
    scales: DVector<f64>,
}

/// A fitted state: attitude, biases (at the mean mid-time) and drift rates.
#[derive(Debug, Clone, PartialEq)]
pub struct GlsFit {
    /// Local (NWU) to body DCM.
    pub dcm: Matrix3<f64>,
    /// Biases (3) then drift rates (3, if estimated), SI.
    pub params: DVector<f64>,
    /// S = rᵀΣ⁻¹r.
    pub s: f64,
    /// Iterations used.
    pub iterations: u32,
}

impl GlsFit {
    /// The attitude part as the white solver's fit (for the prior and the report).
    pub fn as_fit(&self) -> Fit {
        Fit {
            dcm: self.dcm,
            biases: Vector3::new(self.params[0], self.params[1], self.params[2]),
            s: self.s,
            iterations: self.iterations,
        }
    }
}

fn invalid(reason: String) -> SolveError {
    SolveError::InvalidInput { reason }
}

fn not_positive() -> SolveError {
    invalid("the dwell covariance is not positive definite".into())
}

impl GlsProblem {
    /// Prepares a capture under `model`; the noise sigmas of `config` are not used.
    pub fn new(
        capture: &Capture,
        config: &SolverConfig,
        model: &SurveyModel,
    ) -> Result<Self, SolveError> {
        let noise = &model.noise;
        for (name, v) in [
            ("gyro white noise density", noise.gyro.white_density),
            ("accelerometer white noise density", noise.accel.white_density),
            ("dwell", model.dwell_s),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(invalid(format!("{name} must be finite and > 0, got {v}")));
            }
        }
        for (name, s) in [("gyro", &noise.gyro), ("accelerometer", &noise.accel)] {
            for v in [
                s.lsb,
                s.bias_instability,
                s.bias_random_walk_per_rt_s,
                s.bias_drift_per_s,
                s.bias_temp_coeff_per_c,
            ] {
                if !v.is_finite() || v < 0.0 {
                    return Err(invalid(format!("{name} noise figures must be finite and >= 0")));
                }
            }
            if s.bias_instability > 0.0
                && !(s.bias_instability_correlation_time_s.is_finite()
                    && s.bias_instability_correlation_time_s > 0.0)
            {
                return Err(invalid(format!(
                    "{name} bias instability correlation time must be > 0"
                )));
            }
        }
        let intervals = intervals_of(capture, model)?;
        let per_average = |density: f64| density / model.dwell_s.sqrt();
        let white_config = SolverConfig {
            noise: Noise {
                gyro_sigma_rad_s: per_average(noise.gyro.white_density),
                accel_sigma_m_s2: per_average(noise.accel.white_density),
            },
            ..config.clone()
        };
        let base = Problem::new(capture, &white_config)?;
        let n = base.dwells.len();
        let mean_mid = intervals.iter().map(Interval::mid_s).sum::<f64>() / n as f64;
        let centred_mid_s: Vec<f64> = intervals.iter().map(|i| i.mid_s() - mean_mid).collect();
        let estimate_drift = model.estimate_drift;
        let gyro_cov = sensor_covariance(&noise.gyro, &intervals, noise.sample_rate_hz);
        let accel_cov = sensor_covariance(&noise.accel, &intervals, noise.sample_rate_hz);
        let whitener =
            Whitener::per_sensor([&gyro_cov, &accel_cov, &accel_cov]).ok_or_else(not_positive)?;
        // Column scales (see gauss_newton): a rotation at the gyro's full sensitivity, a bias at
        // its own sensor's, a drift rate over the RMS centred time.
        let root_n = (n as f64).sqrt();
        let sg = gyro_cov.trace().sqrt() / root_n;
        let sa = accel_cov.trace().sqrt() / root_n;
        let rot = sg / (base.earth_rate_local.norm() * root_n);
        let rms_t = (centred_mid_s.iter().map(|t| t * t).sum::<f64>() / n as f64).sqrt();
        let mut scales = vec![rot, rot, rot, sg / root_n, sa / root_n, sa / root_n];
        if estimate_drift {
            if rms_t <= 0.0 {
                return Err(invalid(
                    "drift rates need dwells at different device times (all mid-times equal)"
                        .into(),
                ));
            }
            let t = rms_t * root_n;
            scales.extend([sg / t, sa / t, sa / t]);
        }
        Ok(Self {
            base,
            centred_mid_s,
            estimate_drift,
            intervals,
            noise_blocks: [gyro_cov, accel_cov],
            whitener,
            measured_angle: capture.positions.iter().map(|p| p.board_angle_rad.is_some()).collect(),
            systematics: model.systematics,
            gyro_matrix: config.calibration.gyro_matrix,
            accel_matrix: config.calibration.accel_matrix,
            scales: DVector::from_vec(scales),
        })
    }

    /// Number of unknowns: 3 angles, 3 biases, and 3 drift rates if estimated.
    pub fn n_params(&self) -> usize {
        if self.estimate_drift { 9 } else { 6 }
    }

    /// Number of scalar observations.
    pub fn n_obs(&self) -> usize {
        self.base.n_obs()
    }

    /// Degrees of freedom of S.
    pub fn dof(&self) -> u32 {
        u32::try_from(self.n_obs().saturating_sub(self.n_params())).unwrap_or(u32::MAX)
    }

    /// The dwell intervals used.
    pub fn intervals(&self) -> &[Interval] {
        &self.intervals
    }

    /// Adds the consider covariance of the calibration uncertainties at attitude `dcm` to the
    /// noise covariance and refactors (a no-op without systematics).
    pub fn set_systematics_at(&mut self, dcm: &Matrix3<f64>) -> Result<(), SolveError> {
        if self.systematics.is_zero() {
            return Ok(());
        }
        let w_b = dcm * self.base.earth_rate_local;
        let f_b = dcm * self.base.gravity_local;
        let extra = self.systematics.covariance(
            &self.base.dwells,
            &self.measured_angle,
            &self.gyro_matrix,
            &self.accel_matrix,
            &w_b,
            &f_b,
        );
        let n = self.base.dwells.len();
        let mut full = extra;
        for i in 0..n {
            for j in 0..n {
                full[(3 * i, 3 * j)] += self.noise_blocks[0][(i, j)];
                full[(3 * i + 1, 3 * j + 1)] += self.noise_blocks[1][(i, j)];
                full[(3 * i + 2, 3 * j + 2)] += self.noise_blocks[1][(i, j)];
            }
        }
        self.whitener = Whitener::dense(&full).ok_or_else(not_positive)?;
        Ok(())
    }

    /// Bias of sensor k at dwell i under `params`.
    fn bias(&self, params: &DVector<f64>, i: usize, k: usize) -> f64 {
        let drift = if self.estimate_drift { params[3 + k] * self.centred_mid_s[i] } else { 0.0 };
        params[k] + drift
    }

    /// Raw residuals measured − predicted (3n), dwell by dwell.
    pub fn residuals(&self, dcm: &Matrix3<f64>, params: &DVector<f64>) -> DVector<f64> {
        let w_b = dcm * self.base.earth_rate_local;
        let f_b = dcm * self.base.gravity_local;
        let mut r = DVector::zeros(self.n_obs());
        for (i, d) in self.base.dwells.iter().enumerate() {
            let p = predict_rows(&d.rows, &w_b, &f_b, &Vector3::zeros());
            for k in 0..3 {
                r[3 * i + k] = d.measured[k] - p[k] - self.bias(params, i, k);
            }
        }
        r
    }

    /// S = rᵀΣ⁻¹r.
    pub fn s(&self, dcm: &Matrix3<f64>, params: &DVector<f64>) -> f64 {
        let mut r = self.residuals(dcm, params);
        self.whitener.forward(r.as_mut_slice(), 1);
        r.norm_squared()
    }

    /// Whitened normal equations at (dcm, params): N = J̃ᵀJ̃, g = J̃ᵀr̃, S, and the Newton
    /// curvature Σ_m (Σ⁻¹r)_m·∇²h_m of the rotation block (see `model::normal_equations`).
    pub fn normal_equations(&self, dcm: &Matrix3<f64>, params: &DVector<f64>) -> Normal {
        let w_b = dcm * self.base.earth_rate_local;
        let f_b = dcm * self.base.gravity_local;
        let p = self.n_params();
        let width = p + 1;
        let m = self.n_obs();
        // Rows of [J | r], row-major, whitened in place.
        let mut rows = vec![0.0; m * width];
        for (i, d) in self.base.dwells.iter().enumerate() {
            let predicted = predict_rows(&d.rows, &w_b, &f_b, &Vector3::zeros());
            for k in 0..3 {
                let body = if k == 0 { &w_b } else { &f_b };
                let rot = body.cross(&d.rows[k]);
                let row = &mut rows[(3 * i + k) * width..(3 * i + k + 1) * width];
                row[..3].copy_from_slice(rot.as_slice());
                row[3 + k] = 1.0;
                if self.estimate_drift {
                    row[6 + k] = self.centred_mid_s[i];
                }
                row[p] = d.measured[k] - predicted[k] - self.bias(params, i, k);
            }
        }
        self.whitener.forward(&mut rows, width);
        let mut n = DMatrix::zeros(p, p);
        let mut g = DVector::zeros(p);
        let mut s = 0.0;
        let mut z = vec![0.0; m];
        // Whitening within a sensor keeps each row's zero pattern (rotation, that sensor's bias
        // and drift): accumulate over the non-zero columns only.
        let mut nonzero = [0usize; 9];
        for (obs, row) in rows.chunks_exact(width).enumerate() {
            let r = row[p];
            let mut count = 0;
            for (c, &v) in row[..p].iter().enumerate() {
                if v != 0.0 {
                    nonzero[count] = c;
                    count += 1;
                }
            }
            let cols = &nonzero[..count];
            for (ia, &a) in cols.iter().enumerate() {
                let ja = row[a];
                g[a] += ja * r;
                for &b in &cols[ia..] {
                    n[(a, b)] += ja * row[b];
                }
            }
            s += r * r;
            z[obs] = r;
        }
        for a in 0..p {
            for b in 0..a {
                n[(a, b)] = n[(b, a)];
            }
        }
        // z = Σ⁻¹r = L⁻ᵀ·r̃.
        self.whitener.backward_transposed(&mut z);
        // Σ z·(½(u·vᵀ + v·uᵀ) − (u·v)·I) = ½(A + Aᵀ) − c·I with A = Σ z·u·vᵀ, c = Σ z·u·v.
        let mut outer = Matrix3::zeros();
        let mut trace_part = 0.0;
        for (i, d) in self.base.dwells.iter().enumerate() {
            let zw = z[3 * i];
            outer.ger(zw, &d.rows[0], &w_b, 1.0);
            trace_part += zw * d.rows[0].dot(&w_b);
            let mut u_f = d.rows[1] * z[3 * i + 1];
            u_f.axpy(z[3 * i + 2], &d.rows[2], 1.0);
            outer.ger(1.0, &u_f, &f_b, 1.0);
            trace_part += u_f.dot(&f_b);
        }
        let curvature = 0.5 * (outer + outer.transpose()) - trace_part * Matrix3::identity();
        Normal { n, g, s, curvature }
    }
}

/// Whitened normal equations.
#[derive(Debug, Clone, PartialEq)]
pub struct Normal {
    /// J̃ᵀJ̃.
    pub n: DMatrix<f64>,
    /// J̃ᵀr̃.
    pub g: DVector<f64>,
    /// S.
    pub s: f64,
    /// Curvature of the rotation block.
    pub curvature: Matrix3<f64>,
}

/// The dwell intervals: from each dwell's timing, or for a white model without drift (where
/// only the dwell lengths matter) back to back from the nominal dwell.
fn intervals_of(capture: &Capture, model: &SurveyModel) -> Result<Vec<Interval>, SolveError> {
    capture
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| match p.timing {
            Some(t) => {
                let duration = t.duration_s.unwrap_or(model.dwell_s);
                if !t.mid_time_s.is_finite() || !duration.is_finite() || duration <= 0.0 {
                    return Err(invalid(format!(
                        "dwell {i} (index {}): timing must be finite with a duration > 0",
                        p.index
                    )));
                }
                if t.temperature_c.is_some_and(|c| !c.is_finite()) {
                    return Err(invalid(format!("dwell {i}: temperature must be finite")));
                }
                Ok(Interval::centred(t.mid_time_s, duration, t.temperature_c))
            }
            None if model.needs_times() => Err(invalid(format!(
                "dwell {i} (index {}) has no device time: drift and correlated noise need each \
                 dwell's mid-time",
                p.index
            ))),
            None => {
                let start = i as f64 * 2.0 * model.dwell_s;
                Ok(Interval { start_s: start, end_s: start + model.dwell_s, temperature_c: None })
            }
        })
        .collect()
}

/// The covariance N⁻¹ of (δ, biases, drift) and the rcond of the scaled normal matrix.
pub struct Factored {
    /// Covariance of the unknowns.
    pub inverse: DMatrix<f64>,
    /// Estimated reciprocal condition number of the scaled normal matrix.
    pub rcond: f64,
}

/// Factors N; `Singular` only when the scaled matrix is singular to rounding.
pub fn factor(problem: &GlsProblem, n: &DMatrix<f64>) -> Result<Factored, SolveError> {
    if n.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::Singular { rcond: 0.0 });
    }
    let sc = &problem.scales;
    let p = n.nrows();
    let scaled = DMatrix::from_fn(p, p, |i, j| n[(i, j)] * sc[i] * sc[j]);
    let chol = nalgebra::Cholesky::new(scaled).ok_or(SolveError::Singular { rcond: 0.0 })?;
    let inv_scaled = chol.inverse();
    let rcond = 1.0 / inv_scaled.trace();
    if rcond.is_nan() || rcond < SINGULAR_RCOND {
        return Err(SolveError::Singular { rcond: if rcond.is_finite() { rcond } else { 0.0 } });
    }
    let inverse = DMatrix::from_fn(p, p, |i, j| inv_scaled[(i, j)] * sc[i] * sc[j]);
    Ok(Factored { inverse, rcond })
}

fn step_state(
    dcm: &Matrix3<f64>,
    params: &DVector<f64>,
    dx: &DVector<f64>,
) -> (Matrix3<f64>, DVector<f64>, f64) {
    let delta = Vector3::new(dx[0], dx[1], dx[2]);
    let mut p = params.clone();
    for k in 0..p.len() {
        p[k] += dx[3 + k];
    }
    (exp_so3(&delta) * dcm, p, delta.norm())
}

/// Refines (dcm, params) to the minimum of S: Newton where its Hessian is positive definite,
/// else the Gauss-Newton step, else adaptive Levenberg-Marquardt (on whitened residuals; the
/// white solver's [`gauss_newton::refine`] halves Gauss-Newton steps instead). A near-singular N does not stop the
/// iteration: the Newton Hessian carries the second-order information that remains.
pub fn refine(
    problem: &GlsProblem,
    dcm: Matrix3<f64>,
    params: DVector<f64>,
) -> Result<GlsFit, SolveError> {
    let mut c = dcm;
    let mut x = params;
    let mut last_step = f64::INFINITY;
    let mut history = [f64::INFINITY; gauss_newton::STALL_ITERATIONS];
    let mut lm_mu = 1e-3;
    for iteration in 1..=gauss_newton::MAX_ITERATIONS {
        let ne = problem.normal_equations(&c, &x);
        if !ne.s.is_finite() {
            return Err(SolveError::Singular { rcond: 0.0 });
        }
        let gn_step = nalgebra::Cholesky::new(ne.n.clone()).map(|ch| ch.solve(&ne.g));
        let mut hessian = ne.n.clone();
        for a in 0..3 {
            for b in 0..3 {
                hessian[(a, b)] -= ne.curvature[(a, b)];
            }
        }
        let try_step = |dx: &DVector<f64>| {
            let (c_new, x_new, st) = step_state(&c, &x, dx);
            let s_new = problem.s(&c_new, &x_new);
            (s_new <= ne.s * (1.0 + 1e-12) + 1e-300).then_some((c_new, x_new, st, s_new))
        };
        let mut accepted = nalgebra::Cholesky::new(hessian.clone())
            .and_then(|ch| try_step(&ch.solve(&ne.g)))
            .map(|(c1, x1, st, s1)| (c1, x1, st, s1, true));
        if let Some(gn) = &gn_step {
            if accepted.is_none() {
                accepted = try_step(gn).map(|(c1, x1, st, s1)| (c1, x1, st, s1, false));
            }
        }
        // Levenberg-Marquardt on the Newton Hessian with a damping that adapts across
        // iterations (Marquardt: shrink after a success, grow after a failure): it follows the
        // curved, nearly flat valley of a weakly observable attitude where halved
        // Gauss-Newton steps crawl.
        let diag = DMatrix::from_diagonal(&ne.n.diagonal().map(|v| v.max(1e-300)));
        let mut tries = 0;
        while accepted.is_none() && tries < 60 {
            tries += 1;
            accepted = nalgebra::Cholesky::new(&hessian + &diag * lm_mu)
                .and_then(|ch| try_step(&ch.solve(&ne.g)))
                .map(|(c1, x1, st, s1)| (c1, x1, st, s1, false));
            if accepted.is_some() {
                lm_mu = (lm_mu / 3.0).max(1e-12);
            } else {
                lm_mu *= 4.0;
            }
        }
        let Some((c_new, x_new, step, s_new, undamped)) = accepted else {
            return Ok(GlsFit { dcm: c, params: x, s: ne.s, iterations: iteration });
        };
        c = c_new;
        x = x_new;
        last_step = step;
        if !last_step.is_finite() {
            break;
        }
        let whitened = gn_step.as_ref().map_or(f64::INFINITY, |gn| gn.dot(&ne.g));
        let negligible_decrease = undamped && ne.s - s_new < 1e-10 * s_new.min(1.0) + 1e-24;
        let slot = iteration as usize % gauss_newton::STALL_ITERATIONS;
        let stalled = history[slot] - s_new < 1e-6 * s_new.min(1.0) + 1e-24;
        history[slot] = s_new;
        if last_step < gauss_newton::STEP_TOLERANCE_RAD
            || whitened < 1e-12
            || negligible_decrease
            || stalled
        {
            return Ok(GlsFit {
                dcm: orthonormalize(&c),
                params: x,
                s: s_new,
                iterations: iteration,
            });
        }
    }
    Err(SolveError::NotConverged { iterations: gauss_newton::MAX_ITERATIONS, step_rad: last_step })
}

fn orthonormalize(c: &Matrix3<f64>) -> Matrix3<f64> {
    match c.try_inverse() {
        Some(inv) => 0.5 * (c + inv.transpose()),
        None => *c,
    }
}

fn start_params(problem: &GlsProblem, biases: &Vector3<f64>) -> DVector<f64> {
    let mut p = DVector::zeros(problem.n_params() - 3);
    for k in 0..3 {
        p[k] = biases[k];
    }
    p
}

/// Both mirror candidates: the closed-form start (plus extra starts near a horizontal tool
/// axis) refined, then the mirror image of the best refined.
pub fn fit_both(problem: &GlsProblem) -> Result<(GlsFit, GlsFit), SolveError> {
    let base = &problem.base;
    let (c0, b0) = closed_form::start(base)?;
    let mut best = refine(problem, c0, start_params(problem, &b0));
    let f_z = (c0 * base.gravity_local).z;
    if f_z.abs() < 0.3 * base.gravity_local.norm() {
        if let Ok(plane) = closed_form::plane_components(base) {
            for fraction in [0.03, 0.1, 0.25] {
                let Ok(start) = closed_form::start_with_fz(base, &plane, fraction) else {
                    continue;
                };
                if let Ok(fit) = refine(problem, start, start_params(problem, &plane.biases)) {
                    if best.as_ref().map_or(true, |b| fit.s < b.s) {
                        best = Ok(fit);
                    }
                }
            }
        }
    }
    let a = best?;
    let b = refine(problem, mirror::mirror_dcm(&a.dcm), a.params.clone())?;
    Ok((a, b))
}

/// The covariance of a fit and what it rests on.
#[derive(Debug, Clone, PartialEq)]
pub struct FitCovariance {
    /// 1-sigma of every reported angle and bias.
    pub accuracy: Accuracy,
    /// Covariance of (δ, biases[, drift]).
    pub covariance: DMatrix<f64>,
    /// Estimated reciprocal condition number of the scaled normal matrix N.
    pub rcond: f64,
    /// N is weak (rcond below [`WEAK_RCOND`]): the covariance is the inverse of the observed
    /// information (the Newton Hessian N − Σ(Σ⁻¹r)·∇²h, whose curvature term carries the
    /// second-order information left when the first-order one vanishes) where that is
    /// positive definite, else N⁻¹.
    pub weak: bool,
}

/// Covariance and sigmas at a fit: N⁻¹ (the Cramér-Rao bound) where the attitude is
/// first-order observable; near the unobservable set the observed information; `Singular` only
/// where neither is invertible (the data cannot decide).
pub fn accuracy(problem: &GlsProblem, fit: &GlsFit) -> Result<FitCovariance, SolveError> {
    let ne = problem.normal_equations(&fit.dcm, &fit.params);
    let expected = factor(problem, &ne.n);
    let (covariance, rcond, weak) = match expected {
        Ok(f) if f.rcond >= WEAK_RCOND => (f.inverse, f.rcond, false),
        other => {
            let rcond = other.as_ref().map_or(0.0, |f| f.rcond);
            let mut observed = ne.n.clone();
            for a in 0..3 {
                for b in 0..3 {
                    observed[(a, b)] -= ne.curvature[(a, b)];
                }
            }
            match (factor(problem, &observed), other) {
                (Ok(h), _) => (h.inverse, rcond, true),
                (Err(_), Ok(f)) => (f.inverse, rcond, true),
                (Err(e), Err(_)) => return Err(e),
            }
        }
    };
    let p = &covariance;
    let p_rot = nalgebra::Matrix3::from_fn(|i, j| p[(i, j)]);
    let mut acc = angles::rotation_accuracy(&fit.dcm, &p_rot);
    acc.sigma_biases = [p[(3, 3)].sqrt(), p[(4, 4)].sqrt(), p[(5, 5)].sqrt()];
    Ok(FitCovariance { accuracy: acc, covariance, rcond, weak })
}

/// Solves a capture under `model` (see [`super::solve_with`]).
pub fn solve(
    capture: &Capture,
    config: &SolverConfig,
    model: &SurveyModel,
) -> Result<Solution, SolveError> {
    if config.method != Method::GaussNewton {
        return Err(invalid("the survey model needs the Gauss-Newton method".into()));
    }
    let mut problem = GlsProblem::new(capture, config, model)?;
    // The false-alarm form of the threshold refers to the χ² of the model in force, χ²(3n − p)
    // (the white solver's χ²(9) is the product's specification for its 4-position survey).
    let threshold = match config.threshold {
        Threshold::FalseAlarm(p) if p > 0.0 && p < 1.0 => {
            integrity::quantile(f64::from(problem.dof()), 1.0 - p)?
        }
        other => integrity::threshold_value(other)?,
    };
    let (mut primary, mut mirrored) = fit_both(&problem)?;
    if !problem.systematics.is_zero() {
        // The consider covariance depends on the attitude: evaluate it at the first fit and
        // refine again from there (one pass suffices: J_c moves by the noise level only).
        problem.set_systematics_at(&primary.dcm)?;
        primary = refine(&problem, primary.dcm, primary.params.clone())?;
        mirrored = refine(&problem, mirrored.dcm, mirrored.params.clone())?;
    }
    let cov_primary = accuracy(&problem, &primary)?;
    let choice = mirror::choose(
        &config.prior,
        &primary.as_fit(),
        &cov_primary.accuracy,
        &mirrored.as_fit(),
        &cov_primary.accuracy,
    );
    let (chosen, cov, other) = if choice.first {
        (primary, cov_primary, mirrored)
    } else {
        let c = accuracy(&problem, &mirrored)?;
        (mirrored, c, primary)
    };
    let acc = cov.accuracy;
    let mut solution = super::assemble(
        &problem.base,
        Method::GaussNewton,
        threshold,
        &chosen.as_fit(),
        &acc,
        &other.as_fit(),
        choice,
    );
    let r = problem.residuals(&chosen.dcm, &chosen.params);
    for (i, res) in solution.residuals.iter_mut().enumerate() {
        res.gyro_rad_s = r[3 * i];
        res.accel_x_m_s2 = r[3 * i + 1];
        res.accel_y_m_s2 = r[3 * i + 2];
    }
    solution.dof = problem.dof();
    solution.weakly_observable = cov.weak;
    if problem.estimate_drift {
        solution.drift = Some(Drift {
            gyro_rad_s_per_s: chosen.params[3],
            accel_x_m_s2_per_s: chosen.params[4],
            accel_y_m_s2_per_s: chosen.params[5],
            sigma_gyro_rad_s_per_s: cov.covariance[(6, 6)].sqrt(),
            sigma_accel_x_m_s2_per_s: cov.covariance[(7, 7)].sqrt(),
            sigma_accel_y_m_s2_per_s: cov.covariance[(8, 8)].sqrt(),
        });
    }
    Ok(solution)
}
