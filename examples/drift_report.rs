//! Drift report: heading error before (the paper's white model, 4 × 20 s) and after
//! (mirrored 0-1-2-3-3-2-1-0 at 8 × 10 s, the datasheet's covariance, three drift rates
//! estimated) on captures synthesised sample by sample by the simulator's sensor model, with
//! the drift profile, at several attitudes and latitudes, for a navigation-grade FOG
//! and the paper's FOG; beside the white-noise Cramér-Rao bound of a 4 × 20 s survey.
//!
//! Run with `cargo run --release --example drift_report` (a few seconds); it prints Markdown.

#[path = "../tests/it/solver/synth.rs"]
mod synth;

use northfinder::sim::SimConfig;
use northfinder::solver::fisher::{self, SurveyTiming};
use northfinder::solver::gls::SurveyModel;
use northfinder::solver::model::dcm_from_euler;
use northfinder::solver::{Capture, Solution, SolveError, solve, solve_with};
use northfinder::units;
use synth::{Survey, capture, datasheet_of, heading_error_deg, solver_config};

/// Trials per row: the RMS of N trials has a relative standard error of 1/√(2N) = 1.6 %.
const TRIALS: u64 = 2000;
const RATE_HZ: f64 = 5.0;

fn profile(arw: f64, drift: bool, attitude: (f64, f64, f64), latitude: f64) -> SimConfig {
    if drift {
        return synth::drift_profile(arw, attitude, latitude);
    }
    let mut sim = SimConfig::default();
    (sim.attitude.roll_deg, sim.attitude.pitch_deg, sim.attitude.yaw_deg) = attitude;
    sim.site.latitude_deg = latitude;
    sim.gyro.arw_deg_rt_h = arw;
    sim
}

fn survey(positions: &[u8], dwell_s: f64) -> Survey {
    Survey {
        positions: positions.to_vec(),
        dwell_s,
        settle_s: 2.0,
        travel_time_per_90_deg_s: 1.5,
        start_s: 60.0,
        rate_hz: RATE_HZ,
    }
}

struct Stats {
    rms: f64,
    mean: f64,
    sigma: f64,
    rejected: f64,
}

fn run(
    sim: &SimConfig,
    plan: &Survey,
    seed0: u64,
    solver: &dyn Fn(&Capture) -> Result<Solution, SolveError>,
) -> Stats {
    let (mut sq, mut sum, mut sig, mut rejected) = (0.0, 0.0, 0.0, 0usize);
    for seed in seed0..seed0 + TRIALS {
        let (cap, truth) = capture(sim, plan, seed);
        let sol = solver(&cap).expect("solves");
        let e = heading_error_deg(&truth, &sol.dcm_local_to_body);
        sq += e * e;
        sum += e;
        sig += sol.sigma.heading_deg.powi(2);
        rejected += usize::from(!sol.accepted);
    }
    let n = TRIALS as f64;
    Stats {
        rms: (sq / n).sqrt(),
        mean: sum / n,
        sigma: (sig / n).sqrt(),
        rejected: rejected as f64 / n,
    }
}

fn main() {
    println!(
        "| gyro, drift | attitude (r, p, y), lat | white CR 4×20 s (°) | before: RMS / mean / σ (°) | before RMS/σ | after: RMS / mean / σ (°) | after RMS/CR | after σ/RMS | after S > thr |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mirrored = [0u8, 1, 2, 3, 3, 2, 1, 0];
    let mut seed0 = 1;
    for (label, arw, drift) in [
        ("nav 0.002 °/√h, drift", 0.002, true),
        ("nav 0.002 °/√h, none", 0.002, false),
        ("paper 0.037 °/√h, drift", 0.5 * (20.0f64 / 3600.0).sqrt(), true),
    ] {
        for (attitude, latitude) in
            [((0.0, 30.0, 30.0), 60.5), ((0.0, 0.0, 0.0), 30.0), ((20.0, 60.0, 100.0), 60.5)]
        {
            let sim = profile(arw, drift, attitude, latitude);
            let c = dcm_from_euler(
                attitude.0.to_radians(),
                attitude.1.to_radians(),
                attitude.2.to_radians(),
            );
            let s = datasheet_of(&sim);
            let white = SurveyModel::white(
                units::arw_deg_rt_h_to_rad_rt_s(s.gyro_arw_deg_rt_h),
                units::ug_rt_hz_to_m_s2_rt_hz(s.accel_noise_ug_rt_hz),
                20.0,
            );
            let t4 = SurveyTiming { dwell_s: 20.0, settle_s: 2.0, travel_time_per_90_deg_s: 1.5 };
            let bound = fisher::predict(&c, &solver_config(&sim, 20.0), &white, &[0, 1, 2, 3], &t4)
                .unwrap()
                .accuracy
                .sigma
                .heading_deg;
            let cfg4 = solver_config(&sim, 20.0);
            let before = run(&sim, &survey(&[0, 1, 2, 3], 20.0), seed0, &|cap| solve(cap, &cfg4));
            let cfg8 = solver_config(&sim, 10.0);
            let model = SurveyModel {
                noise: s.noise_model(RATE_HZ),
                dwell_s: 10.0,
                estimate_drift: true,
                systematics: Default::default(),
            };
            let after = run(&sim, &survey(&mirrored, 10.0), seed0 + 500_000, &|cap| {
                solve_with(cap, &cfg8, &model)
            });
            seed0 += 1_000_000;
            println!(
                "| {label} | ({}, {}, {}), {latitude}° | {bound:.3} | {:.3} / {:+.3} / {:.3} | {:.2} | {:.3} / {:+.3} / {:.3} | {:.3} | {:.3} | {:.2} % |",
                attitude.0,
                attitude.1,
                attitude.2,
                before.rms,
                before.mean,
                before.sigma,
                before.rms / before.sigma,
                after.rms,
                after.mean,
                after.sigma,
                after.rms / bound,
                after.sigma / after.rms,
                100.0 * after.rejected
            );
        }
    }
}
