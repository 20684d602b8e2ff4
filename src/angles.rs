//! The tool's angle set and its 1-sigma, as plain data with the JSON names every output uses
//! (`roll_deg` ... `heading_deg`, `sigma_heading_deg` ...). No maths here: the solver computes
//! them from its estimate (`solver::angles`), the simulator from its truth (`sim::truth`), so
//! the two share the names and never the code. Definitions: `docs/CONVENTIONS.md`.

use serde::{Deserialize, Serialize};

/// The angles of one attitude of the tool (body z is the tool axis), degrees.
///
/// Embedded with `#[serde(flatten)]`, so its fields sit beside the container's in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ToolAngles {
    /// Roll φ of C_LB = Rx(φ)·Ry(θ)·Rz(ψ) (the reference paper's eq. 10), −180..180 as the
    /// solver reports it.
    pub roll_deg: f64,
    /// Pitch θ, −90..90 as the solver reports it.
    pub pitch_deg: f64,
    /// Yaw ψ, −180..180 as the solver reports it, North toward West (counter-clockwise seen
    /// from above).
    pub yaw_deg: f64,
    /// Inclination: the tool axis from the upward vertical, 0..180.
    pub inclination_deg: f64,
    /// Azimuth of the tool axis's horizontal projection, clockwise from true North, 0..360.
    pub azimuth_deg: f64,
    /// Gravity toolface: from the high side to body x about the tool axis (right-handed),
    /// 0..360.
    pub toolface_deg: f64,
    /// Heading of body x (board x at index 0), clockwise from true North, 0..360; the useful
    /// heading when the tool is near vertical.
    pub heading_deg: f64,
}

/// 1-sigma of the angles of [`ToolAngles`], degrees, plus the heading error about the local
/// vertical and the tilt error. A circular angle's sigma is capped at 180 (undefined there,
/// e.g. the azimuth of a vertical tool or the Euler yaw at gimbal lock).
///
/// Embedded with `#[serde(flatten)]`; its JSON names carry the `sigma_` prefix.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ToolAngleSigmas {
    /// Heading error: the rotation about the local vertical.
    #[serde(rename = "sigma_heading_deg")]
    pub heading_deg: f64,
    /// Tilt error: of the inclination.
    #[serde(rename = "sigma_tilt_deg")]
    pub tilt_deg: f64,
    /// Of the roll.
    #[serde(rename = "sigma_roll_deg")]
    pub(crate) roll_deg: f64,
    /// Of the pitch.
    #[serde(rename = "sigma_pitch_deg")]
    pub(crate) pitch_deg: f64,
    /// Of the yaw.
    #[serde(rename = "sigma_yaw_deg")]
    pub(crate) yaw_deg: f64,
    /// Of the azimuth.
    #[serde(rename = "sigma_azimuth_deg")]
    pub(crate) azimuth_deg: f64,
    /// Of the gravity toolface.
    #[serde(rename = "sigma_toolface_deg")]
    pub(crate) toolface_deg: f64,
}
