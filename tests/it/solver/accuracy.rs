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
                        Ok(s) if s.weakly_observable => {
                            // Only where the attitude is first-order unobservable: tool axis
                            // horizontal and pointing East or West (f_z = ω_z = 0). The minimum
                            // is then fourth-order flat (S ∝ δ⁴), so noise-free data pin it to
                            // ~1e-4° only; S itself must vanish.
                            let z = truth.row(2);
                            assert!(
                                z[2].abs() < 1e-9 && z[0].abs() < 1e-9,
                                "({roll},{pitch},{yaw}) lat {lat}: weak, tool axis {z:?}"
                            );
                            let a = dcm_of(&s.dcm_local_to_body);
                            let b = dcm_of(&s.alternate.dcm_local_to_body);
                            let err =
                                angle_between_deg(&a, &truth).min(angle_between_deg(&b, &truth));
                            assert!(
                                err < 1e-2,
                                "({roll},{pitch},{yaw}) lat {lat}: weak, error {err}°"
                            );
                            assert!(s.s < 1e-6, "S {}", s.s);
                            singular += 1;
                            continue;
                        }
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
                    // < 1e-6°, or < 1e-6 of the sigma where the attitude is nearly unobservable
                    // (horizontal tool axis a few degrees off East-West at ±85°: σ ≈ 180°),
                    // where the minimum is so flat that the iteration converges only linearly.
                    let scale = sol.sigma.tilt_deg.max(sol.sigma.heading_deg).max(1.0);
                    assert!(
                        err < 1e-6 * scale,
                        "({roll},{pitch},{yaw}) lat {lat}: error {err:e}° sigma {scale}"
                    );
                    worst = worst.max(err / scale);
                    assert!((sol.biases.gyro_rad_s - biases.x).abs() < 1e-12);
                    assert!((sol.biases.accel_x_m_s2 - biases.y).abs() < 1e-9);
                    assert!(sol.s < 1e-6, "S {}", sol.s);
                    count += 1;
                }
            }
        }
    }
    eprintln!(
        "grid: {count} solved, {singular} singular, worst error {worst:.3e} deg (per max(1°, sigma))"
    );
    assert!(count > 20 * singular, "{singular} singular of {}", count + singular);
}

fn seeded(seed: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

fn noisy(cap: &Capture, cfg: &SolverConfig, rng: &mut rand_chacha::ChaCha8Rng) -> Capture {
    use rand_distr::{Distribution, Normal};
    let ng = Normal::new(0.0, cfg.noise.gyro_sigma_rad_s).unwrap();
    let na = Normal::new(0.0, cfg.noise.accel_sigma_m_s2).unwrap();
    let mut out = cap.clone();
    for p in &mut out.positions {
        p.gyro_rad_s += ng.sample(rng);
        p.accel_x_m_s2 += na.sample(rng);
        p.accel_y_m_s2 += na.sample(rng);
    }
    out
}

/// Local-frame rotation error ε of an estimate (estimate = truth·(I + [ε×])).
fn local_error(truth: &Matrix3<f64>, estimate: &Matrix3<f64>) -> Vector3<f64> {
    let r = truth.transpose() * estimate;
    0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)])
}

#[test]
fn monte_carlo_rms_matches_reported_sigma_and_cramer_rao() {
    // Paper's noise (FOG 0.5 °/h, accelerometer 30 µg per 20 s average), biases present.
    // With N trials, (N−1)·s²/σ² ~ χ²(N−1): the sample RMS has relative standard deviation
    // ≈ 1/√(2N) = 1.6 % at N = 2000; ±7 % is over 4 standard deviations. The mean of S over N
    // clean captures has standard deviation √(2·6/N) = 0.077 around 6: ±0.4 is 5 of them.
    const N: usize = 2000;
    let biases = Vector3::new(5.0 * northfinder::units::DEG_PER_HOUR_RAD_S, 0.01, -0.02);
    let cases = [
        // (latitude, roll, pitch, yaw, the reference's Cramér-Rao heading sigma if it has one)
        (60.5, 0.0, 0.0, 0.0, Some(2.74)),
        (60.5, 0.0, 50.0, 30.0, Some(2.96)),
        (60.5, 60.0, 0.0, 30.0, Some(4.14)),
        (0.0, 20.0, -35.0, 140.0, None),
        (45.0, 110.0, 10.0, -60.0, None),
    ];
    for (seed, &(lat, roll, pitch, yaw, reference)) in cases.iter().enumerate() {
        let truth = euler_deg(roll, pitch, yaw);
        let up = if truth[(2, 2)] >= 0.0 { ZAxis::Up } else { ZAxis::Down };
        let cfg = config(lat, Prior::ZAxis(up));
        let clean = capture_at(&truth, biases, &cfg);
        let bound = northfinder::solver::plan::predict(&truth, &cfg).unwrap();
        if let Some(r) = reference {
            // The reference rounds to 0.01° (≤ 0.4 % at these values); its constants may
            // differ in the last digit: 1 %.
            assert!(
                (bound.sigma.heading_deg - r).abs() < 0.01 * r,
                "bound {} vs reference {r}",
                bound.sigma.heading_deg
            );
        }
        let mut rng = seeded(100 + seed as u64);
        let (mut sum_h2, mut sum_t2, mut sum_s, mut sum_sigma_h) = (0.0, 0.0, 0.0, 0.0);
        let incl_true = northfinder::solver::angles::tool_angles(&truth).inclination_deg;
        for _ in 0..N {
            let sol = solve(&noisy(&clean, &cfg, &mut rng), &cfg).unwrap();
            let est = dcm_of(&sol.dcm_local_to_body);
            let eps = local_error(&truth, &est);
            sum_h2 += eps.z.to_degrees().powi(2);
            // At a vertical tool axis the inclination error is the length of a 2-D tilt error
            // (Rayleigh); the reported sigma is then the per-axis one (docs/CONVENTIONS.md).
            sum_t2 += if incl_true < 1.0 {
                0.5 * (eps.x.to_degrees().powi(2) + eps.y.to_degrees().powi(2))
            } else {
                (sol.angles.inclination_deg - incl_true).powi(2)
            };
            sum_s += sol.s;
            sum_sigma_h += sol.sigma.heading_deg;
            assert_eq!(sol.dof, 6);
        }
        let n = N as f64;
        let rms_h = (sum_h2 / n).sqrt();
        let rms_t = (sum_t2 / n).sqrt();
        let mean_sigma_h = sum_sigma_h / n;
        eprintln!(
            "lat {lat} ({roll},{pitch},{yaw}): rms heading {rms_h:.3} sigma {mean_sigma_h:.3} bound {:.3}; rms tilt {rms_t:.5} bound {:.5}; mean S {:.2}",
            bound.sigma.heading_deg,
            bound.sigma.tilt_deg,
            sum_s / n
        );
        assert!(
            (rms_h / bound.sigma.heading_deg - 1.0).abs() < 0.07,
            "heading rms {rms_h} vs bound {}",
            bound.sigma.heading_deg
        );
        assert!(
            (mean_sigma_h / bound.sigma.heading_deg - 1.0).abs() < 0.01,
            "reported sigma drifts from the bound"
        );
        assert!(
            (rms_t / bound.sigma.tilt_deg - 1.0).abs() < 0.07,
            "tilt rms {rms_t} vs bound {}",
            bound.sigma.tilt_deg
        );
        assert!((sum_s / n - 6.0).abs() < 0.4, "mean S {}", sum_s / n);
    }
}

#[test]
fn cramer_rao_over_latitude_matches_the_reference_table() {
    // Level: reference 1.35 / 1.56 / 1.91 / 2.74 / 3.94 / 7.76° at 0 / 30 / 45 / 60.5 / 70 / 80°,
    // i.e. σ_ω/(√2·Ω·cos λ). Tolerance 1 %: the table's 0.01° rounding (≤ 0.4 %) plus constants.
    for (lat, reference) in
        [(0.0, 1.35), (30.0, 1.56), (45.0, 1.91), (60.5, 2.74), (70.0, 3.94), (80.0, 7.76)]
    {
        let cfg = config(lat, Prior::ZAxis(ZAxis::Up));
        for yaw in [0.0, 77.0, 200.0] {
            let got = northfinder::solver::plan::predict(&euler_deg(0.0, 0.0, yaw), &cfg)
                .unwrap()
                .sigma
                .heading_deg;
            assert!(
                (got - reference).abs() < 0.01 * reference,
                "lat {lat} yaw {yaw}: {got} vs {reference}"
            );
        }
    }
}

#[test]
fn classic_baseline_reproduces_the_tilt_failure_of_table_one() {
    // Noise-free, latitude 60.5°: the classic yaw is off by up to 3.5° at 2° roll, 7° at 4°,
    // 18° at 10° (worst over yaw, reference note), and fails outright at 30°. Gauss-Newton on
    // the same data is exact.
    let mut cfg = config(60.5, Prior::ZAxis(ZAxis::Up));
    for (roll, lo, hi) in
        [(2.0, 3.45, 3.6), (4.0, 6.95, 7.2), (10.0, 17.8, 18.4), (30.0, 90.0, 180.0)]
    {
        let mut worst = 0.0f64;
        for yaw10 in 0..3600 {
            let yaw = f64::from(yaw10) / 10.0;
            let truth = euler_deg(roll, 0.0, yaw);
            let cap = capture_at(&truth, Vector3::new(1e-5, 0.01, 0.01), &cfg);
            cfg.method = Method::Classic;
            let classic = solve(&cap, &cfg).unwrap();
            let err =
                northfinder::solver::angles::angle_diff_deg(classic.angles.yaw_deg, yaw).abs();
            worst = worst.max(err);
            assert!(
                (classic.angles.roll_deg - roll).abs() < 1e-9,
                "classic tilt is right, its yaw is not"
            );
            if yaw10 % 100 == 0 {
                cfg.method = Method::GaussNewton;
                let gn = solve(&cap, &cfg).unwrap();
                assert!(angle_between_deg(&dcm_of(&gn.dcm_local_to_body), &truth) < 1e-6);
            }
        }
        assert!(worst >= lo && worst <= hi, "roll {roll}: worst classic yaw error {worst}");
    }
    // Level, the classic method is exact too (it is the level special case).
    cfg.method = Method::Classic;
    let truth = euler_deg(0.0, 0.0, 33.0);
    let sol = solve(&capture_at(&truth, Vector3::zeros(), &cfg), &cfg).unwrap();
    assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-9);
    assert_eq!(sol.method, Method::Classic);
}

#[test]
fn mirror_choice_by_prior() {
    let cfg_up = config(45.0, Prior::ZAxis(ZAxis::Up));
    // Inverted tool (roll 150°: body z points down).
    let truth = euler_deg(150.0, 20.0, 60.0);
    let cap = capture_at(&truth, Vector3::new(2e-5, 0.1, 0.1), &cfg_up);
    let up = solve(&cap, &cfg_up).unwrap();
    let down = solve(&cap, &config(45.0, Prior::ZAxis(ZAxis::Down))).unwrap();
    assert!(down.prior_decisive && up.prior_decisive);
    assert!(angle_between_deg(&dcm_of(&down.dcm_local_to_body), &truth) < 1e-6);
    assert!(angle_between_deg(&dcm_of(&up.alternate.dcm_local_to_body), &truth) < 1e-6);
    assert!(up.angles.inclination_deg < 90.0 && down.angles.inclination_deg > 90.0);
    // Both candidates fit exactly, and they are the (I, A) ↔ (180 − I, 180 − A) pair.
    assert!(up.s < 1e-9 && up.alternate.s < 1e-9);
    assert!(
        (up.alternate.angles.inclination_deg - (180.0 - up.angles.inclination_deg)).abs() < 1e-9
    );
    assert!(
        northfinder::solver::angles::angle_diff_deg(
            up.alternate.angles.azimuth_deg,
            180.0 - up.angles.azimuth_deg
        )
        .abs()
            < 1e-9
    );
    assert!(up.mirror_separation_deg > 10.0);

    // Tool axis horizontal (pitch 90°): the z prior cannot decide, an azimuth prior can.
    let truth = euler_deg(0.0, 90.0, 30.0);
    let azimuth = northfinder::solver::angles::tool_angles(&truth).azimuth_deg;
    let cap = capture_at(&truth, Vector3::zeros(), &cfg_up);
    let z = solve(&cap, &cfg_up).unwrap();
    assert!(!z.prior_decisive, "z prior must not claim to decide at a horizontal tool axis");
    for expected in [azimuth + 20.0, azimuth - 20.0] {
        let cfg = config(45.0, Prior::Azimuth { azimuth_rad: expected.to_radians() });
        let sol = solve(&cap, &cfg).unwrap();
        assert!(sol.prior_decisive);
        assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-6);
    }
    // The expected azimuth of the mirror candidate picks the mirror.
    let mirror_az = 180.0 - azimuth;
    let sol =
        solve(&cap, &config(45.0, Prior::Azimuth { azimuth_rad: mirror_az.to_radians() })).unwrap();
    assert!(angle_between_deg(&dcm_of(&sol.alternate.dcm_local_to_body), &truth) < 1e-6);
    // An expected attitude (previous survey, a few degrees off) picks the truth.
    let previous = euler_deg(3.0, 87.0, 35.0);
    let sol = solve(&cap, &config(45.0, Prior::Attitude { dcm_local_to_body: previous })).unwrap();
    assert!(sol.prior_decisive);
    assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-6);
    // Tool axis near vertical: an azimuth prior is meaningless there and says so.
    let cap = capture_at(&euler_deg(0.0005, 0.0003, 10.0), Vector3::zeros(), &cfg_up);
    let sol = solve(&cap, &config(45.0, Prior::Azimuth { azimuth_rad: 0.3 })).unwrap();
    assert!(!sol.prior_decisive);
}

#[test]
fn unobservable_cases_are_reported_not_guessed() {
    let cfg = config(45.0, Prior::ZAxis(ZAxis::Up));
    // Tool axis horizontal pointing East: f_z = ω_z = 0, tilt and heading first-order blind.
    let truth = euler_deg(0.0, 90.0, -90.0);
    let cap = capture_at(&truth, Vector3::zeros(), &cfg);
    // The least-squares solution still exists (S is fourth-order in the blind directions):
    // it is returned, flagged, with sigmas that say "undefined" (the 180° cap).
    let sol = solve(&cap, &cfg).unwrap();
    assert!(sol.weakly_observable);
    assert_eq!(sol.sigma.heading_deg, 180.0);
    assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-2);
    // Only two distinct board angles (0° and 180°, measured twice): ω_x is never seen.
    let level = capture_at(&euler_deg(1.0, 2.0, 3.0), Vector3::zeros(), &cfg);
    let two = Capture {
        positions: vec![
            level.positions[0],
            level.positions[2],
            level.positions[0],
            level.positions[2],
        ],
    };
    assert!(
        matches!(solve(&two, &cfg), Err(SolveError::Singular { .. })),
        "{:?}",
        solve(&two, &cfg)
    );
    // Too few dwells.
    let short = Capture { positions: level.positions[..2].to_vec() };
    assert!(matches!(solve(&short, &cfg), Err(SolveError::InvalidInput { .. })));
    // Non-finite data and configuration.
    let mut bad = level.clone();
    bad.positions[1].gyro_rad_s = f64::NAN;
    assert!(matches!(solve(&bad, &cfg), Err(SolveError::InvalidInput { .. })));
    let mut pole = cfg.clone();
    pole.site.latitude_rad = 89.5f64.to_radians();
    assert!(matches!(solve(&level, &pole), Err(SolveError::InvalidInput { .. })));
    let mut bad_noise = cfg.clone();
    bad_noise.noise.gyro_sigma_rad_s = 0.0;
    assert!(matches!(solve(&level, &bad_noise), Err(SolveError::InvalidInput { .. })));
    // An index without a calibrated angle.
    let mut unknown = level.clone();
    unknown.positions[3].index = 7;
    assert!(matches!(solve(&unknown, &cfg), Err(SolveError::MissingPosition { index: 7, .. })));
}

#[test]
fn calibration_is_honoured() {
    let truth = euler_deg(-25.0, 40.0, 123.0);
    let biases = Vector3::new(3e-5, -0.05, 0.08);
    let mut cfg = config(52.0, Prior::ZAxis(ZAxis::Up));
    // Real stop angles off nominal by up to 2°, and a motor turning the other way.
    cfg.calibration.index_angles_rad =
        [0.5, 91.0, 178.5, 272.0].iter().map(|d: &f64| d.to_radians()).collect();
    cfg.calibration.direction = northfinder::solver::MotorDirection::Negative;
    // Scale-factor and misalignment matrices, including coupling of body z into the board axes.
    cfg.calibration.gyro_matrix =
        Matrix3::new(1.001, 0.002, -0.001, 0.003, 0.998, 0.004, 0.0, 0.001, 1.0);
    cfg.calibration.accel_matrix =
        Matrix3::new(0.999, -0.002, 0.003, 0.001, 1.002, -0.002, 0.0, 0.0, 1.0);
    let cap = capture_at(&truth, biases, &cfg);
    let sol = solve(&cap, &cfg).unwrap();
    assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-6);
    assert!(sol.s < 1e-9);
    // The calibration matters: solved with the nominal one, the same data do not fit.
    let nominal = config(52.0, Prior::ZAxis(ZAxis::Up));
    let wrong = solve(&cap, &nominal).unwrap();
    assert!(wrong.s > 1e3 && !wrong.accepted, "S {}", wrong.s);
    // A measured board angle per dwell overrides the calibration.
    let mut measured = cap.clone();
    let mut cfg_m = cfg.clone();
    cfg_m.calibration.index_angles_rad = Calibration::default().index_angles_rad;
    cfg_m.calibration.direction = northfinder::solver::MotorDirection::Positive;
    for p in &mut measured.positions {
        p.board_angle_rad = Some(-cfg.calibration.index_angles_rad[usize::from(p.index)]);
    }
    let sol = solve(&measured, &cfg_m).unwrap();
    assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-6);
}

#[test]
fn any_number_of_positions() {
    let truth = euler_deg(10.0, -60.0, 250.0);
    let mut cfg = config(30.0, Prior::ZAxis(ZAxis::Up));
    // Eight positions 45° apart, then the twelve dwells of a repeated 0-1-2-3 sequence, then three.
    cfg.calibration.index_angles_rad = (0..8).map(|n| f64::from(n) * 45f64.to_radians()).collect();
    let eight = noise_free_capture(
        &truth,
        &Vector3::new(1e-5, 0.02, 0.03),
        cfg.site.latitude_rad,
        cfg.site.gravity_m_s2,
        &cfg.calibration,
        &[0, 1, 2, 3, 4, 5, 6, 7],
    )
    .unwrap();
    let sol = solve(&eight, &cfg).unwrap();
    assert_eq!(sol.dof, 18);
    assert!(angle_between_deg(&dcm_of(&sol.dcm_local_to_body), &truth) < 1e-6);
    let cfg4 = config(30.0, Prior::ZAxis(ZAxis::Up));
    let twelve = noise_free_capture(
        &truth,
        &Vector3::zeros(),
        cfg4.site.latitude_rad,
        cfg4.site.gravity_m_s2,
        &cfg4.calibration,
        &[0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3],
    )
    .unwrap();
    let sol12 = solve(&twelve, &cfg4).unwrap();
    assert_eq!(sol12.dof, 30);
    assert_eq!(sol12.residuals.len(), 12);
    let three = noise_free_capture(
        &truth,
        &Vector3::zeros(),
        cfg4.site.latitude_rad,
        cfg4.site.gravity_m_s2,
        &cfg4.calibration,
        &[0, 1, 2],
    )
    .unwrap();
    let sol3 = solve(&three, &cfg4).unwrap();
    assert_eq!(sol3.dof, 3);
    assert!(angle_between_deg(&dcm_of(&sol3.dcm_local_to_body), &truth) < 1e-6);
    // Repeating the sequence three times shrinks the sigma by √3.
    let four = solve(&capture_at(&truth, Vector3::zeros(), &cfg4), &cfg4).unwrap();
    assert!((four.sigma.heading_deg / sol12.sigma.heading_deg - 3f64.sqrt()).abs() < 1e-6);
}

#[test]
fn solution_serialises_with_the_contract_field_names() {
    let cfg = config(60.5, Prior::ZAxis(ZAxis::Up));
    let sol = solve(&capture_at(&euler_deg(5.0, 5.0, 5.0), Vector3::zeros(), &cfg), &cfg).unwrap();
    let v = serde_json::to_value(&sol).unwrap();
    for key in [
        "dcm_local_to_body",
        "roll_deg",
        "pitch_deg",
        "yaw_deg",
        "azimuth_deg",
        "inclination_deg",
        "toolface_deg",
        "heading_deg",
        "sigma_heading_deg",
        "sigma_tilt_deg",
        "s",
        "dof",
        "s_threshold",
        "accepted",
        "alternate",
        "biases",
        "residuals",
        "prior_decisive",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert!(v["alternate"].get("dcm_local_to_body").is_some());
    assert!(v.get("capture").is_none(), "capture is the caller's field");
    assert!((v["s_threshold"].as_f64().unwrap() - 21.666).abs() < 1e-3);
    let back: northfinder::solver::Solution = serde_json::from_value(v).unwrap();
    assert_eq!(back, sol);
}

mod solve_pipeline {
    use super::*;
    use northfinder::solver::stream::{StreamError, Summary, solve_stream};
    use proptest::prelude::*;

    fn run(input: &[u8]) -> (Result<Summary, StreamError>, String, String) {
        let cfg = config(60.5, Prior::ZAxis(ZAxis::Up));
        let mut out = Vec::new();
        let mut diag = Vec::new();
        let r = solve_stream(input, &mut out, &mut diag, &cfg);
        (r, String::from_utf8(out).unwrap(), String::from_utf8(diag).unwrap())
    }

    fn good_csv(captures: usize) -> String {
        let cfg = config(60.5, Prior::ZAxis(ZAxis::Up));
        let mut s = String::from("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n");
        for k in 0..captures {
            let cap = capture_at(&euler_deg(10.0, 5.0, 30.0 * k as f64), Vector3::zeros(), &cfg);
            for p in &cap.positions {
                s += &format!(
                    "{},{},{:e},{:e},{:e}\n",
                    k + 1,
                    p.index,
                    p.gyro_rad_s,
                    p.accel_x_m_s2,
                    p.accel_y_m_s2
                );
            }
        }
        s
    }

    #[test]
    fn good_input_gives_one_line_per_capture() {
        let (r, out, _) = run(good_csv(3).as_bytes());
        let summary = r.unwrap();
        assert_eq!(summary.solved, 3);
        let lines: Vec<serde_json::Value> =
            out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[2]["capture"], 3);
        assert!((lines[2]["heading_deg"].as_f64().unwrap() - 300.0).abs() < 1e-6);
    }

    #[test]
    fn bad_input_names_the_line_and_the_problem() {
        let good = good_csv(2);
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        type Edit = Box<dyn Fn(&mut Vec<String>)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|l| l[0] = "capture,index,gyro,accel_x_m_s2,accel_y_m_s2".into()),
                "line 1: unknown column `gyro`",
            ),
            (
                Box::new(|l| l[3] = "1,2,abc,0,0".into()),
                "line 4: column `gyro_rad_s`: `abc` is not a number",
            ),
            (
                Box::new(|l| l[3] = "1,2,NaN,0,0".into()),
                "line 4: column `gyro_rad_s`: value must be finite",
            ),
            (
                Box::new(|l| l[3] = "1,2,0,inf,0".into()),
                "line 4: column `accel_x_m_s2`: value must be finite",
            ),
            (Box::new(|l| l[3] = "1,9,0,0,0".into()), "line 4: index `9` out of range"),
            (Box::new(|l| l[3] = "1,2,0,0".into()), "line 4: 4 fields, the header has 5"),
            (
                Box::new(|l| l[7] = format!("1,{}", "9".repeat(5000))),
                "line 8: longer than 4096 bytes",
            ),
            (Box::new(|l| l.truncate(0)), "input is empty"),
        ];
        for (edit, expected) in cases {
            let mut l = lines.clone();
            edit(&mut l);
            let text = l.join("\n");
            let (r, _, _) = run(text.as_bytes());
            let err = r.expect_err(expected).to_string();
            assert!(err.starts_with(expected), "got `{err}`, want `{expected}`");
        }
        // Not UTF-8.
        let mut bytes = good.clone().into_bytes();
        bytes.extend_from_slice(b"1,0,\xff\xfe,0,0\n");
        assert!(run(&bytes).0.unwrap_err().to_string().starts_with("line 10: not valid UTF-8"));
        // A capture missing an index position: an error line for it, the others solved.
        lines.remove(6); // capture 2, index 1
        let (r, out, diag) = run(lines.join("\n").as_bytes());
        let summary = r.unwrap();
        assert_eq!((summary.solved, summary.failed), (1, 1));
        let second: serde_json::Value = serde_json::from_str(out.lines().nth(1).unwrap()).unwrap();
        assert_eq!(second["capture"], 2);
        assert!(second["error"].as_str().unwrap().contains("missing index position(s) [1]"));
        assert!(diag.contains("capture 2 (line 6)"), "{diag}");
    }

    #[test]
    fn captures_completed_before_a_bad_line_are_written() {
        // Capture 3 completes capture 2 only once its first row parses; as it does not, the bad
        // line might belong to capture 2, which is therefore not solved. Capture 1 is written.
        let mut text = good_csv(3);
        text += "4,0,oops,0,0\n";
        let (r, out, _) = run(text.as_bytes());
        assert!(r.unwrap_err().to_string().starts_with("line 14:"));
        assert_eq!(out.lines().count(), 2);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let _ = run(&bytes);
        }

        #[test]
        fn csv_like_garbage_never_panics(
            rows in proptest::collection::vec(
                proptest::collection::vec(
                    prop_oneof![
                        Just(String::new()), Just("NaN".to_string()), Just("-1".to_string()),
                        Just("1e308".to_string()), Just("3".to_string()), Just("0".to_string()),
                        "[0-9a-z.eE+-]{0,12}", any::<f64>().prop_map(|v| v.to_string()),
                    ],
                    0..7,
                ),
                0..12,
            ),
            header in prop_oneof![
                Just("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2"),
                Just("index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2,board_angle_deg"),
                Just("index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2"),
            ],
        ) {
            let mut text = format!("{header}\n");
            for r in rows {
                text += &r.join(",");
                text.push('\n');
            }
            let _ = run(text.as_bytes());
        }
    }
}

#[test]
fn noise_from_densities_matches_the_papers_per_average_figures() {
    // 0.5 °/h per 20 s average ⇔ ARW 0.5·√(20/3600) °/√h; 30 µg per 20 s ⇔ 30·√20 µg/√Hz.
    let arw = northfinder::units::arw_deg_rt_h_to_rad_rt_s(0.5 * (20.0f64 / 3600.0).sqrt());
    let accel = northfinder::units::ug_rt_hz_to_m_s2_rt_hz(30.0 * 20f64.sqrt());
    let n = Noise::from_densities(arw, accel, 20.0);
    assert!((n.gyro_sigma_rad_s / PAPER_GYRO_SIGMA_RAD_S - 1.0).abs() < 1e-12);
    assert!((n.accel_sigma_m_s2 / PAPER_ACCEL_SIGMA_M_S2 - 1.0).abs() < 1e-12);
    // Four times the dwell halves the sigma.
    let long = Noise::from_densities(arw, accel, 80.0);
    assert!((long.gyro_sigma_rad_s * 2.0 / n.gyro_sigma_rad_s - 1.0).abs() < 1e-12);
}
