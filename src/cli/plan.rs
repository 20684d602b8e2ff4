//! `northfinder plan`: predicted 1-sigma heading and tilt of a survey for a sensor spec, dwell
//! time, latitude and attitude (the Cramér-Rao bound of the solver), to size the dwell before
//! going to site.

use std::process::ExitCode;

use serde::Serialize;

use super::output::{StdoutError, complain, say};

use crate::angles::{ToolAngleSigmas, ToolAngles};
use crate::solver::angles::{dcm_from_survey, tool_angles};
use crate::solver::fisher::{self, SurveyTiming};
use crate::solver::gls::SurveyModel;
use crate::solver::model::dcm_from_euler;
use crate::solver::noise_model::Datasheet;
use crate::solver::{
    Calibration, Method, Noise, Prior, Site, SolverConfig, Threshold, ZAxis, plan, validate,
};
use crate::units;

/// Arguments of `northfinder plan`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct Args {
    /// Gyro angle random walk, °/√h (needs --dwell-s).
    #[arg(
        long,
        allow_hyphen_values = true,
        value_name = "DEG_RT_H",
        requires = "dwell_s",
        conflicts_with = "gyro_sigma_rad_s"
    )]
    pub(crate) gyro_arw_deg_rt_h: Option<f64>,
    /// Accelerometer noise density, µg/√Hz (needs --dwell-s).
    #[arg(
        long,
        allow_hyphen_values = true,
        value_name = "UG_RT_HZ",
        requires = "dwell_s",
        conflicts_with = "accel_sigma_m_s2"
    )]
    pub(crate) accel_noise_ug_rt_hz: Option<f64>,
    /// 1-sigma of one gyro dwell average, rad/s (instead of --gyro-arw-deg-rt-h).
    #[arg(long, allow_hyphen_values = true, value_name = "RAD_S")]
    pub(crate) gyro_sigma_rad_s: Option<f64>,
    /// 1-sigma of one accelerometer dwell average, m/s² (instead of --accel-noise-ug-rt-hz).
    #[arg(long, allow_hyphen_values = true, value_name = "M_S2")]
    pub(crate) accel_sigma_m_s2: Option<f64>,
    /// Dwell time at each index position, s.
    #[arg(long, allow_hyphen_values = true, value_name = "S")]
    pub(crate) dwell_s: Option<f64>,
    /// Geodetic latitude, degrees (−89..89).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG")]
    pub(crate) latitude_deg: f64,
    /// Roll, degrees (paper convention C_LB = Rx(roll)·Ry(pitch)·Rz(yaw)).
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["inclination_deg", "azimuth_deg", "toolface_deg"])]
    pub(crate) roll_deg: Option<f64>,
    /// Pitch, degrees.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["inclination_deg", "azimuth_deg", "toolface_deg"])]
    pub(crate) pitch_deg: Option<f64>,
    /// Yaw, degrees (North toward West).
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["inclination_deg", "azimuth_deg", "toolface_deg"])]
    pub(crate) yaw_deg: Option<f64>,
    /// Inclination of the tool axis from the upward vertical, degrees (0..180).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) inclination_deg: Option<f64>,
    /// Azimuth of the tool axis, degrees clockwise from true North.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) azimuth_deg: Option<f64>,
    /// Gravity toolface, degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) toolface_deg: Option<f64>,
    /// Calibrated board angle of each index position, degrees, comma separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,90,180,270")]
    pub(crate) index_angles_deg: Vec<f64>,
    /// Also print the dwell time per position that reaches this 1-sigma heading, degrees
    /// (needs the density form of the sensor spec).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG")]
    pub(crate) target_heading_deg: Option<f64>,
    /// Position sequence, index numbers in order, repeats allowed (e.g. 0,1,2,3,3,2,1,0);
    /// default: each calibrated index once.
    #[arg(long, value_delimiter = ',', value_name = "N,N,...")]
    pub(crate) positions: Option<Vec<u8>>,
    /// Estimate a linear bias rate per sensor (3 more unknowns).
    #[arg(long)]
    pub(crate) estimate_drift: bool,
    /// Settling time after each index command (a repeated position's too), s (survey time and
    /// dwell mid-times).
    #[arg(long, value_name = "S", default_value_t = 2.0)]
    pub(crate) settle_s: f64,
    /// Motor travel time per 90° of board rotation, s.
    #[arg(long, value_name = "S", default_value_t = 1.5)]
    pub(crate) travel_time_per_90_deg_s: f64,
    /// Gyro bias instability (first-order Gauss-Markov 1-sigma), °/h.
    #[arg(long, value_name = "DPH", default_value_t = 0.0)]
    pub(crate) gyro_bias_instability_dph: f64,
    /// Correlation time of the gyro bias instability, s.
    #[arg(long, value_name = "S", default_value_t = 300.0)]
    pub(crate) gyro_bias_instability_correlation_time_s: f64,
    /// Gyro rate random walk, °/h/√h.
    #[arg(long, value_name = "DPH_RT_H", default_value_t = 0.0)]
    pub(crate) gyro_bias_random_walk_dph_rt_h: f64,
    /// Gyro linear bias drift (1-sigma of the rate), °/h per hour.
    #[arg(long, value_name = "DPH_PER_H", default_value_t = 0.0)]
    pub(crate) gyro_bias_drift_dph_per_h: f64,
    /// Accelerometer bias instability (Gauss-Markov 1-sigma), µg.
    #[arg(long, value_name = "UG", default_value_t = 0.0)]
    pub(crate) accel_bias_instability_ug: f64,
    /// Accelerometer bias random walk, µg/√h.
    #[arg(long, value_name = "UG_RT_H", default_value_t = 0.0)]
    pub(crate) accel_bias_random_walk_ug_rt_h: f64,
    /// Accelerometer linear bias drift (1-sigma of the rate), µg per hour.
    #[arg(long, value_name = "UG_PER_H", default_value_t = 0.0)]
    pub(crate) accel_bias_drift_ug_per_h: f64,
    /// Cap on the survey time when surveying to --target-heading-deg in cycles, s (as the
    /// daemon's `survey.max_survey_s`).
    #[arg(long, value_name = "S", default_value_t = 1800.0)]
    pub(crate) max_survey_s: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

/// The prediction `plan` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct PlanReport {
    /// Latitude, degrees.
    pub(crate) latitude_deg: f64,
    /// 1-sigma of one gyro dwell average, rad/s.
    pub(crate) gyro_sigma_rad_s: f64,
    /// 1-sigma of one accelerometer dwell average, m/s².
    pub(crate) accel_sigma_m_s2: f64,
    /// Dwell per position, s (if given).
    pub(crate) dwell_s: Option<f64>,
    /// Index positions per survey.
    pub(crate) positions: usize,
    /// The attitude planned for: the tool's angles (`roll_deg` ... `heading_deg` in JSON).
    #[serde(flatten)]
    pub(crate) attitude: ToolAngles,
    /// Their predicted 1-sigma (`sigma_heading_deg` ... `sigma_toolface_deg` in JSON).
    #[serde(flatten)]
    pub(crate) sigma: ToolAngleSigmas,
    /// Dwell per position reaching `--target-heading-deg`, s.
    pub(crate) required_dwell_s: Option<f64>,
    /// The position sequence, index numbers in order.
    pub(crate) sequence: Vec<u8>,
    /// Whether drift rates are estimated.
    pub(crate) estimate_drift: bool,
    /// Degrees of freedom of S.
    pub(crate) dof: u32,
    /// Survey time from the first dwell's start to the last one's end (moves and settling
    /// included), s, when the dwell is given.
    pub(crate) survey_s: Option<f64>,
    /// Surveying to `--target-heading-deg` in cycles of the sequence at this dwell (the
    /// daemon's `survey.target_sigma_heading_deg`): the fewest cycles that reach it within
    /// `--max-survey-s` (`None`: none do).
    pub(crate) required_cycles: Option<u32>,
    /// The survey time of those cycles, s: the minimum a survey to the target takes.
    pub(crate) survey_to_target_s: Option<f64>,
}

fn finite_in(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64, String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{name} {v} out of range {lo}..{hi}"))
    }
}

impl Args {
    /// How a survey of `dwell_s` dwells spends its time, by the motor flags.
    fn timing(&self, dwell_s: f64) -> SurveyTiming {
        SurveyTiming {
            dwell_s,
            settle_s: self.settle_s,
            travel_time_per_90_deg_s: self.travel_time_per_90_deg_s,
        }
    }

    /// Computes the prediction.
    pub(crate) fn report(&self) -> Result<PlanReport, String> {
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
        let sequence: Vec<u8> = match &self.positions {
            Some(p) => p.clone(),
            None => (0..self.index_angles_deg.len() as u8).collect(),
        };
        if sequence.len() < 3 || sequence.len() > 256 {
            return Err(format!("--positions needs 3..256 entries, got {}", sequence.len()));
        }
        if let Some(&bad) =
            sequence.iter().find(|&&p| usize::from(p) >= self.index_angles_deg.len())
        {
            return Err(format!(
                "--positions: index {bad} has no calibrated angle ({} in --index-angles-deg)",
                self.index_angles_deg.len()
            ));
        }
        let sheet = self.datasheet()?;
        let general = self.positions.is_some() || self.estimate_drift || !sheet.is_white();
        let (acc, dof, survey_s, required_dwell_s, cycles) = if general {
            let (Some(t), Some(_), Some(_)) =
                (dwell_s, self.gyro_arw_deg_rt_h, self.accel_noise_ug_rt_hz)
            else {
                return Err("--positions, --estimate-drift and the drift figures need \
                            --gyro-arw-deg-rt-h, --accel-noise-ug-rt-hz and --dwell-s"
                    .into());
            };
            let model_at = |dwell: f64| SurveyModel {
                noise: sheet.sheet.noise_model(0.0),
                dwell_s: dwell,
                estimate_drift: self.estimate_drift,
                systematics: Default::default(),
            };
            let predict_at = |dwell: f64| {
                fisher::predict(&dcm, &config, &model_at(dwell), &sequence, &self.timing(dwell))
                    .map_err(|e| format!("at this attitude: {e}"))
            };
            let p = predict_at(t)?;
            let mut cycles = None;
            let required = match self.target_heading_deg {
                Some(target) => {
                    let target = finite_in("--target-heading-deg", target, 1e-6, 180.0)?;
                    let cap = finite_in("--max-survey-s", self.max_survey_s, 1.0, 86_400.0)?;
                    let found = fisher::cycles_to_target(
                        &dcm,
                        &config,
                        &model_at(t),
                        &sequence,
                        &self.timing(t),
                        target,
                        cap,
                    )
                    .map_err(|e| format!("at this attitude: {e}"))?;
                    cycles = found.reaches_target.then_some(found);
                    // With correlated noise one long survey may not reach the target where
                    // cycles of short ones do: an error only when neither does.
                    match (required_dwell(target, &predict_at), &cycles) {
                        (Ok(dwell), _) => Some(dwell),
                        (Err(_), Some(_)) => None,
                        (Err(e), None) => {
                            return Err(format!(
                                "{e}; nor do cycles of {t} s dwells within --max-survey-s {cap} s"
                            ));
                        }
                    }
                }
                None => None,
            };
            (p.accuracy, p.dof, Some(p.survey_s), required, cycles)
        } else {
            let acc = plan::predict(&dcm, &config).map_err(|e| format!("at this attitude: {e}"))?;
            let required = match (self.target_heading_deg, dwell_s, self.gyro_arw_deg_rt_h) {
                (Some(target), Some(t), Some(_)) => {
                    let target = finite_in("--target-heading-deg", target, 1e-6, 180.0)?;
                    // White noise: σ ∝ 1/√T for the gyro-limited heading.
                    Some(t * (acc.sigma.heading_deg / target).powi(2))
                }
                (Some(_), _, _) => {
                    return Err(
                        "--target-heading-deg needs --gyro-arw-deg-rt-h and --dwell-s".into()
                    );
                }
                _ => None,
            };
            let angles: Vec<f64> = sequence
                .iter()
                .map(|&p| self.index_angles_deg[usize::from(p)].to_radians())
                .collect();
            let survey = dwell_s.map(|t| self.timing(t).mid_times_s(&sequence, &angles).1);
            (acc, (3 * sequence.len()).saturating_sub(6) as u32, survey, required, None)
        };
        Ok(PlanReport {
            latitude_deg,
            gyro_sigma_rad_s,
            accel_sigma_m_s2,
            dwell_s,
            positions: sequence.len(),
            attitude: tool_angles(&dcm),
            sigma: acc.sigma,
            required_dwell_s,
            sequence,
            estimate_drift: self.estimate_drift,
            dof,
            survey_s,
            required_cycles: cycles.as_ref().map(|c| c.cycles),
            survey_to_target_s: cycles.as_ref().map(|c| c.prediction.survey_s),
        })
    }

    fn datasheet(&self) -> Result<Sheet, String> {
        let nonneg = |name: &str, v: f64| finite_in(name, v, 0.0, 1e9);
        let sheet = Datasheet {
            gyro_arw_deg_rt_h: self.gyro_arw_deg_rt_h.unwrap_or(0.0),
            gyro_bias_instability_dph: nonneg(
                "--gyro-bias-instability-dph",
                self.gyro_bias_instability_dph,
            )?,
            gyro_bias_instability_correlation_time_s: finite_in(
                "--gyro-bias-instability-correlation-time-s",
                self.gyro_bias_instability_correlation_time_s,
                1e-3,
                1e9,
            )?,
            gyro_bias_random_walk_dph_rt_h: nonneg(
                "--gyro-bias-random-walk-dph-rt-h",
                self.gyro_bias_random_walk_dph_rt_h,
            )?,
            gyro_bias_drift_dph_per_h: nonneg(
                "--gyro-bias-drift-dph-per-h",
                self.gyro_bias_drift_dph_per_h,
            )?,
            accel_noise_ug_rt_hz: self.accel_noise_ug_rt_hz.unwrap_or(0.0),
            accel_bias_instability_ug: nonneg(
                "--accel-bias-instability-ug",
                self.accel_bias_instability_ug,
            )?,
            accel_bias_random_walk_ug_rt_h: nonneg(
                "--accel-bias-random-walk-ug-rt-h",
                self.accel_bias_random_walk_ug_rt_h,
            )?,
            accel_bias_drift_ug_per_h: nonneg(
                "--accel-bias-drift-ug-per-h",
                self.accel_bias_drift_ug_per_h,
            )?,
            ..Datasheet::default()
        };
        finite_in("--settle-s", self.settle_s, 0.0, 1e6)?;
        finite_in("--travel-time-per-90-deg-s", self.travel_time_per_90_deg_s, 0.0, 1e6)?;
        Ok(Sheet { sheet })
    }
}

/// The datasheet of the flags.
struct Sheet {
    sheet: Datasheet,
}

impl Sheet {
    /// No time-correlated term given.
    fn is_white(&self) -> bool {
        self.sheet.noise_model(0.0).is_white()
    }
}

/// The shortest dwell per position at which the predicted heading sigma meets `target`. With
/// correlated noise σ(T) is not ∝ 1/√T: it has a floor (a random walk grows with the survey),
/// so the minimum over a log grid from 10 ms to 10⁵ s is found first, then bisection on the
/// falling branch below it.
fn required_dwell(
    target: f64,
    predict_at: &dyn Fn(f64) -> Result<fisher::Prediction, String>,
) -> Result<f64, String> {
    let sigma = |t: f64| predict_at(t).map(|p| p.accuracy.sigma.heading_deg);
    let grid: Vec<f64> = (0..=70).map(|k| 1e-2 * 10f64.powf(f64::from(k) / 10.0)).collect();
    let mut best = (f64::INFINITY, grid[0]);
    for &t in &grid {
        let s = sigma(t)?;
        if s < best.0 {
            best = (s, t);
        }
        if s <= target {
            break;
        }
    }
    if best.0 > target {
        return Err(format!(
            "no single survey reaches a heading sigma of {target}° with this drift model: the \
             best is {:.4}° at a dwell of {:.1} s per position",
            best.0, best.1
        ));
    }
    let (mut lo, mut hi) = ((best.1 / 10f64.powf(0.1)).ln(), best.1.ln());
    if sigma(lo.exp())? <= target {
        lo = 1e-2f64.ln();
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if sigma(mid.exp())? > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(hi.exp())
}

fn print_text(r: &PlanReport) -> Result<(), StdoutError> {
    say!("Predicted 1-sigma accuracy of one survey (Cramér-Rao bound of the Gauss-Newton solver)")?;
    let dwell = r
        .dwell_s
        .map(|t| format!(", dwell {t} s at each of {} positions", r.positions))
        .unwrap_or_default();
    say!(
        "  sensors   gyro {:.3e} rad/s ({:.3} °/h), accel {:.3e} m/s² ({:.1} µg) per dwell average{dwell}",
        r.gyro_sigma_rad_s,
        r.gyro_sigma_rad_s / units::DEG_PER_HOUR_RAD_S,
        r.accel_sigma_m_s2,
        r.accel_sigma_m_s2 / units::MICRO_G_M_S2
    )?;
    say!("  latitude  {:.3}°", r.latitude_deg)?;
    say!(
        "  attitude  roll {:.2}°, pitch {:.2}°, yaw {:.2}° = inclination {:.2}°, azimuth {:.2}°, toolface {:.2}°",
        r.attitude.roll_deg,
        r.attitude.pitch_deg,
        r.attitude.yaw_deg,
        r.attitude.inclination_deg,
        r.attitude.azimuth_deg,
        r.attitude.toolface_deg
    )?;
    say!("  heading   {:.3}° (about the local vertical)", r.sigma.heading_deg)?;
    say!("  tilt      {:.4}° (inclination)", r.sigma.tilt_deg)?;
    say!(
        "  azimuth   {:.3}°   toolface {:.3}°   (180 = undefined at this attitude)",
        r.sigma.azimuth_deg,
        r.sigma.toolface_deg
    )?;
    let sequence: Vec<String> = r.sequence.iter().map(u8::to_string).collect();
    say!(
        "  sequence  {} ({} dwells{}), S has {} degrees of freedom",
        sequence.join(","),
        r.sequence.len(),
        if r.estimate_drift { ", drift rates estimated" } else { "" },
        r.dof
    )?;
    if let Some(t) = r.survey_s {
        say!(
            "  survey    {t:.1} s from the first dwell to the last (moves and settling included)"
        )?;
    }
    if let Some(t) = r.required_dwell_s {
        say!("  dwell for the target heading sigma: {t:.1} s per position")?;
    }
    if let (Some(n), Some(t)) = (r.required_cycles, r.survey_to_target_s) {
        say!(
            "  or surveying to the target: {n} cycle(s) of this sequence and dwell, {t:.1} s \
             (survey.target_sigma_heading_deg)"
        )?;
    }
    Ok(())
}

/// Runs `northfinder plan`.
pub(crate) fn run(args: Args) -> ExitCode {
    match args.report() {
        Ok(r) if args.json => match serde_json::to_string(&r) {
            Ok(s) => match say!("{s}") {
                Ok(()) => ExitCode::SUCCESS,
                Err(error) => error.exit("plan"),
            },
            Err(e) => {
                complain!("northfinder plan: {e}");
                ExitCode::FAILURE
            }
        },
        Ok(r) => match print_text(&r) {
            Ok(()) => ExitCode::SUCCESS,
            Err(error) => error.exit("plan"),
        },
        Err(message) => {
            complain!("northfinder plan: {message}");
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn report(extra: &[&str]) -> Result<PlanReport, String> {
        let mut argv = vec![
            "plan",
            "--gyro-arw-deg-rt-h",
            "0.002",
            "--accel-noise-ug-rt-hz",
            "134.164",
            "--latitude-deg",
            "60.5",
            "--pitch-deg",
            "30",
            "--yaw-deg",
            "30",
        ];
        argv.extend_from_slice(extra);
        Cli::try_parse_from(argv).map_err(|e| e.to_string())?.args.report()
    }

    /// `plan` of the mirrored 8 × 10 s sequence with drift rates estimated, with `extra`.
    fn mirrored_plan(extra: &[&str]) -> Result<PlanReport, String> {
        report(
            &[&["--dwell-s", "10", "--positions", "0,1,2,3,3,2,1,0", "--estimate-drift"], extra]
                .concat(),
        )
    }

    #[test]
    fn sequence_and_drift_flags_reach_the_fisher_bound() {
        // Issue 10: 0.152° at pitch 30 for 4 × 20 s, the same for the mirrored 8 × 10 s with
        // drift rates; the latter takes three more moves (3 × (1.5 s + 2 s)) and the settling
        // after its repeated index (2 s).
        let four = report(&["--dwell-s", "20"]).unwrap();
        let mirrored = mirrored_plan(&[]).unwrap();
        assert!((four.sigma.heading_deg - 0.152).abs() < 5e-4, "{}", four.sigma.heading_deg);
        assert!((mirrored.sigma.heading_deg / four.sigma.heading_deg - 1.0).abs() < 1e-9);
        assert_eq!((four.dof, mirrored.dof), (6, 15));
        assert!((mirrored.survey_s.unwrap() - four.survey_s.unwrap() - 12.5).abs() < 1e-9);
        // White noise through the general path: σ ∝ 1/√T, so the required dwell for half the
        // sigma is four times the dwell (independent of the bisection).
        let target = format!("{}", mirrored.sigma.heading_deg / 2.0);
        let r = mirrored_plan(&["--target-heading-deg", &target]).unwrap();
        assert!((r.required_dwell_s.unwrap() / 40.0 - 1.0).abs() < 1e-6, "{r:?}");
        // A drift model: the sigma grows, and a random walk puts a floor under it.
        let drifting =
            ["--gyro-bias-instability-dph", "0.05", "--gyro-bias-random-walk-dph-rt-h", "0.01"];
        let d = mirrored_plan(&drifting).unwrap();
        assert!(d.sigma.heading_deg > 1.05 * mirrored.sigma.heading_deg);
        let e = mirrored_plan(&[&drifting[..], &["--target-heading-deg", "0.01"]].concat())
            .unwrap_err();
        assert!(e.contains("no single survey") && e.contains("nor do cycles"), "{e}");
    }

    #[test]
    fn cycles_to_a_target_follow_the_white_bound() {
        // White noise, mirrored sequence with drift rates: k back-to-back cycles have k times
        // the information, so σ(k) = σ(1)/√k exactly; a target just above σ(3) needs 3 cycles,
        // and their time is 3 cycles plus two returns from index 0 to 0 (no move, but the
        // settling after the index command: the default 2 s).
        let one = mirrored_plan(&[]).unwrap();
        let target = format!("{}", one.sigma.heading_deg / 3f64.sqrt() * 1.001);
        let r = mirrored_plan(&["--target-heading-deg", &target]).unwrap();
        assert_eq!(r.required_cycles, Some(3), "{r:?}");
        assert!(
            (r.survey_to_target_s.unwrap() - 3.0 * one.survey_s.unwrap() - 2.0 * 2.0).abs() < 1e-9
        );
        // A cap shorter than three cycles: not reachable in cycles (the single longer dwell is).
        let cap = format!("{}", 2.5 * one.survey_s.unwrap());
        let r = mirrored_plan(&["--target-heading-deg", &target, "--max-survey-s", &cap]).unwrap();
        assert_eq!(r.required_cycles, None);
        assert!(r.required_dwell_s.is_some());
    }

    #[test]
    fn bad_sequences_are_refused() {
        let e = report(&["--dwell-s", "10", "--positions", "0,1,9"]).unwrap_err();
        assert!(e.contains("index 9"), "{e}");
        let e = report(&["--dwell-s", "10", "--positions", "0,1"]).unwrap_err();
        assert!(e.contains("3..256"), "{e}");
        let e = report(&["--positions", "0,1,2,3,3,2,1,0"]).unwrap_err();
        assert!(e.contains("--dwell-s"), "{e}");
    }
}
