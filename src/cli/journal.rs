//! `northfinder journal`: the survey journal as tables — `list` (the default) shows one line
//! per attempt, filtered by time, status, label, hole and count; `show ID` prints one survey's
//! attempts in full. `--json` prints the matching records as stored (JSON lines).
//!
//! Records are read with the typed journal reader ([`crate::journal::read_journal`]); the
//! filters and the status read the typed record, the other columns its JSON form. `--hole` matches the record's `hole_id` key (the stations of a run,
//! `ctl run start`); the journal's run lines are not attempts and are not listed.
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
    /// One line per attempt: time, survey, attempt, status, label, depth, the tool axis's
    /// inclination, azimuth and toolface, the azimuth's 1-sigma, S against the threshold.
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
        let hole_ok = self.hole.as_ref().is_none_or(|wanted| {
            record.station.as_ref().map(|station| &station.hole_id) == Some(wanted)
        });
        in_time && status_ok && label_ok && hole_ok
    }
}

fn text(record: &Value, key: &str) -> Option<String> {
    match record.get(key)? {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        _ => None,
    }
}

fn number(record: &Value, key: &str) -> Option<f64> {
    record.get(key).and_then(Value::as_f64)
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
    // Each record typed (for the filters and its status) and as its JSON (for the columns).
    let records: Vec<(&Record, Value)> = read
        .records
        .iter()
        .filter_map(|record| Some((record, serde_json::to_value(record).ok()?)))
        .collect();
    let filter = Filter {
        since: args.since,
        until: args.until,
        status: args.status,
        label: args.label.clone(),
        hole: args.hole.clone(),
    };
    let mut selected: Vec<&(&Record, Value)> =
        records.iter().filter(|(record, _)| filter.matches(record)).collect();
    if let Some(View::Show { survey_id }) = &args.view {
        selected.retain(|(record, _)| record.survey_id == *survey_id);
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
        selected.iter().map(|(_, json)| format!("{json}\n")).collect()
    } else if matches!(args.view, Some(View::Show { .. })) {
        selected
            .iter()
            .map(|(record, json)| show(record.status, json))
            .collect::<Vec<_>>()
            .join("\n")
    } else if selected.is_empty() {
        complain!("northfinder journal: no records match");
        String::new()
    } else {
        table(&selected.iter().map(|(record, json)| (record.status, json)).collect::<Vec<_>>())
    };
    let written = std::io::Write::write_all(&mut std::io::stdout(), out.as_bytes())
        .map_err(output::StdoutError)
        .and_then(|()| output::flush());
    match written {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => error.exit("journal"),
    }
}

/// Column headers of `list`.
const HEADERS: [&str; 11] = [
    "time (UTC)",
    "survey",
    "att",
    "status",
    "label",
    "depth m",
    "incl °",
    "azim °",
    "tface °",
    "σ azim °",
    "S / thr",
];

fn cells(status: Status, record: &Value) -> [String; 11] {
    let fixed = |key: &str, digits: usize| {
        number(record, key).map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
    };
    let s = match (number(record, "s"), number(record, "s_threshold")) {
        (Some(s), Some(t)) => format!("{s:.2} / {t:.2}"),
        _ => "-".into(),
    };
    [
        text(record, "time_utc").unwrap_or_default().chars().take(19).collect(),
        text(record, "survey_id").unwrap_or_default(),
        text(record, "attempt").unwrap_or_default(),
        status.to_string(),
        text(record, "label").unwrap_or_else(|| "-".into()),
        fixed("depth_m", 1),
        fixed("inclination_deg", 3),
        fixed("azimuth_deg", 3),
        fixed("toolface_deg", 3),
        fixed("sigma_azimuth_deg", 3),
        s,
    ]
}

/// The `list` table: columns as wide as their widest cell, numbers right-aligned.
fn table(records: &[(Status, &Value)]) -> String {
    let rows: Vec<[String; 11]> = records.iter().map(|&(status, r)| cells(status, r)).collect();
    let mut widths = HEADERS.map(|h| h.chars().count());
    for row in &rows {
        for (width, cell) in widths.iter_mut().zip(row) {
            *width = (*width).max(cell.chars().count());
        }
    }
    let numeric = |column: usize| column == 2 || column >= 5;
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
    out
}

/// One attempt in full.
fn show(status: Status, record: &Value) -> String {
    let mut out = String::new();
    let get = |key: &str| text(record, key).unwrap_or_else(|| "-".into());
    out.push_str(&format!(
        "survey {} attempt {} of {}: {}  ({})\n",
        get("survey_id"),
        get("attempt"),
        get("max_attempts"),
        status.to_string().to_uppercase(),
        get("time_utc")
    ));
    if let Some(error) = text(record, "error") {
        out.push_str(&format!("  why: {error}\n"));
    }
    for (name, key) in [("label", "label"), ("hole", "hole_id")] {
        if let Some(value) = text(record, key) {
            out.push_str(&format!("  {name}: {value}\n"));
        }
    }
    if let Some(depth) = number(record, "depth_m") {
        out.push_str(&format!("  depth: {depth} m\n"));
    }
    let device = record.get("device").filter(|d| !d.is_null());
    out.push_str(&format!(
        "  device: {} on {}\n",
        device.map_or_else(
            || "never identified".to_owned(),
            |d| format!(
                "{} serial {} firmware {}",
                text(d, "model").unwrap_or_default(),
                text(d, "serial").unwrap_or_default(),
                text(d, "firmware").unwrap_or_default()
            )
        ),
        get("device_path")
    ));
    if let Some(positions) = record.get("positions").and_then(Value::as_array) {
        out.push_str("  position  index  board °  samples  gyro rad/s    accel x m/s²  accel y m/s²  retries\n");
        for (n, p) in positions.iter().enumerate() {
            let f = |key: &str| number(p, key).unwrap_or(f64::NAN);
            out.push_str(&format!(
                "  {:>8}  {:>5}  {:>7.2}  {:>7}  {:>12.4e}  {:>12.5}  {:>12.5}  {:>7}\n",
                n + 1,
                text(p, "index").unwrap_or_default(),
                f("board_angle_deg"),
                text(p, "samples").unwrap_or_default(),
                f("gyro_mean_rad_s"),
                f("accel_x_mean_m_s2"),
                f("accel_y_mean_m_s2"),
                text(p, "dwell_retries").unwrap_or_default(),
            ));
        }
    }
    if number(record, "azimuth_deg").is_some() {
        out.push_str("  tool axis      value    1-sigma\n");
        for (name, key, sigma) in [
            ("inclination", "inclination_deg", "sigma_tilt_deg"),
            ("azimuth", "azimuth_deg", "sigma_azimuth_deg"),
            ("toolface", "toolface_deg", "sigma_toolface_deg"),
            ("heading", "heading_deg", "sigma_heading_deg"),
        ] {
            out.push_str(&format!(
                "  {name:<12}{:>9.3}°{:>9.3}°\n",
                number(record, key).unwrap_or(f64::NAN),
                number(record, sigma).unwrap_or(f64::NAN)
            ));
        }
        out.push_str(&format!(
            "  S = {:.2} against the threshold {:.2}: {}\n",
            number(record, "s").unwrap_or(f64::NAN),
            number(record, "s_threshold").unwrap_or(f64::NAN),
            if record.get("accepted").and_then(Value::as_bool) == Some(true) {
                "within"
            } else {
                "exceeds"
            }
        ));
    }
    if let Some(qc) = record.get("qc").and_then(Value::as_array).filter(|q| !q.is_empty()) {
        let flags: Vec<String> = qc.iter().filter_map(|f| f.as_str().map(str::to_owned)).collect();
        out.push_str(&format!("  quality flags: {}\n", flags.join(", ")));
    }
    for (name, key) in [("raw samples", "raw_samples_path"), ("raw capture", "raw_capture_path")] {
        if let Some(path) = text(record, key) {
            out.push_str(&format!("  {name}: {path}\n"));
        }
    }
    out.push_str(&format!("  config digest: {}\n", get("config_digest")));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record typed (what the filters read) and as the JSON the columns read (with the
    /// solution's azimuth and S, which the typed record has no solution for).
    fn record(
        time: &str,
        status: &str,
        label: Option<&str>,
        hole: Option<&str>,
    ) -> (Record, Value) {
        let status: Status = serde_json::from_value(status.into()).unwrap();
        let mut typed = Record::for_test("20261216T080000Z-0001", status);
        typed.time_utc = time.into();
        typed.label = label.map(str::to_owned);
        typed.station = hole.map(|hole_id| crate::journal::StationRun {
            hole_id: hole_id.into(),
            run_id: "1".into(),
            direction: crate::hole::RunDirection::In,
            repeat: false,
            stillness_limit: None,
        });
        let mut r = serde_json::to_value(&typed).unwrap();
        for (key, value) in [("azimuth_deg", 123.4567), ("s", 3.0), ("s_threshold", 21.67)] {
            r[key] = value.into();
        }
        (typed, r)
    }

    #[test]
    fn filters_select_by_time_status_label_and_hole() {
        let (early, _) =
            record("2026-12-16T08:00:00.000Z", "accepted", Some("Stand 12"), Some("H-7"));
        let (late, _) = record("2026-12-16T09:30:00.000Z", "rejected", None, None);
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
        let (a, a_json) = record("2026-12-16T08:00:00.000Z", "accepted", Some("stand 12"), None);
        let (b, b_json) = record("2026-12-16T09:30:00.000Z", "aborted", None, None);
        let text = table(&[(a.status, &a_json), (b.status, &b_json)]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("time (UTC)") && lines[0].contains("S / thr"));
        assert!(lines[1].contains("2026-12-16T08:00:00") && lines[1].contains("123.457"));
        assert!(lines[1].contains("3.00 / 21.67"));
        // Same column, same place: the azimuth ends at the same character in every row.
        let end = |line: &str| line.find("123.457").map(|i| i + 7);
        assert_eq!(end(lines[1]), end(lines[2]));
        assert!(parse_status("accepted").is_ok() && parse_status("fine").is_err());
        assert!(parse_time("yesterday").is_err());
    }
}
