//! The static recording in progress (`ctl record-static`): every dwell sample streamed to the
//! raw samples file, fsynced every [`SYNC_EVERY_S`] of device time, progress logged at each
//! twentieth of the duration and shown by `status`, and its summary in the journal record.
//!
//! Only samples the sequencer put in its dwell are written (motor travel and settling are
//! not part of a static record), so the file holds one `index` and an unbroken device-time
//! series: `northfinder characterize --input` reads it as it is, also when a cancel or a
//! fault truncated it (each row is written whole; the last fsync bounds what a crash loses).

use tracing::info;

use super::raw::{RawError, RawRecorder};
use crate::control::StaticRequest;
use crate::journal::StaticProgress;
use crate::protocol::Sample;
use crate::sequencer::Phase;

/// Device time between fsyncs of a static recording's file, s: a crash or power cut loses at
/// most this much of a recording that may run for days.
pub(crate) const SYNC_EVERY_S: f64 = 60.0;

/// Progress reports (log lines) over one recording.
const PROGRESS_STEPS: u32 = 20;

/// The recording's daemon-side state.
#[derive(Debug)]
pub(super) struct StaticRecording {
    pub(super) progress: StaticProgress,
    first_us: Option<u64>,
    last_seq: Option<u32>,
    next_sync_us: u64,
    next_step: u32,
}

impl StaticRecording {
    pub(super) fn new(request: &StaticRequest, path: &std::path::Path) -> Self {
        Self {
            progress: StaticProgress {
                path: path.display().to_string(),
                position: request.position,
                duration_s: request.duration_s,
                recorded_s: 0.0,
                samples: 0,
                seq_gaps: 0,
            },
            first_us: None,
            last_seq: None,
            next_sync_us: 0,
            next_step: 1,
        }
    }

    /// Writes `sample` if the sequencer (having handled it) put it in the dwell; syncs and
    /// logs progress when due.
    pub(super) fn on_sample(
        &mut self,
        survey_id: &str,
        sample: &Sample,
        phase: Phase,
        raw: &mut RawRecorder,
    ) -> Result<(), RawError> {
        if !matches!(phase, Phase::Dwelling { .. }) {
            return Ok(());
        }
        raw.record(sample, phase)?;
        let t = sample.device_time_us;
        let first = *self.first_us.get_or_insert(t);
        if let Some(last) = self.last_seq {
            self.progress.seq_gaps += u64::from(sample.seq.wrapping_sub(last).saturating_sub(1));
        }
        self.last_seq = Some(sample.seq);
        let p = &mut self.progress;
        p.samples += 1;
        p.recorded_s = t.saturating_sub(first) as f64 * 1e-6;
        if t >= self.next_sync_us {
            raw.sync()?;
            self.next_sync_us = t + (SYNC_EVERY_S * 1e6) as u64;
        }
        let step_s = p.duration_s / f64::from(PROGRESS_STEPS);
        if self.next_step < PROGRESS_STEPS && p.recorded_s >= step_s * f64::from(self.next_step) {
            self.next_step += 1;
            info!(
                survey_id,
                samples = p.samples,
                recorded_s = p.recorded_s,
                duration_s = p.duration_s,
                percent = (100.0 * p.recorded_s / p.duration_s).round(),
                seq_gaps = p.seq_gaps,
                path = %p.path,
                "static recording progress"
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_dwell_samples_are_written_and_gaps_counted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.samples.csv");
        let mut raw = RawRecorder::create(&path).unwrap();
        let request = StaticRequest { position: 1, duration_s: 2.0, wait: false };
        let mut recording = StaticRecording::new(&request, &path);
        let dwell = Phase::Dwelling { slot: 0, index: 1 };
        let sample = |seq, device_time_us| Sample {
            seq,
            device_time_us,
            gyro_rad_s: 1e-5,
            accel_x_m_s2: 0.0,
            accel_y_m_s2: 0.0,
            temperature_c: 25.0,
        };
        let settling = Phase::Settling { slot: 0, index: 1 };
        recording.on_sample("s", &sample(1, 0), settling, &mut raw).unwrap();
        for (seq, t) in [(2, 100_000), (3, 200_000), (5, 400_000)] {
            recording.on_sample("s", &sample(seq, t), dwell, &mut raw).unwrap();
        }
        recording.on_sample("s", &sample(6, 500_000), Phase::Idle, &mut raw).unwrap();
        let p = &recording.progress;
        assert_eq!((p.samples, p.seq_gaps), (3, 1));
        assert!((p.recorded_s - 0.3).abs() < 1e-12);
        raw.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 4, "{text}");
        assert!(text.lines().skip(1).all(|l| l.ends_with(",dwelling,0,1")), "{text}");
        assert_eq!(serde_json::to_value(p).unwrap()["samples"], 3);
    }
}
