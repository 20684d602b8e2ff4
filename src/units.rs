//! Physical constants and unit conversions shared by every module (SI inside the code).

/// Earth's rotation rate relative to inertial space (WGS-84), rad/s.
pub const EARTH_RATE_RAD_S: f64 = 7.292_115e-5;

/// Standard gravity, m/s², used to convert micro-g figures from datasheets.
pub(crate) const STANDARD_GRAVITY_M_S2: f64 = 9.806_65;

/// One degree per hour in rad/s (gyro datasheets quote °/h).
pub const DEG_PER_HOUR_RAD_S: f64 = std::f64::consts::PI / 180.0 / 3600.0;

/// One micro-g in m/s² (accelerometer datasheets quote µg).
pub const MICRO_G_M_S2: f64 = STANDARD_GRAVITY_M_S2 * 1e-6;

/// WGS-84 normal gravity on the ellipsoid at geodetic latitude `latitude_rad` (Somigliana), m/s².
pub fn normal_gravity_m_s2(latitude_rad: f64) -> f64 {
    // Somigliana's closed form with the WGS-84 constants (NIMA TR8350.2, eq. 4-1).
    const GAMMA_E: f64 = 9.780_325_335_9;
    const K: f64 = 0.001_931_852_652_41;
    const E2: f64 = 0.006_694_379_990_14;
    let s2 = latitude_rad.sin().powi(2);
    GAMMA_E * (1.0 + K * s2) / (1.0 - E2 * s2).sqrt()
}

/// 1-sigma of one sample of white noise of density `density_per_rt_hz` sampled at `rate_hz`.
///
/// Convention used everywhere in northfinder (simulator, planner, daemon): a density
/// (gyro angle random walk in rad/s/√Hz = rad/√s, accelerometer noise in m/s²/√Hz) is the
/// 1-sigma of a one-second average. So one sample at rate f has σ = density·√f and the mean of
/// a dwell of T seconds has σ = density/√T, whatever the rate.
pub fn white_noise_sample_sigma(density_per_rt_hz: f64, rate_hz: f64) -> f64 {
    density_per_rt_hz * rate_hz.sqrt()
}

/// 1-sigma of the mean of white noise of density `density_per_rt_hz` over `duration_s` seconds
/// (see [`white_noise_sample_sigma`] for the convention).
pub(crate) fn white_noise_mean_sigma(density_per_rt_hz: f64, duration_s: f64) -> f64 {
    density_per_rt_hz / duration_s.sqrt()
}

/// Gyro angle random walk in °/√h to rad/√s (= rad/s/√Hz).
pub fn arw_deg_rt_h_to_rad_rt_s(arw_deg_rt_h: f64) -> f64 {
    arw_deg_rt_h.to_radians() / 60.0
}

/// Accelerometer noise density in µg/√Hz to m/s²/√Hz.
pub fn ug_rt_hz_to_m_s2_rt_hz(noise_ug_rt_hz: f64) -> f64 {
    noise_ug_rt_hz * MICRO_G_M_S2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_gravity_matches_wgs84_equator_and_pole() {
        // Published WGS-84 values: 9.7803253359 at the equator, 9.8321849378 at the poles.
        assert!((normal_gravity_m_s2(0.0) - 9.780_325_335_9).abs() < 1e-9);
        assert!((normal_gravity_m_s2(std::f64::consts::FRAC_PI_2) - 9.832_184_937_8).abs() < 1e-8);
    }

    #[test]
    fn paper_sensor_figures_convert_consistently() {
        // The paper's FOG: 0.5 °/h 1-sigma per 20 s average <=> ARW = 0.5 °/h · √(20 s).
        let arw_deg_rt_h = 0.5 * (20.0_f64 / 3600.0).sqrt();
        let sigma = white_noise_mean_sigma(arw_deg_rt_h_to_rad_rt_s(arw_deg_rt_h), 20.0);
        assert!((sigma - 0.5 * DEG_PER_HOUR_RAD_S).abs() < 1e-15);
        // Per-sample sigma at 100 Hz averaged over 2000 samples gives the same mean sigma.
        let per_sample = white_noise_sample_sigma(ug_rt_hz_to_m_s2_rt_hz(134.0), 100.0);
        let mean = white_noise_mean_sigma(ug_rt_hz_to_m_s2_rt_hz(134.0), 20.0);
        assert!((per_sample / 2000f64.sqrt() - mean).abs() < 1e-15);
    }
}
