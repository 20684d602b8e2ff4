//! Raw recording: every sample of a survey attempt to CSV, and its dwell averages in the
//! `northfinder solve --input` format, so a capture can be re-solved offline.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::protocol::Sample;
use crate::sequencer::Phase;
use crate::solver::Capture;

/// Header of the raw sample file.
pub(crate) const SAMPLES_HEADER: &str =
    "seq,device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2,temperature_c,phase,slot,index";

/// Header of the capture file (`northfinder solve --input`).
pub(crate) const CAPTURE_HEADER: &str = "capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2";

/// Why a raw file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("raw recording {path}: {source}")]
pub(crate) struct RawError {
    /// The file.
    pub(crate) path: PathBuf,
    /// The cause.
    pub(crate) source: io::Error,
}

/// The raw sample file of one attempt, open for appending samples.
#[derive(Debug)]
pub(crate) struct RawRecorder {
    path: PathBuf,
    out: BufWriter<File>,
    samples: u64,
}

impl RawRecorder {
    /// Creates `path` (or, if a file is already there, a new name beside it: see
    /// [`create_new`]) and its directory, and writes the header.
    pub(crate) fn create(path: &Path) -> Result<Self, RawError> {
        let (file, path) = create_new(path)?;
        let err = |source| RawError { path: path.clone(), source };
        let mut out = BufWriter::with_capacity(64 * 1024, file);
        writeln!(out, "{SAMPLES_HEADER}").map_err(err)?;
        Ok(Self { path, out, samples: 0 })
    }

    /// The file being written (the asked-for path, or `<name>~N` beside it on a clash).
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one sample with the phase the sequencer put it in (after handling it, so a
    /// row marked `dwelling` is one the dwell averaged, rejected dwells included).
    pub(crate) fn record(&mut self, sample: &Sample, phase: Phase) -> Result<(), RawError> {
        let (name, slot, index) = match phase {
            Phase::Idle => ("idle", String::new(), String::new()),
            Phase::Moving { slot, index } => ("moving", slot.to_string(), index.to_string()),
            Phase::Settling { slot, index } => ("settling", slot.to_string(), index.to_string()),
            Phase::Dwelling { slot, index } => ("dwelling", slot.to_string(), index.to_string()),
        };
        self.samples += 1;
        writeln!(
            self.out,
            "{},{},{:e},{:e},{:e},{},{name},{slot},{index}",
            sample.seq,
            sample.device_time_us,
            sample.gyro_rad_s,
            sample.accel_x_m_s2,
            sample.accel_y_m_s2,
            sample.temperature_c
        )
        .map_err(|source| RawError { path: self.path.clone(), source })
    }

    /// Samples recorded.
    pub(crate) fn samples(&self) -> u64 {
        self.samples
    }

    /// Flushes the buffer and syncs the file's data (a long recording calls this periodically,
    /// so a crash loses only what came after).
    pub(crate) fn sync(&mut self) -> Result<(), RawError> {
        let err = |source| RawError { path: self.path.clone(), source };
        self.out.flush().map_err(err)?;
        self.out.get_ref().sync_data().map_err(err)
    }

    /// Flushes and syncs the file.
    pub(crate) fn finish(mut self) -> Result<PathBuf, RawError> {
        let err = |source| RawError { path: self.path.clone(), source };
        self.out.flush().map_err(err)?;
        self.out.get_ref().sync_all().map_err(err)?;
        Ok(self.path)
    }
}

/// Creates a new raw file at `path` (mode 0640, as the journal), making its directory (0750, as
/// the journal's, for every directory it makes; one that exists keeps its mode); if a file
/// is already there it is left alone and `<name>~N.<ext>` (first free N) is created instead, so
/// a raw file is never overwritten. Returns the file and the path it got.
pub(crate) fn create_new(path: &Path) -> Result<(File, PathBuf), RawError> {
    use std::os::unix::fs::OpenOptionsExt;
    let err = |source| RawError { path: path.to_owned(), source };
    if let Some(dir) = path.parent().filter(|dir| !dir.as_os_str().is_empty()) {
        // The journal's directory mode, whatever the umask: a raw directory made world
        // writable (umask 000 with create_dir_all's 0777) would let anyone plant files in it.
        use std::os::unix::fs::DirBuilderExt;
        fs::DirBuilder::new()
            .recursive(true)
            .mode(crate::journal::JOURNAL_DIR_MODE)
            .create(dir)
            .map_err(err)?;
    }
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (stem, extension) = match name.find('.') {
        Some(dot) => name.split_at(dot),
        None => (name.as_str(), ""),
    };
    for n in 0u32..1000 {
        let candidate = if n == 0 {
            path.to_owned()
        } else {
            path.with_file_name(format!("{stem}~{n}{extension}"))
        };
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(crate::journal::JOURNAL_FILE_MODE)
            .open(&candidate)
        {
            Ok(file) => return Ok((file, candidate)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(RawError { path: candidate, source: e }),
        }
    }
    Err(err(io::Error::new(io::ErrorKind::AlreadyExists, "1000 files of this name already exist")))
}

/// Writes `capture` as capture number `capture_number` to `path` in the `northfinder solve
/// --input` format (full precision, so re-solving reproduces the journaled solution), with the
/// measured board angles in a `board_angle_deg` column when `with_board_angles` (as the daemon
/// solved it when it used them).
pub(crate) fn write_capture(
    path: &Path,
    capture_number: u32,
    capture: &Capture,
    with_board_angles: bool,
) -> Result<PathBuf, RawError> {
    let angles = with_board_angles && capture.positions.iter().all(|p| p.board_angle_rad.is_some());
    let mut text = CAPTURE_HEADER.to_owned();
    text.push_str(if angles { ",board_angle_deg\n" } else { "\n" });
    for p in &capture.positions {
        // `{:?}` prints the shortest representation that round-trips exactly.
        text.push_str(&format!(
            "{capture_number},{},{:?},{:?},{:?}",
            p.index, p.gyro_rad_s, p.accel_x_m_s2, p.accel_y_m_s2
        ));
        match p.board_angle_rad {
            Some(angle) if angles => text.push_str(&format!(",{:?}\n", angle.to_degrees())),
            _ => text.push('\n'),
        }
    }
    let (mut file, path) = create_new(path)?;
    let err = |source| RawError { path: path.clone(), source };
    file.write_all(text.as_bytes()).map_err(err)?;
    file.sync_all().map_err(err)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::IndexAverage;

    #[test]
    fn raw_directories_are_made_0750_whatever_the_umask() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("raw/nested/s-1.samples.csv");
        RawRecorder::create(&path).unwrap().finish().unwrap();
        // Whatever umask the test runs under, no directory the recorder made grants others
        // anything, and none grants its group write (create_dir_all gave 0755 under umask 022,
        // 0777 under umask 000).
        for made in [dir.path().join("raw"), dir.path().join("raw/nested")] {
            let mode = fs::metadata(&made).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode & 0o027, 0, "{} is {mode:o}", made.display());
        }
    }

    #[test]
    fn samples_and_capture_files_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/s-1.samples.csv");
        let mut raw = RawRecorder::create(&path).unwrap();
        let sample = Sample {
            seq: 9,
            device_time_us: 1234,
            gyro_rad_s: 1.5e-5,
            accel_x_m_s2: 0.25,
            accel_y_m_s2: -9.5,
            temperature_c: 21.5,
        };
        raw.record(&sample, Phase::Dwelling { slot: 1, index: 1 }).unwrap();
        raw.record(&sample, Phase::Idle).unwrap();
        assert_eq!(raw.samples(), 2);
        raw.finish().unwrap();
        let text = fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], SAMPLES_HEADER);
        assert_eq!(lines[1], "9,1234,1.5e-5,2.5e-1,-9.5e0,21.5,dwelling,1,1");
        assert_eq!(lines[2], "9,1234,1.5e-5,2.5e-1,-9.5e0,21.5,idle,,");

        let capture = Capture {
            positions: vec![IndexAverage {
                index: 2,
                board_angle_rad: Some(3.0),
                gyro_rad_s: 1.0 / 3.0 * 1e-5,
                accel_x_m_s2: 0.1,
                accel_y_m_s2: -0.2,
                timing: None,
            }],
        };
        let cpath = dir.path().join("s-1.capture.csv");
        write_capture(&cpath, 1, &capture, false).unwrap();
        let text = fs::read_to_string(&cpath).unwrap();
        assert_eq!(text.lines().next(), Some(CAPTURE_HEADER));
        let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
        assert_eq!(row[..2], ["1", "2"]);
        assert_eq!(row[2].parse::<f64>().unwrap(), capture.positions[0].gyro_rad_s);
        // A second write to the same name leaves the first file alone and gets a new name.
        let first = fs::read_to_string(&cpath).unwrap();
        let second = write_capture(&cpath, 1, &capture, true).unwrap();
        assert_eq!(second, dir.path().join("s-1~1.capture.csv"));
        assert_eq!(fs::read_to_string(&cpath).unwrap(), first, "never overwritten");
        let text = fs::read_to_string(&second).unwrap();
        assert!(text.starts_with(&format!("{CAPTURE_HEADER},board_angle_deg\n")));
        let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
        assert_eq!(row[5].parse::<f64>().unwrap(), 3f64.to_degrees());
    }
}
