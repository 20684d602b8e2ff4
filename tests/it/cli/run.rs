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

/// `run --once` one after another on the simulator's link, each started the moment the one
/// before exits (the simulator hands a fresh pty out once the last host closes, so a run may
/// find the old one going or the new one not yet there): every run leaves a journal record,
/// one that never got to survey included (`aborted`, saying the port could not be opened or
/// identified), whatever its exit status.
#[test]
fn every_run_once_is_journaled_even_one_that_never_got_the_port() {
    use crate::common::daemon::{FAST_SURVEY, Sim, daemon_config};
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 31);
    let config = dir.path().join("northfinder.toml");
    std::fs::write(&config, daemon_config(dir.path(), &sim.link, FAST_SURVEY)).unwrap();
    let journal = dir.path().join("journal.jsonl");
    let records = || -> Vec<serde_json::Value> {
        std::fs::read_to_string(&journal)
            .unwrap_or_default()
            .lines()
            .map(|line| serde_json::from_str(line).unwrap())
            .collect()
    };
    let mut codes = Vec::new();
    for trial in 0..4 {
        let before = records().len();
        let output =
            Command::new(BIN).args(["run", "--once", "--config"]).arg(&config).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        codes.push(output.status.code());
        let after = records();
        assert!(
            after.len() > before,
            "run {trial} exited {:?} without a journal record (exits so far {codes:?}): {stderr}",
            output.status.code()
        );
        let newest = after.last().unwrap();
        match output.status.code() {
            Some(0) => assert_eq!(newest["status"], "accepted", "{newest}"),
            Some(1 | 2) => assert_ne!(newest["status"], "accepted", "{newest}"),
            other => panic!("run {trial} exited {other:?}: {stderr}"),
        }
    }
    eprintln!("exit statuses of the back-to-back runs: {codes:?}");
}
