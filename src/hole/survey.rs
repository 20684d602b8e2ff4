//! A hole surveyed: every run's trajectory from the tie-on, its position uncertainty and its
//! QC, the in-run/out-run comparisons, and which run is the definitive one. What every
//! export is written from.

use super::interpolate::{Node, at_depth};
use super::model::{Hole, Position, Run, RunDirection, Station, TieOn};
use super::qc::{self, QcCheck, QcThresholds, Survey};
use super::trajectory::{TrajectoryError, TrajectoryStation, minimum_curvature};
use super::uncertainty::{PositionUncertainty, position_uncertainty};

/// Why a hole cannot be surveyed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurveyError {
    /// No runs, or a run with no stations.
    #[error("hole {hole}: {what}")]
    Empty {
        /// The hole.
        hole: String,
        /// What is missing.
        what: String,
    },
    /// Two runs share an id.
    #[error("hole {hole}: two runs are called {run}")]
    DuplicateRun {
        /// The hole.
        hole: String,
        /// The repeated id.
        run: String,
    },
    /// A run's trajectory cannot be computed.
    #[error("hole {hole}, run {run}: {source}")]
    Trajectory {
        /// The hole.
        hole: String,
        /// The run.
        run: String,
        /// Why.
        source: TrajectoryError,
    },
}

/// One station surveyed: its input, its place in time, position, uncertainty and QC.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyStation {
    /// The station as taken.
    pub station: Station,
    /// Its position in the run's time order (0 = first taken).
    pub(crate) sequence: usize,
    /// The computed trajectory row.
    pub trajectory: TrajectoryStation,
    /// Its position uncertainty.
    pub uncertainty: PositionUncertainty,
    /// Every check made on it.
    pub(crate) qc: Vec<QcCheck>,
}

/// One run surveyed, its stations in measured-depth order.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSurvey {
    /// The run's id.
    pub(crate) id: String,
    /// In or out.
    pub(crate) direction: RunDirection,
    /// The tie-on its trajectory starts from.
    pub(crate) tie_on: TieOn,
    /// The tie-on as a trajectory row.
    pub(crate) tie_on_row: TrajectoryStation,
    /// The stations by depth.
    pub stations: Vec<SurveyStation>,
}

/// A hole surveyed.
#[derive(Debug, Clone, PartialEq)]
pub struct HoleSurvey {
    pub(crate) hole: Hole,
    /// Its runs, in the order given.
    pub runs: Vec<RunSurvey>,
    /// Index in `runs` of the definitive run (the first in-run, else the first run): the one
    /// single-path exports (collar + survey, LAS, WITSML) write.
    pub(crate) definitive: usize,
    /// The vertical-section azimuth in force, degrees.
    pub(crate) vertical_section_azimuth_deg: f64,
    /// Hole-level checks (in-run against out-run, the worst of each comparison).
    pub qc: Vec<QcCheck>,
}

impl HoleSurvey {
    /// The definitive run.
    pub fn definitive_run(&self) -> &RunSurvey {
        &self.runs[self.definitive]
    }

    /// Every station of every run, run by run.
    pub(crate) fn all_stations(&self) -> impl Iterator<Item = (&RunSurvey, &SurveyStation)> {
        self.runs.iter().flat_map(|r| r.stations.iter().map(move |s| (r, s)))
    }
}

/// The default tie-on: the run's shallowest station, at the origin.
fn default_tie_on(sorted: &[Station]) -> TieOn {
    let first = &sorted[0];
    TieOn {
        md_m: first.md_m,
        inclination_deg: first.inclination_deg,
        azimuth_deg: sorted.iter().find_map(|s| s.azimuth_deg).unwrap_or(0.0),
        position: Position::default(),
    }
}

fn survey_run(hole: &Hole, run: &Run, t: &QcThresholds) -> Result<RunSurvey, SurveyError> {
    if run.stations.is_empty() {
        return Err(SurveyError::Empty {
            hole: hole.id.clone(),
            what: format!("run {} has no stations", run.id),
        });
    }
    let mut order: Vec<usize> = (0..run.stations.len()).collect();
    order.sort_by(|&a, &b| run.stations[a].md_m.total_cmp(&run.stations[b].md_m));
    let sorted: Vec<Station> = order.iter().map(|&k| run.stations[k].clone()).collect();
    let tie_on = hole.tie_on.unwrap_or_else(|| default_tie_on(&sorted));
    let trajectory =
        minimum_curvature(&tie_on, &sorted, hole.grid_convergence_deg, Some(0.0)).map_err(
            |source| SurveyError::Trajectory { hole: hole.id.clone(), run: run.id.clone(), source },
        )?;
    let uncertainty = position_uncertainty(&tie_on, &sorted, run.systematic_covariance_deg2);

    // Checks in time order, then moved to the depth-ordered rows.
    let mut checks: Vec<Vec<QcCheck>> =
        run.stations.iter().map(|s| qc::survey_checks(s, t)).collect();
    for (c, s) in checks.iter_mut().zip(&run.stations) {
        c.extend(qc::temperature_check(s, t));
    }
    for (c, extra) in checks.iter_mut().zip(qc::bias_checks(&run.stations, t)) {
        c.extend(extra);
    }
    for (c, extra) in checks.iter_mut().zip(qc::depth_checks(&run.stations, run.direction, t)) {
        c.extend(extra);
    }
    // Repeats: the earliest-taken station within `same_depth_m`, found among the depth-order
    // neighbours (linear, not a scan of every earlier station).
    for (p, &j) in order.iter().enumerate() {
        let md = run.stations[j].md_m;
        let near = |&&i: &&usize| (run.stations[i].md_m - md).abs() <= t.same_depth_m;
        let above = order[..p].iter().rev().take_while(near);
        let below = order[p + 1..].iter().take_while(near);
        if let Some(&i) = above.chain(below).filter(|&&i| i < j).min() {
            let cmp = qc::compare(
                "repeat",
                &Survey::from(&run.stations[i]),
                &Survey::from(&run.stations[j]),
                t,
            );
            checks[j].extend(cmp);
        }
    }
    let mut previous_md = tie_on.md_m;
    let mut stations = Vec::with_capacity(sorted.len());
    for ((&sequence, row), u) in order.iter().zip(&trajectory.stations).zip(uncertainty) {
        let mut qc = std::mem::take(&mut checks[sequence]);
        qc.extend(qc::dls_check(row.dls_deg_per_30m, row.md_m - previous_md, t));
        previous_md = row.md_m;
        stations.push(SurveyStation {
            station: run.stations[sequence].clone(),
            sequence,
            trajectory: *row,
            uncertainty: u,
            qc,
        });
    }
    Ok(RunSurvey {
        id: run.id.clone(),
        direction: run.direction,
        tie_on,
        tie_on_row: trajectory.tie_on,
        stations,
    })
}

fn nodes(run: &RunSurvey) -> Vec<Node> {
    run.stations
        .iter()
        .map(|s| Node {
            md_m: s.trajectory.md_m,
            inclination_deg: s.trajectory.inclination_deg,
            azimuth_deg: s.trajectory.azimuth_deg,
            azimuth_defined: s.trajectory.azimuth_defined,
            covariance_deg2: s.station.covariance_deg2,
        })
        .collect()
}

/// Compares every out-run station inside an in-run's depth range with the in-run
/// interpolated there; the checks go on the out-run's stations, the worst of each kind into
/// the returned hole-level list (named `<check>_max:<in-run>/<out-run>`).
fn compare_in_out(in_run: &RunSurvey, out_run: &mut RunSurvey, t: &QcThresholds) -> Vec<QcCheck> {
    let reference = nodes(in_run);
    let mut worst: Vec<QcCheck> = Vec::new();
    for s in &mut out_run.stations {
        let Some(interpolated) = at_depth(&reference, s.station.md_m) else { continue };
        let checks = qc::compare("in_out", &interpolated, &Survey::from(&s.station), t);
        for c in &checks {
            let name = format!("{}_max:{}/{}", c.name, in_run.id, out_run.id);
            // The worst verdict, and of equal verdicts the largest value.
            match worst.iter_mut().find(|w| w.name == name) {
                Some(w) if (w.result, w.value) >= (c.result, c.value) => {}
                Some(w) => *w = QcCheck { name, ..c.clone() },
                None => worst.push(QcCheck { name, ..c.clone() }),
            }
        }
        s.qc.extend(checks);
    }
    worst
}

/// Surveys a hole: each run's trajectory, uncertainty and QC, then the in/out comparisons.
pub fn survey_hole(hole: &Hole, runs: &[Run], t: &QcThresholds) -> Result<HoleSurvey, SurveyError> {
    if runs.is_empty() {
        return Err(SurveyError::Empty { hole: hole.id.clone(), what: "no runs".into() });
    }
    for (k, r) in runs.iter().enumerate() {
        if runs[..k].iter().any(|o| o.id == r.id) {
            return Err(SurveyError::DuplicateRun { hole: hole.id.clone(), run: r.id.clone() });
        }
    }
    let mut surveyed =
        runs.iter().map(|r| survey_run(hole, r, t)).collect::<Result<Vec<_>, _>>()?;
    let definitive = surveyed.iter().position(|r| r.direction == RunDirection::In).unwrap_or(0);
    let vertical_section_azimuth_deg = hole.vertical_section_azimuth_deg.unwrap_or_else(|| {
        let d = &surveyed[definitive];
        let last = d.stations.last().map_or(&d.tie_on_row, |s| &s.trajectory);
        if last.north_m.hypot(last.east_m) == 0.0 {
            0.0
        } else {
            super::angles::wrap_360(last.east_m.atan2(last.north_m).to_degrees())
        }
    });
    for r in &mut surveyed {
        let mut trajectory = super::trajectory::Trajectory {
            tie_on: r.tie_on_row,
            stations: r.stations.iter().map(|s| s.trajectory).collect(),
        };
        trajectory.set_reference(hole.grid_convergence_deg, vertical_section_azimuth_deg);
        r.tie_on_row = trajectory.tie_on;
        for (s, row) in r.stations.iter_mut().zip(trajectory.stations) {
            s.trajectory = row;
        }
    }
    let mut hole_qc = Vec::new();
    for i in 0..surveyed.len() {
        for o in 0..surveyed.len() {
            if surveyed[i].direction == RunDirection::In
                && surveyed[o].direction == RunDirection::Out
            {
                let in_run = surveyed[i].clone();
                hole_qc.extend(compare_in_out(&in_run, &mut surveyed[o], t));
            }
        }
    }
    Ok(HoleSurvey {
        hole: hole.clone(),
        runs: surveyed,
        definitive,
        vertical_section_azimuth_deg,
        qc: hole_qc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hole::qc::QcResult;

    fn station(md_m: f64, i: f64, a: f64) -> Station {
        Station {
            md_m,
            inclination_deg: i,
            azimuth_deg: Some(a),
            covariance_deg2: [[0.05f64.powi(2), 0.0], [0.0, 0.5f64.powi(2)]],
            ..Station::default()
        }
    }

    fn hole() -> Hole {
        Hole {
            id: "H1".into(),
            tie_on: None,
            grid_convergence_deg: None,
            vertical_section_azimuth_deg: None,
        }
    }

    /// An out-run that repeats the in-run's directions within noise passes; one whose
    /// inclination reads 0.5° high everywhere (10 combined sigmas) fails every comparison.
    #[test]
    fn in_run_against_out_run() {
        let down: Vec<_> =
            (0..=10).map(|k| station(30.0 * k as f64, 2.0 * k as f64, 100.0)).collect();
        let up: Vec<_> = (0..10)
            .rev()
            .map(|k| station(30.0 * k as f64 + 15.0, 2.0 * k as f64 + 1.0 + 0.01, 100.2))
            .collect();
        let runs = [
            Run {
                id: "in".into(),
                direction: RunDirection::In,
                stations: down.clone(),
                ..Run::default()
            },
            Run {
                id: "out".into(),
                direction: RunDirection::Out,
                stations: up.clone(),
                ..Run::default()
            },
        ];
        let t = QcThresholds::default();
        let h = survey_hole(&hole(), &runs, &t).unwrap();
        assert_eq!(h.definitive, 0);
        let compared = h.runs[1]
            .stations
            .iter()
            .filter(|s| s.qc.iter().any(|c| c.name == "in_out_inclination_sigma"))
            .count();
        assert_eq!(compared, 10);
        assert!(h.qc.iter().all(|c| c.result == QcResult::Pass), "{:?}", h.qc);
        // The out-run stations' depth sequence reads upwards as an out-run should.
        assert!(h.runs[1].stations.iter().flat_map(|s| &s.qc).all(|c| c.result == QcResult::Pass));
        let high: Vec<_> = up
            .iter()
            .map(|s| Station { inclination_deg: s.inclination_deg + 0.5, ..s.clone() })
            .collect();
        let runs = [runs[0].clone(), Run { stations: high, ..runs[1].clone() }];
        let h = survey_hole(&hole(), &runs, &t).unwrap();
        let worst = h.qc.iter().find(|c| c.name == "in_out_inclination_sigma_max:in/out").unwrap();
        assert_eq!(worst.result, QcResult::Fail);
        assert_eq!(
            h.qc.iter().find(|c| c.name == "in_out_inclination_deg_max:in/out").unwrap().result,
            QcResult::Warn
        );
    }

    /// A repeat station is compared with the first survey of its depth; the station list
    /// stays in depth order and the vertical section defaults to the closure direction.
    #[test]
    fn repeats_and_vertical_section() {
        let mut s =
            vec![station(0.0, 10.0, 45.0), station(30.0, 10.0, 45.0), station(60.0, 10.0, 45.0)];
        s.push(Station { repeat: true, inclination_deg: 10.4, ..station(30.0, 10.0, 45.0) });
        let runs = [Run { id: "1".into(), stations: s, ..Run::default() }];
        let h = survey_hole(&hole(), &runs, &QcThresholds::default()).unwrap();
        let r = &h.runs[0];
        assert_eq!(r.stations.iter().map(|s| s.sequence).collect::<Vec<_>>(), [0, 1, 3, 2]);
        let repeat = &r.stations[2];
        assert!(
            repeat
                .qc
                .iter()
                .any(|c| c.name == "repeat_inclination_sigma" && c.result == QcResult::Fail)
        );
        assert!((h.vertical_section_azimuth_deg - 45.0).abs() < 1e-9);
        let last = r.stations.last().unwrap().trajectory;
        assert!((last.vertical_section_m - last.closure_distance_m).abs() < 1e-9);
        assert!(matches!(
            survey_hole(&hole(), &[runs[0].clone(), runs[0].clone()], &QcThresholds::default()),
            Err(SurveyError::DuplicateRun { .. })
        ));
    }
}
