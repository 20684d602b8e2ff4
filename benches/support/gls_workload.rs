//! The generalised least squares workload shared by `benches/solver.rs` (criterion, wall time)
//! and `examples/gls_profile.rs` (a fixed number of solves for callgrind's instruction
//! counts): 64 seeded captures per case, each at a random attitude (roll and pitch within ±0.9 rad, any yaw), with
//! biases and white noise of the navigation-grade drift datasheet.

use nalgebra::Matrix3;
use northfinder::solver::fisher::{self, SurveyTiming};
use northfinder::solver::gls::SurveyModel;
use northfinder::solver::model::dcm_from_euler;
use northfinder::solver::noise_model::Datasheet;
use northfinder::solver::plan;
use northfinder::solver::{
    Calibration, Capture, Method, Noise, Prior, Site, SolverConfig, Threshold, ZAxis,
};
use northfinder::units;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Captures per case.
pub const CAPTURES: usize = 64;

/// The navigation-grade drift datasheet (nav FOG, drifting bias) as the solver's noise model.
pub fn drift_datasheet() -> Datasheet {
    Datasheet {
        gyro_arw_deg_rt_h: 0.002,
        gyro_bias_instability_dph: 0.05,
        gyro_bias_instability_correlation_time_s: 300.0,
        gyro_bias_random_walk_dph_rt_h: 0.01,
        gyro_bias_drift_dph_per_h: 0.5,
        gyro_bias_temp_coeff_dph_per_c: 0.02,
        ..Datasheet::default()
    }
}

/// The solver configuration of every case (latitude 60.5°, z-axis prior).
pub fn config() -> SolverConfig {
    SolverConfig {
        site: Site::at_latitude(60.5f64.to_radians()),
        noise: Noise { gyro_sigma_rad_s: 2.424e-6, accel_sigma_m_s2: 2.942e-4 },
        calibration: Calibration::default(),
        prior: Prior::ZAxis(ZAxis::Up),
        threshold: Threshold::default(),
        method: Method::GaussNewton,
    }
}

/// One benchmarked solve: its captures and the survey model (`None`: the white `solve`).
pub struct Case {
    /// The bench's name.
    pub name: &'static str,
    /// `Some`: `solve_with` under this model; `None`: the paper's white `solve`.
    pub model: Option<SurveyModel>,
    /// The captures.
    pub captures: Vec<Capture>,
}

fn random_dcm(rng: &mut rand_chacha::ChaCha8Rng) -> Matrix3<f64> {
    dcm_from_euler(
        rng.random_range(-0.9..0.9),
        rng.random_range(-0.9..0.9),
        rng.random_range(-3.1..3.1),
    )
}

/// `n` seeded 4-position captures at random attitudes, with biases and white noise of
/// [`config`]'s sigmas (the same first captures for any `n`).
pub fn white_captures(n: usize) -> Vec<Capture> {
    let cfg = config();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let ng = Normal::new(0.0, cfg.noise.gyro_sigma_rad_s).unwrap();
    let na = Normal::new(0.0, cfg.noise.accel_sigma_m_s2).unwrap();
    (0..n)
        .map(|_| {
            let dcm = random_dcm(&mut rng);
            let mut cap = plan::noise_free_capture(
                &dcm,
                &nalgebra::Vector3::new(1e-5, 0.01, -0.02),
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

/// The white 4-position solve (reference) and the full-covariance GLS for 4, 8 (mirrored) and
/// 16 (two mirrored cycles) dwells of the same total dwell, drift rates estimated for the
/// mirrored ones.
pub fn cases() -> Vec<Case> {
    let cfg = config();
    let sheet = drift_datasheet();
    let mirrored: Vec<u8> = vec![0, 1, 2, 3, 3, 2, 1, 0];
    let sixteen: Vec<u8> = mirrored.iter().chain(mirrored.iter()).copied().collect();
    let mut out = Vec::new();

    // The paper's 4 × 20 s survey under the white solver, noise of the configured sigmas.
    let captures = white_captures(CAPTURES);
    out.push(Case { name: "white_4_dwells_per_64", model: None, captures });

    for (name, positions, dwell_s, drift) in [
        ("full_covariance_4_dwells_per_64", vec![0u8, 1, 2, 3], 20.0, false),
        ("full_covariance_drift_8_dwells_per_64", mirrored, 10.0, true),
        ("full_covariance_drift_16_dwells_per_64", sixteen, 5.0, true),
    ] {
        let timing = SurveyTiming { dwell_s, settle_s: 2.0, travel_time_per_90_deg_s: 1.5 };
        let model = SurveyModel {
            noise: sheet.noise_model(100.0),
            dwell_s,
            estimate_drift: drift,
            systematics: Default::default(),
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let sg = units::arw_deg_rt_h_to_rad_rt_s(sheet.gyro_arw_deg_rt_h) / dwell_s.sqrt();
        let sa = units::ug_rt_hz_to_m_s2_rt_hz(sheet.accel_noise_ug_rt_hz) / dwell_s.sqrt();
        let (ng, na) = (Normal::new(0.0, sg).unwrap(), Normal::new(0.0, sa).unwrap());
        let captures = (0..CAPTURES)
            .map(|_| {
                let dcm = random_dcm(&mut rng);
                let (mut cap, _) =
                    fisher::noise_free_capture(&dcm, &cfg, &positions, &timing).unwrap();
                for p in &mut cap.positions {
                    p.gyro_rad_s += 1e-5 + ng.sample(&mut rng);
                    p.accel_x_m_s2 += 0.01 + na.sample(&mut rng);
                    p.accel_y_m_s2 += -0.02 + na.sample(&mut rng);
                }
                cap
            })
            .collect();
        out.push(Case { name, model: Some(model), captures });
    }
    out
}
