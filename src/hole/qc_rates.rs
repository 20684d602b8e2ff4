//! How often the QC cries wolf and how often it catches a fault: a seeded Monte Carlo of
//! honest simulated holes (a smooth true path, an in-run every 30 m with two repeat stations,
//! an out-run half-way between, every station's error drawn from the budget it states:
//! random, shared calibration terms seen through each station's toolface, each run's depth
//! error) and of the same holes with a fault the QC should find (the out-run's azimuth biased,
//! or the in-run's inclination stepping from its middle station on). Pure and deterministic
//! for a seed; `examples/qc_rates.rs` prints the table docs/HOLE.md quotes.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::model::{Hole, Run, RunDirection, Site, Station};
use super::qc::{QcResult, QcThresholds, worst};
use super::survey::survey_hole;

/// A fault put into an otherwise honest hole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// None: the hole is surveyed as its stations' budgets say.
    None,
    /// Every out-run station's azimuth reads this many of its stated sigmas high.
    OutRunAzimuthBias {
        /// Size, in the station's stated azimuth sigmas.
        sigmas: f64,
    },
    /// The in-run's inclination reads this many of its stated sigmas high from its middle
    /// station to the bottom.
    InRunInclinationStep {
        /// Size, in the station's stated inclination sigmas.
        sigmas: f64,
    },
}

/// What the Monte Carlo counted.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rates {
    /// Holes surveyed.
    pub holes: usize,
    /// Holes whose verdict is fail.
    pub holes_failed: usize,
    /// Holes whose verdict is warn or fail.
    pub holes_flagged: usize,
    /// Stations surveyed (both runs).
    pub stations: usize,
    /// Stations with a warning or worse among their own checks.
    pub stations_flagged: usize,
}

impl Rates {
    /// Share of holes that fail.
    pub fn fail_share(&self) -> f64 {
        self.holes_failed as f64 / self.holes.max(1) as f64
    }

    /// Share of stations with a warning or worse.
    pub fn station_flag_share(&self) -> f64 {
        self.stations_flagged as f64 / self.stations.max(1) as f64
    }
}

/// The stated budget of every simulated station: random sigmas, and the size of the shared
/// calibration terms (a misalignment of the tool axis, seen through the toolface, and an
/// azimuth offset of the index angles, seen alike everywhere).
const SIGMA_INCLINATION_DEG: f64 = 0.01;
const SIGMA_AZIMUTH_DEG: f64 = 1.0;
const MISALIGNMENT_DEG: f64 = 0.02;
const INDEX_AZIMUTH_DEG: f64 = 0.3;
/// Station spacing of the in-run, m, and its number of stations.
const SPACING_M: f64 = 30.0;
const IN_STATIONS: usize = 11;

/// The true hole: inclination and azimuth as smooth functions of depth (a constant build and
/// turn plus one slow wave each), DLS under 2.7 °/30 m everywhere.
struct Path {
    inclination: [f64; 5],
    azimuth: [f64; 5],
}

impl Path {
    fn random(rng: &mut ChaCha8Rng) -> Self {
        let mut wave = |base: (f64, f64), rate: f64, amplitude: f64| {
            [
                rng.random_range(base.0..base.1),
                rng.random_range(-rate..rate) / SPACING_M,
                rng.random_range(0.0..amplitude),
                std::f64::consts::TAU / rng.random_range(200.0..600.0),
                rng.random_range(0.0..std::f64::consts::TAU),
            ]
        };
        let inclination = wave((15.0, 60.0), 0.8, 1.0);
        let azimuth = wave((0.0, 360.0), 1.0, 1.5);
        Self { inclination, azimuth }
    }

    fn at(&self, s: f64) -> (f64, f64) {
        let f = |p: &[f64; 5]| p[0] + p[1] * s + p[2] * (p[3] * s + p[4]).sin();
        (f(&self.inclination), f(&self.azimuth))
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// One survey of the true path at nominal depth `md_m`, its true position moved by the run's
/// depth error: the angles the budget says, and the station stating that budget.
fn station(
    rng: &mut ChaCha8Rng,
    path: &Path,
    md_m: f64,
    depth_error_m: f64,
    shared: &[f64; 3],
    repeat: bool,
) -> Station {
    let (inclination, azimuth) = path.at(md_m + depth_error_m);
    // The misalignment turns with the toolface: (cos, sin / sin I) of it in (I, A).
    let toolface = rng.random_range(0.0..std::f64::consts::TAU);
    let per_sin = 1.0 / inclination.to_radians().sin();
    let systematic_deg = vec![
        [MISALIGNMENT_DEG * toolface.cos(), MISALIGNMENT_DEG * toolface.sin() * per_sin],
        [-MISALIGNMENT_DEG * toolface.sin(), MISALIGNMENT_DEG * toolface.cos() * per_sin],
        [0.0, INDEX_AZIMUTH_DEG],
    ];
    let mut error = [normal(rng) * SIGMA_INCLINATION_DEG, normal(rng) * SIGMA_AZIMUTH_DEG];
    for (s, c) in systematic_deg.iter().zip(shared) {
        error[0] += s[0] * c;
        error[1] += s[1] * c;
    }
    let mut covariance_deg2 =
        [[SIGMA_INCLINATION_DEG.powi(2), 0.0], [0.0, SIGMA_AZIMUTH_DEG.powi(2)]];
    for s in &systematic_deg {
        for r in 0..2 {
            for c in 0..2 {
                covariance_deg2[r][c] += s[r] * s[c];
            }
        }
    }
    Station {
        md_m,
        inclination_deg: inclination + error[0],
        azimuth_deg: Some((azimuth + error[1]).rem_euclid(360.0)),
        covariance_deg2,
        systematic_deg,
        repeat,
        ..Station::default()
    }
}

/// Draws one hole (with `fault`) and its two runs.
fn simulate(rng: &mut ChaCha8Rng, fault: Fault, t: &QcThresholds) -> [Run; 2] {
    let path = Path::random(rng);
    let shared = [normal(rng), normal(rng), normal(rng)];
    let depth_error = |rng: &mut ChaCha8Rng, md: f64| {
        (normal(rng) * t.depth_sigma_m, normal(rng) * t.depth_scale_sigma_ppm * 1e-6 * md)
    };
    let (in_ref, in_scale) = depth_error(rng, 1.0);
    let (out_ref, out_scale) = depth_error(rng, 1.0);
    // The in-run: every 30 m, a repeat of the first station after the second (the README's
    // field day) and one of the station above the deepest after the deepest.
    let mut order: Vec<(f64, bool)> =
        (1..=IN_STATIONS).map(|k| (SPACING_M * k as f64, false)).collect();
    order.insert(2, (SPACING_M, true));
    order.push((SPACING_M * (IN_STATIONS - 1) as f64, true));
    let step_from = SPACING_M * (IN_STATIONS / 2 + 1) as f64;
    let in_stations = order
        .into_iter()
        .map(|(md, repeat)| {
            let mut s = station(rng, &path, md, in_ref + in_scale * md, &shared, repeat);
            if let Fault::InRunInclinationStep { sigmas } = fault
                && md >= step_from
            {
                s.inclination_deg += sigmas * s.sigma_inclination_deg();
            }
            s
        })
        .collect();
    let out_stations = (1..IN_STATIONS)
        .rev()
        .map(|k| {
            let md = SPACING_M * k as f64 + SPACING_M / 2.0;
            let mut s = station(rng, &path, md, out_ref + out_scale * md, &shared, false);
            if let Fault::OutRunAzimuthBias { sigmas } = fault {
                s.azimuth_deg = s.azimuth_deg.map(|a| a + sigmas * s.sigma_azimuth_deg());
            }
            s
        })
        .collect();
    [
        Run {
            id: "1".into(),
            direction: RunDirection::In,
            stations: in_stations,
            ..Run::default()
        },
        Run {
            id: "2".into(),
            direction: RunDirection::Out,
            stations: out_stations,
            ..Run::default()
        },
    ]
}

/// Surveys `holes` simulated holes with `fault` from `seed` and counts their verdicts under
/// the default thresholds.
pub fn measure(holes: usize, seed: u64, fault: Fault) -> Rates {
    measure_with(holes, seed, fault, &QcThresholds::default())
}

/// [`measure`] under thresholds `t` (its depth sigmas are also the simulated depth errors').
pub fn measure_with(holes: usize, seed: u64, fault: Fault, t: &QcThresholds) -> Rates {
    let t = *t;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hole = Hole {
        id: "MC".into(),
        tie_on: None,
        grid_convergence_deg: None,
        vertical_section_azimuth_deg: None,
        collar: None,
        site: Site::default(),
    };
    let mut rates = Rates::default();
    for _ in 0..holes {
        let runs = simulate(&mut rng, fault, &t);
        let Ok(survey) = survey_hole(&hole, &runs, &t) else { continue };
        rates.holes += 1;
        let verdict = survey.verdict().result;
        rates.holes_failed += usize::from(verdict == QcResult::Fail);
        rates.holes_flagged += usize::from(verdict != QcResult::Pass);
        for (_, s) in survey.all_stations() {
            rates.stations += 1;
            rates.stations_flagged += usize::from(worst(&s.qc) != QcResult::Pass);
        }
    }
    rates
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast check of the targets, 300 holes per case (each station's checks are many
    /// and correlated; the holes are independent, so the counts of holes are binomial).
    ///
    /// - False fail ≤ 2 %: at most 6 of 300 honest holes may fail. If the true rate were the
    ///   target the count would exceed 6 with probability 0.39; at the 0.2 % docs/HOLE.md
    ///   measures over 10,000 holes, with probability 2e-4.
    /// - Warnings ≤ 5 % of honest stations: 300 holes have 6,900 stations; stations of one
    ///   hole are not independent, but even counted as 300 clusters of 23 the standard error
    ///   of a 1-2 % share is below 0.5 %, so the 5 % bar sits 6 standard errors away.
    /// - Caught ≥ 95 %: at least 285 of 300 faulty holes fail. At the 98 % measured for the
    ///   inclination step (99.9 % for the azimuth bias), 16 or more misses of 300 have
    ///   probability 4e-4 (Poisson of mean 6).
    #[test]
    fn honest_holes_pass_and_faults_are_caught() {
        let honest = measure(300, 16, Fault::None);
        assert_eq!(honest.holes, 300);
        assert!(honest.holes_failed <= 6, "{honest:?}");
        assert!(honest.station_flag_share() <= 0.05, "{honest:?}");
        for fault in
            [Fault::OutRunAzimuthBias { sigmas: 3.0 }, Fault::InRunInclinationStep { sigmas: 6.0 }]
        {
            let faulty = measure(300, 17, fault);
            assert!(faulty.holes_failed >= 285, "{fault:?}: {faulty:?}");
        }
    }

    /// The numbers docs/HOLE.md quotes (10,000 holes per case; a few seconds in release,
    /// `cargo test --release -- --ignored qc_rates`).
    #[test]
    #[ignore]
    fn qc_rates_over_ten_thousand_holes() {
        for fault in [
            Fault::None,
            Fault::OutRunAzimuthBias { sigmas: 3.0 },
            Fault::InRunInclinationStep { sigmas: 6.0 },
        ] {
            let r = measure(10_000, 16, fault);
            eprintln!(
                "{fault:?}: {r:?} fail {:.4} flagged stations {:.4}",
                r.fail_share(),
                r.station_flag_share()
            );
            match fault {
                Fault::None => assert!(r.fail_share() <= 0.02 && r.station_flag_share() <= 0.05),
                _ => assert!(r.fail_share() >= 0.95),
            }
        }
    }
}
