//! Forward model: what each dwell's gyro and accelerometers read for a given attitude and biases,
//! and its Jacobian with respect to a small rotation and the three biases.
//!
//! Per dwell k with board angle θ_k (v_board = Rz(−θ_k)·v_body, passive Rz) the board reads
//!   gyro    = e_yᵀ·M_ω·Rz(−θ_k)·C·ω_L + b_ω
//!   accel x = e_xᵀ·M_a·Rz(−θ_k)·C·f_L + b_x
//!   accel y = e_yᵀ·M_a·Rz(−θ_k)·C·f_L + b_y
//! with C = C_LB, ω_L = Ω(cos λ, 0, sin λ) and f_L = (0, 0, g) in NWU. Each reading is a
//! body-frame row u (a "sensing row") dotted with the body vector, plus a bias. The rotation is
//! perturbed on the left, C(δ) = Exp(δ)·C ≈ (I + [δ×])·C, so d(u·C·v_L)/dδ = (C·v_L × u)ᵀ.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::{Calibration, Capture, MotorDirection, SolveError, SolverConfig};
use crate::units::EARTH_RATE_RAD_S;

/// Largest |latitude| accepted: at the poles Earth rate is parallel to gravity and heading is
/// unobservable.
pub(crate) const MAX_LATITUDE_DEG: f64 = 89.0;

/// One dwell prepared for the model: body-frame sensing rows and the measured averages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Dwell {
    /// Index position number.
    pub(crate) index: u8,
    /// Board angle used, rad.
    pub(crate) board_angle_rad: f64,
    /// Body-frame sensing rows of gyro, accel x, accel y.
    pub(crate) rows: [Vector3<f64>; 3],
    /// Measured gyro (rad/s), accel x, accel y (m/s²).
    pub(crate) measured: Vector3<f64>,
}

/// A capture prepared for fitting: dwells, reference vectors and weights.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Problem {
    /// The dwells, in input order.
    pub(crate) dwells: Vec<Dwell>,
    /// Earth rate in local NWU, rad/s.
    pub(crate) earth_rate_local: Vector3<f64>,
    /// Specific force at rest in local NWU, m/s².
    pub(crate) gravity_local: Vector3<f64>,
    /// Weights (1/σ²) of gyro, accel x, accel y.
    pub(crate) weights: Vector3<f64>,
    /// Noise sigmas of gyro, accel x, accel y (one dwell average).
    pub(crate) sigmas: Vector3<f64>,
}

/// A fitted attitude with its biases and S.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Fit {
    /// Local (NWU) to body DCM.
    pub(crate) dcm: Matrix3<f64>,
    /// Gyro (rad/s), accel x, accel y (m/s²) biases.
    pub(crate) biases: Vector3<f64>,
    /// S = v'Wv at the fit.
    pub(crate) s: f64,
    /// Gauss-Newton iterations used.
    pub(crate) iterations: u32,
}

/// Passive rotation about z by `angle_rad`: Rz(a) = [[c, s, 0], [−s, c, 0], [0, 0, 1]].
pub(crate) fn rz(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Passive rotation about y: Ry(a) = [[c, 0, −s], [0, 1, 0], [s, 0, c]].
pub(crate) fn ry(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Passive rotation about x: Rx(a) = [[1, 0, 0], [0, c, s], [0, −s, c]].
pub(crate) fn rx(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// C_LB = Rx(roll)·Ry(pitch)·Rz(yaw) (paper eq. 10).
pub fn dcm_from_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Matrix3<f64> {
    rx(roll_rad) * ry(pitch_rad) * rz(yaw_rad)
}

/// Exp(δ) = I + sin|δ|/|δ|·[δ×] + (1 − cos|δ|)/|δ|²·[δ×]² (Rodrigues), exact on SO(3).
pub(crate) fn exp_so3(delta: &Vector3<f64>) -> Matrix3<f64> {
    let angle = delta.norm();
    let k = delta.cross_matrix();
    if angle < 1e-8 {
        // Series to second order: the cubic term is below 1e-24 here.
        Matrix3::identity() + k + 0.5 * k * k
    } else {
        Matrix3::identity()
            + (angle.sin() / angle) * k
            + ((1.0 - angle.cos()) / (angle * angle)) * k * k
    }
}

/// Earth rate in local NWU at `latitude_rad`, rad/s.
pub fn earth_rate_local(latitude_rad: f64) -> Vector3<f64> {
    let (s, c) = latitude_rad.sin_cos();
    EARTH_RATE_RAD_S * Vector3::new(c, 0.0, s)
}

/// The board angle of a dwell of index `index`: the calibrated one, signed by the direction.
pub(crate) fn calibrated_board_angle_rad(
    calibration: &Calibration,
    index: u8,
) -> Result<f64, SolveError> {
    let angle = calibration.index_angles_rad.get(usize::from(index)).copied().ok_or(
        SolveError::MissingPosition { index, calibrated: calibration.index_angles_rad.len() },
    )?;
    Ok(match calibration.direction {
        MotorDirection::Positive => angle,
        MotorDirection::Negative => -angle,
    })
}

/// Body-frame sensing rows (gyro, accel x, accel y) at board angle `board_angle_rad`.
pub(crate) fn sensing_rows(calibration: &Calibration, board_angle_rad: f64) -> [Vector3<f64>; 3] {
    // Row vector e_iᵀ·M·Rz(−θ) as a column: Rz(−θ)ᵀ·(row i of M)ᵀ.
    let r_t = rz(-board_angle_rad).transpose();
    let gyro = r_t * calibration.gyro_matrix.row(1).transpose();
    let ax = r_t * calibration.accel_matrix.row(0).transpose();
    let ay = r_t * calibration.accel_matrix.row(1).transpose();
    [gyro, ax, ay]
}

/// Predicted (gyro, accel x, accel y) of one dwell with sensing `rows`.
pub(crate) fn predict_rows(
    rows: &[Vector3<f64>; 3],
    earth_rate_body: &Vector3<f64>,
    gravity_body: &Vector3<f64>,
    biases: &Vector3<f64>,
) -> Vector3<f64> {
    Vector3::new(
        rows[0].dot(earth_rate_body) + biases[0],
        rows[1].dot(gravity_body) + biases[1],
        rows[2].dot(gravity_body) + biases[2],
    )
}

fn check_finite(name: &str, value: f64, positive: bool) -> Result<(), SolveError> {
    if !value.is_finite() || (positive && value <= 0.0) {
        return Err(SolveError::InvalidInput {
            reason: format!(
                "{name} must be finite{}, got {value}",
                if positive { " and > 0" } else { "" }
            ),
        });
    }
    Ok(())
}

/// Checks a configuration: finite latitude within ±[`MAX_LATITUDE_DEG`], positive gravity and
/// sigmas, finite calibration.
pub(crate) fn validate_config(config: &SolverConfig) -> Result<(), SolveError> {
    let site = &config.site;
    check_finite("latitude", site.latitude_rad, false)?;
    if site.latitude_rad.abs() > MAX_LATITUDE_DEG.to_radians() {
        return Err(SolveError::InvalidInput {
            reason: format!(
                "latitude {:.3}° is beyond ±{MAX_LATITUDE_DEG}°: heading is unobservable \
                     near the poles",
                site.latitude_rad.to_degrees()
            ),
        });
    }
    check_finite("gravity", site.gravity_m_s2, true)?;
    check_finite("gyro sigma", config.noise.gyro_sigma_rad_s, true)?;
    check_finite("accelerometer sigma", config.noise.accel_sigma_m_s2, true)?;
    let cal = &config.calibration;
    for (name, m) in [("gyro matrix", &cal.gyro_matrix), ("accel matrix", &cal.accel_matrix)] {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::InvalidInput { reason: format!("{name} is not finite") });
        }
    }
    if cal.index_angles_rad.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::InvalidInput {
            reason: "calibrated index angles must be finite".into(),
        });
    }
    Ok(())
}

impl Problem {
    /// Prepares a capture: validates it and the configuration, resolves board angles.
    pub(crate) fn new(capture: &Capture, config: &SolverConfig) -> Result<Self, SolveError> {
        validate_config(config)?;
        let cal = &config.calibration;
        let site = &config.site;
        let mut dwells = Vec::with_capacity(capture.positions.len());
        for p in &capture.positions {
            let board_angle_rad = match p.board_angle_rad {
                Some(a) => {
                    check_finite("board angle", a, false)?;
                    a
                }
                None => calibrated_board_angle_rad(cal, p.index)?,
            };
            for (name, v) in [
                ("gyro average", p.gyro_rad_s),
                ("accel x average", p.accel_x_m_s2),
                ("accel y average", p.accel_y_m_s2),
            ] {
                if !v.is_finite() {
                    return Err(SolveError::InvalidInput {
                        reason: format!("{name} of index {} must be finite, got {v}", p.index),
                    });
                }
            }
            dwells.push(Dwell {
                index: p.index,
                board_angle_rad,
                rows: sensing_rows(cal, board_angle_rad),
                measured: Vector3::new(p.gyro_rad_s, p.accel_x_m_s2, p.accel_y_m_s2),
            });
        }
        if dwells.len() < 3 {
            return Err(SolveError::InvalidInput {
                reason: format!(
                    "{} dwell(s): at least 3 board positions are needed for 3 angles and 3 biases",
                    dwells.len()
                ),
            });
        }
        let sg = config.noise.gyro_sigma_rad_s;
        let sa = config.noise.accel_sigma_m_s2;
        Ok(Self {
            dwells,
            earth_rate_local: earth_rate_local(site.latitude_rad),
            gravity_local: Vector3::new(0.0, 0.0, site.gravity_m_s2),
            weights: Vector3::new(1.0 / (sg * sg), 1.0 / (sa * sa), 1.0 / (sa * sa)),
            sigmas: Vector3::new(sg, sa, sa),
        })
    }

    /// Column scales of the unknowns (δ, b_ω, b_x, b_y) for the singularity test: the reciprocal
    /// square root of the information one unit would carry if its sensor saw it with full
    /// sensitivity at every dwell (σ_ω/(Ω√n) for a rotation, σ/√n for a bias).
    pub(crate) fn column_scales(&self) -> Vector6<f64> {
        let root_n = (self.dwells.len() as f64).sqrt();
        let rot = self.sigmas[0] / (self.earth_rate_local.norm() * root_n);
        Vector6::new(
            rot,
            rot,
            rot,
            self.sigmas[0] / root_n,
            self.sigmas[1] / root_n,
            self.sigmas[2] / root_n,
        )
    }

    /// Number of scalar observations (3 per dwell).
    pub(crate) fn n_obs(&self) -> usize {
        3 * self.dwells.len()
    }

    /// Residuals (measured − predicted) of each dwell, with its index.
    pub(crate) fn residuals<'a>(
        &'a self,
        dcm: &Matrix3<f64>,
        biases: &Vector3<f64>,
    ) -> impl Iterator<Item = (u8, Vector3<f64>)> + 'a {
        let w_b = dcm * self.earth_rate_local;
        let f_b = dcm * self.gravity_local;
        let biases = *biases;
        self.dwells
            .iter()
            .map(move |d| (d.index, d.measured - predict_rows(&d.rows, &w_b, &f_b, &biases)))
    }

    /// S = Σ w·r² at (dcm, biases).
    pub(crate) fn s(&self, dcm: &Matrix3<f64>, biases: &Vector3<f64>) -> f64 {
        self.residuals(dcm, biases).map(|(_, r)| r.component_mul(&r).dot(&self.weights)).sum()
    }

    /// Normal equations at (dcm, biases): N = JᵀWJ, g = JᵀW·r (r = measured − predicted) and S,
    /// for the unknowns x = (δ, b_ω, b_x, b_y) with C(δ) = Exp(δ)·C, plus the second-order term
    /// Σ w·r·∇²h of the rotation block (the biases enter linearly). For a reading u·Exp(δ)·v_B,
    /// ∇²h = ½(u·v_Bᵀ + v_B·uᵀ) − (u·v_B)·I from Exp(δ) = I + [δ×] + ½[δ×]² + O(δ³).
    pub(crate) fn normal_equations(
        &self,
        dcm: &Matrix3<f64>,
        biases: &Vector3<f64>,
    ) -> NormalEquations {
        let w_b = dcm * self.earth_rate_local;
        let f_b = dcm * self.gravity_local;
        let mut n = Matrix6::zeros();
        let mut g = Vector6::zeros();
        let mut curvature = Matrix3::zeros();
        let mut s = 0.0;
        for d in &self.dwells {
            let predicted = predict_rows(&d.rows, &w_b, &f_b, biases);
            for k in 0..3 {
                let body = if k == 0 { &w_b } else { &f_b };
                let u = &d.rows[k];
                let rot = body.cross(u);
                let mut j = Vector6::zeros();
                j.fixed_rows_mut::<3>(0).copy_from(&rot);
                j[3 + k] = 1.0;
                let w = self.weights[k];
                let r = d.measured[k] - predicted[k];
                n.ger(w, &j, &j, 1.0);
                g.axpy(w * r, &j, 1.0);
                let uv = u * body.transpose();
                curvature +=
                    (w * r) * (0.5 * (uv + uv.transpose()) - u.dot(body) * Matrix3::identity());
                s += w * r * r;
            }
        }
        NormalEquations { n, g, s, curvature }
    }
}

/// The normal equations of one Gauss-Newton / Newton step (see [`Problem::normal_equations`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NormalEquations {
    /// JᵀWJ.
    pub(crate) n: Matrix6<f64>,
    /// JᵀW·r.
    pub(crate) g: Vector6<f64>,
    /// S at the expansion point.
    pub(crate) s: f64,
    /// Σ w·r·∇²h over the rotation block: the Newton Hessian is N − this (rotation block).
    pub(crate) curvature: Matrix3<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_rotations_are_the_papers_c_n() {
        // Paper eqs. 13-15: C_n = Rz(−n·90°) in the passive form.
        let c1 = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let c2 = Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0));
        let c3 = Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        for (n, c) in [(1.0, c1), (2.0, c2), (3.0, c3)] {
            assert!((rz(-n * std::f64::consts::FRAC_PI_2) - c).abs().max() < 1e-15);
        }
    }

    #[test]
    fn exp_so3_is_a_rotation_and_matches_axis_angle() {
        let d = Vector3::new(0.3, -1.2, 2.0);
        let r = exp_so3(&d);
        assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-14);
        assert!((r.determinant() - 1.0).abs() < 1e-14);
        let axis = nalgebra::Unit::new_normalize(d);
        // Active rotation by |d| about d: nalgebra's Rotation3 is active.
        let expected = nalgebra::Rotation3::from_axis_angle(&axis, d.norm());
        assert!((r - expected.matrix()).abs().max() < 1e-14);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let cfg = SolverConfig {
            site: super::super::Site::at_latitude(0.7),
            noise: super::super::Noise { gyro_sigma_rad_s: 1e-6, accel_sigma_m_s2: 1e-3 },
            calibration: Calibration::default(),
            prior: super::super::Prior::ZAxis(super::super::ZAxis::Up),
            threshold: super::super::Threshold::default(),
            method: super::super::Method::GaussNewton,
        };
        let capture = Capture {
            positions: (0..4)
                .map(|i| super::super::IndexAverage {
                    index: i,
                    board_angle_rad: None,
                    gyro_rad_s: 1e-5 * f64::from(i),
                    accel_x_m_s2: 0.3 * f64::from(i),
                    accel_y_m_s2: -0.2,
                    timing: None,
                })
                .collect(),
        };
        let p = Problem::new(&capture, &cfg).unwrap();
        let c = dcm_from_euler(0.4, -0.9, 2.1);
        let b = Vector3::new(1e-5, 0.02, -0.01);
        // g = JᵀW r with r = m − h; check J column-wise via dS/dx = −2 g.
        let ne = p.normal_equations(&c, &b);
        let (g, s0) = (ne.g, ne.s);
        let h = 1e-7;
        for i in 0..6 {
            let mut dx = Vector6::zeros();
            dx[i] = h;
            let eval = |sign: f64| {
                let d = dx * sign;
                let rot = Vector3::new(d[0], d[1], d[2]);
                let bb = b + Vector3::new(d[3], d[4], d[5]);
                p.s(&(exp_so3(&rot) * c), &bb)
            };
            let numeric = (eval(1.0) - eval(-1.0)) / (2.0 * h);
            let analytic = -2.0 * g[i];
            assert!(
                (numeric - analytic).abs() < 1e-5 * analytic.abs().max(s0),
                "component {i}: numeric {numeric} analytic {analytic}"
            );
        }
        // Rotation block of the Hessian: ∇²S/2 = N − curvature, against differences of −g.
        let hessian = ne.n.fixed_view::<3, 3>(0, 0) - ne.curvature;
        let mut numeric = Matrix3::zeros();
        for i in 0..3 {
            let mut d = Vector3::zeros();
            d[i] = 1e-5;
            for j in 0..3 {
                let mut e = Vector3::zeros();
                e[j] = 1e-5;
                let f = |a: &Vector3<f64>| p.s(&(exp_so3(a) * c), &b);
                numeric[(i, j)] =
                    (f(&(d + e)) - f(&(d - e)) - f(&(e - d)) + f(&(-d - e))) / (4.0 * 1e-10) / 2.0;
            }
        }
        assert!(
            (numeric - hessian).abs().max() < 1e-4 * hessian.abs().max(),
            "numeric {numeric} analytic {hessian}"
        );
    }
}
