//! The sensor physics: true Earth rate and gravity seen by the indexed board, and the error
//! model of the gyro and accelerometers (noise, bias processes, temperature, scale, quantisation).
//!
//! Implemented from the reference's rotations, independently of `crate::solver`, so the simulator
//! stays an independent truth. Pure: time is a parameter, randomness comes from a seeded RNG.

use nalgebra::{Matrix3, Vector3};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::config::SimConfig;
use crate::units;

/// Passive rotation about x by `a` rad (the reference's Rx).
pub(crate) fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// Passive rotation about y by `a` rad (the reference's Ry).
pub(crate) fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// Passive rotation about z by `a` rad (the reference's Rz).
pub(crate) fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// C_LB = Rx(roll)·Ry(pitch)·Rz(yaw): maps local (NWU) vectors to the body frame.
pub fn dcm_local_to_body(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Matrix3<f64> {
    rx(roll_rad) * ry(pitch_rad) * rz(yaw_rad)
}

/// Earth rate in the local NWU frame, rad/s.
pub fn earth_rate_local_rad_s(latitude_rad: f64) -> Vector3<f64> {
    units::EARTH_RATE_RAD_S * Vector3::new(latitude_rad.cos(), 0.0, latitude_rad.sin())
}

/// Specific force at rest in the local NWU frame (up is +g), m/s².
pub fn specific_force_local_m_s2(gravity_m_s2: f64) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, gravity_m_s2)
}

/// Body-to-board rotation at board angle θ: v_board = Rz(−θ)·v_body.
pub fn body_to_board(board_angle_rad: f64) -> Matrix3<f64> {
    rz(-board_angle_rad)
}

/// Rounds `value` to a multiple of `lsb` (no rounding for `lsb == 0`).
pub(crate) fn quantise(value: f64, lsb: f64) -> f64 {
    if lsb > 0.0 { (value / lsb).round() * lsb } else { value }
}

/// One reading of the three sensors, SI.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// Gyro about board y, rad/s.
    pub gyro_rad_s: f64,
    /// Accelerometer along board x, m/s².
    pub accel_x_m_s2: f64,
    /// Accelerometer along board y, m/s².
    pub accel_y_m_s2: f64,
}

impl std::ops::Add for Reading {
    type Output = Reading;
    fn add(self, o: Reading) -> Reading {
        Reading {
            gyro_rad_s: self.gyro_rad_s + o.gyro_rad_s,
            accel_x_m_s2: self.accel_x_m_s2 + o.accel_x_m_s2,
            accel_y_m_s2: self.accel_y_m_s2 + o.accel_y_m_s2,
        }
    }
}

#[cfg(test)]
/// Error-free readings at board angle θ for body-frame Earth rate and specific force.
pub(crate) fn ideal_reading(
    earth_rate_body_rad_s: &Vector3<f64>,
    specific_force_body_m_s2: &Vector3<f64>,
    board_angle_rad: f64,
) -> Reading {
    let c = body_to_board(board_angle_rad);
    let w = c * earth_rate_body_rad_s;
    let f = c * specific_force_body_m_s2;
    Reading { gyro_rad_s: w.y, accel_x_m_s2: f.x, accel_y_m_s2: f.y }
}

/// The board temperature: first-order approach from the start to the ambient temperature, °C.
pub fn board_temperature_c(config: &SimConfig, t_s: f64) -> f64 {
    let t = &config.temperature;
    t.ambient_c + (t.start_c - t.ambient_c) * (-t_s / t.time_constant_s).exp()
}

/// A bias that wanders: random walk + first-order Gauss-Markov + linear drift, propagated with
/// the exact discretisation for any step, so the result does not depend on the sample rate.
#[derive(Debug, Clone)]
struct WanderingBias {
    random_walk_per_rt_s: f64,
    markov_sigma: f64,
    markov_tau_s: f64,
    drift_per_s: f64,
    walk: f64,
    markov: f64,
}

impl WanderingBias {
    /// A bias at rest from datasheet figures in the sensor's own unit (`unit_si` converts one
    /// of it to SI): random walk per √h, instability, its correlation time, drift per hour.
    fn from_datasheet(
        random_walk_per_rt_h: f64,
        instability: f64,
        correlation_time_s: f64,
        drift_per_h: f64,
        unit_si: f64,
    ) -> Self {
        Self {
            // per √h → per √s: √h = 60 √s.
            random_walk_per_rt_s: random_walk_per_rt_h * unit_si / 60.0,
            markov_sigma: instability * unit_si,
            markov_tau_s: correlation_time_s,
            drift_per_s: drift_per_h * unit_si / 3600.0,
            walk: 0.0,
            markov: 0.0,
        }
    }

    fn value(&self, t_s: f64) -> f64 {
        self.walk + self.markov + self.drift_per_s * t_s
    }

    fn step(&mut self, dt_s: f64, rng: &mut ChaCha8Rng) {
        if dt_s <= 0.0 {
            return;
        }
        if self.random_walk_per_rt_s > 0.0 {
            self.walk += self.random_walk_per_rt_s * dt_s.sqrt() * normal(rng);
        }
        if self.markov_sigma > 0.0 {
            let phi = (-dt_s / self.markov_tau_s).exp();
            self.markov =
                phi * self.markov + self.markov_sigma * (1.0 - phi * phi).sqrt() * normal(rng);
        }
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// The error model of the three sensors, SI. Draws from its own RNG stream.
#[derive(Debug, Clone)]
pub struct SensorModel {
    gyro_density: f64,
    accel_density: f64,
    gyro_turn_on: f64,
    accel_turn_on: [f64; 2],
    gyro_temp_coeff: f64,
    accel_temp_coeff: f64,
    reference_c: f64,
    gyro_lsb: f64,
    accel_lsb: f64,
    gyro_matrix: Matrix3<f64>,
    accel_matrix: Matrix3<f64>,
    gyro_wander: WanderingBias,
    accel_wander: [WanderingBias; 2],
    last_t_s: f64,
    rng: ChaCha8Rng,
}

impl SensorModel {
    /// Builds the model; the random turn-on parts of the biases are drawn here from `rng`.
    pub fn new(config: &SimConfig, mut rng: ChaCha8Rng) -> Self {
        let g = &config.gyro;
        let a = &config.accel;
        let dph = units::DEG_PER_HOUR_RAD_S;
        let ug = units::MICRO_G_M_S2;
        let gyro_turn_on = (g.bias_dph + g.bias_repeatability_dph * normal(&mut rng)) * dph;
        let accel_turn_on = [
            (a.bias_x_ug + a.bias_repeatability_ug * normal(&mut rng)) * ug,
            (a.bias_y_ug + a.bias_repeatability_ug * normal(&mut rng)) * ug,
        ];
        let accel_wander = WanderingBias::from_datasheet(
            a.bias_random_walk_ug_rt_h,
            a.bias_instability_ug,
            a.bias_instability_correlation_time_s,
            a.bias_drift_ug_per_h,
            ug,
        );
        let mut model = Self {
            gyro_density: units::arw_deg_rt_h_to_rad_rt_s(g.arw_deg_rt_h),
            accel_density: units::ug_rt_hz_to_m_s2_rt_hz(a.noise_ug_rt_hz),
            gyro_turn_on,
            accel_turn_on,
            gyro_temp_coeff: g.bias_temp_coeff_dph_per_c * dph,
            accel_temp_coeff: a.bias_temp_coeff_ug_per_c * ug,
            reference_c: config.temperature.reference_c,
            gyro_lsb: g.lsb_dph * dph,
            accel_lsb: a.lsb_ug * ug,
            gyro_matrix: Matrix3::from_fn(|r, c| g.matrix[r][c]),
            accel_matrix: Matrix3::from_fn(|r, c| a.matrix[r][c]),
            gyro_wander: WanderingBias::from_datasheet(
                g.bias_random_walk_dph_rt_h,
                g.bias_instability_dph,
                g.bias_instability_correlation_time_s,
                g.bias_drift_dph_per_h,
                dph,
            ),
            accel_wander: [accel_wander.clone(), accel_wander],
            last_t_s: 0.0,
            rng,
        };
        // Start the Gauss-Markov parts in their stationary distribution.
        let gm = model.gyro_wander.markov_sigma;
        model.gyro_wander.markov = gm * normal(&mut model.rng);
        for axis in 0..2 {
            let s = model.accel_wander[axis].markov_sigma;
            model.accel_wander[axis].markov = s * normal(&mut model.rng);
        }
        model
    }

    /// Draws the noise from here on from `rng` (a station's own stream); the biases and their
    /// wander go on as they were.
    pub(crate) fn reseed(&mut self, rng: ChaCha8Rng) {
        self.rng = rng;
    }

    /// Turn-on biases (gyro, accel x, accel y) in the board frame at the reference temperature.
    pub(crate) fn turn_on_bias(&self) -> Reading {
        Reading {
            gyro_rad_s: self.gyro_turn_on,
            accel_x_m_s2: self.accel_turn_on[0],
            accel_y_m_s2: self.accel_turn_on[1],
        }
    }

    /// The total bias at time `t_s` and board temperature `temperature_c` (no noise).
    pub(crate) fn bias(&self, t_s: f64, temperature_c: f64) -> Reading {
        let dt_c = temperature_c - self.reference_c;
        Reading {
            gyro_rad_s: self.gyro_turn_on
                + self.gyro_wander.value(t_s)
                + self.gyro_temp_coeff * dt_c,
            accel_x_m_s2: self.accel_turn_on[0]
                + self.accel_wander[0].value(t_s)
                + self.accel_temp_coeff * dt_c,
            accel_y_m_s2: self.accel_turn_on[1]
                + self.accel_wander[1].value(t_s)
                + self.accel_temp_coeff * dt_c,
        }
    }

    /// One measured sample at device time `t_s` (non-decreasing between calls), sampled at
    /// `rate_hz`, for the true board-frame rate and specific force, plus a disturbance (vibration)
    /// already in sensor axes.
    pub fn measure(
        &mut self,
        t_s: f64,
        rate_hz: f64,
        rate_board_rad_s: &Vector3<f64>,
        force_board_m_s2: &Vector3<f64>,
        temperature_c: f64,
        disturbance: Reading,
    ) -> Reading {
        let dt = t_s - self.last_t_s;
        self.last_t_s = self.last_t_s.max(t_s);
        self.gyro_wander.step(dt, &mut self.rng);
        for axis in 0..2 {
            self.accel_wander[axis].step(dt, &mut self.rng);
        }
        let w = self.gyro_matrix * rate_board_rad_s;
        let f = self.accel_matrix * force_board_m_s2;
        let bias = self.bias(t_s, temperature_c);
        let gyro_sigma = units::white_noise_sample_sigma(self.gyro_density, rate_hz);
        let accel_sigma = units::white_noise_sample_sigma(self.accel_density, rate_hz);
        let noise = Reading {
            gyro_rad_s: gyro_sigma * normal(&mut self.rng),
            accel_x_m_s2: accel_sigma * normal(&mut self.rng),
            accel_y_m_s2: accel_sigma * normal(&mut self.rng),
        };
        let raw = Reading { gyro_rad_s: w.y, accel_x_m_s2: f.x, accel_y_m_s2: f.y }
            + bias
            + noise
            + disturbance;
        Reading {
            gyro_rad_s: quantise(raw.gyro_rad_s, self.gyro_lsb),
            accel_x_m_s2: quantise(raw.accel_x_m_s2, self.accel_lsb),
            accel_y_m_s2: quantise(raw.accel_y_m_s2, self.accel_lsb),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn index_readings_follow_the_reference_sign_table() {
        // An arbitrary attitude so every component is distinct and non-zero.
        let c = dcm_local_to_body(0.3, -0.7, 1.1);
        let w = c * earth_rate_local_rad_s(0.9);
        let f = c * specific_force_local_m_s2(9.81);
        let expected = [(w.y, f.x, f.y), (w.x, -f.y, f.x), (-w.y, -f.x, -f.y), (-w.x, f.y, -f.x)];
        for (n, (g, ax, ay)) in expected.into_iter().enumerate() {
            let r = ideal_reading(&w, &f, n as f64 * FRAC_PI_2);
            assert!((r.gyro_rad_s - g).abs() < 1e-18, "gyro at index {n}");
            assert!((r.accel_x_m_s2 - ax).abs() < 1e-12, "accel x at index {n}");
            assert!((r.accel_y_m_s2 - ay).abs() < 1e-12, "accel y at index {n}");
        }
    }

    #[test]
    fn board_rotation_at_the_indices_is_the_papers_c_n() {
        let c1 = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!((body_to_board(FRAC_PI_2) - c1).norm() < 1e-15);
        let c3 = Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!((body_to_board(3.0 * FRAC_PI_2) - c3).norm() < 1e-15);
    }

    #[test]
    fn level_tool_sees_gravity_up_and_earth_rate_north() {
        // Level, yaw 0: body = local, so f_B = (0,0,g) and w_B = Ω(cos φ, 0, sin φ).
        let c = dcm_local_to_body(0.0, 0.0, 0.0);
        let lat = 60.5_f64.to_radians();
        let w = c * earth_rate_local_rad_s(lat);
        assert!((w.x - units::EARTH_RATE_RAD_S * lat.cos()).abs() < 1e-18);
        // Yaw turns North toward West: at yaw 90° body x points West, so w_B.x = 0 and
        // w_B.y = −Ω cos φ (North is then along body −y).
        let w = dcm_local_to_body(0.0, 0.0, FRAC_PI_2) * earth_rate_local_rad_s(lat);
        assert!(w.x.abs() < 1e-18);
        assert!((w.y + units::EARTH_RATE_RAD_S * lat.cos()).abs() < 1e-18);
    }

    #[test]
    fn noise_free_model_is_ideal_plus_bias_and_quantised() {
        let mut config = SimConfig::default();
        config.gyro.arw_deg_rt_h = 0.0;
        config.accel.noise_ug_rt_hz = 0.0;
        config.accel.lsb_ug = 10.0;
        let mut m = SensorModel::new(&config, ChaCha8Rng::seed_from_u64(1));
        let w = Vector3::new(1e-5, 2e-5, 3e-5);
        let f = Vector3::new(0.1, 0.2, 9.8);
        let r = m.measure(1.0, 100.0, &w, &f, 25.0, Reading::default());
        let lsb = 10.0 * units::MICRO_G_M_S2;
        let ax = 0.1 + 5000.0 * units::MICRO_G_M_S2;
        assert!((r.accel_x_m_s2 - ax).abs() <= lsb / 2.0 + 1e-15);
        assert!((r.accel_x_m_s2 / lsb - (r.accel_x_m_s2 / lsb).round()).abs() < 1e-9);
        let g = 2e-5 + 10.0 * units::DEG_PER_HOUR_RAD_S;
        assert!((r.gyro_rad_s - g).abs() <= 0.0005 * units::DEG_PER_HOUR_RAD_S + 1e-18);
    }

    #[test]
    fn temperature_coefficient_and_drift_move_the_bias() {
        let mut config = SimConfig::default();
        config.gyro.bias_temp_coeff_dph_per_c = 0.5;
        config.gyro.bias_drift_dph_per_h = 2.0;
        let m = SensorModel::new(&config, ChaCha8Rng::seed_from_u64(1));
        let b0 = m.bias(0.0, 25.0).gyro_rad_s;
        let b1 = m.bias(3600.0, 27.0).gyro_rad_s;
        let expected = (2.0 + 0.5 * 2.0) * units::DEG_PER_HOUR_RAD_S;
        assert!((b1 - b0 - expected).abs() < 1e-15);
    }

    #[test]
    fn random_walk_variance_grows_linearly_with_time() {
        // 400 independent models; after one hour the walk's variance is q²·t. The sample
        // variance of 400 normals has relative std √(2/399) ≈ 7 %; 25 % is > 3.5 sigma.
        let mut config = SimConfig::default();
        config.accel.bias_random_walk_ug_rt_h = 50.0;
        let mut values = Vec::new();
        for seed in 0..400 {
            let mut m = SensorModel::new(&config, ChaCha8Rng::seed_from_u64(seed));
            // Two unequal steps: the exact discretisation must not care.
            m.accel_wander[0].step(600.0, &mut m.rng);
            m.accel_wander[0].step(3000.0, &mut m.rng);
            values.push(m.accel_wander[0].walk / units::MICRO_G_M_S2);
        }
        let var = values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64;
        assert!((var / 2500.0 - 1.0).abs() < 0.25, "variance {var} µg², expected 2500");
    }

    #[test]
    fn board_temperature_approaches_ambient() {
        let mut config = SimConfig::default();
        config.temperature.start_c = 20.0;
        config.temperature.ambient_c = 60.0;
        config.temperature.time_constant_s = 100.0;
        assert_eq!(board_temperature_c(&config, 0.0), 20.0);
        let t = board_temperature_c(&config, 100.0);
        assert!((t - (60.0 - 40.0 / std::f64::consts::E)).abs() < 1e-12);
    }
}
