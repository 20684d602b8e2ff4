//! The `run` command as a process: `northfinder run --once` exits 0 when accepted, 1 when not and
//! 2 when it cannot start, and bad configs are reported naming the file and key, never a panic.

use std::path::Path;
use std::process::Command;

use northfinder::sim::SimConfig;

use crate::common::BIN;
use crate::common::sim_config::sim;

/// Writes a daemon config file for `northfinder run` against the sonde at `link`.
fn config_file(dir: &Path, link: &Path, lock_timeout_s: f64) -> std::path::PathBuf {
    let path = dir.join("northfinder.toml");
    let text = format!(
        "[serial]\ndevice = {link:?}\nreconnect_min_s = 0.1\n\n[site]\nlatitude_deg = 45.0\n\n\
         [calibration]\nuse_measured_board_angles = true\n\n[survey]\nlock_timeout_s = {lock_timeout_s:?}\n\n\
         [journal]\npath = {journal:?}\n\n[control]\nenabled = false\n\n[log]\nlevel = \"warn\"\n",
        journal = dir.join("journal.jsonl"),
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `northfinder run --config FILE --once` against a simulator with `sim`; its exit code.
fn run_once(sim: SimConfig, lock_timeout_s: f64, start_sim: bool) -> Option<i32> {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("sonde");
    let config = config_file(dir.path(), &link, lock_timeout_s);
    let runtime =
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    runtime.block_on(async move {
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let simulator = if start_sim {
            let simulator = northfinder::sim::Simulator::start(sim, &link).unwrap();
            Some(tokio::spawn(simulator.run(async move {
                let _ = stopped.await;
            })))
        } else {
            None
        };
        let status = tokio::task::spawn_blocking(move || {
            Command::new(BIN).args(["run", "--once", "--config"]).arg(&config).status().unwrap()
        })
        .await
        .unwrap();
        let _ = stop.send(());
        if let Some(task) = simulator {
            task.await.unwrap().unwrap();
        }
        status.code()
    })
}

#[test]
fn run_once_exits_0_when_accepted_1_when_not_and_2_when_it_cannot_start() {
    assert_eq!(run_once(sim(0.0, 30.0, 0.0, 45.0, 21), 15.0, true), Some(0));
    let mut stalled = sim(0.0, 30.0, 0.0, 45.0, 22);
    stalled.faults.motor.enabled = true;
    assert_eq!(run_once(stalled, 0.5, true), Some(1));
    // No sonde at the configured path: `--once` reports it and does not wait for one.
    assert_eq!(run_once(sim(0.0, 0.0, 0.0, 45.0, 23), 15.0, false), Some(2));
}

#[test]
fn bad_configs_are_reported_naming_the_file_and_key_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("[site]\nlatitude_deg = 123.0\n", "site.latitude_deg"),
        ("[site]\nlatitude_deg = 45.0\n[survey]\ndwell_s = -1.0\n", "survey.dwell_s"),
        ("[site]\nlatitude_deg = 45.0\nbogus = 1\n", "bogus"),
        ("[site]\nlatitude_deg = \"north\"\n", "latitude_deg"),
        ("[site\nlatitude_deg = 45.0\n", "TOML syntax error"),
    ];
    for (text, expected) in cases {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let output =
            Command::new(BIN).args(["run", "--once", "--config"]).arg(&path).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{text}: {stderr}");
        assert!(stderr.contains("bad.toml") && stderr.contains(expected), "{text}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let output = Command::new(BIN)
        .args(["run", "--config"])
        .arg(dir.path().join("missing.toml"))
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("missing.toml"));
}
