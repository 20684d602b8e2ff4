//! The truth the simulator plays: attitude, survey angles, site, turn-on biases and index
//! geometry, as a serde record (`--truth PATH` writes it as JSON).

use serde::{Deserialize, Serialize};

use super::config::{MotorDirection, SimConfig};
use super::physics;
use crate::angles::ToolAngles;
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
    pub(crate) biases: BiasTruth,
    /// Index geometry.
    pub(crate) motor: MotorTruth,
    /// Earth rate in the body frame, rad/s (C_LB·w_L).
    pub(crate) earth_rate_body_rad_s: [f64; 3],
    /// Specific force in the body frame, m/s² (C_LB·f_L).
    pub(crate) specific_force_body_m_s2: [f64; 3],
}

/// The true attitude in the paper's convention and in survey angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttitudeTruth {
    /// C_LB = Rx(roll)·Ry(pitch)·Rz(yaw), local NWU to body, rows.
    pub dcm_local_to_body: [[f64; 3]; 3],
    /// The tool's angles, with the names the solver reports (`roll_deg` ... `heading_deg` in
    /// JSON), computed here from the simulator's own C_LB (never by solver code). Roll, pitch
    /// and yaw are as configured (not brought into the solver's ranges). With (z_N, z_W, z_U)
    /// the tool (body z) axis in local NWU (third row of C_LB), (x_N, x_W, x_U) body x (first
    /// row) and (u_x, u_y, u_z) local Up in the body frame (third column):
    /// inclination = acos z_U; azimuth = atan2(−z_W, z_N) (clockwise from North, toward East);
    /// toolface = atan2(−u_y, u_x), the angle from the high side (Up projected on the body xy
    /// plane) to body x about +z; heading = atan2(−x_W, x_N). Azimuth and toolface of a
    /// vertical tool (undefined) are 0, as is the heading of a vertical body x.
    #[serde(flatten)]
    pub angles: ToolAngles,
}

/// The site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteTruth {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Gravity used, m/s².
    pub(crate) gravity_m_s2: f64,
    /// Earth rate used, rad/s.
    pub(crate) earth_rate_rad_s: f64,
}

/// Turn-on biases, board frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct BiasTruth {
    /// Gyro (board y), rad/s.
    pub(crate) gyro_rad_s: f64,
    /// Gyro, °/h.
    pub(crate) gyro_dph: f64,
    /// Accelerometer x, m/s².
    pub(crate) accel_x_m_s2: f64,
    /// Accelerometer x, µg.
    pub(crate) accel_x_ug: f64,
    /// Accelerometer y, m/s².
    pub(crate) accel_y_m_s2: f64,
    /// Accelerometer y, µg.
    pub(crate) accel_y_ug: f64,
}

/// Index geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct MotorTruth {
    /// Turning direction.
    pub(crate) direction: MotorDirection,
    /// Mean true board angle θ of each index (direction applied), degrees. Each stop adds a
    /// random error of `stop_angle_sigma_deg`.
    pub(crate) board_angles_deg: Vec<f64>,
    /// 1-sigma stop-angle error, degrees.
    pub(crate) stop_angle_sigma_deg: f64,
}

impl AttitudeTruth {
    /// From Euler angles in degrees.
    pub fn from_euler_deg(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Self {
        let c = physics::dcm_local_to_body(
            roll_deg.to_radians(),
            pitch_deg.to_radians(),
            yaw_deg.to_radians(),
        );
        // Below this horizontal component an axis counts as vertical (its direction undefined).
        const VERTICAL: f64 = 1e-12;
        let clockwise_from = |north: f64, west: f64| {
            if north.hypot(west) < VERTICAL {
                0.0
            } else {
                (-west).atan2(north).to_degrees().rem_euclid(360.0)
            }
        };
        let (z, x) = (c.row(2), c.row(0));
        let up = c.column(2);
        Self {
            dcm_local_to_body: std::array::from_fn(|r| std::array::from_fn(|k| c[(r, k)])),
            angles: ToolAngles {
                roll_deg,
                pitch_deg,
                yaw_deg,
                inclination_deg: z[2].clamp(-1.0, 1.0).acos().to_degrees(),
                azimuth_deg: clockwise_from(z[0], z[1]),
                // From the high side (u_x, u_y) to body x (angle 0): minus atan2(u_y, u_x).
                toolface_deg: clockwise_from(up[0], up[1]),
                heading_deg: clockwise_from(x[0], x[1]),
            },
        }
    }
}

impl Truth {
    /// The truth of `config`, with the turn-on biases the sensor model drew.
    pub(crate) fn new(config: &SimConfig, turn_on_bias: physics::Reading) -> Self {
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
        let t = AttitudeTruth::from_euler_deg(0.0, 0.0, 0.0).angles;
        assert!(t.inclination_deg.abs() < 1e-12);
        // Pitch 90°: body z = C_LB row 2 = (sin p·..) — Ry(90°) maps local x to body z, so the
        // tool axis points North: inclination 90°, azimuth 0.
        let t = AttitudeTruth::from_euler_deg(0.0, 90.0, 0.0).angles;
        assert!((t.inclination_deg - 90.0).abs() < 1e-9);
        assert!(t.azimuth_deg.abs() < 1e-9 || (t.azimuth_deg - 360.0).abs() < 1e-9);
        // Yaw +90° turns North toward West: the same pitched axis now points West = 270°.
        let t = AttitudeTruth::from_euler_deg(0.0, 90.0, 90.0).angles;
        assert!((t.azimuth_deg - 270.0).abs() < 1e-9, "{}", t.azimuth_deg);
        // Inverted: inclination 180°.
        let t = AttitudeTruth::from_euler_deg(180.0, 0.0, 0.0).angles;
        assert!((t.inclination_deg - 180.0).abs() < 1e-9);
    }

    #[test]
    fn toolface_and_heading_of_simple_attitudes() {
        // Level, yaw 30°: C_LB = Rz(30°) passive, body x = first row = (cos 30°, sin 30°, 0)
        // in NWU, 30° West of North: heading 330°.
        let t = AttitudeTruth::from_euler_deg(0.0, 0.0, 30.0).angles;
        assert!((t.heading_deg - 330.0).abs() < 1e-9, "{}", t.heading_deg);
        // Roll 30°: Up in body = Rx(30°)·e_z = (0, sin 30°, cos 30°), the high side is +y;
        // turning +y about +z onto +x takes 270°.
        let t = AttitudeTruth::from_euler_deg(30.0, 0.0, 0.0).angles;
        assert!((t.toolface_deg - 270.0).abs() < 1e-9, "{}", t.toolface_deg);
        // Pitch 30°: Up in body = Ry(30°)·e_z = (−sin 30°, 0, cos 30°), the high side is −x:
        // toolface 180°.
        let t = AttitudeTruth::from_euler_deg(0.0, 30.0, 0.0).angles;
        assert!((t.toolface_deg - 180.0).abs() < 1e-9, "{}", t.toolface_deg);
        // Vertical tool: toolface undefined, written 0.
        assert_eq!(AttitudeTruth::from_euler_deg(0.0, 0.0, 77.0).angles.toolface_deg, 0.0);
    }
}
