//! The simulated sonde's config at an attitude and latitude, shared by the real-path surveys and
//! the `run` command's tests.

use northfinder::sim::{SimConfig, TimeScale};

/// The simulated sonde at an attitude and latitude, time-scale max.
///
/// Its angle encoder is the default (0.0001°) and the daemon uses the measured board angles.
/// The solver's weighting models sensor noise only; the encoder's error moves a tilted
/// accelerometer reading by at most g·δ = 9.8 × 1.7e-6 = 1.7e-5 m/s², 0.06 of the 2.9e-4 m/s²
/// sigma of a 20 s average, so the real path's 4-sigma checks judge the daemon, not the encoder.
pub fn sim(roll_deg: f64, pitch_deg: f64, yaw_deg: f64, latitude_deg: f64, seed: u64) -> SimConfig {
    let mut sim = SimConfig { seed, time_scale: TimeScale::Max, ..SimConfig::default() };
    sim.attitude.roll_deg = roll_deg;
    sim.attitude.pitch_deg = pitch_deg;
    sim.attitude.yaw_deg = yaw_deg;
    sim.site.latitude_deg = latitude_deg;
    sim
}
