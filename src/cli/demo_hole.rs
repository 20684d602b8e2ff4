//! `northfinder demo --hole`: the simulated sonde lowered through a known synthetic hole. At
//! each station the simulator is turned to the true attitude of the hole there (for the
//! mounting asked), the daemon (in-process, on the real pty path) surveys it inside a run
//! (`run_start`, `survey --depth-m D` per station, `run_end`, as `ctl` sends them), and the
//! hole is rebuilt from the journal alone, as `northfinder hole --journal` does: the HTML
//! report is written and the computed trajectory printed beside the truth (minimum curvature
//! of the true hole angles), each difference in the propagated 1-sigma of its coordinate.

use std::path::Path;

use tokio::sync::{mpsc, oneshot};

use super::output::say;
use crate::config::Config;
use crate::control::{Reply, ReplyBody, Request, RunStartRequest, SurveyRequest};
use crate::daemon::{ControlEnvelope, Options, Settings};
use crate::hole::export::{ExportOptions, html};
use crate::hole::{Hole, QcThresholds, Run, RunDirection, Station, ToolAxis, survey_hole};
use crate::sim::config::AttitudeConfig;
use crate::sim::{SimConfig, Simulator};
use crate::solver::ZAxis;

/// The hole id the demo surveys.
pub const DEMO_HOLE_ID: &str = "DEMO-1";

/// The synthetic hole: (measured depth m, hole inclination °, hole azimuth °) of each station,
/// a build and turn across North (azimuth 340° → 20°) away from vertical, where every angle
/// is well observed and the z-axis prior decisive.
pub const DEMO_STATIONS: [(f64, f64, f64); 8] = [
    (30.0, 12.0, 340.0),
    (60.0, 15.0, 345.0),
    (90.0, 18.0, 352.0),
    (120.0, 21.0, 0.0),
    (150.0, 24.0, 6.0),
    (180.0, 27.0, 12.0),
    (210.0, 30.0, 16.0),
    (240.0, 33.0, 20.0),
];

/// The simulator's attitude (roll 0) whose +body z points along the hole's mounting: with
/// roll 0 the tool axis has inclination = pitch and azimuth = −yaw (`docs/CONVENTIONS.md`);
/// up-hole mounting points it opposite the down-hole direction.
pub fn attitude_for(inclination_deg: f64, azimuth_deg: f64, axis: ToolAxis) -> AttitudeConfig {
    let (pitch_deg, tool_azimuth_deg) = match axis {
        ToolAxis::UpHole => (inclination_deg, azimuth_deg + 180.0),
        ToolAxis::DownHole => (180.0 - inclination_deg, azimuth_deg),
    };
    AttitudeConfig { roll_deg: 0.0, pitch_deg, yaw_deg: -tool_azimuth_deg }
}

/// Asks the in-process daemon; its reply.
async fn ask(control: &mpsc::Sender<ControlEnvelope>, request: Request) -> Result<Reply, String> {
    let (reply, answer) = oneshot::channel();
    control
        .send(ControlEnvelope { request, reply })
        .await
        .map_err(|_| "the daemon stopped".to_owned())?;
    answer.await.map_err(|_| "the daemon dropped the request".to_owned())
}

fn refused(what: &str, reply: &Reply) -> String {
    format!("{what}: {}", reply.error_text().unwrap_or("unexpected reply"))
}

/// Runs the hole demo in `dir` (journal, pty link, report); true when every station was
/// accepted and every coordinate is within `max_sigmas` of the truth.
pub(super) async fn hole_demo(
    mut sim: SimConfig,
    mut config: Config,
    axis: ToolAxis,
    dir: &Path,
    report: &Path,
    max_sigmas: f64,
    keep: bool,
) -> Result<bool, super::demo::Stop> {
    let link = dir.join("sonde");
    let journal = dir.join("journal.jsonl");
    config.serial.device = link.clone();
    config.journal.path = journal.clone();
    config.control.enabled = false;
    config.calibration.tool_axis = axis;
    config.solver.z_axis = match axis {
        ToolAxis::UpHole => ZAxis::Up,
        ToolAxis::DownHole => ZAxis::Down,
    };
    config.validate("demo").map_err(|e| e.to_string())?;
    let (_, i0, a0) = DEMO_STATIONS[0];
    sim.attitude = attitude_for(i0, a0, axis);
    let simulator = Simulator::start(sim, &link).map_err(|e| e.to_string())?;
    let pose = simulator.pose_handle();
    let (stop_sim, sim_stopped) = oneshot::channel::<()>();
    let sim_task = tokio::spawn(simulator.run(async move {
        let _ = sim_stopped.await;
    }));
    let settings = Settings::from_config(&config).map_err(|e| e.to_string())?;
    let (control, requests) = mpsc::channel(4);
    let (stop_daemon, daemon_stopped) = oneshot::channel::<()>();
    let options = Options {
        once: false,
        control: Some(requests),
        reload: None,
        events: None,
        signals: false,
    };
    let daemon = crate::daemon::service::run(settings, options, async move {
        let _ = daemon_stopped.await;
    });
    let hole_file = format!(
        "id = \"{DEMO_HOLE_ID}\"\n[tie_on]\nmd_m = 0\ninclination_deg = {i0}\nazimuth_deg = {a0}\n\
         north_m = 0\neast_m = 0\ntvd_m = 0\n"
    );
    let script = async {
        let start = Request::RunStart(RunStartRequest {
            hole_id: DEMO_HOLE_ID.into(),
            direction: RunDirection::In,
            hole_file: Some(crate::control::HoleFileText {
                name: "demo hole".into(),
                text: hole_file,
            }),
        });
        let reply = ask(&control, start).await?;
        let Reply::Ok(ReplyBody::Run { .. }) = reply else {
            return Err(refused("run start", &reply));
        };
        let mut accepted = 0;
        for &(md_m, inclination_deg, azimuth_deg) in &DEMO_STATIONS {
            pose.set(attitude_for(inclination_deg, azimuth_deg, axis));
            let survey = Request::Survey(SurveyRequest {
                wait: true,
                depth_m: Some(md_m),
                label: Some(format!("{DEMO_HOLE_ID} {md_m} m")),
                ..SurveyRequest::default()
            });
            let reply = ask(&control, survey).await?;
            let Reply::Ok(ReplyBody::Survey { record, .. }) = &reply else {
                return Err(refused("survey", &reply));
            };
            let status = record.get("status").and_then(|s| s.as_str()).unwrap_or("?");
            accepted += usize::from(status == "accepted");
            let angle = |key: &str| record.get(key).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
            say!(
                "station {md_m:>6.1} m: {status}, hole inclination {:.3}° (true {inclination_deg}), \
                 azimuth {:.3}° (true {azimuth_deg})",
                angle("hole_inclination_deg"),
                angle("hole_azimuth_deg"),
            )
            .map_err(|_| "standard output closed".to_owned())?;
        }
        let reply = ask(&control, Request::RunEnd).await?;
        let Reply::Ok(ReplyBody::Run { .. }) = reply else {
            return Err(refused("run end", &reply));
        };
        Ok::<usize, String>(accepted)
    };
    let (outcome, accepted) = tokio::join!(daemon, async {
        let accepted = script.await;
        let _ = stop_daemon.send(());
        accepted
    });
    let _ = stop_sim.send(());
    let _ = sim_task.await;
    outcome.map_err(|e| e.to_string())?;
    let accepted = accepted?;

    // The journal alone, as `northfinder hole --journal` reads it.
    let read = crate::journal::read_journal(&journal).map_err(|e| e.to_string())?;
    let found = crate::hole::from_journal::hole_from_journal(&read, DEMO_HOLE_ID, None)
        .map_err(|e| e.to_string())?;
    let measured = survey_hole(&found.hole, &found.runs, &QcThresholds::default())
        .map_err(|e| e.to_string())?;
    let truth_run = Run {
        id: "truth".into(),
        direction: RunDirection::In,
        stations: DEMO_STATIONS
            .iter()
            .map(|&(md_m, inclination_deg, azimuth_deg)| Station {
                md_m,
                inclination_deg,
                azimuth_deg: Some(azimuth_deg),
                ..Station::default()
            })
            .collect(),
        systematic_covariance_deg2: None,
    };
    let truth_hole = Hole { id: "truth".into(), ..found.hole.clone() };
    let truth = survey_hole(&truth_hole, &[truth_run], &QcThresholds::default())
        .map_err(|e| e.to_string())?;
    let options = ExportOptions {
        dls_per_100ft: false,
        meta: crate::hole::export::ReportMeta {
            generated_utc: time::OffsetDateTime::now_utc()
                .format(&time::format_description::well_known::Rfc3339)
                .ok(),
            source: Some(journal.display().to_string()),
            ..found.meta.clone()
        },
    };
    std::fs::write(report, html::html(&measured, &options))
        .map_err(|e| format!("cannot write {}: {e}", report.display()))?;

    say!("")?;
    say!(
        "{:>7} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
        "md m",
        "incl °",
        "azi °",
        "north m",
        "true",
        "east m",
        "true",
        "tvd m",
        "true",
        "worst σ"
    )?;
    let mut worst = 0.0_f64;
    let run = measured.definitive_run();
    for (m, t) in run.stations.iter().zip(&truth.definitive_run().stations) {
        let (p, q, u) = (m.trajectory.position(), t.trajectory.position(), &m.uncertainty);
        let sigmas = [
            (p.north_m - q.north_m) / u.sigma_north_m,
            (p.east_m - q.east_m) / u.sigma_east_m,
            (p.tvd_m - q.tvd_m) / u.sigma_tvd_m,
        ];
        let station_worst = sigmas.iter().map(|s| s.abs()).fold(0.0, f64::max);
        worst = worst.max(station_worst);
        say!(
            "{:>7.1} {:>8.3} {:>8.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>7.2}",
            m.trajectory.md_m,
            m.station.inclination_deg,
            m.station.azimuth_deg.unwrap_or(f64::NAN),
            p.north_m,
            q.north_m,
            p.east_m,
            q.east_m,
            p.tvd_m,
            q.tvd_m,
            station_worst,
        )?;
    }
    let all = accepted == DEMO_STATIONS.len() && run.stations.len() == DEMO_STATIONS.len();
    say!(
        "{accepted}/{} stations accepted; worst position error {worst:.2} σ (limit {max_sigmas}); \
         report {}; journal {}",
        DEMO_STATIONS.len(),
        report.display(),
        if keep { journal.display().to_string() } else { "(temporary)".into() }
    )?;
    Ok(all && worst <= max_sigmas)
}
