//! `northfinder plan`: predicted 1-sigma heading and tilt of a survey for a sensor spec, dwell
//! time, latitude and attitude (the Cramér-Rao bound of the solver), to size the dwell before
//! going to site.

use std::process::ExitCode;

use super::output::{StdoutError, complain, say};

use crate::solver::plan::{PlanError, PlanInput, PlanReport};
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

impl Args {
    /// The plan these flags ask for (unchecked: [`PlanInput::plan`] checks it).
    pub(crate) fn input(&self) -> PlanInput {
        PlanInput {
            gyro_arw_deg_rt_h: self.gyro_arw_deg_rt_h,
            accel_noise_ug_rt_hz: self.accel_noise_ug_rt_hz,
            gyro_sigma_rad_s: self.gyro_sigma_rad_s,
            accel_sigma_m_s2: self.accel_sigma_m_s2,
            dwell_s: self.dwell_s,
            latitude_deg: self.latitude_deg,
            roll_deg: self.roll_deg,
            pitch_deg: self.pitch_deg,
            yaw_deg: self.yaw_deg,
            inclination_deg: self.inclination_deg,
            azimuth_deg: self.azimuth_deg,
            toolface_deg: self.toolface_deg,
            index_angles_deg: self.index_angles_deg.clone(),
            target_heading_deg: self.target_heading_deg,
            positions: self.positions.clone(),
            estimate_drift: self.estimate_drift,
            settle_s: self.settle_s,
            travel_time_per_90_deg_s: self.travel_time_per_90_deg_s,
            gyro_bias_instability_dph: self.gyro_bias_instability_dph,
            gyro_bias_instability_correlation_time_s: self.gyro_bias_instability_correlation_time_s,
            gyro_bias_random_walk_dph_rt_h: self.gyro_bias_random_walk_dph_rt_h,
            gyro_bias_drift_dph_per_h: self.gyro_bias_drift_dph_per_h,
            accel_bias_instability_ug: self.accel_bias_instability_ug,
            accel_bias_random_walk_ug_rt_h: self.accel_bias_random_walk_ug_rt_h,
            accel_bias_drift_ug_per_h: self.accel_bias_drift_ug_per_h,
            max_survey_s: self.max_survey_s,
        }
    }

    /// Computes the prediction.
    pub(crate) fn report(&self) -> Result<PlanReport, PlanError> {
        self.input().plan()
    }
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

    /// The flags' defaults and values reach the plan input unchanged (the plan itself is
    /// tested in `solver::plan`).
    #[test]
    fn flags_become_the_plan_input() {
        let argv = [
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
            "--positions",
            "0,1,2,3,3,2,1,0",
        ];
        let e = Cli::try_parse_from(argv).err().map(|e| e.to_string()).unwrap_or_default();
        // The densities need the dwell: clap refuses them without it.
        assert!(e.contains("--dwell-s"), "{e}");
        let argv = [&argv[..], &["--dwell-s", "10"]].concat();
        let input = Cli::try_parse_from(argv).unwrap().args.input();
        assert_eq!(
            input,
            PlanInput {
                positions: Some(vec![0, 1, 2, 3, 3, 2, 1, 0]),
                dwell_s: Some(10.0),
                ..crate::solver::plan::tests::input()
            }
        );
    }
}
