//! `northfinder demo`: one full survey against the built-in simulated sonde, through the real
//! serial path (a pty opened with tokio-serial), printed beside the simulator's truth.

use std::path::PathBuf;
use std::process::ExitCode;

use super::output::{Stop, complain, say};
use crate::config::{Config, ConfigError};
use crate::daemon::Outcome;
use crate::harness::hole::{DEMO_HOLE_ID, DEMO_STATIONS, HoleDemoError};
use crate::harness::{Comparison, HarnessError, survey_against_simulator};
use crate::journal::Status;
use crate::sim::{SimConfig, SimConfigError, TimeScale};
use crate::solver::ZAxis;

/// Largest error, in sigmas, of an accepted demo survey that still counts as a success.
const MAX_ERROR_SIGMAS: f64 = 4.0;

/// Arguments of `northfinder demo`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// True roll of the simulated sonde, degrees.
    #[arg(long, value_name = "R", default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) roll_deg: f64,
    /// True pitch, degrees.
    #[arg(long, value_name = "P", default_value_t = 30.0, allow_hyphen_values = true)]
    pub(crate) pitch_deg: f64,
    /// True yaw, degrees (turns North toward West).
    #[arg(long, value_name = "Y", default_value_t = 30.0, allow_hyphen_values = true)]
    pub(crate) yaw_deg: f64,
    /// Site latitude, degrees.
    #[arg(long, value_name = "L", default_value_t = 60.5, allow_hyphen_values = true)]
    pub(crate) latitude_deg: f64,
    /// Which way the tool axis points (the solver's mirror-ambiguity prior).
    #[arg(long, value_name = "up|down", value_parser = super::run::parse_z_axis)]
    pub(crate) z_axis: Option<ZAxis>,
    /// Seed of the simulator's random processes.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub(crate) seed: u64,
    /// Simulator device time against wall time: a factor (1 = real time) or `max`.
    #[arg(long, value_name = "X|max", default_value = "max")]
    pub(crate) time_scale: TimeScale,
    /// Dwell per index position, device seconds.
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub(crate) dwell_s: f64,
    /// Keep the raw samples and capture files (and the journal) in this directory.
    #[arg(long, value_name = "DIR")]
    pub(crate) keep: Option<PathBuf>,
    /// Print the daemon's progress log.
    #[arg(long, short)]
    pub(crate) verbose: bool,
    /// Hole mode: lower the sonde through a known synthetic hole, survey every station inside
    /// a run, write the HTML report (to `--report`) and print the trajectory beside the truth
    /// (the attitude flags are not used).
    #[arg(long)]
    pub(crate) hole: bool,
    /// Hole mode: which way +body z points in the hole (`calibration.tool_axis`).
    #[arg(long, value_name = "up-hole|down-hole", default_value = "up-hole")]
    pub(crate) tool_axis: crate::hole::ToolAxis,
    /// Hole mode: where the HTML report goes [default: DEMO-1.html in `--keep`, else in the
    /// current directory].
    #[arg(long, value_name = "FILE.html")]
    pub(crate) report: Option<PathBuf>,
}

/// Runs `northfinder demo`.
pub(crate) fn run(args: Args) -> ExitCode {
    init_logging(args.verbose);
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(runtime) => runtime,
        Err(err) => {
            complain!("northfinder demo: cannot start the async runtime: {err}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(demo(&args)) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(Stop::Output(error)) => error.exit("demo"),
        Err(Stop::Failed(err)) => {
            complain!("northfinder demo: {err}");
            ExitCode::FAILURE
        }
    }
}

/// Why the demo could not run to its verdict.
#[derive(Debug, thiserror::Error)]
pub(crate) enum DemoError {
    /// The simulator settings were refused.
    #[error(transparent)]
    Sim(#[from] SimConfigError),
    /// The daemon config was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The `--keep` directory could not be created.
    #[error("{}: {source}", path.display())]
    Keep {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The temporary working directory could not be created.
    #[error("temporary directory {}: {source}", path.display())]
    TempDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The survey against the simulator could not be run or read back.
    #[error(transparent)]
    Survey(#[from] HarnessError),
    /// The hole demo could not run to its verdict.
    #[error(transparent)]
    Hole(#[from] HoleDemoError),
}

impl From<DemoError> for Stop<DemoError> {
    fn from(error: DemoError) -> Self {
        Stop::Failed(error)
    }
}

async fn demo(args: &Args) -> Result<bool, Stop<DemoError>> {
    if args.hole {
        return hole(args).await;
    }
    let mut sim =
        SimConfig { seed: args.seed, time_scale: args.time_scale, ..SimConfig::default() };
    sim.attitude.roll_deg = args.roll_deg;
    sim.attitude.pitch_deg = args.pitch_deg;
    sim.attitude.yaw_deg = args.yaw_deg;
    sim.site.latitude_deg = args.latitude_deg;
    // The solver weights the dwell averages by sensor noise only, not by the noise of the
    // motor's angle encoder whose readings the daemon uses (below). At the simulator's default
    // 0.0001° that noise moves an accelerometer reading by at most g·1.7e-6 rad = 1.7 µg, a
    // twentieth of the 30 µg sigma of a 20 s average: the demo's sonde runs with that encoder.
    sim.validate().map_err(DemoError::from)?;

    let mut config = Config::for_latitude_deg(args.latitude_deg).map_err(DemoError::from)?;
    config.survey.dwell_s = args.dwell_s;
    config.calibration.use_measured_board_angles = true;
    if let Some(dir) = &args.keep {
        config.raw.enabled = true;
        config.raw.directory = dir.join("raw");
    }
    if let Some(z_axis) = args.z_axis {
        config.solver.z_axis = z_axis;
    }
    let (dir, temp) = work_dir(args.keep.as_deref())?;
    say!(
        "northfinder demo: simulated sonde at roll {:.1}°, pitch {:.1}°, yaw {:.1}°, latitude {:.1}°, \
         time scale {}, {} s dwells",
        args.roll_deg,
        args.pitch_deg,
        args.yaw_deg,
        args.latitude_deg,
        match args.time_scale {
            TimeScale::Max => "max".to_owned(),
            TimeScale::Factor(x) => format!("{x}x"),
        },
        args.dwell_s
    )?;
    let started = std::time::Instant::now();
    let survey = survey_against_simulator(sim, config, &dir).await.map_err(DemoError::from)?;
    drop(temp);
    let wall_s = started.elapsed().as_secs_f64();
    for record in &survey.records {
        let error = record.error.as_deref().unwrap_or("");
        say!("attempt {}: {} {}", record.attempt, record.status, error)?;
    }
    let Some(last) = survey.records.last() else {
        say!("no survey record was written ({:?})", survey.outcome)?;
        return Ok(false);
    };
    let accepted = survey.outcome == Outcome::Surveyed(Status::Accepted);
    let Some(comparison) = Comparison::of(last, &survey.truth) else {
        say!("the last attempt has no solution: {}", last.error.as_deref().unwrap_or("?"))?;
        return Ok(false);
    };
    say!("")?;
    say!(
        "{:<16}{:>10}{:>10}{:>10}{:>10}{:>10}",
        last.hole_angles
            .as_ref()
            .map_or_else(|| "tool axis".to_owned(), |h| format!("hole, {}", h.tool_axis)),
        "truth",
        "measured",
        "error",
        "1-sigma",
        "error/σ"
    )?;
    if let Some(hole) = &last.hole_angles {
        // The hole's angles first (what a driller reads), the truth's from its DCM alone.
        let (true_i, true_a) = true_hole_angles(&survey.truth, hole.tool_axis);
        let e_a = crate::hole::angles::wrap_180(hole.hole_azimuth_deg - true_a);
        let (s_i, s_a) = (hole.sigma_hole_inclination_deg, hole.sigma_hole_azimuth_deg);
        let e_i = hole.hole_inclination_deg - true_i;
        for (name, [t, m, e, s]) in [
            ("inclination °", [true_i, hole.hole_inclination_deg, e_i, s_i]),
            ("azimuth °", [true_a, hole.hole_azimuth_deg, e_a, s_a]),
            ("dip °", [true_i - 90.0, hole.dip_deg, e_i, s_i]),
        ] {
            say!("{name:<16}{t:>10.3}{m:>10.3}{e:>10.3}{s:>10.3}{:>10.2}", e / s)?;
        }
        say!("tool axis (the sonde's +z, not the hole)")?;
    }
    for (name, [t, m, e, s]) in [
        ("inclination °", comparison.inclination),
        ("azimuth °", comparison.azimuth),
        ("toolface °", comparison.toolface),
        ("heading °", comparison.heading),
    ] {
        say!("{name:<16}{t:>10.3}{m:>10.3}{e:>10.3}{s:>10.3}{:>10.2}", e / s)?;
    }
    let solution = last.solution.as_ref();
    say!(
        "S = {:.2} (threshold {:.2}), {}, {} attempt(s), {:.2} s wall, journal {}",
        solution.map_or(f64::NAN, |s| s.s),
        solution.map_or(f64::NAN, |s| s.s_threshold),
        if accepted { "accepted" } else { "NOT accepted" },
        survey.records.len(),
        wall_s,
        if args.keep.is_some() {
            survey.journal.display().to_string()
        } else {
            "(temporary)".into()
        },
    )?;
    if let Some(alternate) = solution.filter(|s| !s.prior_decisive).map(|s| &s.alternate) {
        // Near a horizontal tool axis "z up/down" cannot tell the mirror candidates apart:
        // show the other one, so a wrong pick is visibly the ambiguity, not a bad solution.
        say!(
            "mirror ambiguity: the z-axis prior cannot decide at this attitude; the other \
             candidate is azimuth {:.3}°, inclination {:.3}° (truth {:.3}°, {:.3}°); an expected \
             azimuth (solver.expected_azimuth_deg) decides",
            alternate.angles.azimuth_deg,
            alternate.angles.inclination_deg,
            comparison.azimuth[0],
            comparison.inclination[0],
        )?;
    }
    let within = comparison.worst_sigmas() <= MAX_ERROR_SIGMAS;
    if !within {
        say!("error exceeds {MAX_ERROR_SIGMAS} sigma")?;
    }
    Ok(accepted && within)
}

/// The hole angles of the truth's attitude for a mounting, from its DCM by their definitions
/// (`docs/CONVENTIONS.md`): the down-hole direction is −z (up-hole) or +z, row 2 of C_LB in
/// North-West-Up; its angle from Down, its azimuth clockwise from North.
fn true_hole_angles(truth: &crate::sim::Truth, axis: crate::hole::ToolAxis) -> (f64, f64) {
    let z = truth.attitude.dcm_local_to_body[2];
    let sign = if axis == crate::hole::ToolAxis::UpHole { -1.0 } else { 1.0 };
    let (north, west, up) = (sign * z[0], sign * z[1], sign * z[2]);
    let inclination = north.hypot(west).atan2(-up).to_degrees();
    (inclination, (-west).atan2(north).to_degrees().rem_euclid(360.0))
}

/// `demo --hole` (`demo_hole.rs`, `harness::hole`), in `--keep` or a temporary directory.
async fn hole(args: &Args) -> Result<bool, Stop<DemoError>> {
    let mut sim =
        SimConfig { seed: args.seed, time_scale: args.time_scale, ..SimConfig::default() };
    sim.site.latitude_deg = args.latitude_deg;
    let mut config = Config::for_latitude_deg(args.latitude_deg).map_err(DemoError::from)?;
    config.survey.dwell_s = args.dwell_s;
    config.calibration.use_measured_board_angles = true;
    let (dir, temp) = work_dir(args.keep.as_deref())?;
    let report = match (&args.report, &args.keep) {
        (Some(report), _) => report.clone(),
        (None, Some(dir)) => dir.join(format!("{}.html", DEMO_HOLE_ID)),
        (None, None) => PathBuf::from(format!("{}.html", DEMO_HOLE_ID)),
    };
    say!(
        "northfinder demo --hole: {} stations of hole {} ({} tool axis), latitude {:.1}°, {} s dwells",
        DEMO_STATIONS.len(),
        DEMO_HOLE_ID,
        args.tool_axis,
        args.latitude_deg,
        args.dwell_s
    )?;
    let kept = args.keep.is_some();
    let ok =
        super::demo_hole::run(sim, config, args.tool_axis, &dir, &report, MAX_ERROR_SIGMAS, kept)
            .await;
    drop(temp);
    ok.map_err(|stop| stop.map_failed(DemoError::Hole))
}

fn init_logging(verbose: bool) {
    use crate::config::LogFormat;
    let level = if verbose { "info" } else { "warn" };
    if let Err(err @ crate::logging::LoggingError::BadFilter { .. }) =
        crate::logging::init(LogFormat::Human, level)
    {
        complain!("northfinder demo: {err}; using {level:?}");
        let _ = crate::logging::install(LogFormat::Human, "demo", level);
    }
}

/// The demo's working directory: `--keep DIR` (created if missing, left in place), else a
/// private temporary directory whose guard removes it when dropped.
fn work_dir(keep: Option<&std::path::Path>) -> Result<(PathBuf, Option<TempDir>), DemoError> {
    match keep {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .map_err(|source| DemoError::Keep { path: dir.to_owned(), source })?;
            Ok((dir.to_path_buf(), None))
        }
        None => {
            let temp = TempDir::create()?;
            Ok((temp.0.clone(), Some(temp)))
        }
    }
}

/// A private temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn create() -> Result<Self, DemoError> {
        use std::os::unix::fs::DirBuilderExt;
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let name = format!("northfinder-demo-{}-{nanos:09}", std::process::id());
        let path = std::env::temp_dir().join(name);
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&path)
            .map_err(|source| DemoError::TempDir { path: path.clone(), source })?;
        Ok(Self(path))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
