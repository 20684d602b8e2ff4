//! One in-process survey against the simulator: the simulated sonde on a real pty, the daemon's
//! `--once` survey on it through tokio-serial, its journal read back and judged against the truth.
//!
//! This is the harness of `northfinder demo`, the end-to-end tests and the survey benchmark (a
//! bench cannot see `tests/`).

use std::path::{Path, PathBuf};

use crate::config::{Config, ConfigError};
use crate::daemon::{self, DaemonError, Options, Outcome, Settings};
use crate::journal::{JournalError, Record, read_journal};
use crate::sim::{SimConfig, SimError, Simulator, Truth};

/// What one simulated survey produced.
#[derive(Debug)]
pub struct SimulatedSurvey {
    /// How the daemon's `--once` run ended.
    pub outcome: Outcome,
    /// Every journal record it wrote, in order.
    pub records: Vec<Record>,
    /// The truth the simulator played.
    pub truth: Truth,
    /// The journal file.
    pub(crate) journal: PathBuf,
}

/// Why a simulated survey could not be run or read back.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// The daemon config (with the harness's redirections) was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The simulator could not start or stopped with an error.
    #[error("simulator: {0}")]
    Simulator(#[from] SimError),
    /// The simulator's task panicked or was cancelled.
    #[error("simulator task: {0}")]
    SimulatorTask(#[from] tokio::task::JoinError),
    /// The daemon could not run.
    #[error(transparent)]
    Daemon(#[from] DaemonError),
    /// The journal the daemon wrote could not be read.
    #[error(transparent)]
    Journal(#[from] JournalError),
}

/// Runs the simulator with `sim` on a pty in `dir` and the daemon with `config` (its device,
/// journal and control socket redirected into `dir`) for one survey (`--once`).
///
/// Must run inside a tokio runtime with timers and IO enabled.
pub async fn survey_against_simulator(
    sim: SimConfig,
    mut config: Config,
    dir: &Path,
) -> Result<SimulatedSurvey, HarnessError> {
    let link = dir.join("sonde");
    let journal = dir.join("journal.jsonl");
    config.serial.device = link.clone();
    config.journal.path = journal.clone();
    config.control.enabled = false;
    config.validate("demo")?;
    let simulator = Simulator::start(sim, &link)?;
    let truth = simulator.truth().clone();
    let (stop_sim, sim_stopped) = tokio::sync::oneshot::channel::<()>();
    let sim_task = tokio::spawn(simulator.run(async move {
        let _ = sim_stopped.await;
    }));
    let options = Options { once: true, control: None, reload: None, events: None, signals: false };
    let settings = Settings::from_config(&config).map_err(DaemonError::from)?;
    let outcome = daemon::service::run(settings, options, std::future::pending()).await;
    let _ = stop_sim.send(());
    let _report = sim_task.await??;
    let outcome = outcome?;
    let records = read_journal(&journal)?.records;
    Ok(SimulatedSurvey { outcome, records, truth, journal })
}

/// Errors of a solution against the truth, in degrees and in sigmas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// (truth, measured, error, sigma) of the inclination, degrees.
    pub(crate) inclination: [f64; 4],
    /// Same for the azimuth (clockwise from true North).
    pub(crate) azimuth: [f64; 4],
    /// Same for the gravity toolface.
    pub(crate) toolface: [f64; 4],
    /// Same for the heading of body x (defined at any inclination).
    pub(crate) heading: [f64; 4],
}

/// Inclinations (from vertical, either way) under which azimuth and toolface are not judged:
/// both are undefined at vertical and their linearised sigmas meaningless near it.
const NEAR_VERTICAL_DEG: f64 = 5.0;

impl Comparison {
    /// Compares an accepted record's solution with the truth.
    pub fn of(record: &Record, truth: &Truth) -> Option<Self> {
        let s = record.solution.as_ref()?;
        let truth_angles = &truth.attitude.angles;
        let row = |t: f64, m: f64, sigma: f64, wrap: bool| -> [f64; 4] {
            let e = if wrap { crate::solver::angles::angle_diff_deg(m, t) } else { m - t };
            [t, m, e, sigma]
        };
        Some(Self {
            inclination: row(
                truth_angles.inclination_deg,
                s.angles.inclination_deg,
                s.sigma.tilt_deg,
                false,
            ),
            azimuth: row(truth_angles.azimuth_deg, s.angles.azimuth_deg, s.sigma.azimuth_deg, true),
            toolface: row(
                truth_angles.toolface_deg,
                s.angles.toolface_deg,
                s.sigma.toolface_deg,
                true,
            ),
            heading: row(truth_angles.heading_deg, s.angles.heading_deg, s.sigma.heading_deg, true),
        })
    }

    /// The largest |error| / sigma of the angles that are defined at this attitude
    /// (inclination and heading always; azimuth and toolface away from vertical).
    pub fn worst_sigmas(&self) -> f64 {
        let inclination = self.inclination[0];
        let near_vertical = inclination.min(180.0 - inclination) < NEAR_VERTICAL_DEG;
        let mut judged = vec![self.inclination, self.heading];
        if !near_vertical {
            judged.extend([self.azimuth, self.toolface]);
        }
        judged.iter().map(|[_, _, e, s]| (e / s).abs()).fold(0.0, f64::max)
    }
}
