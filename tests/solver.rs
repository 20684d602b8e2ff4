//! Solver behaviour against independent truth: the forward model against the reference table,
//! exact recovery on a dense attitude × latitude grid, mirror choice, singularity detection,
//! Monte Carlo against the reported sigma and the Cramér-Rao figures, the classic baseline's
//! tilt failure, and the `solve` pipeline on bad input.

use nalgebra::{Matrix3, Vector3};
use northfinder::solver::model::{dcm_from_euler, earth_rate_local};
use northfinder::solver::plan::noise_free_capture;
use northfinder::solver::{
    Calibration, Capture, Method, Noise, Prior, Site, SolveError, SolverConfig, Threshold, ZAxis,
    solve,
};

const PAPER_GYRO_SIGMA_RAD_S: f64 = 0.5 * northfinder::units::DEG_PER_HOUR_RAD_S;
const PAPER_ACCEL_SIGMA_M_S2: f64 = 30.0 * northfinder::units::MICRO_G_M_S2;

fn config(latitude_deg: f64, prior: Prior) -> SolverConfig {
    SolverConfig {
        site: Site::at_latitude(latitude_deg.to_radians()),
        noise: Noise {
            gyro_sigma_rad_s: PAPER_GYRO_SIGMA_RAD_S,
            accel_sigma_m_s2: PAPER_ACCEL_SIGMA_M_S2,
        },
        calibration: Calibration::default(),
        prior,
        threshold: Threshold::default(),
        method: Method::GaussNewton,
    }
}

fn euler_deg(r: f64, p: f64, y: f64) -> Matrix3<f64> {
    dcm_from_euler(r.to_radians(), p.to_radians(), y.to_radians())
}

fn capture_at(c: &Matrix3<f64>, biases: Vector3<f64>, cfg: &SolverConfig) -> Capture {
    noise_free_capture(
        c,
        &biases,
        cfg.site.latitude_rad,
        cfg.site.gravity_m_s2,
        &cfg.calibration,
        &[0, 1, 2, 3],
    )
    .unwrap()
}

fn dcm_of(rows: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| rows[i][j])
}

fn angle_between_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    northfinder::solver::angles::rotation_angle_deg(a, b)
}

#[test]
fn forward_model_matches_the_reference_table() {
    // Per index n = 0..3: gyro +w_y,+w_x,−w_y,−w_x; accel x +f_x,−f_y,−f_x,+f_y; accel y +f_y,+f_x,−f_y,−f_x.
    let cfg = config(37.0, Prior::ZAxis(ZAxis::Up));
    let c = euler_deg(23.0, -41.0, 117.0);
    let w = c * earth_rate_local(cfg.site.latitude_rad);
    let f = c * Vector3::new(0.0, 0.0, cfg.site.gravity_m_s2);
    let cap = capture_at(&c, Vector3::zeros(), &cfg);
    let expect = [[w.y, f.x, f.y], [w.x, -f.y, f.x], [-w.y, -f.x, -f.y], [-w.x, f.y, -f.x]];
    for (p, e) in cap.positions.iter().zip(expect) {
        assert!((p.gyro_rad_s - e[0]).abs() < 1e-18, "gyro at {}", p.index);
        assert!((p.accel_x_m_s2 - e[1]).abs() < 1e-14, "accel x at {}", p.index);
        assert!((p.accel_y_m_s2 - e[2]).abs() < 1e-14, "accel y at {}", p.index);
    }
}

#[test]
fn noise_free_recovery_on_a_dense_grid_with_large_biases() {
    // Biases far larger than the signals: 100 °/h gyro (Earth rate is 15 °/h), 0.05 g accel.
    let biases = Vector3::new(100.0 * northfinder::units::DEG_PER_HOUR_RAD_S, 0.5, -0.4);
    let mut worst = 0.0f64;
    let mut count = 0;
    let mut singular = 0;
    for lat in [-85.0, -60.5, -30.0, 0.0, 15.0, 45.0, 60.5, 85.0] {
        for roll in [-180.0, -135.0, -60.0, -10.0, 0.0, 2.0, 45.0, 90.0, 150.0] {
            for pitch in [-90.0, -89.9, -70.0, -20.0, 0.0, 4.0, 50.0, 89.0, 90.0] {
                for yaw in [-170.0, -95.0, -30.0, 0.0, 20.0, 75.0, 135.0, 180.0] {
                    let truth = euler_deg(roll, pitch, yaw);
                    let up = if truth[(2, 2)] >= 0.0 { ZAxis::Up } else { ZAxis::Down };
                    let cfg = config(lat, Prior::ZAxis(up));
                    let cap = capture_at(&truth, biases, &cfg);
                    let sol = match solve(&cap, &cfg) {
                        Ok(s) => s,
                        Err(SolveError::Singular { .. }) => {
                            // Allowed only where the attitude is truly unobservable: tool axis
                            // horizontal and pointing East or West (f_z = ω_z = 0).
                            let z = truth.row(2);
                            assert!(
                                z[2].abs() < 1e-9 && z[0].abs() < 1e-9,
                                "({roll},{pitch},{yaw}) lat {lat}: singular, tool axis {z:?}"
                            );
                            singular += 1;
                            continue;
                        }
                        Err(e) => panic!("({roll},{pitch},{yaw}) lat {lat}: {e}"),
                    };
                    let a = dcm_of(&sol.dcm_local_to_body);
                    let b = dcm_of(&sol.alternate.dcm_local_to_body);
                    // Horizontal tool axis: the z prior cannot decide; either candidate may be
                    // chosen, and one of them must be the truth.
                    let err = angle_between_deg(&a, &truth).min(angle_between_deg(&b, &truth));
                    if sol.prior_decisive {
                        assert!(
                            angle_between_deg(&a, &truth) < 1e-6,
                            "({roll},{pitch},{yaw}) lat {lat}: chose the mirror"
                        );
                    }
                    worst = worst.max(err);
                    assert!((sol.biases.gyro_rad_s - biases.x).abs() < 1e-12);
                    assert!((sol.biases.accel_x_m_s2 - biases.y).abs() < 1e-9);
                    assert!(sol.s < 1e-6, "S {}", sol.s);
                    count += 1;
                }
            }
        }
    }
    eprintln!("grid: {count} solved, {singular} singular, worst error {worst:.3e} deg");
    assert!(worst < 1e-6, "worst {worst}");
    assert!(count > 20 * singular, "{singular} singular of {}", count + singular);
}
