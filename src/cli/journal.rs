//! `northfinder journal`: the survey journal as tables — `list` (the default) shows one line
//! per attempt, filtered by time, status, label, hole and count; `show ID` prints one survey's
//! attempts in full. `--json` prints the matching records as stored (JSON lines).
//!
//! Records are read with the typed journal reader ([`crate::journal::read_journal`]), which
//! ignores the keys a newer version added, so such a record still lists; every column is a
//! field of [`Record`]. `--hole` matches the record's `hole_id` (the stations of a run, `ctl
//! run start`); the journal's run lines are not attempts and are not listed.
//!
//! Exit status: 0 shown (also when nothing matches: "no records match" on stderr); 1 `show`
//! found no such survey; 2 bad arguments or an unreadable journal.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;
use serde_json::Value;
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

use super::output::{self, complain};

use crate::journal::{Record, Status};

/// Arguments of `northfinder journal`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// The journal file (journal.path of the daemon's config).
    #[arg(long, value_name = "PATH", default_value = "/var/lib/northfinder/journal.jsonl")]
    pub(crate) journal: PathBuf,
    /// Only records at or after this time (RFC 3339, e.g. 2026-12-16T08:00:00Z).
    #[arg(long, value_name = "RFC3339", global = true, value_parser = parse_time)]
    pub(crate) since: Option<OffsetDateTime>,
    /// Only records before this time (RFC 3339).
    #[arg(long, value_name = "RFC3339", global = true, value_parser = parse_time)]
    pub(crate) until: Option<OffsetDateTime>,
    /// Only attempts that ended so: accepted, rejected, aborted or failed.
    #[arg(long, value_name = "STATUS", global = true, value_parser = parse_status)]
    pub(crate) status: Option<Status>,
    /// Only records whose label contains this text (case-insensitive).
    #[arg(long, value_name = "TEXT", global = true)]
    pub(crate) label: Option<String>,
    /// Only records of this hole (their `hole_id`).
    #[arg(long, value_name = "ID", global = true)]
    pub(crate) hole: Option<String>,
    /// Only the newest N matching records.
    #[arg(long, value_name = "N", global = true)]
    pub(crate) last: Option<usize>,
    /// The matching records as stored, one JSON object per line.
    #[arg(long, global = true)]
    pub(crate) json: bool,
    /// What to show (default: list).
    #[command(subcommand)]
    pub(crate) view: Option<View>,
}

/// What `journal` shows.
#[derive(Debug, Clone, PartialEq, Subcommand)]
pub(crate) enum View {
    /// One line per attempt: time, survey, attempt, status, label, hole, run, depth, the hole's
    /// inclination, azimuth and dip, the azimuth's 1-sigma, S against the threshold.
    List,
    /// Every attempt of one survey in full: positions, solution, quality flags, files.
    Show {
        /// The survey id (as listed).
        survey_id: String,
    },
}

fn parse_time(text: &str) -> Result<OffsetDateTime, String> {
    OffsetDateTime::parse(text, &Rfc3339)
        .map_err(|e| format!("`{text}` is not an RFC 3339 time like 2026-12-16T08:00:00Z: {e}"))
}

fn parse_status(text: &str) -> Result<Status, String> {
    serde_json::from_value(Value::from(text))
        .map_err(|_| format!("`{text}` is not one of accepted, rejected, aborted, failed"))
}

/// The filters of the command line.
#[derive(Debug, Default)]
struct Filter {
    since: Option<OffsetDateTime>,
    until: Option<OffsetDateTime>,
    status: Option<Status>,
    label: Option<String>,
    hole: Option<String>,
}

impl Filter {
    fn matches(&self, record: &Record) -> bool {
        let time = OffsetDateTime::parse(&record.time_utc, &Rfc3339).ok();
        let in_time = match (self.since, self.until, time) {
            (None, None, _) => true,
            (_, _, None) => false,
            (since, until, Some(t)) => since.is_none_or(|s| t >= s) && until.is_none_or(|u| t < u),
        };
        let status_ok = self.status.is_none_or(|wanted| record.status == wanted);
        let label_ok = self.label.as_ref().is_none_or(|wanted| {
            record.label.as_ref().is_some_and(|l| l.to_lowercase().contains(&wanted.to_lowercase()))
        });
        let hole_ok = self.hole.as_ref().is_none_or(|wanted| hole_id(record) == Some(wanted));
        in_time && status_ok && label_ok && hole_ok
    }
}

/// The hole of a station taken inside a run.
fn hole_id(record: &Record) -> Option<&str> {
    record.station.as_ref().map(|s| s.hole_id.as_str())
}

/// Runs `northfinder journal`.
pub(crate) fn run(args: Args) -> ExitCode {
    let read = match crate::journal::read_journal(&args.journal) {
        Ok(read) => read,
        Err(err) => {
            complain!("northfinder journal: {err}");
            return ExitCode::from(2);
        }
    };
    for (line, reason) in &read.skipped {
        complain!("northfinder journal: {} line {line} skipped: {reason}", args.journal.display());
    }
    let filter = Filter {
        since: args.since,
        until: args.until,
        status: args.status,
        label: args.label.clone(),
        hole: args.hole.clone(),
    };
    let mut selected: Vec<&Record> = read.records.iter().filter(|r| filter.matches(r)).collect();
    if let Some(View::Show { survey_id }) = &args.view {
        selected.retain(|r| r.survey_id == *survey_id);
        if selected.is_empty() {
            complain!(
                "northfinder journal: no survey {survey_id} in {} (with these filters); \
                 `northfinder journal --journal {} list` shows the ids",
                args.journal.display(),
                args.journal.display()
            );
            return ExitCode::FAILURE;
        }
    }
    if let Some(n) = args.last {
        let skip = selected.len().saturating_sub(n);
        selected.drain(..skip);
    }
    let out = if args.json {
        // Through a JSON value, whose object sorts its keys: the form `--json` has always had.
        selected
            .iter()
            .filter_map(|r| serde_json::to_value(r).ok())
            .map(|r| format!("{r}\n"))
            .collect()
    } else if matches!(args.view, Some(View::Show { .. })) {
        selected.iter().map(|r| show(r)).collect::<Vec<_>>().join("\n")
    } else if selected.is_empty() {
        complain!("northfinder journal: no records match");
        String::new()
    } else {
        table(&selected)
    };
    let written = std::io::Write::write_all(&mut std::io::stdout(), out.as_bytes())
        .map_err(output::StdoutError)
        .and_then(|()| output::flush());
    match written {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => error.exit("journal"),
    }
}

/// Column headers of `list`: the hole's angles (`docs/CONVENTIONS.md`), not the tool's.
const HEADERS: [&str; 13] = [
    "time (UTC)",
    "survey",
    "att",
    "status",
    "label",
    "hole",
    "run",
    "depth m",
    "hole incl °",
    "hole azim °",
    "dip °",
    "σ azim °",
    "S / thr",
];

fn cells(record: &Record) -> [String; 13] {
    let fixed = |value: Option<f64>, digits: usize| {
        value.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
    };
    let solution = record.solution.as_ref();
    let hole = record.hole_angles.as_ref();
    let angle = |angle: fn(&crate::journal::HoleAngleFields) -> f64| fixed(hole.map(angle), 3);
    let s = solution.map_or_else(|| "-".into(), |s| format!("{:.2} / {:.2}", s.s, s.s_threshold));
    let station = record.station.as_ref();
    [
        record.time_utc.chars().take(19).collect(),
        record.survey_id.clone(),
        record.attempt.to_string(),
        record.status.to_string(),
        record.label.clone().unwrap_or_else(|| "-".into()),
        station.map_or_else(|| "-".into(), |s| s.hole_id.clone()),
        station.map_or_else(|| "-".into(), |s| s.run_id.clone() + if s.repeat { " r" } else { "" }),
        fixed(record.depth_m, 2),
        angle(|h| h.hole_inclination_deg),
        angle(|h| h.hole_azimuth_deg),
        angle(|h| h.dip_deg),
        angle(|h| h.sigma_hole_azimuth_deg),
        s,
    ]
}

/// The `list` table: columns as wide as their widest cell, numbers right-aligned.
fn table(records: &[&Record]) -> String {
    let rows: Vec<[String; 13]> = records.iter().map(|r| cells(r)).collect();
    let mut widths = HEADERS.map(|h| h.chars().count());
    for row in &rows {
        for (width, cell) in widths.iter_mut().zip(row) {
            *width = (*width).max(cell.chars().count());
        }
    }
    let numeric = |column: usize| column == 2 || column >= 7;
    let line = |row: &[String]| {
        let mut out = String::new();
        for (column, cell) in row.iter().enumerate() {
            let pad = widths[column].saturating_sub(cell.chars().count());
            if column > 0 {
                out.push_str("  ");
            }
            if numeric(column) {
                out.push_str(&" ".repeat(pad));
                out.push_str(cell);
            } else {
                out.push_str(cell);
                out.push_str(&" ".repeat(pad));
            }
        }
        out.trim_end().to_owned() + "\n"
    };
    let mut out = line(&HEADERS.map(str::to_owned));
    for row in &rows {
        out.push_str(&line(row));
    }
    if records.iter().any(|r| r.solution.is_some() && r.hole_angles.is_none()) {
        out.push_str(
            "(- for hole angles: records written before they were journaled; `journal show` \
             gives their tool angles)\n",
        );
    }
    out
}

/// One attempt in full.
fn show(record: &Record) -> String {
    let mut out = String::new();
    out.push_str(&format!(
        "survey {} attempt {} of {}: {}  ({})\n",
        record.survey_id,
        record.attempt,
        record.max_attempts,
        record.status.to_string().to_uppercase(),
        record.time_utc
    ));
    if let Some(error) = &record.error {
        out.push_str(&format!("  why: {error}\n"));
    }
    let place = super::station::Place::of(record).describe();
    if !place.is_empty() {
        out.push_str(&format!("  station: {place}\n"));
    }
    if let Some(label) = &record.label {
        out.push_str(&format!("  label: {label}\n"));
    }
    if let Some(hole) = super::station::hole_of(record) {
        out.push_str(&super::station::hole_table(&hole, "  "));
    }
    out.push_str(&format!(
        "  device: {} on {}\n",
        record.device.as_ref().map_or_else(
            || "never identified".to_owned(),
            |d| format!("{} serial {} firmware {}", d.model, d.serial, d.firmware)
        ),
        record.device_path
    ));
    out.push_str(
        "  position  index  board °  samples  gyro rad/s    accel x m/s²  accel y m/s²  retries\n",
    );
    for (n, p) in record.positions.iter().enumerate() {
        out.push_str(&format!(
            "  {:>8}  {:>5}  {:>7.2}  {:>7}  {:>12.4e}  {:>12.5}  {:>12.5}  {:>7}\n",
            n + 1,
            p.index,
            p.board_angle_deg,
            p.samples,
            p.gyro_mean_rad_s,
            p.accel_x_mean_m_s2,
            p.accel_y_mean_m_s2,
            p.dwell_retries,
        ));
    }
    if let Some(solution) = &record.solution {
        let (angles, sigma) = (&solution.angles, &solution.sigma);
        out.push_str(
            "  tool axis (the sonde's +z, not the hole)\n  tool angle     value    1-sigma\n",
        );
        for (name, value, sigma) in [
            ("inclination", angles.inclination_deg, sigma.tilt_deg),
            ("azimuth", angles.azimuth_deg, sigma.azimuth_deg),
            ("toolface", angles.toolface_deg, sigma.toolface_deg),
            ("heading", angles.heading_deg, sigma.heading_deg),
        ] {
            out.push_str(&format!("  {name:<12}{value:>9.3}°{sigma:>9.3}°\n"));
        }
        out.push_str(&format!(
            "  S = {:.2} against the threshold {:.2}: {}\n",
            solution.s,
            solution.s_threshold,
            if solution.accepted { "within" } else { "exceeds" }
        ));
    }
    if !record.qc.is_empty() {
        let flags: Vec<String> = record.qc.iter().map(ToString::to_string).collect();
        out.push_str(&format!("  quality flags: {}\n", flags.join(", ")));
    }
    for (name, path) in
        [("raw samples", &record.raw_samples_path), ("raw capture", &record.raw_capture_path)]
    {
        if let Some(path) = path {
            out.push_str(&format!("  {name}: {path}\n"));
        }
    }
    out.push_str(&format!("  config digest: {}\n", record.config_digest));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::hole::RunDirection;
    use crate::journal::StationRun;

    /// An attempt at `time` with an azimuth of 123.4567° and S = 3.00 against 21.67 (the
    /// solution of the 0.1.0 fixture's first record, so a real one, with those values set).
    fn record(time: &str, status: Status, label: Option<&str>, hole: Option<&str>) -> Record {
        let fixture = include_str!("../../tests/fixtures/journal-v1.jsonl");
        let first: Record = serde_json::from_str(fixture.lines().next().unwrap()).unwrap();
        let mut solution = first.solution.unwrap();
        solution.angles.azimuth_deg = 123.4567;
        (solution.s, solution.s_threshold) = (3.0, 21.67);
        let mut r = Record::for_test("20261216T080000Z-0001", status);
        r.time_utc = time.into();
        r.config_digest = "ab".into();
        r.hole_angles =
            Some(crate::journal::HoleAngleFields::of(&solution, crate::hole::ToolAxis::UpHole, ""));
        r.solution = Some(solution);
        r.label = label.map(Into::into);
        r.station = hole.map(|hole| StationRun {
            hole_id: hole.into(),
            run_id: "1".into(),
            direction: RunDirection::In,
            repeat: false,
            stillness_limit: None,
        });
        r
    }

    #[test]
    fn filters_select_by_time_status_label_and_hole() {
        let early =
            record("2026-12-16T08:00:00.000Z", Status::Accepted, Some("Stand 12"), Some("H-7"));
        let late = record("2026-12-16T09:30:00.000Z", Status::Rejected, None, None);
        let at = |t: &str| OffsetDateTime::parse(t, &Rfc3339).unwrap();
        let filter = Filter { since: Some(at("2026-12-16T09:00:00Z")), ..Default::default() };
        assert!(!filter.matches(&early) && filter.matches(&late));
        let filter = Filter { until: Some(at("2026-12-16T09:00:00Z")), ..Default::default() };
        assert!(filter.matches(&early) && !filter.matches(&late));
        let filter = Filter { status: Some(Status::Rejected), ..Default::default() };
        assert!(!filter.matches(&early) && filter.matches(&late));
        let filter = Filter { label: Some("stand".into()), ..Default::default() };
        assert!(filter.matches(&early) && !filter.matches(&late));
        let filter = Filter { hole: Some("H-7".into()), ..Default::default() };
        assert!(filter.matches(&early) && !filter.matches(&late));
        assert!(Filter::default().matches(&late));
    }

    #[test]
    fn the_table_aligns_columns_and_marks_missing_values() {
        let a = record("2026-12-16T08:00:00.000Z", Status::Accepted, Some("stand 12"), None);
        let b = record("2026-12-16T09:30:00.000Z", Status::Aborted, None, None);
        let text = table(&[&a, &b]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("time (UTC)") && lines[0].contains("S / thr"));
        // The hole's azimuth (up-hole: the tool's 123.457° + 180°), not the tool's.
        assert!(lines[1].contains("2026-12-16T08:00:00") && lines[1].contains("303.457"));
        assert!(!text.contains("123.457"), "{text}");
        assert!(lines[0].contains("hole azim °") && lines[0].contains("dip °"), "{text}");
        assert!(lines[1].contains("3.00 / 21.67"));
        // Same column, same place: the azimuth ends at the same character in every row.
        let end = |line: &str| line.find("303.457").map(|i| i + 7);
        assert_eq!(end(lines[1]), end(lines[2]));
        assert!(parse_status("accepted").is_ok() && parse_status("fine").is_err());
        assert!(parse_time("yesterday").is_err());
    }

    #[test]
    fn show_leads_with_the_station_and_the_hole_angles_of_either_mounting() {
        let mut r = record("2026-12-16T08:00:00.000Z", Status::Accepted, None, Some("H-7"));
        r.depth_m = Some(30.0);
        let tool = r.solution.as_ref().unwrap().angles;
        for (axis, inclination, azimuth) in [
            (crate::hole::ToolAxis::UpHole, tool.inclination_deg, tool.azimuth_deg + 180.0),
            (crate::hole::ToolAxis::DownHole, 180.0 - tool.inclination_deg, tool.azimuth_deg),
        ] {
            r.hole_angles =
                Some(crate::journal::HoleAngleFields::of(r.solution.as_ref().unwrap(), axis, ""));
            let text = show(&r);
            let at = |needle: &str| text.find(needle).unwrap_or_else(|| panic!("{needle}: {text}"));
            assert!(
                at("station: hole H-7, run 1, depth 30 m") < at(&format!("hole ({axis} mounting)"))
            );
            let line = |name: &str| {
                text.lines().find(|l| l.trim_start().starts_with(name)).unwrap().to_owned()
            };
            assert!(line("inclination").contains(&format!("{inclination:.3}°")), "{text}");
            assert!(
                line("azimuth").contains(&format!("{:.3}°", azimuth.rem_euclid(360.0))),
                "{text}"
            );
            assert!(line("dip").contains(&format!("{:.3}°", inclination - 90.0)), "{text}");
            // The tool's angles come after, under their own heading.
            assert!(at(&format!("hole ({axis} mounting)")) < at("tool axis (the sonde's +z"));
        }
    }
}
