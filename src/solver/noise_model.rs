//! Sensor datasheet → covariance of the dwell averages of one survey: white noise (angle random
//! walk, noise density) and quantisation, bias instability as a first-order Gauss-Markov process,
//! rate random walk, a linear bias drift and a temperature coefficient, for the gyro and each
//! accelerometer axis.
//!
//! The parameter names and meanings are the simulator's (`src/sim/config.rs`,
//! `docs/SIMULATOR.md`), with the sensor as prefix, so one datasheet fills both. Every figure
//! defaults to 0 except the white densities: the paper's white model.
//!
//! Dwell i averages the sensor over the device-time interval I_i = [a_i, b_i] (mid-time m_i,
//! length T_i = b_i − a_i). For a stationary error with autocovariance r(Δ),
//! Cov(ȳ_i, ȳ_j) = (1/(T_i T_j))·∫_{I_i}∫_{I_j} r(s − t) dt ds
//!              = (1/(T_i T_j))·[Φ(b_i − a_j) − Φ(a_i − a_j) − Φ(b_i − b_j) + Φ(a_i − b_j)]
//! with Φ the even double antiderivative of r (Φ'' = r, Φ(0) = Φ'(0) = 0):
//! - white noise of density q (σ of a 1 s mean): r = q²·δ, Φ(x) = q²|x|/2 (the overlap length);
//! - Gauss-Markov of 1-sigma σ and correlation time τ: r = σ²·e^{−|Δ|/τ},
//!   Φ(x) = σ²τ²·(|x|/τ − 1 + e^{−|x|/τ}).
//!
//! The rate random walk (bias b(t) = q·W(t), Var grows as q²t) is not stationary; its
//! covariance min(s, t)·q² = q²·((s + t) − |s − t|)/2 integrates in closed form with
//! Φ(x) = |x|³/6 for the |s − t| part. The walk's value at the survey's first dwell start is a
//! constant common to every dwell of the sensor, absorbed by the estimated bias, so time is
//! counted from there. Likewise a linear drift of unknown rate (1-sigma d) contributes
//! d²·(m_i − m̄)(m_j − m̄), and a temperature coefficient of 1-sigma k contributes
//! k²·(θ_i − θ̄)(θ_j − θ̄) with θ the dwell's mean board temperature: both rank one, the mean
//! removed because the common part is the bias. Quantisation with step Δ is white with
//! Δ²/12 per sample when the signal noise per sample is at least about one step (the dither
//! condition the simulator's noisy sensors meet), i.e. a density² of Δ²/(12·rate).
//!
//! Pure: no IO, no clock.

use nalgebra::DMatrix;

use crate::units;

/// The error figures of one sensor axis, SI (rad/s for the gyro, m/s² for an accelerometer).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct SensorNoise {
    /// White noise density: the 1-sigma of a one-second mean (rad/√s, m/s²/√Hz).
    pub(crate) white_density: f64,
    /// Output quantisation step (0 = none).
    pub(crate) lsb: f64,
    /// Bias instability: 1-sigma of the first-order Gauss-Markov bias process.
    pub(crate) bias_instability: f64,
    /// Correlation time of the bias instability, s (> 0 when `bias_instability` > 0).
    pub(crate) bias_instability_correlation_time_s: f64,
    /// Rate random walk (bias random walk) q: the bias variance grows as q²·t (unit/√s).
    pub(crate) bias_random_walk_per_rt_s: f64,
    /// 1-sigma of an unknown linear bias rate, unit per second.
    pub(crate) bias_drift_per_s: f64,
    /// 1-sigma of the bias temperature coefficient, unit per °C.
    pub(crate) bias_temp_coeff_per_c: f64,
}

impl SensorNoise {
    /// Pure white noise of `density` (the paper's model).
    pub(crate) fn white(density: f64) -> Self {
        Self { white_density: density, ..Self::default() }
    }

    /// True when only the white density (and quantisation) is set: no time-correlated term.
    pub(crate) fn is_white(&self) -> bool {
        self.bias_instability == 0.0
            && self.bias_random_walk_per_rt_s == 0.0
            && self.bias_drift_per_s == 0.0
            && self.bias_temp_coeff_per_c == 0.0
    }
}

/// The noise of the three sensors and the sample rate (for quantisation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// The gyro (board y).
    pub(crate) gyro: SensorNoise,
    /// Each accelerometer axis (x and y have independent processes with these figures).
    pub(crate) accel: SensorNoise,
    /// Sample rate, Hz (only quantisation depends on it).
    pub(crate) sample_rate_hz: f64,
}

/// The sensor datasheet in the units and names of the daemon's `[sensors]` section (the
/// simulator's `[gyro]`/`[accel]` keys with the sensor as prefix): the one type of it, which
/// the config's `[sensors]` holds and `plan` fills from its flags. All default to 0 but the
/// two white densities, which default to the paper's sensors, and the correlation times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Datasheet {
    /// Gyro angle random walk, °/√h.
    pub gyro_arw_deg_rt_h: f64,
    /// Gyro bias instability (Gauss-Markov 1-sigma), °/h.
    pub gyro_bias_instability_dph: f64,
    /// Correlation time of the gyro bias instability, s.
    pub gyro_bias_instability_correlation_time_s: f64,
    /// Gyro rate random walk, °/h/√h.
    pub gyro_bias_random_walk_dph_rt_h: f64,
    /// Gyro linear bias drift, °/h per hour.
    pub gyro_bias_drift_dph_per_h: f64,
    /// Gyro bias temperature coefficient, °/h per °C.
    pub gyro_bias_temp_coeff_dph_per_c: f64,
    /// Gyro output quantisation step, °/h.
    pub gyro_lsb_dph: f64,
    /// Accelerometer noise density, µg/√Hz.
    pub accel_noise_ug_rt_hz: f64,
    /// Accelerometer bias instability (Gauss-Markov 1-sigma), µg.
    pub accel_bias_instability_ug: f64,
    /// Correlation time of the accelerometer bias instability, s.
    pub accel_bias_instability_correlation_time_s: f64,
    /// Accelerometer bias random walk, µg/√h.
    pub accel_bias_random_walk_ug_rt_h: f64,
    /// Accelerometer linear bias drift, µg per hour.
    pub accel_bias_drift_ug_per_h: f64,
    /// Accelerometer bias temperature coefficient, µg per °C.
    pub accel_bias_temp_coeff_ug_per_c: f64,
    /// Accelerometer output quantisation step, µg.
    pub accel_lsb_ug: f64,
}

impl Default for Datasheet {
    fn default() -> Self {
        Self {
            // The paper's FOG (0.5 °/h per 20 s mean) and accelerometer (30 µg per 20 s mean).
            gyro_arw_deg_rt_h: 0.5 * (20.0_f64 / 3600.0).sqrt(),
            gyro_bias_instability_dph: 0.0,
            gyro_bias_instability_correlation_time_s: 300.0,
            gyro_bias_random_walk_dph_rt_h: 0.0,
            gyro_bias_drift_dph_per_h: 0.0,
            gyro_bias_temp_coeff_dph_per_c: 0.0,
            gyro_lsb_dph: 0.0,
            accel_noise_ug_rt_hz: 30.0 * 20.0_f64.sqrt(),
            accel_bias_instability_ug: 0.0,
            accel_bias_instability_correlation_time_s: 300.0,
            accel_bias_random_walk_ug_rt_h: 0.0,
            accel_bias_drift_ug_per_h: 0.0,
            accel_bias_temp_coeff_ug_per_c: 0.0,
            accel_lsb_ug: 0.0,
        }
    }
}

impl Datasheet {
    /// The model in SI at `sample_rate_hz`.
    pub fn noise_model(&self, sample_rate_hz: f64) -> NoiseModel {
        let dph = units::DEG_PER_HOUR_RAD_S;
        let ug = units::MICRO_G_M_S2;
        // per √h → per √s: √h = 60 √s; per h → per s: /3600.
        NoiseModel {
            gyro: SensorNoise {
                white_density: units::arw_deg_rt_h_to_rad_rt_s(self.gyro_arw_deg_rt_h),
                lsb: self.gyro_lsb_dph * dph,
                bias_instability: self.gyro_bias_instability_dph * dph,
                bias_instability_correlation_time_s: self.gyro_bias_instability_correlation_time_s,
                bias_random_walk_per_rt_s: self.gyro_bias_random_walk_dph_rt_h * dph / 60.0,
                bias_drift_per_s: self.gyro_bias_drift_dph_per_h * dph / 3600.0,
                bias_temp_coeff_per_c: self.gyro_bias_temp_coeff_dph_per_c * dph,
            },
            accel: SensorNoise {
                white_density: units::ug_rt_hz_to_m_s2_rt_hz(self.accel_noise_ug_rt_hz),
                lsb: self.accel_lsb_ug * ug,
                bias_instability: self.accel_bias_instability_ug * ug,
                bias_instability_correlation_time_s: self.accel_bias_instability_correlation_time_s,
                bias_random_walk_per_rt_s: self.accel_bias_random_walk_ug_rt_h * ug / 60.0,
                bias_drift_per_s: self.accel_bias_drift_ug_per_h * ug / 3600.0,
                bias_temp_coeff_per_c: self.accel_bias_temp_coeff_ug_per_c * ug,
            },
            sample_rate_hz,
        }
    }
}

/// The device-time interval a dwell averaged over, s, and its mean board temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Interval {
    pub(crate) start_s: f64,
    /// End, s (> start).
    pub(crate) end_s: f64,
    /// Mean board temperature, °C, if measured.
    pub(crate) temperature_c: Option<f64>,
}

impl Interval {
    /// The interval of a dwell of `duration_s` centred on `mid_s`.
    pub(crate) fn centred(mid_s: f64, duration_s: f64, temperature_c: Option<f64>) -> Self {
        Self { start_s: mid_s - 0.5 * duration_s, end_s: mid_s + 0.5 * duration_s, temperature_c }
    }

    /// Length, s.
    pub(crate) fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }

    /// Mid-time, s.
    pub(crate) fn mid_s(&self) -> f64 {
        0.5 * (self.start_s + self.end_s)
    }
}

/// u − 1 + e^{−u} for u ≥ 0, accurate also for small u (where it is u²/2 − u³/6 + …).
fn gm_phi(u: f64) -> f64 {
    if u < 0.1 {
        // Taylor series to u⁹: the next term is below 1e-17 relative at u = 0.1.
        let mut term = u * u / 2.0;
        let mut sum = 0.0;
        for k in 3..=10 {
            sum += term;
            term *= -u / f64::from(k);
        }
        sum
    } else {
        u + (-u).exp_m1()
    }
}

/// The bracket Φ(b_i − a_j) − Φ(a_i − a_j) − Φ(b_i − b_j) + Φ(a_i − b_j) of a kernel's Φ.
fn bracket(phi: impl Fn(f64) -> f64, i: &Interval, j: &Interval) -> f64 {
    phi(i.end_s - j.start_s) - phi(i.start_s - j.start_s) - phi(i.end_s - j.end_s)
        + phi(i.start_s - j.end_s)
}

/// ∫_{I}∫_{J} e^{−|s−t|/τ} ds dt.
pub(crate) fn gauss_markov_double_integral(i: &Interval, j: &Interval, tau_s: f64) -> f64 {
    bracket(|x| tau_s * tau_s * gm_phi(x.abs() / tau_s), i, j)
}

/// ∫_{I}∫_{J} min(s − t0, t − t0) ds dt, both intervals after `t0`.
pub(crate) fn random_walk_double_integral(i: &Interval, j: &Interval, t0: f64) -> f64 {
    let (a, b) = (i.start_s - t0, i.end_s - t0);
    let (c, d) = (j.start_s - t0, j.end_s - t0);
    // min(s, t) = (s + t − |s − t|)/2.
    let linear = 0.5 * ((d - c) * (b * b - a * a) + (b - a) * (d * d - c * c));
    let abs = bracket(|x| x.abs().powi(3) / 6.0, i, j);
    0.5 * (linear - abs)
}

/// Overlap length of two intervals, s.
pub(crate) fn overlap_s(i: &Interval, j: &Interval) -> f64 {
    (i.end_s.min(j.end_s) - i.start_s.max(j.start_s)).max(0.0)
}

/// Covariance matrix (n × n) of the n dwell averages of one sensor axis.
pub(crate) fn sensor_covariance(
    noise: &SensorNoise,
    intervals: &[Interval],
    sample_rate_hz: f64,
) -> DMatrix<f64> {
    let n = intervals.len();
    let t0 = intervals.iter().map(|i| i.start_s).fold(f64::INFINITY, f64::min);
    let mean_mid = intervals.iter().map(Interval::mid_s).sum::<f64>() / n.max(1) as f64;
    let temperatures: Option<Vec<f64>> = intervals.iter().map(|i| i.temperature_c).collect();
    let mean_temp = temperatures.as_ref().map(|t| t.iter().sum::<f64>() / n.max(1) as f64);
    let quant = if noise.lsb > 0.0 && sample_rate_hz > 0.0 {
        noise.lsb * noise.lsb / (12.0 * sample_rate_hz)
    } else {
        0.0
    };
    let white = noise.white_density * noise.white_density + quant;
    let gm = noise.bias_instability * noise.bias_instability;
    let tau = noise.bias_instability_correlation_time_s;
    let rw = noise.bias_random_walk_per_rt_s * noise.bias_random_walk_per_rt_s;
    let drift = noise.bias_drift_per_s * noise.bias_drift_per_s;
    let temp = noise.bias_temp_coeff_per_c * noise.bias_temp_coeff_per_c;
    // Per-interval factors of the Gauss-Markov integral of two disjoint intervals i before j:
    // τ²·(1 − e^{−T_i/τ})·(1 − e^{−T_j/τ})·e^{−(a_j − b_i)/τ}, one exponential per pair.
    let gm_edge: Vec<f64> = if gm > 0.0 {
        intervals.iter().map(|i| -(-i.duration_s() / tau).exp_m1()).collect()
    } else {
        Vec::new()
    };
    let mut out = DMatrix::zeros(n, n);
    for r in 0..n {
        for c in r..n {
            let (i, j) = (&intervals[r], &intervals[c]);
            let norm = 1.0 / (i.duration_s() * j.duration_s());
            let mut v = white * overlap_s(i, j) * norm;
            if gm > 0.0 {
                let integral = if i.end_s <= j.start_s {
                    tau * tau * gm_edge[r] * gm_edge[c] * (-(j.start_s - i.end_s) / tau).exp()
                } else if j.end_s <= i.start_s {
                    tau * tau * gm_edge[r] * gm_edge[c] * (-(i.start_s - j.end_s) / tau).exp()
                } else {
                    gauss_markov_double_integral(i, j, tau)
                };
                v += gm * integral * norm;
            }
            if rw > 0.0 {
                v += rw * random_walk_double_integral(i, j, t0) * norm;
            }
            if drift > 0.0 {
                v += drift * (i.mid_s() - mean_mid) * (j.mid_s() - mean_mid);
            }
            if let (true, Some(t), Some(m)) = (temp > 0.0, temperatures.as_ref(), mean_temp) {
                v += temp * (t[r] - m) * (t[c] - m);
            }
            out[(r, c)] = v;
            out[(c, r)] = v;
        }
    }
    out
}

impl NoiseModel {
    /// The paper's model: white noise only.
    pub(crate) fn white(gyro_density: f64, accel_density: f64) -> Self {
        Self {
            gyro: SensorNoise::white(gyro_density),
            accel: SensorNoise::white(accel_density),
            sample_rate_hz: 0.0,
        }
    }

    /// True when no sensor has a time-correlated term.
    pub(crate) fn is_white(&self) -> bool {
        self.gyro.is_white() && self.accel.is_white()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn intervals() -> Vec<Interval> {
        // Four 10 s dwells with 3 s moves, one repeated position without a move, and an
        // overlapping pair (not a real survey, but the formulas must hold for any intervals).
        vec![
            Interval { start_s: 0.0, end_s: 10.0, temperature_c: None },
            Interval { start_s: 13.0, end_s: 23.0, temperature_c: None },
            Interval { start_s: 23.0, end_s: 33.0, temperature_c: None },
            Interval { start_s: 40.0, end_s: 60.0, temperature_c: None },
            Interval { start_s: 50.0, end_s: 55.0, temperature_c: None },
        ]
    }

    /// Numerical double integral by the midpoint rule on a fine grid (independent of Φ).
    fn numeric(i: &Interval, j: &Interval, k: impl Fn(f64, f64) -> f64) -> f64 {
        let steps = 800;
        let (hi, hj) = (i.duration_s() / steps as f64, j.duration_s() / steps as f64);
        let mut sum = 0.0;
        for p in 0..steps {
            let s = i.start_s + (p as f64 + 0.5) * hi;
            for q in 0..steps {
                let t = j.start_s + (q as f64 + 0.5) * hj;
                sum += k(s, t);
            }
        }
        sum * hi * hj
    }

    #[test]
    fn closed_forms_match_numerical_integration() {
        let iv = intervals();
        for i in &iv {
            for j in &iv {
                let tau = 30.0;
                let gm = gauss_markov_double_integral(i, j, tau);
                let gm_num = numeric(i, j, |s, t| (-(s - t).abs() / tau).exp());
                // Midpoint rule: relative error O(h²/τ²) with a kink on the diagonal; 1e-4 is
                // generous for h = 0.0125..0.025 s.
                assert!((gm - gm_num).abs() < 1e-4 * gm_num.abs().max(1.0), "{gm} {gm_num}");
                let rw = random_walk_double_integral(i, j, 0.0);
                let rw_num = numeric(i, j, f64::min);
                assert!((rw - rw_num).abs() < 1e-5 * rw_num.abs(), "{rw} {rw_num}");
            }
        }
        // A very long correlation time: e^{−|Δ|/τ} → 1, the integral → T_i·T_j (series branch).
        let (a, b) = (&iv[0], &iv[3]);
        let v = gauss_markov_double_integral(a, b, 1e9);
        assert!((v - 200.0).abs() < 1e-5, "{v}");
    }

    #[test]
    fn white_part_is_density_squared_over_duration() {
        let iv = intervals();
        let noise = SensorNoise::white(2.0);
        let c = sensor_covariance(&noise, &iv, 100.0);
        assert!((c[(0, 0)] - 4.0 / 10.0).abs() < 1e-15);
        assert_eq!(c[(0, 1)], 0.0);
        // [40, 60] and [50, 55] overlap for 5 s: 4·5/(20·5).
        assert!((c[(3, 4)] - 0.2).abs() < 1e-15);
    }

    #[test]
    fn covariance_of_simulated_processes_matches_the_closed_form() {
        // Monte Carlo of the processes themselves (exact discretisation at 0.05 s, averages by
        // the midpoint of each step), independent of the Φ algebra. With n = 4000 trials the
        // sample covariance of elements (i, j) has standard error
        // √((C_ii·C_jj + C_ij²)/n) ≤ √(2/n)·max C_ii ≈ 2.2 % of the largest variance; the
        // tolerance is 5 standard errors (10 %, every element of a 5 × 5 matrix tested, so a
        // single 5-sigma deviation among 15 has chance < 1e-5). The discretisation error is
        // O(dt/T) ≈ 0.5 %.
        let iv = intervals();
        let noise = SensorNoise {
            white_density: 0.0,
            bias_instability: 1.0,
            bias_instability_correlation_time_s: 20.0,
            bias_random_walk_per_rt_s: 0.3,
            ..SensorNoise::default()
        };
        let expected = sensor_covariance(&SensorNoise { white_density: 1e-12, ..noise }, &iv, 0.0);
        let dt = 0.05;
        let steps = (60.0 / dt) as usize;
        let trials = 4000;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut sums = DMatrix::<f64>::zeros(iv.len(), iv.len());
        let mut means = vec![0.0; iv.len()];
        for _ in 0..trials {
            let mut gm: f64 = StandardNormal.sample(&mut rng);
            let mut walk = 0.0;
            let mut avg = vec![0.0; iv.len()];
            for k in 0..steps {
                let t = (k as f64 + 0.5) * dt;
                // Values at the step's midpoint: half a step from the previous grid point.
                let n1: f64 = StandardNormal.sample(&mut rng);
                let n2: f64 = StandardNormal.sample(&mut rng);
                let half = (-0.5 * dt / 20.0_f64).exp();
                let gm_mid = half * gm + (1.0 - half * half).sqrt() * n1;
                let walk_mid = walk + 0.3 * (0.5 * dt).sqrt() * n2;
                let value = gm_mid + walk_mid;
                for (slot, i) in iv.iter().enumerate() {
                    if t > i.start_s && t < i.end_s {
                        avg[slot] += value * dt / i.duration_s();
                    }
                }
                // Second half step from the midpoint to the next grid point.
                let n3: f64 = StandardNormal.sample(&mut rng);
                let n4: f64 = StandardNormal.sample(&mut rng);
                gm = half * gm_mid + (1.0 - half * half).sqrt() * n3;
                walk = walk_mid + 0.3 * (0.5 * dt).sqrt() * n4;
            }
            for a in 0..iv.len() {
                means[a] += avg[a] / trials as f64;
                for b in 0..iv.len() {
                    sums[(a, b)] += avg[a] * avg[b] / trials as f64;
                }
            }
        }
        let scale = expected.diagonal().max();
        for a in 0..iv.len() {
            for b in 0..iv.len() {
                // The walk starts at 0 at t0 = 0 here, as the closed form assumes.
                let sample = sums[(a, b)] - means[a] * means[b];
                let e = expected[(a, b)];
                assert!(
                    (sample - e).abs() < 0.10 * scale,
                    "element ({a},{b}): sample {sample:.4} expected {e:.4}"
                );
            }
        }
    }

    #[test]
    fn rank_one_terms_and_datasheet_units() {
        let iv: Vec<Interval> = [(0.0, 25.0), (20.0, 30.0), (40.0, 35.0)]
            .iter()
            .map(|&(m, t)| Interval::centred(m, 10.0, Some(t)))
            .collect();
        let drift = SensorNoise { bias_drift_per_s: 2.0, ..SensorNoise::default() };
        let c = sensor_covariance(&drift, &iv, 0.0);
        // Mid-times 0, 20, 40 about their mean 20: −20, 0, 20.
        assert!((c[(0, 2)] + 4.0 * 400.0).abs() < 1e-9);
        assert!(c[(1, 1)].abs() < 1e-12);
        let temp = SensorNoise { bias_temp_coeff_per_c: 0.5, ..SensorNoise::default() };
        let c = sensor_covariance(&temp, &iv, 0.0);
        // Temperatures 25, 30, 35 about their mean 30: (−5)²·0.5².
        assert!((c[(0, 0)] - 0.25 * 25.0).abs() < 1e-12);
        // Datasheet conversions: 1 °/h/√h = 1/60 °/h/√s; 1 °/h/h = 1/3600 °/h/s.
        let sheet = Datasheet {
            gyro_bias_random_walk_dph_rt_h: 60.0,
            gyro_bias_drift_dph_per_h: 3600.0,
            ..Datasheet::default()
        };
        let m = sheet.noise_model(100.0);
        let dph = units::DEG_PER_HOUR_RAD_S;
        assert!((m.gyro.bias_random_walk_per_rt_s - dph).abs() < 1e-20);
        assert!((m.gyro.bias_drift_per_s - dph).abs() < 1e-20);
        assert!(Datasheet::default().noise_model(100.0).is_white());
    }
}
