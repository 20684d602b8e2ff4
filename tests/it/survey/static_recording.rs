//! The static recording end to end: `ctl record-static` against the simulated sonde over the
//! pty (daemon and simulator as child processes, the simulator at time scale max), then
//! `northfinder characterize` on the file it printed: the two-command workflow of
//! docs/CHARACTERIZE.md, judged against the simulator's own noise parameters.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::common::daemon::{Daemon, Sim, ctl, daemon_config};
use crate::common::{BIN, wait_for};

/// The simulator: a navigation-grade sonde with every noise term characterize fits (the
/// `nav_grade` sonde of tests/it/cli/characterize.rs, on the pty): FOG 0.002 °/√h, bias
/// instability 0.05 °/h (Tc 300 s), rate random walk 0.01 °/h/√h; accelerometers 20 µg/√Hz,
/// 10 µg (Tc 300 s), 3 µg/√h. Quantisation off (not in the fitted model).
const NAV_SONDE: &str = "[gyro]\narw_deg_rt_h = 0.002\nbias_instability_dph = 0.05\n\
    bias_instability_correlation_time_s = 300.0\nbias_random_walk_dph_rt_h = 0.01\nlsb_dph = 0.0\n\
    [accel]\nnoise_ug_rt_hz = 20.0\nbias_instability_ug = 10.0\n\
    bias_instability_correlation_time_s = 300.0\nbias_random_walk_ug_rt_h = 3.0\nlsb_ug = 0.0\n";

/// The daemon for it: 2 Hz (see the recovery test for why), the sensors configured to match
/// (they set the stillness limits), static recordings to `dir/raw`.
fn start(dir: &Path, sim: &Sim) -> Daemon {
    let survey = "settle_s = 1.0\nlock_timeout_s = 3.0\nsilence_timeout_s = 3.0\n";
    let config = format!(
        "{}\n[sensors]\nsample_rate_hz = 2\ngyro_arw_deg_rt_h = 0.002\naccel_noise_ug_rt_hz = 20.0\n\
         \n[raw]\ndirectory = \"{}\"\n",
        daemon_config(dir, &sim.link, survey),
        dir.join("raw").display()
    );
    Daemon::start(dir, &config)
}

fn characterize_json(path: &str) -> Result<Value, String> {
    let out = Command::new(BIN).args(["characterize", "--input", path, "--json"]).output().unwrap();
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    Ok(serde_json::from_slice(&out.stdout).unwrap())
}

/// `ctl record-static --wait`: the printed record.
fn record_static(daemon: &Daemon, position: &str, duration_s: &str) -> (Option<i32>, Value) {
    let args = ["record-static", "--position", position, "--duration-s", duration_s, "--wait"];
    let out = ctl(&daemon.socket, &args);
    let record: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {out:?}\n{}", daemon.log_text()));
    (out.status.code(), record["record"].clone())
}

#[test]
fn a_static_recording_characterizes_to_the_simulators_parameters() {
    // Why 12 h at 2 Hz: the record length the fit needs (rate random walk needs the hours), and
    // 86 400 samples cross the pty in about two seconds at time scale max (the wall time is the
    // pty path and characterize: seconds, also in debug). The Allan deviation at τ ≥ 0.5 s
    // does not depend on the rate (the simulator's white noise is a density), and 0.5 s … 3 h
    // spans every term: white below ~100 s, the Gauss-Markov hump around 1.9·300 s, random
    // walk in the last octaves; 100 Hz would only add octaves below 0.5 s and 50× the bytes.
    //
    // White noise: ν ≈ 43 000 at τ0, so N is known to ~0.3 % (1 sigma, measured over 40 seeds,
    // docs/CHARACTERIZE.md): the 10 % asked is > 30 sigma and must hold on every sensor. Bias
    // instability and random walk: each interval is a 95 % one; all 6 are asserted to cover
    // the truth on this one fixed seed (P(all 6) ≈ 0.95⁶ = 74 % for a fresh seed, so a
    // different seed may miss one: that is the statistics; the coverage itself is tested on
    // 30 intervals in tests/it/cli/characterize.rs). What this test adds is that the daemon's file
    // is that recording: one index, no gap, every sample, read by the real command.
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), NAV_SONDE, 31);
    let daemon = start(dir.path(), &sim);
    let (code, record) = record_static(&daemon, "0", "43200");
    assert_eq!(code, Some(0), "{record}\n{}", daemon.log_text());
    assert_eq!(record["status"], "accepted");
    let recording = &record["static_recording"];
    let path = recording["path"].as_str().unwrap();
    assert_eq!(record["raw_samples_path"], path);
    assert!(path.starts_with(&dir.path().join("raw").display().to_string()), "{path}");
    // Every sample of 12 h at 2 Hz (± the sample that opens the dwell), none missing.
    let samples = recording["samples"].as_u64().unwrap();
    assert!(samples.abs_diff(86_400) <= 1, "{recording}");
    assert_eq!(recording["seq_gaps"], 0);
    assert!((recording["recorded_s"].as_f64().unwrap() - 43_200.0).abs() <= 1.0, "{recording}");
    // The journal holds the same record, and the log reported progress.
    let journal = daemon.journal_records();
    assert_eq!(journal.last().unwrap()["static_recording"], *recording);
    // The typed reader reads the field back; a recording has no solution.
    let typed = northfinder::journal::read_journal(&daemon.journal).unwrap();
    let last = typed.records.last().unwrap();
    assert_eq!(last.static_recording.as_ref().unwrap().samples, samples);
    assert!(last.solution.is_none(), "{:?}", last.solution);
    assert!(daemon.log_text().matches("static recording progress").count() >= 10);
    let text = std::fs::read_to_string(path).unwrap();
    assert_eq!(text.lines().count() as u64, samples + 1);

    let json = characterize_json(path).unwrap();
    let checks = [
        (
            "gyro",
            ["arw_deg_rt_h", "bias_instability_dph", "rate_random_walk_dph_rt_h"],
            [0.002, 0.05, 0.01],
        ),
        (
            "accel_x",
            ["noise_ug_rt_hz", "bias_instability_ug", "bias_random_walk_ug_rt_h"],
            [20.0, 10.0, 3.0],
        ),
        (
            "accel_y",
            ["noise_ug_rt_hz", "bias_instability_ug", "bias_random_walk_ug_rt_h"],
            [20.0, 10.0, 3.0],
        ),
    ];
    for (sensor, keys, truth) in checks {
        let white = json[sensor][keys[0]].as_f64().unwrap();
        eprintln!("{sensor}: {}", json[sensor]);
        assert!((white / truth[0] - 1.0).abs() < 0.10, "{sensor} white {white} vs {}", truth[0]);
        for k in 1..3 {
            let ci = &json[sensor]["ci95"][keys[k]];
            let (low, high) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
            assert!(
                (low..=high).contains(&truth[k]),
                "{sensor} {}: [{low}, {high}] vs {}",
                keys[k],
                truth[k]
            );
        }
    }
}

#[test]
fn a_cancelled_recording_leaves_a_file_characterize_reads() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), NAV_SONDE, 32);
    let daemon = start(dir.path(), &sim);
    let out = ctl(&daemon.socket, &["record-static", "--position", "2", "--duration-s", "43200"]);
    assert!(out.status.success(), "{out:?}");
    // Wait until a good part is recorded (status shows the recording's progress), then cancel.
    let progress = wait_for("2000 samples recorded", || {
        let status = daemon.status();
        status.static_recording.filter(|p| p.samples >= 2000)
    });
    assert_eq!(progress.position, 2);
    let out = ctl(&daemon.socket, &["cancel"]);
    assert!(out.status.success(), "{out:?}");
    let record = wait_for("the aborted record", || {
        daemon.journal_records().into_iter().rev().find(|r| r["status"] == "aborted")
    });
    assert!(record["error"].as_str().unwrap().contains("cancelled"), "{record}");
    let recording = &record["static_recording"];
    let path = recording["path"].as_str().unwrap();
    let samples = recording["samples"].as_u64().unwrap();
    assert!((2000..86_400).contains(&samples), "{recording}");
    let text = std::fs::read_to_string(path).unwrap();
    assert_eq!(text.lines().count() as u64, samples + 1, "every sample counted is in the file");
    assert!(text.lines().skip(1).all(|l| l.ends_with(",dwelling,0,2")));
    // Truncated but whole: characterize reads it and finds the white noise it can resolve.
    let json = characterize_json(path).unwrap();
    let arw = json["gyro"]["arw_deg_rt_h"].as_f64().unwrap();
    assert!((arw / 0.002 - 1.0).abs() < 0.10, "{arw}");
}

#[test]
fn a_shaken_board_or_a_motor_fault_fails_the_recording_clearly() {
    // Shaken: vibration through the whole recording; the stillness check at its end fails it
    // (no re-capture of hours), the file is kept and named.
    // A 600 s recording at `index` on a sonde with `faults`, which must fail; its record, and the
    // directory it was written in (kept while the record's file is looked at).
    let failed = |faults: &str, seed: u64, index: &str| {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), &format!("{NAV_SONDE}{faults}"), seed);
        let daemon = start(dir.path(), &sim);
        let (code, record) = record_static(&daemon, index, "600");
        assert_eq!(code, Some(4), "{record}");
        assert_eq!(record["status"], "failed");
        (record, dir)
    };
    let (record, _dir) = failed(
        "[faults.vibration]\nenabled = true\nstart_times_s = [0.0]\nduration_s = 100000.0\n",
        33,
        "1",
    );
    let error = record["error"].as_str().unwrap();
    assert!(error.contains("not still at index 1"), "{error}");
    assert!(Path::new(record["static_recording"]["path"].as_str().unwrap()).exists());

    // Motor fault: the board never gets to the position; nothing is recorded.
    let (record, _dir) =
        failed("[faults.motor]\nenabled = true\nmode = \"fault\"\nfault_after_s = 1.0\n", 34, "3");
    assert!(record["error"].as_str().unwrap().contains("motor fault"), "{record}");
    assert_eq!(record["static_recording"]["samples"], 0);
}
