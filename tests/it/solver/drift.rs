//! Drift-robust surveys end to end at solver level: captures synthesised by the simulator's
//! sensor model with a navigation-grade drift profile, solved by the white 4-position solver
//! (before) and by the generalised least squares with the datasheet's covariance and three
//! drift rates on the mirrored 8-position sequence (after); the Fisher bound figures; the
//! horizontal tool axis.

use super::synth::{Survey, capture, heading_error_deg};
pub use super::synth::{datasheet_of, drift_profile, solver_config};
use northfinder::sim::SimConfig;
use northfinder::solver::fisher::{self, SurveyTiming};
use northfinder::solver::gls::SurveyModel;
use northfinder::solver::model::dcm_from_euler;
use northfinder::solver::{
    Calibration, Capture, Method, Noise, Prior, Site, Solution, SolveError, SolverConfig,
    Threshold, solve, solve_with,
};
use northfinder::units;

const NAV_ARW_DEG_RT_H: f64 = 0.002;
const PAPER_ARW_DEG_RT_H: f64 = 0.037_267_799_624_996_5; // 0.5·√(20/3600)
const SAMPLE_RATE_HZ: f64 = 5.0;
const SETTLE_S: f64 = 2.0;
const TRAVEL_PER_90_S: f64 = 1.5;

pub fn survey(positions: &[u8], dwell_s: f64) -> Survey {
    Survey {
        positions: positions.to_vec(),
        dwell_s,
        settle_s: SETTLE_S,
        travel_time_per_90_deg_s: TRAVEL_PER_90_S,
        start_s: 60.0,
        rate_hz: SAMPLE_RATE_HZ,
    }
}

pub const FOUR: [u8; 4] = [0, 1, 2, 3];
pub const MIRRORED: [u8; 8] = [0, 1, 2, 3, 3, 2, 1, 0];

/// The white-noise Cramér-Rao heading sigma of a 4 × 20 s survey (the drift model's yardstick), °.
pub fn white_bound_deg(sim: &SimConfig) -> f64 {
    let a = &sim.attitude;
    let c =
        dcm_from_euler(a.roll_deg.to_radians(), a.pitch_deg.to_radians(), a.yaw_deg.to_radians());
    let cfg = solver_config(sim, 20.0);
    let sheet = datasheet_of(sim);
    let model = SurveyModel::white(
        units::arw_deg_rt_h_to_rad_rt_s(sheet.gyro_arw_deg_rt_h),
        units::ug_rt_hz_to_m_s2_rt_hz(sheet.accel_noise_ug_rt_hz),
        20.0,
    );
    let timing = SurveyTiming {
        dwell_s: 20.0,
        settle_s: SETTLE_S,
        travel_time_per_90_deg_s: TRAVEL_PER_90_S,
    };
    fisher::predict(&c, &cfg, &model, &FOUR, &timing).unwrap().accuracy.sigma.heading_deg
}

/// Heading statistics over seeded trials.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    pub rms_deg: f64,
    pub mean_deg: f64,
    pub sigma_deg: f64,
    pub mean_s: f64,
    pub rejected: usize,
    pub failed: usize,
}

pub fn run(
    sim: &SimConfig,
    plan: &Survey,
    trials: u64,
    seed0: u64,
    solver: impl Fn(&Capture) -> Result<Solution, SolveError>,
) -> Stats {
    let (mut sq, mut sum, mut sig, mut s_sum, mut rejected, mut failed) =
        (0.0, 0.0, 0.0, 0.0, 0, 0);
    for seed in seed0..seed0 + trials {
        let (cap, truth) = capture(sim, plan, seed);
        match solver(&cap) {
            Ok(sol) => {
                let e = heading_error_deg(&truth, &sol.dcm_local_to_body);
                sq += e * e;
                sum += e;
                sig += sol.sigma.heading_deg.powi(2);
                rejected += usize::from(!sol.accepted);
                s_sum += sol.s;
            }
            Err(_) => failed += 1,
        }
    }
    let n = (trials as usize - failed) as f64;
    Stats {
        rms_deg: (sq / n).sqrt(),
        mean_deg: sum / n,
        sigma_deg: (sig / n).sqrt(),
        mean_s: s_sum / n,
        rejected,
        failed,
    }
}

/// The "after" solver: mirrored sequence, datasheet covariance, drift rates estimated.
pub fn after(sim: &SimConfig, dwell_s: f64) -> impl Fn(&Capture) -> Result<Solution, SolveError> {
    let cfg = solver_config(sim, dwell_s);
    let model = SurveyModel {
        noise: datasheet_of(sim).noise_model(SAMPLE_RATE_HZ),
        dwell_s,
        estimate_drift: true,
        systematics: Default::default(),
    };
    move |cap| solve_with(cap, &cfg, &model)
}

/// The "before" solver: the paper's white model, 4 positions.
pub fn before(sim: &SimConfig, dwell_s: f64) -> impl Fn(&Capture) -> Result<Solution, SolveError> {
    let cfg = solver_config(sim, dwell_s);
    move |cap| solve(cap, &cfg)
}

// Trials: the RMS of n trials has a relative standard error of 1/√(2n). The expected RMS of the
// mirrored GLS is its own bound, 1.09-1.10 × the white 4-position bound here (the bias
// instability over the 100 s survey), so the 15 % band leaves a 5 % margin; n = 4000 puts that
// at 4.5 standard errors (1.1 %); the ±10 % check of the reported sigma against the RMS is 9
// standard errors; the mean's standard error is σ/√n = 0.016 σ, so 0.2 σ is 12 of them. The
// attitudes use disjoint seeds.
const TRIALS: u64 = 4000;

const ATTITUDES: [((f64, f64, f64), f64); 3] =
    [((0.0, 30.0, 30.0), 60.5), ((0.0, 0.0, 0.0), 30.0), ((20.0, 60.0, 100.0), 60.5)];

#[test]
fn mirrored_gls_with_drift_meets_the_white_bound_honestly_under_drift() {
    let mut rejected = 0;
    for (k, (attitude, latitude)) in ATTITUDES.into_iter().enumerate() {
        let sim = drift_profile(NAV_ARW_DEG_RT_H, attitude, latitude);
        let bound = white_bound_deg(&sim);
        let seed0 = 1000 + 100_000 * k as u64;
        let s = run(&sim, &survey(&MIRRORED, 10.0), TRIALS, seed0, after(&sim, 10.0));
        eprintln!("after {attitude:?} {latitude}: {s:?} bound {bound:.4}");
        assert_eq!(s.failed, 0);
        assert!(
            (s.rms_deg / bound - 1.0).abs() < 0.15,
            "RMS {:.4} vs white bound {bound:.4}",
            s.rms_deg
        );
        assert!(s.mean_deg.abs() < 0.2 * bound, "mean {:.4} vs bound {bound:.4}", s.mean_deg);
        assert!(
            (s.sigma_deg / s.rms_deg - 1.0).abs() < 0.10,
            "reported {:.4} vs RMS {:.4}",
            s.sigma_deg,
            s.rms_deg
        );
        // S is χ²(24 − 9 = 15): mean 15, standard error √(30/n) = 0.09.
        assert!((s.mean_s - 15.0).abs() < 0.5, "mean S {:.3}", s.mean_s);
        rejected += s.rejected;
    }
    // Default threshold: 1 % false alarm against χ²(15). Over 12000 trials the rate's standard
    // error is 0.09 %; ±0.5 % is 5.5 of them.
    let rate = rejected as f64 / (3 * TRIALS) as f64;
    assert!((rate - 0.01).abs() < 0.005, "false re-measure rate {rate}");
}

#[test]
fn the_white_four_position_solver_is_overconfident_and_biased_under_drift() {
    // The "before": same profile, the paper's model. Its sigma is the white bound
    // while drift adds error it does not model: RMS/σ well above 1 and a mean error of several
    // tenths of σ (the deterministic drift and warming). 1000 trials: RMS to ±2.2 %.
    let sim = drift_profile(NAV_ARW_DEG_RT_H, (0.0, 30.0, 30.0), 60.5);
    let s = run(&sim, &survey(&FOUR, 20.0), 1000, 7, before(&sim, 20.0));
    eprintln!("before: {s:?}");
    assert!(s.rms_deg / s.sigma_deg > 1.3, "{s:?}");
    assert!(s.mean_deg.abs() > 0.5 * s.sigma_deg, "{s:?}");
}

#[test]
fn with_the_papers_gyro_the_drift_model_costs_nothing() {
    // The paper's FOG hides the drift under its noise; the mirrored GLS must stay on the white
    // bound there too (its correlated part is negligible beside 2.7° of white noise).
    // 2000 trials: RMS to ±1.6 %, the bound ratio expected ≈ 1.00.
    let sim = drift_profile(PAPER_ARW_DEG_RT_H, (0.0, 30.0, 30.0), 60.5);
    let bound = white_bound_deg(&sim);
    let s = run(&sim, &survey(&MIRRORED, 10.0), 2000, 3, after(&sim, 10.0));
    eprintln!("paper gyro after: {s:?} bound {bound:.4}");
    assert!((s.rms_deg / bound - 1.0).abs() < 0.08, "{s:?} bound {bound}");
    assert!((s.sigma_deg / s.rms_deg - 1.0).abs() < 0.08, "{s:?}");
}

#[test]
fn a_horizontal_tool_axis_is_solved_and_flagged_not_refused() {
    // Exactly horizontal tool axis (roll 90°), random azimuth, the paper's noise at 60.5°, an
    // expected azimuth 10° off as the prior (a well plan). Before the GLS about 5.7 % of these
    // ended in `NotConverged` / `Singular` (114 of 2000 in the accuracy report's setting); now
    // every one has a least-squares answer. Those flagged `weakly_observable` lie near
    // of East-West (40° at most), and their reported heading sigma (from the observed information, or the
    // 180° cap) is not below the error actually made there.
    use nalgebra::Vector3;
    use northfinder::solver::angles::tool_angles;
    use northfinder::solver::plan::noise_free_capture;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (mut weak, mut weak_err_sq, mut weak_sigma_sq) = (0usize, 0.0, 0.0);
    let trials = 1000;
    for _ in 0..trials {
        let yaw: f64 = rng.random_range(-180.0..180.0);
        let truth = dcm_from_euler(90f64.to_radians(), 0.0, yaw.to_radians());
        let a = tool_angles(&truth);
        let cfg = SolverConfig {
            site: Site::at_latitude(60.5f64.to_radians()),
            noise: Noise {
                gyro_sigma_rad_s: 0.5 * units::DEG_PER_HOUR_RAD_S,
                accel_sigma_m_s2: 30.0 * units::MICRO_G_M_S2,
            },
            calibration: Calibration::default(),
            prior: Prior::Azimuth { azimuth_rad: (a.azimuth_deg + 10.0).to_radians() },
            threshold: Threshold::default(),
            method: Method::GaussNewton,
        };
        let ng = Normal::new(0.0, cfg.noise.gyro_sigma_rad_s).unwrap();
        let na = Normal::new(0.0, cfg.noise.accel_sigma_m_s2).unwrap();
        let biases = Vector3::new(5.0 * units::DEG_PER_HOUR_RAD_S, 0.0196, -0.0196);
        let mut cap = noise_free_capture(
            &truth,
            &biases,
            cfg.site.latitude_rad,
            cfg.site.gravity_m_s2,
            &cfg.calibration,
            &FOUR,
        )
        .unwrap();
        for p in &mut cap.positions {
            p.gyro_rad_s += ng.sample(&mut rng);
            p.accel_x_m_s2 += na.sample(&mut rng);
            p.accel_y_m_s2 += na.sample(&mut rng);
        }
        let sol = solve(&cap, &cfg).unwrap_or_else(|e| panic!("azimuth {:.1}: {e}", a.azimuth_deg));
        if sol.weakly_observable {
            let from_east_west = (a.azimuth_deg.rem_euclid(180.0) - 90.0).abs();
            assert!(from_east_west < 40.0, "weak at azimuth {:.1}", a.azimuth_deg);
            weak += 1;
            weak_err_sq += heading_error_deg(&truth, &sol.dcm_local_to_body).powi(2);
            weak_sigma_sq += sol.sigma.heading_deg.powi(2);
        }
    }
    eprintln!(
        "horizontal: {weak} of {trials} weak; their heading RMS {:.2}°, reported {:.2}°",
        (weak_err_sq / weak as f64).sqrt(),
        (weak_sigma_sq / weak as f64).sqrt()
    );
    // Some, but few, are weak (about 4 % at this latitude).
    assert!(weak > 5 && weak < 100, "{weak}");
    assert!(weak_sigma_sq >= weak_err_sq, "reported sigma below the error made");
}

#[test]
fn mirrored_sequence_makes_linear_drift_free_in_the_fisher_bound() {
    // The drift figures: nav FOG (ARW 0.002 °/√h), latitude 60.5°, white noise. The 4 × 20 s
    // survey without drift terms and the mirrored 8 × 10 s survey with three drift rates
    // estimated have the same Cramér-Rao heading sigma: 0.147° level, 0.152° at pitch 30°,
    // 0.288° at roll 20° pitch 60° yaw 100°. These need the gyro only: they hold to the third
    // digit for any accelerometer at or below the paper's 30 µg per 20 s (134 µg/√Hz; checked
    // at that and at 30 µg/√Hz); a 10× noisier accelerometer adds 0.5 % at level.
    let arw = units::arw_deg_rt_h_to_rad_rt_s(NAV_ARW_DEG_RT_H);
    let t4 = SurveyTiming {
        dwell_s: 20.0,
        settle_s: SETTLE_S,
        travel_time_per_90_deg_s: TRAVEL_PER_90_S,
    };
    let t8 = SurveyTiming { dwell_s: 10.0, ..t4 };
    for accel_ug_rt_hz in [134.164, 30.0] {
        let accel = units::ug_rt_hz_to_m_s2_rt_hz(accel_ug_rt_hz);
        let white = SurveyModel::white(arw, accel, 20.0);
        let drift = SurveyModel { estimate_drift: true, ..white };
        for ((r, p, y), expected) in
            [((0.0, 0.0, 30.0), 0.147), ((0.0, 30.0, 30.0), 0.152), ((20.0, 60.0, 100.0), 0.288)]
        {
            let c = dcm_from_euler(f64::to_radians(r), f64::to_radians(p), f64::to_radians(y));
            let sim = drift_profile(NAV_ARW_DEG_RT_H, (r, p, y), 60.5);
            let cfg = solver_config(&sim, 20.0);
            let four = fisher::predict(&c, &cfg, &white, &FOUR, &t4).unwrap();
            let mirrored = fisher::predict(&c, &cfg, &drift, &MIRRORED, &t8).unwrap();
            let four_drift = fisher::predict(&c, &cfg, &drift, &FOUR, &t4).unwrap();
            let h4 = four.accuracy.sigma.heading_deg;
            let h8 = mirrored.accuracy.sigma.heading_deg;
            assert!((h4 - expected).abs() < 5e-4, "({r},{p},{y}): {h4}");
            assert!((h8 / h4 - 1.0).abs() < 1e-9, "({r},{p},{y}): {h8} vs {h4}");
            assert_eq!((four.dof, mirrored.dof), (6, 15));
            // Without the symmetry, drift terms cost heading information.
            assert!(four_drift.accuracy.sigma.heading_deg > 1.5 * h4);
            // Only the motor time grows: 3 more moves of 90° (1.5 s) and settling (2 s), and
            // the settling after the repeated index.
            assert!((mirrored.survey_s - four.survey_s - 3.0 * 3.5 - 2.0).abs() < 1e-9);
        }
    }
}
