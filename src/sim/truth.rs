//! The truth the simulator plays: attitude, survey angles, site, turn-on biases and index
//! geometry, as a serde record (`--truth PATH` writes it as JSON).

use serde::{Deserialize, Serialize};

use super::config::{MotorDirection, SimConfig};
use super::physics;
use crate::units;

/// Everything a test needs to judge a survey of the simulated sonde.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// The seed the simulator runs with.
    pub seed: u64,
    /// The true attitude.
    pub attitude: AttitudeTruth,
    /// The site.
    pub site: SiteTruth,
    /// Turn-on biases in the board frame at the reference temperature (device time 0). With
    /// drift, random walk or a temperature coefficient configured the bias moves from these.
    pub biases: BiasTruth,
    /// Index geometry.
    pub motor: MotorTruth,
    /// Earth rate in the body frame, rad/s (C_LB·w_L).
    pub earth_rate_body_rad_s: [f64; 3],
    /// Specific force in the body frame, m/s² (C_LB·f_L).
    pub specific_force_body_m_s2: [f64; 3],
}

/// The true attitude in the paper's convention and in survey angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttitudeTruth {
    /// C_LB = Rx(roll)·Ry(pitch)·Rz(yaw), local NWU to body, rows.
    pub dcm_local_to_body: [[f64; 3]; 3],
    /// Roll, degrees (as configured).
    pub roll_deg: f64,
    /// Pitch, degrees (as configured).
    pub pitch_deg: f64,
    /// Yaw, degrees (as configured; turns North toward West).
    pub yaw_deg: f64,
    /// Inclination of the tool (body z) axis from the upward vertical, degrees, 0..180:
    /// acos of C_LB[2][2].
    pub inclination_deg: f64,
    /// Azimuth of the horizontal projection of the tool (body z) axis, degrees clockwise from
    /// true North (toward East), 0..360: atan2(−z_W, z_N) where (z_N, z_W, z_U) is body z in
    /// the local NWU frame (the third row of C_LB). 0 when the axis is vertical (undefined).
    pub azimuth_deg: f64,
}

/// The site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteTruth {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Gravity used, m/s².
    pub gravity_m_s2: f64,
    /// Earth rate used, rad/s.
    pub earth_rate_rad_s: f64,
}

/// Turn-on biases, board frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasTruth {
    /// Gyro (board y), rad/s.
    pub gyro_rad_s: f64,
    /// Gyro, °/h.
    pub gyro_dph: f64,
    /// Accelerometer x, m/s².
    pub accel_x_m_s2: f64,
    /// Accelerometer x, µg.
    pub accel_x_ug: f64,
    /// Accelerometer y, m/s².
    pub accel_y_m_s2: f64,
    /// Accelerometer y, µg.
    pub accel_y_ug: f64,
}

/// Index geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotorTruth {
    /// Turning direction.
    pub direction: MotorDirection,
    /// Mean true board angle θ of each index (direction applied), degrees. Each stop adds a
    /// random error of `stop_angle_sigma_deg`.
    pub board_angles_deg: Vec<f64>,
    /// 1-sigma stop-angle error, degrees.
    pub stop_angle_sigma_deg: f64,
}

impl AttitudeTruth {
    /// From Euler angles in degrees.
    pub fn from_euler_deg(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Self {
        let c = physics::dcm_local_to_body(
            roll_deg.to_radians(),
            pitch_deg.to_radians(),
            yaw_deg.to_radians(),
        );
        let z = c.row(2);
        let inclination_deg = z[2].clamp(-1.0, 1.0).acos().to_degrees();
        let horizontal = z[0].hypot(z[1]);
        let azimuth_deg = if horizontal < 1e-12 {
            0.0
        } else {
            (-z[1]).atan2(z[0]).to_degrees().rem_euclid(360.0)
        };
        Self {
            dcm_local_to_body: std::array::from_fn(|r| std::array::from_fn(|k| c[(r, k)])),
            roll_deg,
            pitch_deg,
            yaw_deg,
            inclination_deg,
            azimuth_deg,
        }
    }
}

impl Truth {
    /// The truth of `config`, with the turn-on biases the sensor model drew.
    pub fn new(config: &SimConfig, turn_on_bias: physics::Reading) -> Self {
        let a = &config.attitude;
        let attitude = AttitudeTruth::from_euler_deg(a.roll_deg, a.pitch_deg, a.yaw_deg);
        let c = nalgebra::Matrix3::from_fn(|r, k| attitude.dcm_local_to_body[r][k]);
        let gravity = config.gravity_m_s2();
        let lat = config.site.latitude_deg.to_radians();
        let w = c * physics::earth_rate_local_rad_s(lat);
        let f = c * physics::specific_force_local_m_s2(gravity);
        let sign = match config.motor.direction {
            MotorDirection::Positive => 1.0,
            MotorDirection::Negative => -1.0,
        };
        Self {
            seed: config.seed,
            attitude,
            site: SiteTruth {
                latitude_deg: config.site.latitude_deg,
                gravity_m_s2: gravity,
                earth_rate_rad_s: units::EARTH_RATE_RAD_S,
            },
            biases: BiasTruth {
                gyro_rad_s: turn_on_bias.gyro_rad_s,
                gyro_dph: turn_on_bias.gyro_rad_s / units::DEG_PER_HOUR_RAD_S,
                accel_x_m_s2: turn_on_bias.accel_x_m_s2,
                accel_x_ug: turn_on_bias.accel_x_m_s2 / units::MICRO_G_M_S2,
                accel_y_m_s2: turn_on_bias.accel_y_m_s2,
                accel_y_ug: turn_on_bias.accel_y_m_s2 / units::MICRO_G_M_S2,
            },
            motor: MotorTruth {
                direction: config.motor.direction,
                board_angles_deg: config.motor.index_angles_deg.iter().map(|d| sign * d).collect(),
                stop_angle_sigma_deg: config.motor.stop_angle_sigma_deg,
            },
            earth_rate_body_rad_s: [w.x, w.y, w.z],
            specific_force_body_m_s2: [f.x, f.y, f.z],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survey_angles_of_simple_attitudes() {
        // Level, yaw 0: tool axis straight up.
        let t = AttitudeTruth::from_euler_deg(0.0, 0.0, 0.0);
        assert!(t.inclination_deg.abs() < 1e-12);
        // Pitch 90°: body z = C_LB row 2 = (sin p·..) — Ry(90°) maps local x to body z, so the
        // tool axis points North: inclination 90°, azimuth 0.
        let t = AttitudeTruth::from_euler_deg(0.0, 90.0, 0.0);
        assert!((t.inclination_deg - 90.0).abs() < 1e-9);
        assert!(t.azimuth_deg.abs() < 1e-9 || (t.azimuth_deg - 360.0).abs() < 1e-9);
        // Yaw +90° turns North toward West: the same pitched axis now points West = 270°.
        let t = AttitudeTruth::from_euler_deg(0.0, 90.0, 90.0);
        assert!((t.azimuth_deg - 270.0).abs() < 1e-9, "{}", t.azimuth_deg);
        // Inverted: inclination 180°.
        let t = AttitudeTruth::from_euler_deg(180.0, 0.0, 0.0);
        assert!((t.inclination_deg - 180.0).abs() < 1e-9);
    }
}
