//! The built `northfinder` binary: `solve` on the shipped example and on bad input, `plan`.

use std::io::Write;
use std::process::{Command, Output, Stdio};

use nalgebra::Matrix3;
use northfinder::solver::model::dcm_from_euler;

use crate::common::BIN;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const PAPER_NOISE: [&str; 4] = ["--gyro-sigma-rad-s", "2.424e-6", "--accel-sigma-m-s2", "2.942e-4"];

fn run(args: &[&str], stdin: Option<&[u8]>) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .current_dir(ROOT)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn northfinder");
    let mut pipe = child.stdin.take().unwrap();
    // The child may exit before reading (bad flags): a broken pipe here is expected.
    let _ = pipe.write_all(stdin.unwrap_or_default());
    drop(pipe);
    child.wait_with_output().unwrap()
}

fn solve(extra: &[&str], stdin: Option<&[u8]>) -> (i32, Vec<serde_json::Value>, String) {
    let mut args = vec!["solve", "--latitude-deg", "60.5"];
    args.extend_from_slice(&PAPER_NOISE);
    args.extend_from_slice(extra);
    let out = run(&args, stdin);
    let lines = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).expect("each stdout line is JSON"))
        .collect();
    (out.status.code().unwrap_or(-1), lines, String::from_utf8(out.stderr).unwrap())
}

fn dcm(v: &serde_json::Value) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| v[i][j].as_f64().unwrap())
}

#[test]
fn shipped_example_solves_to_its_truth() {
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{ROOT}/docs/examples/captures.truth.json")).unwrap(),
    )
    .unwrap();
    let (code, lines, stderr) = solve(&["--input", "docs/examples/captures.csv"], None);
    assert_eq!(code, 0, "{stderr}");
    let captures = truth["captures"].as_array().unwrap();
    assert_eq!(lines.len(), captures.len());
    for (line, t) in lines.iter().zip(captures) {
        assert_eq!(line["capture"], t["capture"]);
        let deg = |k: &str| t[k].as_f64().unwrap().to_radians();
        let truth_dcm = dcm_from_euler(deg("roll_deg"), deg("pitch_deg"), deg("yaw_deg"));
        let est = dcm(&line["dcm_local_to_body"]);
        // Heading error about the local vertical and inclination error within 4 sigma: a
        // Gaussian exceeds that with probability 6e-5 per quantity.
        let r = truth_dcm.transpose() * est;
        let heading_err = (0.5 * (r[(1, 0)] - r[(0, 1)])).to_degrees();
        let sigma_h = line["sigma_heading_deg"].as_f64().unwrap();
        assert!(
            heading_err.abs() < 4.0 * sigma_h,
            "capture {}: heading error {heading_err}",
            t["capture"]
        );
        let incl_err =
            line["inclination_deg"].as_f64().unwrap() - t["inclination_deg"].as_f64().unwrap();
        let sigma_t = line["sigma_tilt_deg"].as_f64().unwrap();
        // 1e-4°: the truth file's rounding.
        assert!(
            incl_err.abs() < 4.0 * sigma_t + 1e-4,
            "capture {}: inclination error {incl_err}",
            t["capture"]
        );
        let faulty = !t["fault"].is_null();
        assert_eq!(line["accepted"].as_bool().unwrap(), !faulty, "capture {}", t["capture"]);
        assert_eq!(line["dof"], 6);
        assert!((line["s_threshold"].as_f64().unwrap() - 21.666).abs() < 1e-3);
        assert!(line["alternate"]["dcm_local_to_body"].is_array());
    }
    assert!(
        stderr.contains("6 capture(s): 6 solved (1 above the S threshold 21.67), 0 failed"),
        "{stderr}"
    );
}

#[test]
fn stdin_classic_and_threshold_options() {
    let csv = std::fs::read(format!("{ROOT}/docs/examples/captures.csv")).unwrap();
    let (code, gn, _) = solve(&["--input", "-"], Some(&csv));
    assert_eq!(code, 0);
    let (code, classic, _) = solve(&["--input", "-", "--method", "classic"], Some(&csv));
    assert_eq!(code, 0);
    assert_eq!(classic[0]["method"], "classic");
    // Capture 2 is tilted 22° (truth yaw 100°): the classic yaw is off by tens of degrees and
    // its attitude fails the integrity test; Gauss-Newton's is within its sigma and accepted.
    let yaw_err = |v: &[serde_json::Value]| (v[1]["yaw_deg"].as_f64().unwrap() - 100.0).abs();
    assert!(
        yaw_err(&classic) > 10.0
            && yaw_err(&gn) < 3.0 * gn[1]["sigma_heading_deg"].as_f64().unwrap()
    );
    assert!(!classic[1]["accepted"].as_bool().unwrap() && gn[1]["accepted"].as_bool().unwrap());
    let (_, lines, _) = solve(&["--input", "-", "--false-alarm", "0.05"], Some(&csv));
    assert!((lines[0]["s_threshold"].as_f64().unwrap() - 16.919).abs() < 1e-3);
    let (_, lines, _) = solve(&["--input", "-", "--s-threshold", "100"], Some(&csv));
    assert!(lines[5]["accepted"].as_bool().unwrap());
    // The expected-azimuth prior replaces the z-axis prior.
    let (_, lines, _) = solve(&["--input", "-", "--expected-azimuth-deg", "30"], Some(&csv));
    assert!(
        (lines[2]["inclination_deg"].as_f64().unwrap() - 130.0).abs() < 0.1,
        "an expected azimuth of 30° picks the mirror (azimuth 20°, inclination 130°) of capture 3"
    );
}

#[test]
fn unsolvable_capture_gets_an_error_line_and_a_non_zero_exit() {
    // Capture 7 lacks index 3; capture 8 after it is still solved.
    let mut csv = std::fs::read_to_string(format!("{ROOT}/docs/examples/captures.csv")).unwrap();
    csv += "7,0,1e-5,0.01,0.01\n7,1,1e-5,0.01,0.01\n7,2,1e-5,0.01,0.01\n";
    for line in csv.clone().lines().filter(|l| l.starts_with("1,")) {
        csv += &line.replacen("1,", "8,", 1);
        csv.push('\n');
    }
    let (code, lines, stderr) = solve(&["--input", "-"], Some(csv.as_bytes()));
    assert_eq!(code, 1);
    assert_eq!(lines.len(), 8);
    assert_eq!(lines[6]["capture"], 7);
    assert!(lines[6]["error"].as_str().unwrap().contains("missing index position(s) [3]"));
    assert!(lines[7]["azimuth_deg"].is_number());
    assert!(stderr.contains("capture 7 (line 26)"), "{stderr}");
}

#[test]
fn bad_input_and_flags_exit_non_zero_with_a_message() {
    let header = "capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n";
    let cases: Vec<(Vec<&str>, String, &str)> = vec![
        (
            vec![],
            format!("{header}1,0,1e-5,NaN,0\n"),
            "line 2: column `accel_x_m_s2`: value must be finite",
        ),
        (vec![], "capture,index,gyro\n".into(), "line 1: unknown column `gyro`"),
        (vec![], format!("{header}1,x,0,0,0\n"), "line 2: index `x` out of range"),
        (
            vec![],
            format!("{header}1,0,{},0,0\n", "1".repeat(10_000)),
            "line 2: longer than 4096 bytes",
        ),
        (vec!["--latitude-deg", "95"], header.into(), "--latitude-deg 95 out of range"),
        (
            vec!["--gyro-sigma-rad-s", "-1"],
            header.into(),
            "--gyro-sigma-rad-s -1 must be a finite number > 0",
        ),
        (vec!["--false-alarm", "2"], header.into(), "false-alarm probability must be in (0, 1)"),
        (vec!["--false-alarm", "1e-17"], header.into(), "at least 1e-12"),
        (
            vec!["--index-angles-deg", "0,90"],
            header.into(),
            "--index-angles-deg needs 3..64 angles",
        ),
    ];
    for (flags, input, expected) in cases {
        let mut args = vec!["solve", "--input", "-"];
        let defaults = [
            ("--latitude-deg", "60.5"),
            ("--gyro-sigma-rad-s", "2.424e-6"),
            ("--accel-sigma-m-s2", "2.942e-4"),
        ];
        for (flag, value) in defaults {
            if !flags.contains(&flag) {
                args.extend_from_slice(&[flag, value]);
            }
        }
        args.extend_from_slice(&flags);
        let out = run(&args, Some(input.as_bytes()));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{expected}: {stderr}");
        assert!(stderr.contains(expected), "want `{expected}`, got `{stderr}`");
        assert!(!stderr.contains("panicked"));
    }
    // A site and sensors `solve` accepts, so only the flag under test is wrong.
    let site = ["--latitude-deg", "0", "--gyro-sigma-rad-s", "1e-6", "--accel-sigma-m-s2", "1e-4"];
    let out = run(&[&["solve", "--input", "/nonexistent/x.csv"][..], &site].concat(), None);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot open /nonexistent/x.csv"));
    let out = run(&[&["solve", "--input", "-"][..], &site, &["--method", "magic"]].concat(), None);
    assert_eq!(out.status.code(), Some(2), "clap rejects unknown values");
}

#[test]
fn plan_predicts_the_cramer_rao_heading() {
    // The paper's sensors as densities: 0.5 °/h per 20 s average is an ARW of 0.5·√(20/3600)
    // °/√h; 30 µg per 20 s average is 30·√20 µg/√Hz. Reference: 2.74° level at 60.5°.
    let arw = format!("{}", 0.5 * (20.0f64 / 3600.0).sqrt());
    let accel = format!("{}", 30.0 * 20f64.sqrt());
    let out = run(
        &[
            "plan",
            "--gyro-arw-deg-rt-h",
            &arw,
            "--accel-noise-ug-rt-hz",
            &accel,
            "--dwell-s",
            "20",
            "--latitude-deg",
            "60.5",
            "--json",
            "--target-heading-deg",
            "1.37",
        ],
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sigma = v["sigma_heading_deg"].as_f64().unwrap();
    assert!((sigma - 2.74).abs() < 0.01 * 2.74, "{sigma}");
    // Halving the sigma needs four times the dwell.
    assert!((v["required_dwell_s"].as_f64().unwrap() / 80.0 - 1.0).abs() < 0.01);
    // Text form, survey-angle attitude.
    let out = run(
        &[
            "plan",
            "--gyro-sigma-rad-s",
            "2.424e-6",
            "--accel-sigma-m-s2",
            "2.942e-4",
            "--latitude-deg",
            "60.5",
            "--inclination-deg",
            "50",
            "--azimuth-deg",
            "300",
        ],
        None,
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("heading") && text.contains("tilt"), "{text}");
    let out = run(
        &[
            "plan",
            "--gyro-sigma-rad-s",
            "1e-6",
            "--accel-sigma-m-s2",
            "1e-4",
            "--latitude-deg",
            "91",
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--latitude-deg 91 out of range"));
}

/// Every key of a JSON text in written order (nested objects' keys where they appear; the
/// texts compared here have no `"` inside strings).
fn keys_in_written_order(text: &str) -> Vec<String> {
    let mut keys = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find('"') {
        let after = &rest[start + 1..];
        let Some(end) = after.find('"') else { break };
        let (name, tail) = (&after[..end], &after[end + 1..]);
        if tail.trim_start().starts_with(':') {
            keys.push(name.to_owned());
        }
        rest = tail;
    }
    keys
}

fn first_line_keys(text: &str) -> (serde_json::Value, Vec<String>) {
    let line = text.lines().next().unwrap();
    (serde_json::from_str(line).unwrap(), keys_in_written_order(line))
}

/// Numbers equal to 1e-9 relative, every other value exactly: the same maths on the same
/// input gives the same bits on one machine; the tolerance only allows another compiler's
/// instruction choice (fused multiply-add) to move the last digits.
fn assert_same_values(got: &serde_json::Value, want: &serde_json::Value, at: &str) {
    use serde_json::Value;
    match (got, want) {
        (Value::Number(g), Value::Number(w)) => {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            assert!((g - w).abs() <= 1e-9 * (1.0 + w.abs()), "{at}: {g} vs {w}");
        }
        (Value::Object(g), Value::Object(w)) => {
            for (key, w) in w {
                assert_same_values(&g[key], w, &format!("{at}.{key}"));
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{at}");
            for (i, (g, w)) in g.iter().zip(w).enumerate() {
                assert_same_values(g, w, &format!("{at}[{i}]"));
            }
        }
        (g, w) => assert_eq!(g, w, "{at}"),
    }
}

/// `solve` prints the same fields, in the same order, with the same values, as the release
/// before the angle and sigma types were shared (its output on the same capture is the fixture).
#[test]
fn solve_output_keeps_its_fields_and_values() {
    let capture = "tests/fixtures/capture-v1.csv";
    let args = [&["solve", "--latitude-deg", "60.5"], &PAPER_NOISE[..], &["--input", capture]];
    let out = run(&args.concat(), None);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (got, got_keys) = first_line_keys(std::str::from_utf8(&out.stdout).unwrap());
    let (want, want_keys) = first_line_keys(include_str!("../../fixtures/solve-v1.jsonl"));
    // Fields added since the fixture are the only change: the tool angles' covariance (in
    // its place after the sigmas) and the weak-observability flag (last).
    const ADDED: [&str; 2] = ["tool_angle_covariance_deg2", "weakly_observable"];
    let toolface = got_keys.iter().position(|k| k == "sigma_toolface_deg").unwrap();
    assert_eq!(got_keys[toolface + 1], ADDED[0]);
    assert_eq!(got_keys.last().map(String::as_str), Some(ADDED[1]));
    assert_eq!(got["weakly_observable"], serde_json::Value::Bool(false));
    let old_keys: Vec<String> =
        got_keys.into_iter().filter(|k| !ADDED.contains(&k.as_str())).collect();
    assert_eq!(old_keys, want_keys);
    assert_same_values(&got, &want, "solve");
}

/// `plan --json` keeps every field of the earlier release in order and with its value; sharing
/// the angle and sigma types added the heading and the Euler sigmas beside them.
#[test]
fn plan_output_keeps_its_fields_and_values() {
    let args = ["plan", "--latitude-deg", "60", "--gyro-sigma-rad-s", "2.4e-6"];
    let out = run(
        &[&args[..], &["--accel-sigma-m-s2", "2.9e-4", "--pitch-deg", "30", "--json"]].concat(),
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (got, got_keys) = first_line_keys(std::str::from_utf8(&out.stdout).unwrap());
    let (want, want_keys) = first_line_keys(include_str!("../../fixtures/plan-v1.json"));
    let kept: Vec<&String> = got_keys.iter().filter(|k| want_keys.contains(k)).collect();
    assert_eq!(kept, want_keys.iter().collect::<Vec<_>>(), "earlier fields, in order");
    let added: Vec<&str> =
        got_keys.iter().filter(|k| !want_keys.contains(k)).map(String::as_str).collect();
    // Added since: the sequence, the drift choice, S's degrees of freedom, survey time and
    // the cycles (and their time) of a survey to the target.
    assert_eq!(
        added,
        [
            "heading_deg",
            "sigma_roll_deg",
            "sigma_pitch_deg",
            "sigma_yaw_deg",
            "sequence",
            "estimate_drift",
            "dof",
            "survey_s",
            "required_cycles",
            "survey_to_target_s"
        ]
    );
    assert_same_values(&got, &want, "plan");
}

/// Peak resident memory of a running process, kB (`VmHWM` of /proc/PID/status).
fn peak_rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line["VmHWM:".len()..].trim().trim_end_matches("kB").trim().parse().unwrap()
}

/// `solve`'s memory does not grow with its input: a million distinct capture ids
/// streamed through it. Its peak is read while it waits for more input, after it has taken
/// in all but the last 128 KiB (the pipe and its read buffer): before, every id was kept in
/// a set (~110 MB per million); now only the last 16,384 ids are remembered (~2 MB).
#[test]
fn a_million_captures_stream_through_solve_in_bounded_memory() {
    let captures = 1_000_000usize;
    let mut input = String::from("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n");
    for n in 0..captures {
        // One dwell each: every capture fails quickly ("missing index position(s)"), so the
        // run measures the reader, not the solver.
        input.push_str(&format!("{n},0,1e-5,0.1,9.8\n"));
    }
    let mut args = vec!["solve", "--input", "-", "--latitude-deg", "60.5"];
    args.extend_from_slice(&PAPER_NOISE);
    let mut child = Command::new(BIN)
        .args(&args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut pipe = child.stdin.take().unwrap();
    pipe.write_all(input.as_bytes()).unwrap();
    pipe.flush().unwrap();
    let peak_kb = peak_rss_kb(child.id());
    drop(pipe);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "every capture fails, none is malformed");
    // The binary alone peaks at a few MB; 30 MB leaves room for the allocator while a
    // set of a million ids would need several times that.
    assert!(peak_kb < 30_000, "peak resident memory {peak_kb} kB");
}

/// An endless capture (one id on every row) is refused at the bound with the file and line,
/// instead of being held in memory until it ends (1.27 GB before the bound).
#[test]
fn an_endless_capture_is_refused_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("endless.csv");
    let mut input = String::from("capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n");
    for _ in 0..2_000_000 {
        input.push_str("7,0,1e-5,0.1,9.8\n");
    }
    std::fs::write(&path, input).unwrap();
    let path_text = path.to_str().unwrap();
    let mut args = vec!["solve", "--input", path_text, "--latitude-deg", "60.5"];
    args.extend_from_slice(&PAPER_NOISE);
    let out = Command::new(BIN).args(&args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let max = northfinder::solver::csv::MAX_ROWS_PER_CAPTURE;
    let expected = format!(
        "northfinder solve: {path_text}: line {}: capture `7` (from line 2) has more than {max} rows",
        max + 2
    );
    assert!(stderr.contains(&expected), "{stderr}");
    assert!(out.stdout.is_empty(), "the partial capture is not solved");
}
