//! The hole's trajectory: position uncertainty against a Monte Carlo of the same model, minimum
//! curvature against wellpathpy over 2 km, and the in/out comparison flagging an offset run.

use northfinder::hole::{
    Hole, Position, QcThresholds, Run, RunDirection, Station, TieOn, minimum_curvature,
    position_uncertainty, survey_hole,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

use super::{python, run_script, two_km_hole};

fn origin() -> TieOn {
    TieOn { md_m: 0.0, inclination_deg: 0.0, azimuth_deg: 340.0, position: Position::default() }
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect()
}

/// Linear propagation against a seeded Monte Carlo of the same model: every station's
/// angles perturbed by its own covariance (independently) plus one systematic draw shared
/// by all, the trajectory recomputed, and the sample sigma of north, east and TVD compared
/// at three depths. Sample size: the relative standard error of a sample standard deviation
/// is 1/√(2(N−1)) = 0.5 % at N = 20,000, so the 5 % tolerance is 10 standard errors: with 12
/// comparisons the chance that sampling alone fails the test is below 1e-20, while a
/// propagation error of 5 % or more (a missing factor, a dropped term) cannot pass. The
/// model's own nonlinearity at ~1° angle errors is of order 1e-4 relative.
#[test]
fn position_uncertainty_agrees_with_monte_carlo() {
    let stations: Vec<Station> = two_km_hole(40.0)
        .into_iter()
        .map(|mut s| {
            s.azimuth_deg.get_or_insert(340.0);
            s.covariance_deg2[0][1] =
                0.3 * (s.covariance_deg2[0][0] * s.covariance_deg2[1][1]).sqrt();
            s.covariance_deg2[1][0] = s.covariance_deg2[0][1];
            s
        })
        .collect();
    let systematic = [[0.02f64.powi(2), 0.0], [0.0, 0.4f64.powi(2)]];
    let tie = origin();
    let linear = position_uncertainty(&tie, &stations, Some(systematic));
    let checked = [10usize, 30, stations.len() - 1];
    let n = 20_000;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
    // Cholesky of a 2×2 covariance: [[a, 0], [b, c]].
    let chol = |m: [[f64; 2]; 2]| {
        let a = m[0][0].sqrt();
        let b = if a > 0.0 { m[1][0] / a } else { 0.0 };
        (a, b, (m[1][1] - b * b).max(0.0).sqrt())
    };
    let (sa, sb, sc) = chol(systematic);
    let mut sums = vec![[[0.0f64; 3]; 2]; checked.len()]; // per check: [sum, sum of squares]
    let mut perturbed = stations.clone();
    for _ in 0..n {
        let (z1, z2) = (normal(), normal());
        let (di_sys, da_sys) = (sa * z1, sb * z1 + sc * z2);
        for (p, s) in perturbed.iter_mut().zip(&stations) {
            let (a, b, c) = chol(s.covariance_deg2);
            let (z1, z2) = (normal(), normal());
            // A perturbed inclination below 0 is the same direction at +|I| turned by 180°
            // (how the linear model sees a tilt through the vertical).
            let inclination = s.inclination_deg + a * z1 + di_sys;
            let turn = if inclination < 0.0 { 180.0 } else { 0.0 };
            p.inclination_deg = inclination.abs();
            p.azimuth_deg = s.azimuth_deg.map(|az| az + b * z1 + c * z2 + da_sys + turn);
        }
        let t = minimum_curvature(&tie, &perturbed, None, Some(0.0)).expect("perturbed trajectory");
        for (k, &j) in checked.iter().enumerate() {
            let r = &t.stations[j];
            for (axis, v) in [r.north_m, r.east_m, r.tvd_m].into_iter().enumerate() {
                sums[k][0][axis] += v;
                sums[k][1][axis] += v * v;
            }
        }
    }
    for (k, &j) in checked.iter().enumerate() {
        let u = &linear[j];
        for (axis, want) in [u.sigma_north_m, u.sigma_east_m, u.sigma_tvd_m].into_iter().enumerate()
        {
            let mean = sums[k][0][axis] / n as f64;
            let sigma =
                ((sums[k][1][axis] / n as f64 - mean * mean) * n as f64 / (n - 1) as f64).sqrt();
            let ratio = sigma / want;
            eprintln!(
                "station {j} axis {axis}: linear {want:.4} m, Monte Carlo {sigma:.4} m, ratio {ratio:.4}"
            );
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "station {j} axis {axis}: linear {want} vs MC {sigma}"
            );
        }
    }
}

/// Minimum curvature against wellpathpy over a 2 km hole with a vertical top, azimuths
/// crossing North, a straight tangent and a drop: every station within 1 mm (the two agree
/// to rounding; 1 mm is the bar), dogleg severities within 1e-6 °/30 m.
#[test]
fn minimum_curvature_matches_wellpathpy_over_2_km() {
    let Some(py) = python("wellpathpy") else { return };
    let stations = two_km_hole(10.0);
    let ours = minimum_curvature(&origin(), &stations, None, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("stations.csv");
    // wellpathpy needs a number for the vertical station's azimuth: any will do (sin 0 = 0).
    let rows: String = ours
        .stations
        .iter()
        .map(|r| format!("{},{},{}\n", r.md_m, r.inclination_deg, r.azimuth_deg))
        .collect();
    std::fs::write(&input, rows).unwrap();
    let theirs = run_script(&py, "mincurve.py", &input).unwrap();
    let (north, east, tvd, dls) = (
        numbers(&theirs["north"]),
        numbers(&theirs["east"]),
        numbers(&theirs["tvd"]),
        numbers(&theirs["dls"]),
    );
    assert_eq!(north.len(), ours.stations.len());
    let mut worst = 0.0f64;
    for (k, r) in ours.stations.iter().enumerate() {
        for (a, b) in [(r.north_m, north[k]), (r.east_m, east[k]), (r.tvd_m, tvd[k])] {
            worst = worst.max((a - b).abs());
            assert!((a - b).abs() < 1e-3, "station {k} at MD {}: {a} vs wellpathpy {b}", r.md_m);
        }
        if dls[k].is_finite() {
            assert!(
                (r.dls_deg_per_30m - dls[k]).abs() < 1e-6,
                "DLS at MD {}: {} vs {}",
                r.md_m,
                r.dls_deg_per_30m,
                dls[k]
            );
        }
    }
    let last = ours.stations.last().unwrap();
    eprintln!(
        "2 km hole: worst difference from wellpathpy {worst:.3e} m; bottom N {:.3} E {:.3} TVD {:.3}",
        last.north_m, last.east_m, last.tvd_m
    );
    assert!(last.closure_distance_m > 800.0, "the hole really deviates");
}

/// One in-run and one out-run built from the same truth with a 0.3° azimuth offset pass the
/// in/out comparison; one with a 3° offset (2.65σ at each station) fails by its offset over
/// all the stations.
#[test]
fn in_out_comparison_flags_an_offset_run() {
    let truth = two_km_hole(30.0);
    let in_run = Run {
        id: "in".into(),
        direction: RunDirection::In,
        stations: truth.clone(),
        systematic_covariance_deg2: None,
    };
    let shifted = |offset: f64| Run {
        id: "out".into(),
        direction: RunDirection::Out,
        stations: truth
            .iter()
            .rev()
            .map(|s| Station { azimuth_deg: s.azimuth_deg.map(|a| a + offset), ..s.clone() })
            .collect(),
        systematic_covariance_deg2: None,
    };
    let hole = Hole {
        id: "H".into(),
        tie_on: None,
        grid_convergence_deg: None,
        vertical_section_azimuth_deg: None,
        ..Hole::default()
    };
    let t = QcThresholds::default();
    let good = survey_hole(&hole, &[in_run.clone(), shifted(0.3)], &t).unwrap();
    let find = |s: &northfinder::hole::HoleSurvey, name: &str| {
        s.qc.iter().find(|c| c.name == name).cloned().unwrap()
    };
    use northfinder::hole::QcResult;
    assert_eq!(find(&good, "in_out_azimuth_sigma_max:in/out").result, QcResult::Pass);
    assert_eq!(find(&good, "in_out_azimuth_offset_sigma:in/out").result, QcResult::Pass);
    let bad = survey_hole(&hole, &[in_run, shifted(3.0)], &t).unwrap();
    let sigma = find(&bad, "in_out_azimuth_sigma_max:in/out");
    // 3° over the combined 0.8·√2 = 1.13° at most (the depth errors through the hole's turn
    // only add): 2.65σ, a pass by the station's test (honest: the survey is noisy), and
    // within the 1° industry tolerance widened by 3σ of the difference; but the same 3° at
    // every one of the out-run's stations is an offset far beyond noise, which fails.
    assert!(sigma.value <= 3.0 / (0.8 * 2f64.sqrt()) + 1e-9, "{sigma:?}");
    assert!(sigma.value > 0.9 * 3.0 / (0.8 * 2f64.sqrt()), "{sigma:?}");
    assert_eq!(sigma.result, QcResult::Pass);
    assert_eq!(find(&bad, "in_out_azimuth_deg_max:in/out").result, QcResult::Pass);
    let offset = find(&bad, "in_out_azimuth_offset_sigma:in/out");
    assert_eq!(offset.result, QcResult::Fail, "{offset:?}");
    assert_eq!(bad.verdict().result, QcResult::Fail);
}
