//! Fit of the sensor noise model to an Allan variance curve, with 95 % confidence intervals
//! that account for the chi-square spread of each Allan variance estimate.
//!
//! The model is the simulator's (`docs/SIMULATOR.md`) and the daemon's `[sensors]` one:
//! white rate noise of density N, a first-order Gauss-Markov bias of 1-sigma σ_b and
//! correlation time T_c, and a random walk of the bias of density K. Its Allan variance is
//! the sum of the three (independent processes):
//!
//! σ²(τ) = N²/τ + σ_b²·g(τ/T_c) + K²·τ/3,  g(x) = (2/x)·[1 − (3 − 4e^{−x} + e^{−2x})/(2x)]
//!
//! (IEEE Std 952 Annex C for the white and random-walk terms; the Gauss-Markov term from
//! integrating its autocorrelation σ_b²·e^{−|t|/T_c}). On the log-log plot, N is the value of
//! the −1/2-slope asymptote at τ = 1 s and K that of the +1/2-slope asymptote at τ = 3 s: the
//! IEEE 952 reading of the slopes, fitted on the whole curve instead of read off two points.
//!
//! Each estimate s_i is σ_i²·χ²_ν/ν with ν_i the equivalent degrees of freedom (module
//! [`super::edf`]). The fit maximises that likelihood, Σ ν_i/2·(s_i/σ_i² + ln σ_i²) → min,
//! by iteratively reweighted non-negative least squares (weights ν_i/σ_i² from the *model*,
//! not from the data: weighting by the data itself gives the low points more weight and reads
//! every slope low, most at long τ where ν is a handful). Confidence intervals come from the
//! profile likelihood: the values of a parameter whose best fit over the others is within
//! χ²₁(0.95)/2 of the optimum, times a variance inflation for the correlation between the
//! octaves that this likelihood ignores ([`VARIANCE_INFLATION`], calibrated by simulation; the
//! tests measure the coverage on other seeds).

use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::allan::AllanPoint;
use super::edf::{NoiseType, overlapping_edf};

/// Why no noise model could be fitted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FitError {
    /// Too few octaves to separate three noise terms.
    #[error(
        "only {got} averaging times (octaves up to a quarter of the record); the fit needs at least {need}: record longer"
    )]
    TooFewPoints {
        /// Octaves available.
        got: usize,
        /// Octaves needed.
        need: usize,
    },
    /// The series does not vary (e.g. a quantised sensor stuck at one value).
    #[error("the series is constant: its Allan deviation is zero at every averaging time")]
    Constant,
}

/// A fitted value with its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// Maximum-likelihood value.
    pub value: f64,
    /// Lower end of the 95 % interval.
    pub low: f64,
    /// Upper end of the 95 % interval.
    pub high: f64,
}

impl Estimate {
    fn scaled(self, factor: f64) -> Self {
        Self { value: self.value * factor, low: self.low * factor, high: self.high * factor }
    }

    /// Whether `x` lies inside the interval.
    pub fn contains(&self, x: f64) -> bool {
        self.low <= x && x <= self.high
    }
}

/// The noise model, in the series' unit u (rad/s or m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// White noise density N, u·√s (= u/√Hz in the one-second-average convention of
    /// `units::white_noise_sample_sigma`).
    pub(crate) white_density: f64,
    /// Gauss-Markov bias 1-sigma σ_b, u.
    pub(crate) instability_sigma: f64,
    /// Gauss-Markov correlation time T_c, s.
    pub(crate) correlation_time_s: f64,
    /// Bias random walk density K, u/√s.
    pub(crate) random_walk_density: f64,
}

impl NoiseModel {
    /// Allan variance of the model at `tau_s`, u².
    pub(crate) fn avar(&self, tau_s: f64) -> f64 {
        let c = columns(tau_s, self.correlation_time_s);
        c[0] * self.white_density.powi(2)
            + c[1] * self.instability_sigma.powi(2)
            + c[2] * self.random_walk_density.powi(2)
    }

    /// Allan deviation of the white term alone (the −1/2 asymptote), u.
    pub(crate) fn white_asymptote(&self, tau_s: f64) -> f64 {
        self.white_density / tau_s.sqrt()
    }

    /// Allan deviation of the random-walk term alone (the +1/2 asymptote), u.
    pub(crate) fn random_walk_asymptote(&self, tau_s: f64) -> f64 {
        self.random_walk_density * (tau_s / 3.0).sqrt()
    }

    /// Allan deviation of the Gauss-Markov term alone, u.
    pub(crate) fn instability_part(&self, tau_s: f64) -> f64 {
        self.instability_sigma * gauss_markov_shape(tau_s / self.correlation_time_s).sqrt()
    }
}

/// The fit of one sensor.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NoiseFit {
    /// The maximum-likelihood model.
    pub(crate) model: NoiseModel,
    /// White noise density N with its interval, u·√s.
    pub(crate) white_density: Estimate,
    /// Gauss-Markov 1-sigma σ_b with its interval, u.
    pub(crate) instability_sigma: Estimate,
    /// Correlation time T_c with its interval (on the fit's grid, ±19 %), s.
    pub(crate) correlation_time_s: Estimate,
    /// Random-walk density K with its interval, u/√s.
    pub(crate) random_walk_density: Estimate,
    /// Equivalent degrees of freedom used at each point (same order as the input).
    pub(crate) edf: Vec<f64>,
    /// IEEE 952 flat-region reading for a flicker bias: the lowest Allan deviation / 0.664, u.
    pub(crate) flicker_floor: f64,
}

/// How much larger than the independent-octaves likelihood says the variance of each estimate
/// (white, Gauss-Markov, random walk) really is: the Allan variances of neighbouring octaves
/// share samples and are positively correlated, so the likelihood that treats them as
/// independent counts information twice. Calibrated on 20 seeded 12 h simulator recordings
/// (`docs/CHARACTERIZE.md`: spread of the estimates over the seeds against the uncorrected
/// interval widths: ×1.7 for white noise, ×2.2 for the Gauss-Markov sigma, ×1.4 for the random
/// walk, squared and rounded up), and checked on other seeds by the coverage test.
const VARIANCE_INFLATION: [f64; 3] = [3.0, 5.0, 2.0];

/// Fewest octaves for a fit of four parameters.
const MIN_POINTS: usize = 6;
/// Correlation-time grid: this many values per octave of τ.
const GRID_PER_OCTAVE: f64 = 4.0;

/// Fits the noise model to overlapping Allan variances (all from one series).
pub(crate) fn fit(points: &[AllanPoint]) -> Result<NoiseFit, FitError> {
    if points.len() < MIN_POINTS {
        return Err(FitError::TooFewPoints { got: points.len(), need: MIN_POINTS });
    }
    let mut avars: Vec<f64> = points.iter().map(|p| p.avar).collect();
    let scale = median(&avars);
    if scale.is_nan() || scale <= 0.0 || scale.is_infinite() {
        return Err(FitError::Constant);
    }
    // Work with variances of order one: the weights ν/σ⁴ of rad/s data would be 1e28.
    avars.iter_mut().for_each(|s| *s /= scale);
    let tau: Vec<f64> = points.iter().map(|p| p.tau_s).collect();
    // First degrees of freedom from the data's own slope, then from the fitted model's.
    let data_slope = |i: usize| {
        let (a, b) = (i.saturating_sub(1), (i + 1).min(points.len() - 1));
        let (sa, sb) = (avars[a].max(f64::MIN_POSITIVE), avars[b].max(f64::MIN_POSITIVE));
        (sb / sa).ln() / (tau[b] / tau[a]).ln()
    };
    let edf_for = |slope: &dyn Fn(usize) -> f64| -> Vec<f64> {
        (0..points.len())
            .map(|i| overlapping_edf(NoiseType::nearest(slope(i)), points[i].samples, points[i].m))
            .collect()
    };
    let mut problem = Problem { tau: tau.clone(), avar: avars.clone(), edf: edf_for(&data_slope) };
    let mut best = problem.best_over_grid(None);
    for _ in 0..2 {
        let model = best.model();
        let model_slope = |i: usize| {
            let h = 1.01_f64;
            (model.avar(tau[i] * h) / model.avar(tau[i] / h)).ln() / (2.0 * h.ln())
        };
        problem.edf = edf_for(&model_slope);
        best = problem.best_over_grid(None);
    }
    let chi2_95 = ChiSquared::new(1.0).map(|c| c.inverse_cdf(0.95)).unwrap_or(3.841);
    let threshold = |j: usize| best.nll + chi2_95 / 2.0 * VARIANCE_INFLATION[j];
    let intervals: Vec<(f64, f64)> =
        (0..3).map(|j| problem.profile_interval(j, best.params[j], threshold(j))).collect();
    let grid = problem.grid();
    let inside: Vec<f64> =
        grid.iter().copied().filter(|&t| problem.solve(t, None).nll <= threshold(1)).collect();
    let t_low = inside.iter().copied().fold(best.correlation_time_s, f64::min);
    let t_high = inside.iter().copied().fold(best.correlation_time_s, f64::max);
    let root = scale.sqrt();
    let estimate = |j: usize| Estimate {
        value: best.params[j].sqrt(),
        low: intervals[j].0.sqrt(),
        high: intervals[j].1.sqrt(),
    };
    let model = best.model();
    Ok(NoiseFit {
        model: NoiseModel {
            white_density: model.white_density * root,
            instability_sigma: model.instability_sigma * root,
            correlation_time_s: model.correlation_time_s,
            random_walk_density: model.random_walk_density * root,
        },
        white_density: estimate(0).scaled(root),
        instability_sigma: estimate(1).scaled(root),
        correlation_time_s: Estimate { value: best.correlation_time_s, low: t_low, high: t_high },
        random_walk_density: estimate(2).scaled(root),
        edf: problem.edf.clone(),
        flicker_floor: points.iter().map(AllanPoint::adev).fold(f64::INFINITY, f64::min) / 0.664,
    })
}

fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted[sorted.len() / 2]
}

/// g(x) of the module doc: the Allan variance of a unit Gauss-Markov process at τ = x·T_c.
fn gauss_markov_shape(x: f64) -> f64 {
    if x < 1e-3 {
        // Series: the bracket cancels to O(x²) and loses digits below here.
        2.0 * x / 3.0 - x * x / 2.0 + 7.0 * x.powi(3) / 30.0
    } else {
        let bracket = -4.0 * (-x).exp_m1() + (-2.0 * x).exp_m1();
        (2.0 / x) * (1.0 - bracket / (2.0 * x))
    }
}

/// The three model columns at τ: white, Gauss-Markov (unit σ_b), random walk.
fn columns(tau_s: f64, correlation_time_s: f64) -> [f64; 3] {
    [1.0 / tau_s, gauss_markov_shape(tau_s / correlation_time_s), tau_s / 3.0]
}

/// One fit result in normalised units: the variances (N², σ_b², K²) at correlation time T_c.
#[derive(Debug, Clone, Copy)]
struct Solution {
    params: [f64; 3],
    correlation_time_s: f64,
    nll: f64,
}

impl Solution {
    fn model(&self) -> NoiseModel {
        NoiseModel {
            white_density: self.params[0].sqrt(),
            instability_sigma: self.params[1].sqrt(),
            correlation_time_s: self.correlation_time_s,
            random_walk_density: self.params[2].sqrt(),
        }
    }
}

struct Problem {
    tau: Vec<f64>,
    avar: Vec<f64>,
    edf: Vec<f64>,
}

impl Problem {
    /// Correlation times tried: from half the shortest to twice the longest τ.
    fn grid(&self) -> Vec<f64> {
        let low = self.tau[0] / 2.0;
        let high = self.tau[self.tau.len() - 1] * 2.0;
        let steps = ((high / low).log2() * GRID_PER_OCTAVE).ceil() as i32;
        (0..=steps).map(|k| low * 2f64.powf(k as f64 / GRID_PER_OCTAVE)).collect()
    }

    fn best_over_grid(&self, fixed: Option<(usize, f64)>) -> Solution {
        self.grid()
            .into_iter()
            .map(|t| self.solve(t, fixed))
            .min_by(|a, b| a.nll.total_cmp(&b.nll))
            .expect("the grid is never empty")
    }

    fn nll(&self, model: &[f64]) -> f64 {
        model
            .iter()
            .zip(&self.avar)
            .zip(&self.edf)
            .map(|((v, s), nu)| nu / 2.0 * (s / v + v.ln()))
            .sum()
    }

    /// Maximum likelihood at correlation time `t`, optionally with parameter j held at a value.
    fn solve(&self, t: f64, fixed: Option<(usize, f64)>) -> Solution {
        let cols: Vec<[f64; 3]> = self.tau.iter().map(|&tau| columns(tau, t)).collect();
        let evaluate = |p: &[f64; 3]| -> Vec<f64> {
            cols.iter().map(|c| (c[0] * p[0] + c[1] * p[1] + c[2] * p[2]).max(1e-12)).collect()
        };
        let free: Vec<usize> = (0..3).filter(|j| fixed.is_none_or(|(f, _)| f != *j)).collect();
        let mut params = [0.0; 3];
        if let Some((j, value)) = fixed {
            params[j] = value;
        }
        let mut model = self.avar.iter().map(|s| s.max(1e-12)).collect::<Vec<_>>();
        for _ in 0..50 {
            let weights: Vec<f64> =
                self.edf.iter().zip(&model).map(|(nu, v)| nu / (v * v)).collect();
            let target: Vec<f64> = self
                .avar
                .iter()
                .zip(&cols)
                .map(|(s, c)| s - fixed.map_or(0.0, |(j, value)| c[j] * value))
                .collect();
            let solved = nonnegative_least_squares(&cols, &free, &weights, &target);
            for (k, &j) in free.iter().enumerate() {
                params[j] = solved[k];
            }
            let next = evaluate(&params);
            let change =
                next.iter().zip(&model).map(|(a, b)| (a / b - 1.0).abs()).fold(0.0, f64::max);
            model = next;
            if change < 1e-7 {
                break;
            }
        }
        Solution { params, correlation_time_s: t, nll: self.nll(&model) }
    }

    /// The profile-likelihood interval of parameter j: where the best fit with it held is within
    /// the threshold.
    fn profile_interval(&self, j: usize, best: f64, threshold: f64) -> (f64, f64) {
        let inside = |value: f64| self.best_over_grid(Some((j, value))).nll <= threshold;
        let bisect = |mut good: f64, mut bad: f64| {
            for _ in 0..30 {
                let mid = 0.5 * (good + bad);
                if inside(mid) { good = mid } else { bad = mid }
            }
            good
        };
        let low = if inside(0.0) { 0.0 } else { bisect(best, 0.0) };
        // Any positive start: a zero best fit still has a finite upper bound.
        let mut high = if best > 0.0 { best * 2.0 } else { 1e-6 };
        let mut last_inside = best;
        for _ in 0..80 {
            if !inside(high) {
                break;
            }
            last_inside = high;
            high *= 2.0;
        }
        (low, bisect(last_inside, high))
    }
}

/// min Σ w_i (y_i − Σ_k A_ik p_k)² over p ≥ 0, columns `free` of `cols`: the best feasible
/// unconstrained solution over every subset of the columns (at most 8), which is the optimum
/// (the optimum's non-zero set solves its own unconstrained problem).
fn nonnegative_least_squares(cols: &[[f64; 3]], free: &[usize], w: &[f64], y: &[f64]) -> Vec<f64> {
    let objective = |p: &[f64]| -> f64 {
        cols.iter()
            .zip(w.iter().zip(y))
            .map(|(c, (wi, yi))| {
                let fit: f64 = free.iter().zip(p).map(|(&j, pk)| c[j] * pk).sum();
                wi * (yi - fit).powi(2)
            })
            .sum()
    };
    let mut best = vec![0.0; free.len()];
    let mut best_objective = objective(&best);
    for mask in 1u32..(1 << free.len()) {
        let chosen: Vec<usize> = (0..free.len()).filter(|k| mask & (1 << k) != 0).collect();
        let n = chosen.len();
        let mut normal = [[0.0; 4]; 3];
        for (c, (wi, yi)) in cols.iter().zip(w.iter().zip(y)) {
            for (r, &kr) in chosen.iter().enumerate() {
                let ar = c[free[kr]];
                for (q, &kq) in chosen.iter().enumerate() {
                    normal[r][q] += wi * ar * c[free[kq]];
                }
                normal[r][3] += wi * ar * yi;
            }
        }
        let Some(solution) = solve_small(&mut normal, n) else { continue };
        if solution.iter().any(|x| *x < 0.0 || !x.is_finite()) {
            continue;
        }
        let mut p = vec![0.0; free.len()];
        for (k, &kc) in chosen.iter().enumerate() {
            p[kc] = solution[k];
        }
        let value = objective(&p);
        if value < best_objective {
            best_objective = value;
            best = p;
        }
    }
    best
}

/// Gaussian elimination with partial pivoting on an n×n system stored as rows [a…, b].
fn solve_small(m: &mut [[f64; 4]; 3], n: usize) -> Option<Vec<f64>> {
    for col in 0..n {
        let pivot = (col..n).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[pivot][col].abs() < 1e-300 {
            return None;
        }
        m.swap(col, pivot);
        let pivot_row = m[col];
        for row in m.iter_mut().take(n).skip(col + 1) {
            let f = row[col] / pivot_row[col];
            for (k, value) in row.iter_mut().enumerate().skip(col) {
                if k < n || k == 3 {
                    *value -= f * pivot_row[k];
                }
            }
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let tail: f64 = (row + 1..n).map(|k| m[row][k] * x[k]).sum();
        x[row] = (m[row][3] - tail) / m[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_markov_shape_limits() {
        // Short τ: like a random walk of the rate, σ² → (2/3)·x (q = 2σ²/T_c, q·τ/3).
        assert!((gauss_markov_shape(1e-4) / (2e-4 / 3.0) - 1.0).abs() < 1e-3);
        // Series and closed form agree where they meet.
        let x: f64 = 1e-3;
        let bracket = -4.0 * (-x).exp_m1() + (-2.0 * x).exp_m1();
        let closed = (2.0 / x) * (1.0 - bracket / (2.0 * x));
        assert!((closed / gauss_markov_shape(x * 0.999_999) - 1.0).abs() < 1e-5);
        // Long τ: like white noise of density² 2σ²T_c, σ² → 2/x.
        assert!((gauss_markov_shape(1e4) / 2e-4 - 1.0).abs() < 1e-3);
        // Independently: σ² = Var(ȳ) − Cov(ȳ₁, ȳ₂) of adjacent τ-averages of a process with
        // autocorrelation e^{−|u|/T_c}: Var = (2/x²)(x − 1 + e^{−x}), Cov = ((1 − e^{−x})/x)².
        for x in [0.01_f64, 0.5, 1.89, 10.0] {
            let var = 2.0 / (x * x) * (x - 1.0 + (-x).exp());
            let cov = ((1.0 - (-x).exp()) / x).powi(2);
            assert!((gauss_markov_shape(x) / (var - cov) - 1.0).abs() < 1e-6, "x {x}");
        }
        // The peak of the Allan deviation: 0.6174·σ at τ ≈ 1.89·T_c (the same closed form,
        // maximised numerically).
        let (x_peak, g_peak) = (1..4000)
            .map(|k| k as f64 * 1e-3)
            .map(|x| (x, gauss_markov_shape(x)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!((x_peak - 1.893).abs() < 0.01, "{x_peak}");
        assert!((g_peak.sqrt() - 0.6174).abs() < 1e-3, "{}", g_peak.sqrt());
    }

    #[test]
    fn nnls_finds_the_constrained_optimum() {
        // y = 2·col0 exactly, with col1 negatively useful: p1 must stay at 0.
        let cols: Vec<[f64; 3]> = (1..8).map(|k| [1.0 / k as f64, -(k as f64), k as f64]).collect();
        let y: Vec<f64> = cols.iter().map(|c| 2.0 * c[0]).collect();
        let p = nonnegative_least_squares(&cols, &[0, 1, 2], &[1.0; 7], &y);
        assert!((p[0] - 2.0).abs() < 1e-12 && p[1] == 0.0 && p[2].abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn exact_model_curve_is_recovered() {
        // Noise-free input: the model's own Allan variances with a large ν; the fit must return
        // the model (to the correlation-time grid) with tight intervals around it.
        let truth = NoiseModel {
            white_density: 3.0,
            instability_sigma: 0.2,
            // A value on the correlation-time grid (0.005 s · 2^(64/4)), so the fit can be exact.
            correlation_time_s: 327.68,
            random_walk_density: 0.004,
        };
        let points: Vec<AllanPoint> = (0..22)
            .map(|k| {
                let m = 1u64 << k;
                let tau_s = m as f64 * 0.01;
                AllanPoint { m, tau_s, avar: truth.avar(tau_s), terms: 1, samples: 1 << 30 }
            })
            .filter(|p| p.tau_s <= 10_000.0)
            .collect();
        let fit = fit(&points).unwrap();
        assert!((fit.white_density.value / 3.0 - 1.0).abs() < 1e-3, "{:?}", fit.white_density);
        assert!(fit.white_density.contains(3.0));
        assert!(fit.instability_sigma.contains(0.2), "{:?}", fit.instability_sigma);
        assert!(fit.random_walk_density.contains(0.004), "{:?}", fit.random_walk_density);
        assert!(fit.correlation_time_s.contains(327.68), "{:?}", fit.correlation_time_s);
    }

    #[test]
    fn too_few_points_and_constant_series_are_errors() {
        let p = AllanPoint { m: 1, tau_s: 1.0, avar: 1.0, terms: 10, samples: 10 };
        assert_eq!(fit(&[p; 3]), Err(FitError::TooFewPoints { got: 3, need: 6 }));
        let zero = AllanPoint { avar: 0.0, ..p };
        assert_eq!(fit(&[zero; 8]), Err(FitError::Constant));
    }
}
