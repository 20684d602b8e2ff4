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
use northfinder::solver::stream::solve_stream;
use northfinder::solver::{Capture, Method, SolverConfig, Threshold, solve, solve_with};

const CAPTURES: usize = 20_000;

fn config(method: Method) -> SolverConfig {
    SolverConfig { method, ..gls_workload::config() }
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
    let caps = gls_workload::white_captures(256);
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

    let file = csv(&gls_workload::white_captures(CAPTURES));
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
