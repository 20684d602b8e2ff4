//! `northfinder solve`: solve logged captures offline, CSV in (file or stdin), one JSON line per
//! capture out.
//!
//! Exit status: 0 when every capture was solved (accepted or not: see each line's `accepted`),
//! 1 when at least one capture could not be solved (its line carries `error`), 2 on bad input or
//! bad options (a message on stderr names the line and the problem; lines already written stay).

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use super::output::{StdoutError, complain};
use crate::solver::csv::{
    Assembler, CaptureId, CsvError, Header, MAX_LINE_BYTES, ParsedCapture, is_skippable,
    missing_indexes, parse_header, parse_row,
};
use crate::solver::{
    Calibration, Method, MotorDirection, Noise, Prior, Site, SolveError, SolverConfig, Threshold,
    ZAxis, solve, validate,
};

/// Arguments of `northfinder solve`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct Args {
    /// Input CSV (`-` for standard input); header
    /// `capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2` (capture and board_angle_deg optional);
    /// the rows of one capture together, at most 1024 of them. Read as a stream in bounded
    /// memory, whatever its length.
    #[arg(long, value_name = "PATH|-")]
    pub(crate) input: String,
    /// Geodetic latitude of the site, degrees (−89..89).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG")]
    pub(crate) latitude_deg: f64,
    /// Local gravity, m/s² (default: WGS-84 normal gravity at the latitude).
    #[arg(long, allow_hyphen_values = true, value_name = "M_S2")]
    pub(crate) gravity_m_s2: Option<f64>,
    /// 1-sigma noise of one gyro dwell average, rad/s.
    #[arg(long, allow_hyphen_values = true, value_name = "RAD_S")]
    pub(crate) gyro_sigma_rad_s: f64,
    /// 1-sigma noise of one accelerometer dwell average (each axis), m/s².
    #[arg(long, allow_hyphen_values = true, value_name = "M_S2")]
    pub(crate) accel_sigma_m_s2: f64,
    /// Which way the tool (body z) axis points; the prior that picks the mirror candidate.
    #[arg(long, value_enum, default_value = "up", conflicts_with = "expected_azimuth_deg")]
    pub(crate) z_axis: ZAxisArg,
    /// Expected azimuth of the tool axis (well plan or previous survey), degrees clockwise from
    /// true North; replaces the z-axis prior (use it when the tool lies near horizontal).
    #[arg(long, allow_hyphen_values = true, value_name = "DEG")]
    pub(crate) expected_azimuth_deg: Option<f64>,
    /// Estimation method.
    #[arg(long, value_enum, default_value = "gauss-newton")]
    pub(crate) method: MethodArg,
    /// Re-measure threshold on S as a value (default: 99 % quantile of χ²(9) = 21.67).
    #[arg(long, allow_hyphen_values = true, value_name = "S", conflicts_with = "false_alarm")]
    pub(crate) s_threshold: Option<f64>,
    /// Re-measure threshold as a false-alarm probability against χ²(9), in (0, 1).
    #[arg(long, allow_hyphen_values = true, value_name = "P")]
    pub(crate) false_alarm: Option<f64>,
    /// Calibrated board angle of each index position, degrees, comma separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,90,180,270")]
    pub(crate) index_angles_deg: Vec<f64>,
    /// Turning direction of the indexing motor.
    #[arg(long, value_enum, default_value = "positive")]
    pub(crate) motor_direction: DirectionArg,
}

/// `--z-axis` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ZAxisArg {
    /// Tool axis points up.
    Up,
    /// Tool axis points down.
    Down,
}

/// `--method` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum MethodArg {
    /// Weighted Gauss-Newton with biases (default).
    GaussNewton,
    /// Classic level-assumption baseline.
    Classic,
}

/// `--motor-direction` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum DirectionArg {
    /// Index n is the board turned by +n·90°.
    Positive,
    /// Index n is the board turned by −n·90°.
    Negative,
}

/// Why the options do not describe a usable solver configuration.
#[derive(Debug, thiserror::Error)]
pub(crate) enum OptionsError {
    /// A value outside its range.
    #[error("{flag} {value} out of range {range}")]
    OutOfRange {
        /// The flag.
        flag: &'static str,
        /// Its value.
        value: f64,
        /// The range it must be in.
        range: &'static str,
    },
    /// A sigma that is not a finite positive number.
    #[error("{flag} {value} must be a finite number > 0")]
    NotPositive {
        /// The flag.
        flag: &'static str,
        /// Its value.
        value: f64,
    },
    /// Too few or too many index angles.
    #[error("--index-angles-deg needs 3..64 angles, got {0}")]
    IndexAngleCount(usize),
    /// An index angle that is not an angle.
    #[error("--index-angles-deg: {0} is not an angle in −720..720")]
    IndexAngle(f64),
    /// The solver refuses the configuration.
    #[error(transparent)]
    Solver(#[from] SolveError),
}

impl Args {
    /// The solver configuration these options describe, validated.
    pub(crate) fn config(&self) -> Result<SolverConfig, OptionsError> {
        let out_of_range =
            |flag, value, range| Err(OptionsError::OutOfRange { flag, value, range });
        if !(self.latitude_deg.is_finite() && self.latitude_deg.abs() <= 89.0) {
            return out_of_range("--latitude-deg", self.latitude_deg, "−89..89");
        }
        let latitude_rad = self.latitude_deg.to_radians();
        let mut site = Site::at_latitude(latitude_rad);
        if let Some(g) = self.gravity_m_s2 {
            if !(g.is_finite() && (9.7..=9.9).contains(&g)) {
                return out_of_range("--gravity-m-s2", g, "9.7..9.9");
            }
            site.gravity_m_s2 = g;
        }
        for (flag, value) in [
            ("--gyro-sigma-rad-s", self.gyro_sigma_rad_s),
            ("--accel-sigma-m-s2", self.accel_sigma_m_s2),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(OptionsError::NotPositive { flag, value });
            }
        }
        if self.index_angles_deg.len() < 3 || self.index_angles_deg.len() > 64 {
            return Err(OptionsError::IndexAngleCount(self.index_angles_deg.len()));
        }
        if let Some(a) = self.index_angles_deg.iter().find(|a| !(a.is_finite() && a.abs() <= 720.0))
        {
            return Err(OptionsError::IndexAngle(*a));
        }
        let prior = match self.expected_azimuth_deg {
            Some(a) if a.is_finite() && (-360.0..=720.0).contains(&a) => {
                Prior::Azimuth { azimuth_rad: a.to_radians() }
            }
            Some(a) => return out_of_range("--expected-azimuth-deg", a, "0..360"),
            None => Prior::ZAxis(match self.z_axis {
                ZAxisArg::Up => ZAxis::Up,
                ZAxisArg::Down => ZAxis::Down,
            }),
        };
        let threshold = match (self.s_threshold, self.false_alarm) {
            (Some(s), _) => Threshold::Value(s),
            (None, Some(p)) => Threshold::FalseAlarm(p),
            (None, None) => Threshold::default(),
        };
        let config = SolverConfig {
            site,
            noise: Noise {
                gyro_sigma_rad_s: self.gyro_sigma_rad_s,
                accel_sigma_m_s2: self.accel_sigma_m_s2,
            },
            calibration: Calibration {
                index_angles_rad: self.index_angles_deg.iter().map(|a| a.to_radians()).collect(),
                direction: match self.motor_direction {
                    DirectionArg::Positive => MotorDirection::Positive,
                    DirectionArg::Negative => MotorDirection::Negative,
                },
                ..Calibration::default()
            },
            prior,
            threshold,
            method: match self.method {
                MethodArg::GaussNewton => Method::GaussNewton,
                MethodArg::Classic => Method::Classic,
            },
        };
        validate(&config)?;
        // Resolve a false-alarm threshold once instead of per capture.
        let value = crate::solver::integrity::threshold_value(config.threshold)?;
        Ok(SolverConfig { threshold: Threshold::Value(value), ..config })
    }
}

/// Counts of one run of [`solve_stream`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    /// Captures read.
    pub(crate) captures: usize,
    /// Captures solved (a JSON solution line written).
    pub solved: usize,
    /// Of those, captures with S above the threshold (`accepted: false`).
    pub(crate) rejected: usize,
    /// Captures that could not be solved (an `error` line written).
    pub failed: usize,
}

/// Why a run of [`solve_stream`] stopped early.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// The input is malformed.
    #[error("{0}")]
    Csv(#[from] CsvError),
    /// Reading the input failed.
    #[error("{0}")]
    Input(io::Error),
    /// Writing the output (stdout) failed.
    #[error("cannot write to standard output: {0}")]
    Output(io::Error),
}

/// Reads one line of at most `max` bytes (without its `\n` / `\r\n`) into `buf`. Returns
/// `Ok(false)` at end of input, `Err(None)` if the line is longer than `max`.
pub(crate) fn read_capped_line(
    reader: &mut impl BufRead,
    buf: &mut Vec<u8>,
    max: usize,
) -> Result<bool, Option<io::Error>> {
    buf.clear();
    loop {
        let available = match reader.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(Some(e)),
        };
        if available.is_empty() {
            return Ok(!buf.is_empty());
        }
        let (chunk, done) = match available.iter().position(|&b| b == b'\n') {
            Some(i) => (&available[..i], Some(i + 1)),
            None => (available, None),
        };
        if buf.len() + chunk.len() > max {
            return Err(None);
        }
        buf.extend_from_slice(chunk);
        let consumed = done.unwrap_or(chunk.len());
        reader.consume(consumed);
        if done.is_some() {
            if buf.last() == Some(&b'\r') {
                buf.pop();
            }
            return Ok(true);
        }
    }
}

fn write_error_line(out: &mut impl Write, id: &CaptureId, message: &str) -> io::Result<()> {
    #[derive(serde::Serialize)]
    struct ErrorLine<'a> {
        capture: &'a CaptureId,
        error: &'a str,
    }
    serde_json::to_writer(&mut *out, &ErrorLine { capture: id, error: message })?;
    out.write_all(b"\n")
}

fn emit(
    parsed: &ParsedCapture,
    config: &SolverConfig,
    out: &mut impl Write,
    diagnostics: &mut impl Write,
    scratch: &mut Vec<u8>,
    summary: &mut Summary,
) -> io::Result<()> {
    summary.captures += 1;
    let missing = missing_indexes(&parsed.capture, config.calibration.index_angles_rad.len());
    let result = if missing.is_empty() {
        solve(&parsed.capture, config).map_err(|e| e.to_string())
    } else {
        Err(format!("missing index position(s) {missing:?}"))
    };
    match result {
        Ok(solution) => {
            summary.solved += 1;
            if !solution.accepted {
                summary.rejected += 1;
            }
            // {"capture":ID, + the solution's own fields: cheaper than serde's flatten.
            scratch.clear();
            serde_json::to_writer(&mut *scratch, &solution)?;
            out.write_all(b"{\"capture\":")?;
            serde_json::to_writer(&mut *out, &parsed.id)?;
            out.write_all(b",")?;
            out.write_all(&scratch[1..])?;
            out.write_all(b"\n")
        }
        Err(message) => {
            summary.failed += 1;
            // A full or closed stderr must not stop the solutions going to stdout.
            let _ = writeln!(
                diagnostics,
                "northfinder solve: capture {} (line {}): {message}",
                parsed.id, parsed.first_line
            );
            write_error_line(out, &parsed.id, &message)
        }
    }
}

/// The whole `solve` pipeline on a stream: parse, solve, write one JSON line per capture to
/// `out`, a message per failed capture to `diagnostics`. Stops at the first malformed line
/// (after writing every capture completed before it).
pub fn solve_stream(
    mut input: impl BufRead,
    out: &mut impl Write,
    diagnostics: &mut impl Write,
    config: &SolverConfig,
) -> Result<Summary, StreamError> {
    let mut summary = Summary::default();
    let mut line = Vec::with_capacity(256);
    let mut scratch = Vec::with_capacity(4096);
    let mut header: Option<Header> = None;
    let mut assembler = Assembler::default();
    let index_count = config.calibration.index_angles_rad.len();
    let mut line_no = 0usize;
    let result = loop {
        line_no += 1;
        match read_capped_line(&mut input, &mut line, MAX_LINE_BYTES) {
            Ok(true) => {}
            Ok(false) => break Ok(()),
            Err(None) => {
                break Err(CsvError::LineTooLong { line: line_no, max: MAX_LINE_BYTES }.into());
            }
            Err(Some(e)) => break Err(StreamError::Input(e)),
        }
        let Ok(text) = std::str::from_utf8(&line) else {
            break Err(CsvError::NotUtf8 { line: line_no }.into());
        };
        // A UTF-8 byte-order mark on the first line is not part of the header.
        let text = if line_no == 1 { text.trim_start_matches('\u{feff}') } else { text };
        if is_skippable(text) {
            continue;
        }
        let Some(h) = &header else {
            match parse_header(text, line_no) {
                Ok(h) => header = Some(h),
                Err(e) => break Err(e.into()),
            }
            continue;
        };
        let row = match parse_row(h, text, line_no, index_count) {
            Ok(r) => r,
            Err(e) => break Err(e.into()),
        };
        match assembler.push(row, line_no) {
            Ok(Some(done)) => emit(&done, config, out, diagnostics, &mut scratch, &mut summary)
                .map_err(StreamError::Output)?,
            Ok(None) => {}
            Err(e) => break Err(e.into()),
        }
    };
    // Captures completed before a malformed line are still written; the partial one is not.
    if result.is_ok() {
        if header.is_none() {
            out.flush().map_err(StreamError::Output)?;
            return Err(CsvError::Empty.into());
        }
        if let Some(last) = assembler.finish() {
            emit(&last, config, out, diagnostics, &mut scratch, &mut summary)
                .map_err(StreamError::Output)?;
        }
    }
    out.flush().map_err(StreamError::Output)?;
    result.map(|()| summary)
}

/// Runs `northfinder solve`.
pub(crate) fn run(args: Args) -> ExitCode {
    let config = match args.config() {
        Ok(c) => c,
        Err(message) => {
            complain!("northfinder solve: {message}");
            return ExitCode::from(2);
        }
    };
    let input: Box<dyn BufRead> = if args.input == "-" {
        Box::new(BufReader::with_capacity(1 << 16, io::stdin().lock()))
    } else {
        let path = PathBuf::from(&args.input);
        match File::open(&path) {
            Ok(f) => Box::new(BufReader::with_capacity(1 << 16, f)),
            Err(e) => {
                complain!("northfinder solve: cannot open {}: {e}", path.display());
                return ExitCode::from(2);
            }
        }
    };
    let stdout = io::stdout();
    let mut out = BufWriter::with_capacity(1 << 16, stdout.lock());
    let mut diagnostics = io::stderr().lock();
    match solve_stream(input, &mut out, &mut diagnostics, &config) {
        Ok(summary) => {
            let _ = writeln!(
                diagnostics,
                "northfinder solve: {} capture(s): {} solved ({} above the S threshold {:.2}), {} failed",
                summary.captures,
                summary.solved,
                summary.rejected,
                crate::solver::integrity::threshold_value(config.threshold).unwrap_or(f64::NAN),
                summary.failed
            );
            if summary.failed > 0 { ExitCode::FAILURE } else { ExitCode::SUCCESS }
        }
        Err(StreamError::Output(e)) => StdoutError(e).exit("solve"),
        Err(e) => {
            let _ = writeln!(diagnostics, "northfinder solve: {}: {e}", args.input);
            ExitCode::from(2)
        }
    }
}
