//! Criterion benchmarks of the solver: time per capture (goal < 10 µs) and the throughput of the
//! whole `solve` pipeline (CSV parse + solve + JSON lines) on a 20,000-capture file (goal
//! > 20,000 captures/s).
//!
//! Group `gls`: the generalised least squares with the full covariance for 4-, 8- and 16-dwell
//! sequences beside the white 4-position solve (goal: 8 dwells under 20 µs per capture); the
//! workload is `support/gls_workload.rs`, shared with `examples/gls_profile.rs` (callgrind).

#[path = "support/gls_workload.rs"]
mod gls_workload;

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use northfinder::cli::solve::solve_stream;
use northfinder::solver::model::dcm_from_euler;
use northfinder::solver::plan::noise_free_capture;
use northfinder::solver::{
    Calibration, Capture, Method, Noise, Prior, Site, SolverConfig, Threshold, ZAxis, solve,
    solve_with,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

const CAPTURES: usize = 20_000;

fn config(method: Method) -> SolverConfig {
    SolverConfig {
        site: Site::at_latitude(60.5f64.to_radians()),
        noise: Noise { gyro_sigma_rad_s: 2.424e-6, accel_sigma_m_s2: 2.942e-4 },
        calibration: Calibration::default(),
        prior: Prior::ZAxis(ZAxis::Up),
        threshold: Threshold::default(),
        method,
    }
}

/// Noisy captures at random tilts up to 80° and random yaw, with biases.
fn captures(n: usize) -> Vec<Capture> {
    let cfg = config(Method::GaussNewton);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let ng = Normal::new(0.0, cfg.noise.gyro_sigma_rad_s).unwrap();
    let na = Normal::new(0.0, cfg.noise.accel_sigma_m_s2).unwrap();
    (0..n)
        .map(|_| {
            let c: Matrix3<f64> = dcm_from_euler(
                rng.random_range(-0.9..0.9),
                rng.random_range(-0.9..0.9),
                rng.random_range(-3.1..3.1),
            );
            let mut cap = noise_free_capture(
                &c,
                &Vector3::new(1e-5, 0.01, -0.02),
                cfg.site.latitude_rad,
                cfg.site.gravity_m_s2,
                &cfg.calibration,
                &[0, 1, 2, 3],
            )
            .unwrap();
            for p in &mut cap.positions {
                p.gyro_rad_s += ng.sample(&mut rng);
                p.accel_x_m_s2 += na.sample(&mut rng);
                p.accel_y_m_s2 += na.sample(&mut rng);
            }
            cap
        })
        .collect()
}

fn csv(caps: &[Capture]) -> Vec<u8> {
    let mut s = String::from("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n");
    for (k, cap) in caps.iter().enumerate() {
        for p in &cap.positions {
            s += &format!(
                "{},{},{:.6e},{:.7},{:.7}\n",
                k + 1,
                p.index,
                p.gyro_rad_s,
                p.accel_x_m_s2,
                p.accel_y_m_s2
            );
        }
    }
    s.into_bytes()
}

fn bench_solver(c: &mut Criterion) {
    let caps = captures(256);
    let mut group = c.benchmark_group("solver");
    group.throughput(Throughput::Elements(caps.len() as u64));
    for (name, method) in
        [("gauss_newton_per_256", Method::GaussNewton), ("classic_per_256", Method::Classic)]
    {
        let cfg = config(method);
        group.bench_function(name, |b| {
            b.iter(|| {
                for cap in &caps {
                    black_box(solve(black_box(cap), &cfg).unwrap());
                }
            })
        });
    }
    group.finish();

    let file = csv(&captures(CAPTURES));
    let mut resolved = config(Method::GaussNewton);
    resolved.threshold = Threshold::Value(northfinder::solver::CHI2_9_QUANTILE_99);
    let mut group = c.benchmark_group("solve_command");
    group.sample_size(10);
    group.throughput(Throughput::Elements(CAPTURES as u64));
    group.bench_function("csv_to_json_20000_captures", |b| {
        let mut out = Vec::with_capacity(64 << 20);
        b.iter(|| {
            out.clear();
            let summary =
                solve_stream(black_box(&file[..]), &mut out, &mut std::io::sink(), &resolved)
                    .unwrap();
            assert_eq!(summary.solved, CAPTURES);
        })
    });
    group.finish();
}

/// Generalised least squares with the full covariance of the dwell averages (Gauss-Markov,
/// random walk, drift, temperature terms) for 4-, 8- and 16-dwell sequences, drift rates
/// estimated for the mirrored ones, beside the white 4-position solve measured in the same run
/// (the reference that makes numbers from a loaded machine comparable). Goal: 8 dwells under
/// 20 µs per capture.
fn bench_gls(c: &mut Criterion) {
    let cfg = gls_workload::config();
    let mut group = c.benchmark_group("gls");
    for case in gls_workload::cases() {
        group.throughput(Throughput::Elements(case.captures.len() as u64));
        group.bench_function(case.name, |b| {
            b.iter(|| {
                for cap in &case.captures {
                    let solution = match &case.model {
                        Some(model) => solve_with(black_box(cap), &cfg, model),
                        None => solve(black_box(cap), &cfg),
                    };
                    black_box(solution.unwrap());
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_solver, bench_gls);
criterion_main!(benches);
