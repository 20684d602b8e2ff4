//! `northfinder simulate`: runs the simulated sonde on a pseudo-terminal until SIGINT/SIGTERM.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::sim::{SimConfig, Simulator, TimeScale, Truth};

/// Arguments of `northfinder simulate`. Command-line values override the config file.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Publish the pty's slave at this symlink (a stale symlink is replaced; a regular file is
    /// never clobbered). Removed on exit.
    #[arg(long, value_name = "PATH")]
    pub link: PathBuf,
    /// Simulator config (TOML); see config/simulator.toml for every setting.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// True roll, degrees.
    #[arg(long, value_name = "R", allow_hyphen_values = true)]
    pub roll_deg: Option<f64>,
    /// True pitch, degrees.
    #[arg(long, value_name = "P", allow_hyphen_values = true)]
    pub pitch_deg: Option<f64>,
    /// True yaw, degrees (turns North toward West).
    #[arg(long, value_name = "Y", allow_hyphen_values = true)]
    pub yaw_deg: Option<f64>,
    /// Site latitude, degrees (-90..90).
    #[arg(long, value_name = "L", allow_hyphen_values = true)]
    pub latitude_deg: Option<f64>,
    /// Seed of every random process.
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Device time against wall time: a positive factor (1 = real time) or `max`.
    #[arg(long, value_name = "X|max")]
    pub time_scale: Option<TimeScale>,
    /// Write the truth the simulator plays (attitude, biases, site) as JSON to this file.
    #[arg(long, value_name = "PATH")]
    pub truth: Option<PathBuf>,
}

/// The config file (or the defaults) with the command-line overrides applied and validated.
pub fn build_config(args: &Args) -> Result<SimConfig, String> {
    let mut config = match &args.config {
        Some(path) => SimConfig::load(path).map_err(|e| e.to_string())?,
        None => SimConfig::default(),
    };
    let finite = |flag: &str, v: Option<f64>| match v {
        Some(x) if !x.is_finite() => Err(format!("{flag}: must be a finite number, got {x}")),
        _ => Ok(v),
    };
    if let Some(v) = finite("--roll-deg", args.roll_deg)? {
        config.attitude.roll_deg = v;
    }
    if let Some(v) = finite("--pitch-deg", args.pitch_deg)? {
        config.attitude.pitch_deg = v;
    }
    if let Some(v) = finite("--yaw-deg", args.yaw_deg)? {
        config.attitude.yaw_deg = v;
    }
    if let Some(v) = finite("--latitude-deg", args.latitude_deg)? {
        if !(-90.0..=90.0).contains(&v) {
            return Err(format!("--latitude-deg: must be within -90..=90, got {v}"));
        }
        config.site.latitude_deg = v;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(scale) = args.time_scale {
        config.time_scale = scale;
    }
    config.validate().map_err(|e| e.to_string())?;
    Ok(config)
}

fn write_truth(path: &Path, truth: &Truth) -> Result<(), String> {
    let json = serde_json::to_string_pretty(truth).expect("truth serialises");
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, json + "\n")
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| format!("{}: cannot write the truth: {e}", path.display()))
}

async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).expect("install a SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("install a SIGINT handler");
    tokio::select! {
        _ = term.recv() => tracing::info!("SIGTERM: stopping"),
        _ = int.recv() => tracing::info!("SIGINT: stopping"),
    }
}

/// Runs `northfinder simulate`.
pub fn run(args: Args) -> ExitCode {
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .try_init();
    let config = match build_config(&args) {
        Ok(config) => config,
        Err(message) => {
            eprintln!("northfinder simulate: {message}");
            return ExitCode::FAILURE;
        }
    };
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("northfinder simulate: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result = runtime.block_on(async {
        let sim = Simulator::start(config, &args.link).map_err(|e| e.to_string())?;
        if let Some(path) = &args.truth {
            write_truth(path, sim.truth())?;
        }
        sim.run(shutdown_signal()).await.map_err(|e| e.to_string())
    });
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("northfinder simulate: {message}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn parse(line: &[&str]) -> Args {
        Cli::try_parse_from(std::iter::once("simulate").chain(line.iter().copied())).unwrap().args
    }

    #[test]
    fn command_line_overrides_the_defaults() {
        let args = parse(&[
            "--link",
            "/tmp/x",
            "--roll-deg",
            "-30",
            "--pitch-deg",
            "110",
            "--yaw-deg",
            "5",
            "--latitude-deg",
            "-45",
            "--seed",
            "9",
            "--time-scale",
            "max",
        ]);
        let c = build_config(&args).unwrap();
        assert_eq!(
            (c.attitude.roll_deg, c.attitude.pitch_deg, c.attitude.yaw_deg),
            (-30.0, 110.0, 5.0)
        );
        assert_eq!(c.site.latitude_deg, -45.0);
        assert_eq!(c.seed, 9);
        assert_eq!(c.time_scale, TimeScale::Max);
    }

    #[test]
    fn bad_values_are_refused_with_the_flag_named() {
        let err = build_config(&parse(&["--link", "/tmp/x", "--latitude-deg", "123"])).unwrap_err();
        assert!(err.contains("--latitude-deg"), "{err}");
        assert!(Cli::try_parse_from(["simulate", "--link", "x", "--time-scale", "fast"]).is_err());
        assert!(Cli::try_parse_from(["simulate", "--link", "x", "--seed", "-1"]).is_err());
        let err =
            build_config(&parse(&["--link", "x", "--config", "/nonexistent.toml"])).unwrap_err();
        assert!(err.contains("/nonexistent.toml"), "{err}");
    }
}
