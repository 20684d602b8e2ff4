//! `northfinder plan`: predicted 1-sigma heading and tilt of a survey for a sensor spec, dwell
//! time, latitude and attitude (the Cramér-Rao bound of the solver), to size the dwell before
//! going to site.

use std::process::ExitCode;

use serde::Serialize;

use crate::angles::{ToolAngleSigmas, ToolAngles};
use crate::solver::angles::{dcm_from_survey, tool_angles};
use crate::solver::model::dcm_from_euler;
use crate::solver::{
    Calibration, Method, Noise, Prior, Site, SolverConfig, Threshold, ZAxis, plan, validate,
};
use crate::units;

/// Arguments of `northfinder plan`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Gyro angle random walk, °/√h (needs --dwell-s).
    #[arg(
        long,
        allow_hyphen_values = true,
        value_name = "DEG_RT_H",
        requires = "dwell_s",
        conflicts_with = "gyro_sigma_rad_s"
    )]
    pub gyro_arw_deg_rt_h: Option<f64>,
    /// Accelerometer noise density, µg/√Hz (needs --dwell-s).
    #[arg(
        long,
        allow_hyphen_values = true,
        value_name = "UG_RT_HZ",
        requires = "dwell_s",
        conflicts_with = "accel_sigma_m_s2"
    )]
    pub accel_noise_ug_rt_hz: Option<f64>,
    /// 1-sigma of one gyro dwell average, rad/s (instead of --gyro-arw-deg-rt-h).
    #[arg(long, allow_hyphen_values = true, value_name = "RAD_S")]
    pub gyro_sigma_rad_s: Option<f64>,
    /// 1-sigma of one accelerometer dwell average, m/s² (instead of --accel-noise-ug-rt-hz).
    #[arg(long, allow_hyphen_values = true, value_name = "M_S2")]
    pub accel_sigma_m_s2: Option<f64>,
    /// Dwell time at each index position, s.
    #[arg(long, allow_hyphen_values = true, value_name = "S")]
    pub dwell_s: Option<f64>,
    /// Geodetic latitude, degrees (−89..89).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG")]
    pub latitude_deg: f64,
    /// Roll, degrees (paper convention C_LB = Rx(roll)·Ry(pitch)·Rz(yaw)).
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["inclination_deg", "azimuth_deg", "toolface_deg"])]
    pub roll_deg: Option<f64>,
    /// Pitch, degrees.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["inclination_deg", "azimuth_deg", "toolface_deg"])]
    pub pitch_deg: Option<f64>,
    /// Yaw, degrees (North toward West).
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["inclination_deg", "azimuth_deg", "toolface_deg"])]
    pub yaw_deg: Option<f64>,
    /// Inclination of the tool axis from the upward vertical, degrees (0..180).
    #[arg(long, allow_hyphen_values = true)]
    pub inclination_deg: Option<f64>,
    /// Azimuth of the tool axis, degrees clockwise from true North.
    #[arg(long, allow_hyphen_values = true)]
    pub azimuth_deg: Option<f64>,
    /// Gravity toolface, degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub toolface_deg: Option<f64>,
    /// Calibrated board angle of each index position, degrees, comma separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,90,180,270")]
    pub index_angles_deg: Vec<f64>,
    /// Also print the dwell time per position that reaches this 1-sigma heading, degrees
    /// (needs the density form of the sensor spec).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG")]
    pub target_heading_deg: Option<f64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The prediction `plan` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// 1-sigma of one gyro dwell average, rad/s.
    pub gyro_sigma_rad_s: f64,
    /// 1-sigma of one accelerometer dwell average, m/s².
    pub accel_sigma_m_s2: f64,
    /// Dwell per position, s (if given).
    pub dwell_s: Option<f64>,
    /// Index positions per survey.
    pub positions: usize,
    /// The attitude planned for: the tool's angles (`roll_deg` ... `heading_deg` in JSON).
    #[serde(flatten)]
    pub attitude: ToolAngles,
    /// Their predicted 1-sigma (`sigma_heading_deg` ... `sigma_toolface_deg` in JSON).
    #[serde(flatten)]
    pub sigma: ToolAngleSigmas,
    /// Dwell per position reaching `--target-heading-deg`, s.
    pub required_dwell_s: Option<f64>,
}

fn finite_in(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64, String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{name} {v} out of range {lo}..{hi}"))
    }
}

impl Args {
    /// Computes the prediction.
    pub fn report(&self) -> Result<PlanReport, String> {
        let latitude_deg = finite_in("--latitude-deg", self.latitude_deg, -89.0, 89.0)?;
        let dwell_s = self.dwell_s.map(|d| finite_in("--dwell-s", d, 1e-3, 1e6)).transpose()?;
        // Densities go through Noise::from_densities (σ of a dwell mean = density/√T), the
        // same conversion the daemon uses.
        let density = |value: Option<f64>, name: &str, lo: f64, hi: f64| {
            value.map(|v| finite_in(name, v, lo, hi)).transpose()
        };
        let arw = density(self.gyro_arw_deg_rt_h, "--gyro-arw-deg-rt-h", 1e-9, 1e3)?
            .map(units::arw_deg_rt_h_to_rad_rt_s);
        let accel = density(self.accel_noise_ug_rt_hz, "--accel-noise-ug-rt-hz", 1e-6, 1e6)?
            .map(units::ug_rt_hz_to_m_s2_rt_hz);
        let from_densities =
            |t: f64| Noise::from_densities(arw.unwrap_or(0.0), accel.unwrap_or(0.0), t);
        let gyro_sigma_rad_s = match (arw, self.gyro_sigma_rad_s, dwell_s) {
            (Some(_), _, Some(t)) => from_densities(t).gyro_sigma_rad_s,
            (None, Some(s), _) => finite_in("--gyro-sigma-rad-s", s, 1e-15, 1.0)?,
            _ => {
                return Err("give --gyro-arw-deg-rt-h with --dwell-s, or --gyro-sigma-rad-s".into());
            }
        };
        let accel_sigma_m_s2 = match (accel, self.accel_sigma_m_s2, dwell_s) {
            (Some(_), _, Some(t)) => from_densities(t).accel_sigma_m_s2,
            (None, Some(s), _) => finite_in("--accel-sigma-m-s2", s, 1e-12, 10.0)?,
            _ => {
                return Err(
                    "give --accel-noise-ug-rt-hz with --dwell-s, or --accel-sigma-m-s2".into()
                );
            }
        };
        let deg = |name: &str, v: Option<f64>| -> Result<f64, String> {
            finite_in(name, v.unwrap_or(0.0), -720.0, 720.0).map(f64::to_radians)
        };
        let survey = self.inclination_deg.is_some()
            || self.azimuth_deg.is_some()
            || self.toolface_deg.is_some();
        let dcm = if survey {
            dcm_from_survey(
                finite_in("--inclination-deg", self.inclination_deg.unwrap_or(0.0), 0.0, 180.0)?
                    .to_radians(),
                deg("--azimuth-deg", self.azimuth_deg)?,
                deg("--toolface-deg", self.toolface_deg)?,
            )
        } else {
            dcm_from_euler(
                deg("--roll-deg", self.roll_deg)?,
                deg("--pitch-deg", self.pitch_deg)?,
                deg("--yaw-deg", self.yaw_deg)?,
            )
        };
        if self.index_angles_deg.len() < 3 || self.index_angles_deg.len() > 64 {
            return Err(format!(
                "--index-angles-deg needs 3..64 angles, got {}",
                self.index_angles_deg.len()
            ));
        }
        for &a in &self.index_angles_deg {
            finite_in("--index-angles-deg", a, -720.0, 720.0)?;
        }
        let config = SolverConfig {
            site: Site::at_latitude(latitude_deg.to_radians()),
            noise: Noise { gyro_sigma_rad_s, accel_sigma_m_s2 },
            calibration: Calibration {
                index_angles_rad: self.index_angles_deg.iter().map(|a| a.to_radians()).collect(),
                ..Calibration::default()
            },
            prior: Prior::ZAxis(ZAxis::Up),
            threshold: Threshold::default(),
            method: Method::GaussNewton,
        };
        validate(&config).map_err(|e| e.to_string())?;
        let acc = plan::predict(&dcm, &config).map_err(|e| format!("at this attitude: {e}"))?;
        let required_dwell_s = match (self.target_heading_deg, dwell_s, self.gyro_arw_deg_rt_h) {
            (Some(target), Some(t), Some(_)) => {
                let target = finite_in("--target-heading-deg", target, 1e-6, 180.0)?;
                // White noise: σ ∝ 1/√T for the gyro-limited heading.
                Some(t * (acc.sigma.heading_deg / target).powi(2))
            }
            (Some(_), _, _) => {
                return Err("--target-heading-deg needs --gyro-arw-deg-rt-h and --dwell-s".into());
            }
            _ => None,
        };
        Ok(PlanReport {
            latitude_deg,
            gyro_sigma_rad_s,
            accel_sigma_m_s2,
            dwell_s,
            positions: self.index_angles_deg.len(),
            attitude: tool_angles(&dcm),
            sigma: acc.sigma,
            required_dwell_s,
        })
    }
}

fn print_text(r: &PlanReport) {
    println!(
        "Predicted 1-sigma accuracy of one survey (Cramér-Rao bound of the Gauss-Newton solver)"
    );
    let dwell = r
        .dwell_s
        .map(|t| format!(", dwell {t} s at each of {} positions", r.positions))
        .unwrap_or_default();
    println!(
        "  sensors   gyro {:.3e} rad/s ({:.3} °/h), accel {:.3e} m/s² ({:.1} µg) per dwell average{dwell}",
        r.gyro_sigma_rad_s,
        r.gyro_sigma_rad_s / units::DEG_PER_HOUR_RAD_S,
        r.accel_sigma_m_s2,
        r.accel_sigma_m_s2 / units::MICRO_G_M_S2
    );
    println!("  latitude  {:.3}°", r.latitude_deg);
    println!(
        "  attitude  roll {:.2}°, pitch {:.2}°, yaw {:.2}° = inclination {:.2}°, azimuth {:.2}°, toolface {:.2}°",
        r.attitude.roll_deg,
        r.attitude.pitch_deg,
        r.attitude.yaw_deg,
        r.attitude.inclination_deg,
        r.attitude.azimuth_deg,
        r.attitude.toolface_deg
    );
    println!("  heading   {:.3}° (about the local vertical)", r.sigma.heading_deg);
    println!("  tilt      {:.4}° (inclination)", r.sigma.tilt_deg);
    println!(
        "  azimuth   {:.3}°   toolface {:.3}°   (180 = undefined at this attitude)",
        r.sigma.azimuth_deg, r.sigma.toolface_deg
    );
    if let Some(t) = r.required_dwell_s {
        println!("  dwell for the target heading sigma: {t:.1} s per position");
    }
}

/// Runs `northfinder plan`.
pub fn run(args: Args) -> ExitCode {
    match args.report() {
        Ok(r) if args.json => match serde_json::to_string(&r) {
            Ok(s) => {
                println!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("northfinder plan: {e}");
                ExitCode::FAILURE
            }
        },
        Ok(r) => {
            print_text(&r);
            ExitCode::SUCCESS
        }
        Err(message) => {
            eprintln!("northfinder plan: {message}");
            ExitCode::from(2)
        }
    }
}
