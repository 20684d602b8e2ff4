//! A field day rehearsed on the simulator with the real binaries, as `docs/HOLE.md` tells it:
//! `simulate --trajectory`, `run`, `ctl run start`, for each station `simulate
//! --move-to-depth-m` (the winch) and `ctl survey --wait --depth-m` (a repeat with
//! `--repeat`), `ctl run end`, `hole --journal`. The trajectory file is the truth.

use std::process::Command;

use serde_json::Value;

use crate::common::BIN;
use crate::common::daemon::{Daemon, Sim, ctl_ok, daemon_config};

/// 60 s dwells (device time, which the simulator runs at full speed): an azimuth sigma of about
/// 1.6° at these inclinations (8.7° at the tests' usual 2 s), small enough that a mounting or
/// mirror mistake, tens of degrees, is far outside the bound below.
const SURVEY: &str = "settle_s = 1.0\ndwell_s = 60.0\nlock_timeout_s = 3.0\n\
    silence_timeout_s = 1.0\nmax_attempts = 3\nmax_dwell_retries = 2\n";

/// The χ²(2) value a station's angle error exceeds with probability 1e-4 under the stated
/// covariance: the tail of χ²(2) is e^(−x/2), so x = −2 ln 1e-4 = 18.4. With the four
/// stations below, an honest rehearsal fails this test by chance at most 4e-4 of the time
/// (union bound); a wrong mounting sign (180° in azimuth, or 2·i in inclination) is thousands.
const CHI2_BOUND: f64 = 18.420680743952367;

/// The hole: depth, hole inclination, hole azimuth (across North, well off vertical, where
/// the azimuth is well observed).
const STATIONS: [(f64, f64, f64); 3] = [(30.0, 20.0, 350.0), (60.0, 24.0, 2.0), (90.0, 28.0, 12.0)];

fn chi2(measured: (f64, f64), truth: (f64, f64), c: &Value) -> f64 {
    let c = |i: usize, j: usize| c[i][j].as_f64().unwrap();
    let di = measured.0 - truth.0;
    let da = (measured.1 - truth.1 + 180.0).rem_euclid(360.0) - 180.0;
    let det = c(0, 0) * c(1, 1) - c(0, 1) * c(1, 0);
    (c(1, 1) * di * di - (c(0, 1) + c(1, 0)) * di * da + c(0, 0) * da * da) / det
}

#[test]
fn a_field_day_rehearsed_with_the_real_commands_matches_the_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let trajectory = dir.path().join("trajectory.toml");
    let mut text = String::from("tool_axis = \"up-hole\"\n");
    for (depth, i, a) in STATIONS {
        text +=
            &format!("[[station]]\ndepth_m = {depth}\ninclination_deg = {i}\nazimuth_deg = {a}\n");
    }
    std::fs::write(&trajectory, text).unwrap();
    let sim = Sim::start_with(
        dir.path(),
        "\"max\"",
        "",
        5,
        &["--trajectory".as_ref(), trajectory.as_os_str()],
    );
    let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, SURVEY));
    let hole_file = dir.path().join("ddh.toml");
    std::fs::write(&hole_file, "id = \"DDH-R\"\n").unwrap();
    let s = &daemon.socket;
    ctl_ok(s, &["run", "start", "--hole", "DDH-R", "--hole-file", hole_file.to_str().unwrap()]);
    // 30, 60, 90, then a repeat at 30: the winch, then the survey, as the surveyor does it.
    let plan = [(30.0, false), (60.0, false), (90.0, false), (30.0, true)];
    let mut records = Vec::new();
    for (depth, repeat) in plan {
        let depth_text = format!("{depth}");
        let moved = Command::new(BIN)
            .args(["simulate", "--link"])
            .arg(&sim.link)
            .args(["--move-to-depth-m", &depth_text])
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&moved.stdout);
        assert!(moved.status.success(), "move: {}", String::from_utf8_lossy(&moved.stderr));
        assert!(said.contains(&format!("sonde at {depth} m")), "{said}");
        let mut args = vec!["survey", "--wait", "--depth-m", &depth_text];
        if repeat {
            args.push("--repeat");
        }
        let reply = ctl_ok(s, &args);
        assert_eq!(reply["record"]["status"], "accepted", "{reply}");
        records.push(reply["record"].clone());
    }
    // A depth outside the trajectory moves nothing and says so.
    let refused = Command::new(BIN)
        .args(["simulate", "--link"])
        .arg(&sim.link)
        .args(["--move-to-depth-m", "500"])
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("outside the trajectory's 30..=90 m")
    );
    ctl_ok(s, &["run", "end"]);

    // The hole from the journal alone: its stations' hole angles are the trajectory's within
    // their stated covariance.
    let out = Command::new(BIN)
        .args(["hole", "--hole", "DDH-R", "--format", "json", "--journal"])
        .arg(&daemon.journal)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let hole: Value = serde_json::from_slice(&out.stdout).unwrap();
    let stations = hole["stations"].as_array().unwrap();
    assert_eq!(stations.len(), 4, "{hole}");
    for station in stations {
        let md = station["md_m"].as_f64().unwrap();
        let &(_, i, a) = STATIONS.iter().find(|s| s.0 == md).expect("a trajectory depth");
        let f = |k: &str| station[k].as_f64().unwrap();
        let measured = (f("inclination_deg"), f("azimuth_deg"));
        let x = chi2(measured, (i, a), &station["hole_angle_covariance_deg2"]);
        assert!(x <= CHI2_BOUND, "station at {md} m: {measured:?} vs ({i}, {a}): χ² {x}");
    }
    // Fresh noise: the repeat is a new measurement of the same place, not a replay of the
    // first station's numbers (the same dwell means would be the same noise drawn again).
    let (first, repeat) = (&records[0], &records[3]);
    for k in 0..4 {
        let mean = |r: &Value| r["positions"][k]["gyro_mean_rad_s"].as_f64().unwrap();
        assert_ne!(mean(first), mean(repeat), "position {k}: the repeat replayed the noise");
    }
    let f = |r: &Value, k: &str| r[k].as_f64().unwrap();
    assert_ne!(f(first, "hole_azimuth_deg"), f(repeat, "hole_azimuth_deg"));
    // ... and agrees with it within the two stations' sigmas (5 of the combined sigma).
    let combined = f(first, "sigma_hole_azimuth_deg").hypot(f(repeat, "sigma_hole_azimuth_deg"));
    let da = (f(first, "hole_azimuth_deg") - f(repeat, "hole_azimuth_deg") + 180.0)
        .rem_euclid(360.0)
        - 180.0;
    assert!(da.abs() < 5.0 * combined, "repeat azimuth differs by {da}° (σ {combined}°)");
}
