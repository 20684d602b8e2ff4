//! Accuracy report: Gauss-Newton vs the classic level-assumption method vs the Cramér-Rao bound,
//! over tilt and over latitude, on seeded simulated captures with the paper's noise; plus the
//! measured distribution of S on clean captures.
//!
//! Run with `cargo run --release --example accuracy_report` (about a second); it prints Markdown.

use nalgebra::{Matrix3, Vector3};
use northfinder::solver::angles::tool_angles;
use northfinder::solver::integrity::{CHI2_9_QUANTILE_99, exceedance, quantile};
use northfinder::solver::model::dcm_from_euler;
use northfinder::solver::plan::{noise_free_capture, predict};
use northfinder::solver::{
    Calibration, Capture, Method, Noise, Prior, Site, SolverConfig, Threshold, ZAxis, solve,
};
use northfinder::units::{DEG_PER_HOUR_RAD_S, MICRO_G_M_S2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Trials per table row; the RMS of N trials has a relative standard error of 1/√(2N) = 1.6 %.
const TRIALS: usize = 2000;
/// Clean captures for the S distribution; the rate near 0.14 % has a standard error of 0.012 %.
const S_TRIALS: usize = 100_000;

fn config(latitude_deg: f64, prior: Prior, method: Method) -> SolverConfig {
    SolverConfig {
        site: Site::at_latitude(latitude_deg.to_radians()),
        noise: Noise {
            gyro_sigma_rad_s: 0.5 * DEG_PER_HOUR_RAD_S,
            accel_sigma_m_s2: 30.0 * MICRO_G_M_S2,
        },
        calibration: Calibration::default(),
        prior,
        threshold: Threshold::default(),
        method,
    }
}

fn noisy_capture(truth: &Matrix3<f64>, cfg: &SolverConfig, rng: &mut ChaCha8Rng) -> Capture {
    let ng = Normal::new(0.0, cfg.noise.gyro_sigma_rad_s).unwrap();
    let na = Normal::new(0.0, cfg.noise.accel_sigma_m_s2).unwrap();
    // Biases far above the noise: 5 °/h gyro, 2 mg accelerometers.
    let biases = Vector3::new(5.0 * DEG_PER_HOUR_RAD_S, 0.0196, -0.0196);
    let mut cap = noise_free_capture(
        truth,
        &biases,
        cfg.site.latitude_rad,
        cfg.site.gravity_m_s2,
        &cfg.calibration,
        &[0, 1, 2, 3],
    )
    .expect("valid capture");
    for p in &mut cap.positions {
        p.gyro_rad_s += ng.sample(rng);
        p.accel_x_m_s2 += na.sample(rng);
        p.accel_y_m_s2 += na.sample(rng);
    }
    cap
}

/// Heading error about the local vertical, degrees (estimate = truth·(I + [ε×]), ε_Up).
fn heading_error_deg(truth: &Matrix3<f64>, rows: &[[f64; 3]; 3]) -> f64 {
    let est = Matrix3::from_fn(|i, j| rows[i][j]);
    let r = truth.transpose() * est;
    // Full angle, not the small-angle ε, so that gross failures show their true size.
    let s = 0.5 * (r[(1, 0)] - r[(0, 1)]);
    let c = 0.5 * (r[(0, 0)] + r[(1, 1)]);
    s.atan2(c).to_degrees()
}

#[derive(Default)]
struct Row {
    gn_sq: f64,
    classic_sq: f64,
    classic_max: f64,
    bound_sq: f64,
    gn_failed: usize,
    classic_rejected: usize,
    gn_rejected: usize,
    n: usize,
}

/// Runs `TRIALS` captures of attitude `roll` (about body x, like the paper's jig), random yaw.
fn row(latitude_deg: f64, roll_deg: f64, rng: &mut ChaCha8Rng) -> Row {
    let mut out = Row::default();
    for _ in 0..TRIALS {
        let yaw = rng.random_range(-180.0..180.0f64);
        let truth = dcm_from_euler(roll_deg.to_radians(), 0.0, yaw.to_radians());
        let angles = tool_angles(&truth);
        // Near a horizontal tool axis the z prior cannot decide: use an expected azimuth 10° off
        // (a well plan); elsewhere which way the tool points.
        let prior = if (angles.inclination_deg - 90.0).abs() < 10.0 {
            Prior::Azimuth { azimuth_rad: (angles.azimuth_deg + 10.0).to_radians() }
        } else if angles.inclination_deg < 90.0 {
            Prior::ZAxis(ZAxis::Up)
        } else {
            Prior::ZAxis(ZAxis::Down)
        };
        let gn_cfg = config(latitude_deg, prior, Method::GaussNewton);
        let classic_cfg = config(latitude_deg, prior, Method::Classic);
        let cap = noisy_capture(&truth, &gn_cfg, rng);
        match (solve(&cap, &gn_cfg), predict(&truth, &gn_cfg)) {
            (Ok(sol), Ok(bound)) => {
                out.gn_sq += heading_error_deg(&truth, &sol.dcm_local_to_body).powi(2);
                out.bound_sq += bound.sigma.heading_deg.powi(2);
                out.gn_rejected += usize::from(!sol.accepted);
            }
            _ => out.gn_failed += 1,
        }
        if let Ok(sol) = solve(&cap, &classic_cfg) {
            let e = heading_error_deg(&truth, &sol.dcm_local_to_body);
            out.classic_sq += e * e;
            out.classic_max = out.classic_max.max(e.abs());
            out.classic_rejected += usize::from(!sol.accepted);
        }
        out.n += 1;
    }
    out
}

fn print_row(label: &str, r: &Row) {
    let solved = (r.n - r.gn_failed) as f64;
    let pct = |k: usize| 100.0 * k as f64 / r.n as f64;
    println!(
        "| {label} | {:.2} | {:.2} | {:.2} | {:.1} | {:.1} % | {:.1} % | {} |",
        (r.gn_sq / solved).sqrt(),
        (r.bound_sq / solved).sqrt(),
        (r.classic_sq / r.n as f64).sqrt(),
        r.classic_max,
        pct(r.gn_rejected),
        pct(r.classic_rejected),
        r.gn_failed
    );
}

fn header(first: &str) {
    println!(
        "| {first} | GN RMS heading (°) | Cramér-Rao (°) | classic RMS (°) | classic max (°) | GN S > 21.67 | classic S > 21.67 | GN failed |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(20_261_214);
    println!("# northfinder accuracy report");
    println!();
    println!(
        "Paper's sensors: FOG 0.5 °/h and accelerometer 30 µg (1-sigma of one 20 s average), biases \
         5 °/h and 2 mg estimated, 4 positions, {TRIALS} seeded captures per row, random yaw. \
         Heading error about the local vertical. Cramér-Rao is the RMS over the trials of the bound at \
         the true attitude."
    );
    println!();
    println!("## Over tilt (roll about body x), latitude 60.5°");
    println!();
    header("tilt");
    for tilt in [0.0, 2.0, 4.0, 10.0, 30.0, 50.0, 70.0, 85.0, 90.0, 110.0] {
        print_row(&format!("{tilt}°"), &row(60.5, tilt, &mut rng));
    }
    println!();
    println!("## Over latitude, level and 30° tilt");
    println!();
    header("latitude, tilt");
    for lat in [0.0, 30.0, 45.0, 60.5, 70.0, 80.0, 85.0] {
        for tilt in [0.0, 30.0] {
            print_row(&format!("{lat}°, {tilt}°"), &row(lat, tilt, &mut rng));
        }
    }
    println!();

    // S on clean captures at random attitudes (tilt up to 80°, every yaw), random latitude.
    let mut sum = 0.0;
    let mut sum_sq = 0.0;
    let mut above_default = 0usize;
    let chi2_6_99 = quantile(6.0, 0.99).expect("quantile");
    let mut above_chi2_6 = 0usize;
    let mut iterations = 0u64;
    let mut max_iterations = 0u32;
    let mut failures = 0usize;
    for _ in 0..S_TRIALS {
        let lat = rng.random_range(-80.0..80.0f64);
        let truth = dcm_from_euler(
            rng.random_range(-80.0..80.0f64).to_radians(),
            rng.random_range(-80.0..80.0f64).to_radians(),
            rng.random_range(-180.0..180.0f64).to_radians(),
        );
        let cfg = config(lat, Prior::ZAxis(ZAxis::Up), Method::GaussNewton);
        match solve(&noisy_capture(&truth, &cfg, &mut rng), &cfg) {
            Ok(sol) => {
                sum += sol.s;
                sum_sq += sol.s * sol.s;
                above_default += usize::from(sol.s > CHI2_9_QUANTILE_99);
                above_chi2_6 += usize::from(sol.s > chi2_6_99);
                iterations += u64::from(sol.iterations);
                max_iterations = max_iterations.max(sol.iterations);
            }
            Err(_) => failures += 1,
        }
    }
    let n = (S_TRIALS - failures) as f64;
    let mean = sum / n;
    let var = sum_sq / n - mean * mean;
    println!("## S on clean captures");
    println!();
    println!(
        "{S_TRIALS} clean captures (random tilt up to about 80°, random yaw, latitude ±80°, paper's noise):"
    );
    println!();
    println!("| quantity | measured | χ²(6) | χ²(9) |");
    println!("| --- | --- | --- | --- |");
    println!("| mean S | {mean:.3} | 6 | 9 |");
    println!("| variance of S | {var:.2} | 12 | 18 |");
    println!(
        "| rate S > 21.67 (default threshold) | {:.3} % | {:.3} % | 1 % |",
        100.0 * above_default as f64 / n,
        100.0 * exceedance(6.0, CHI2_9_QUANTILE_99)
    );
    println!(
        "| rate S > {chi2_6_99:.2} (99 % of χ²(6)) | {:.3} % | 1 % | {:.2} % |",
        100.0 * above_chi2_6 as f64 / n,
        100.0 * exceedance(9.0, chi2_6_99)
    );
    println!();
    println!(
        "Gauss-Newton iterations: mean {:.2}, max {max_iterations}; failures {failures}.",
        iterations as f64 / n
    );
}
