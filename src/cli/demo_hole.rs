//! `northfinder demo --hole`: runs the hole demo of [`crate::harness::hole`] and prints it, a
//! line per station as the daemon answers, then the rebuilt trajectory beside the truth and
//! the verdict.

use std::path::Path;

use super::output::{Stop, say};
use crate::config::Config;
use crate::harness::hole::{DEMO_STATIONS, HoleDemoError, StationSurveyed, hole_demo};
use crate::hole::ToolAxis;
use crate::sim::SimConfig;

impl From<HoleDemoError> for Stop<HoleDemoError> {
    fn from(error: HoleDemoError) -> Self {
        Stop::Failed(error)
    }
}

fn print_station(s: &StationSurveyed) -> std::io::Result<()> {
    let status = s.status.map_or_else(|| "?".to_owned(), |s| s.to_string());
    say!(
        "station {:>6.1} m: {status}, hole inclination {:.3}° (true {}), azimuth {:.3}° (true {})",
        s.md_m,
        s.hole_inclination_deg,
        s.true_inclination_deg,
        s.hole_azimuth_deg,
        s.true_azimuth_deg,
    )
    .map_err(|e| e.0)
}

/// Runs the hole demo in `dir` (journal, pty link, report) and prints it; true when every
/// station was accepted and every coordinate is within `max_sigmas` of the truth.
pub(super) async fn run(
    sim: SimConfig,
    config: Config,
    axis: ToolAxis,
    dir: &Path,
    report: &Path,
    max_sigmas: f64,
    keep: bool,
) -> Result<bool, Stop<HoleDemoError>> {
    let demo = hole_demo(sim, config, axis, dir, report, max_sigmas, print_station).await?;
    say!("")?;
    say!(
        "{:>7} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>7}",
        "md m",
        "incl °",
        "azi °",
        "north m",
        "true",
        "east m",
        "true",
        "tvd m",
        "true",
        "angle χ²",
        "worst σ"
    )?;
    for s in &demo.stations {
        let (p, q) = (s.position, s.truth);
        say!(
            "{:>7.1} {:>8.3} {:>8.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>8.2} {:>7.2}",
            s.md_m,
            s.inclination_deg,
            s.azimuth_deg,
            p.north_m,
            q.north_m,
            p.east_m,
            q.east_m,
            p.tvd_m,
            q.tvd_m,
            s.angle_chi2,
            s.worst_sigmas,
        )?;
    }
    say!(
        "{}/{} stations accepted; worst angle χ² {:.2} (limit {:.1}); worst position error {:.2} \
         σ of the truth's Monte Carlo (limit {max_sigmas}); report {}; journal {}",
        demo.accepted,
        DEMO_STATIONS.len(),
        demo.worst_chi2,
        demo.chi2_bound,
        demo.worst_sigmas,
        report.display(),
        if keep { demo.journal.display().to_string() } else { "(temporary)".into() }
    )?;
    let within = demo.within();
    if !within {
        say!("the computed trajectory disagrees with the truth beyond the bound")?;
    }
    Ok(demo.all_accepted() && within)
}
