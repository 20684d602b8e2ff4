//! Physical constants and unit conversions shared by every module (SI inside the code).

/// Earth's rotation rate relative to inertial space (WGS-84), rad/s.
pub const EARTH_RATE_RAD_S: f64 = 7.292_115e-5;

/// Standard gravity, m/s², used to convert micro-g figures from datasheets.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.806_65;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_gravity_matches_wgs84_equator_and_pole() {
        // Published WGS-84 values: 9.7803253359 at the equator, 9.8321849378 at the poles.
        assert!((normal_gravity_m_s2(0.0) - 9.780_325_335_9).abs() < 1e-9);
        assert!((normal_gravity_m_s2(std::f64::consts::FRAC_PI_2) - 9.832_184_937_8).abs() < 1e-8);
    }
}
