//! `characterize` on simulator recordings with known parameters: the fitted noise parameters
//! against the simulator's truth, the Allan deviation against a closed form and against
//! allantools, and the command line (JSON contract, plot, bad input).

use std::io::Write;
use std::path::Path;
use std::process::Command as Process;

use northfinder::characterize::{Characterisation, Characterizer, SampleRow, Sensor};
use northfinder::protocol::{Command, Message};
use northfinder::sim::{SimConfig, Sonde};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// A static recording from the simulator's sans-IO sonde (the model behind the pty): locked at
/// index 0, streaming at `rate_hz` for `duration_s` of device time; `sink` gets every sample.
fn record(config: &SimConfig, rate_hz: u32, duration_s: f64, mut sink: impl FnMut(SampleRow)) {
    let mut sonde = Sonde::new(config).unwrap();
    let mut messages = sonde.handle(&Command::Stream { rate_hz }, 0);
    let end_us = (duration_s * 1e6) as u64;
    let mut now_us = 0;
    while now_us < end_us {
        now_us = (now_us + 60_000_000).min(end_us);
        sonde.advance_into(now_us, &mut messages);
        for message in messages.drain(..) {
            if let Message::Sample(s) = message {
                sink(SampleRow {
                    device_time_us: s.device_time_us,
                    gyro_rad_s: s.gyro_rad_s,
                    accel_x_m_s2: s.accel_x_m_s2,
                    accel_y_m_s2: s.accel_y_m_s2,
                });
            }
        }
    }
}

fn characterise(config: &SimConfig, rate_hz: u32, duration_s: f64) -> Characterisation {
    let mut characterizer = Characterizer::default();
    let mut n = 0;
    record(config, rate_hz, duration_s, |row| {
        n += 1;
        characterizer.push(row, n).unwrap();
    });
    characterizer.finish().unwrap()
}

/// A navigation-grade sonde with every noise term of the simulator visible in 12 h:
/// config/simulator.toml's realistic values (bias instability 0.05 °/h, rate random walk
/// 0.01 °/h/√h) on a nav FOG of 0.002 °/√h, and accelerometers of 20 µg/√Hz with a 10 µg
/// Gauss-Markov bias and 3 µg/√h random walk. Quantisation off: it is not in the fitted model.
fn nav_grade(seed: u64) -> SimConfig {
    let mut c = SimConfig { seed, ..SimConfig::default() };
    c.gyro.arw_deg_rt_h = 0.002;
    c.gyro.bias_instability_dph = 0.05;
    c.gyro.bias_instability_correlation_time_s = 300.0;
    c.gyro.bias_random_walk_dph_rt_h = 0.01;
    c.gyro.lsb_dph = 0.0;
    c.accel.noise_ug_rt_hz = 20.0;
    c.accel.bias_instability_ug = 10.0;
    c.accel.bias_instability_correlation_time_s = 300.0;
    c.accel.bias_random_walk_ug_rt_h = 3.0;
    c.accel.lsb_ug = 0.0;
    c
}

#[test]
fn recovers_the_simulators_parameters_within_their_intervals() {
    // Ten 12 h recordings (seeds 201..=210: neither the 20 seeds the interval inflation was
    // calibrated on, 1..=20, nor the 20 it was checked on, 101..=120; docs/CHARACTERIZE.md).
    // At 2 Hz: the simulator's white noise is a density (units::white_noise_sample_sigma), so
    // the Allan deviation at τ ≥ 0.5 s does not depend on the rate, and 0.5 s … 3 h spans
    // every term (white below ~100 s, Gauss-Markov around 1.9·300 s, random walk at hours);
    // 100 Hz would only add octaves below 0.5 s and 50× the samples (the bench runs 100 Hz).
    //
    // White noise: ν ≈ 43 000 at τ0, so N is known to ~0.3 % (1 sigma, measured over 40 seeds);
    // the 10 % asked is > 30 sigma: it must hold for every recording. Bias instability and
    // random walk: each interval is a 95 % one, so of 30 (10 seeds × 3 sensors) at most a few
    // may miss; with 95 % coverage P(5 or more misses of 30) = 1.6 %, so ≥ 26 covered is
    // asserted (an uncorrected likelihood, which ignores the correlation between octaves,
    // covered the instability only 50-65 % on the calibration seeds and fails this).
    let mut covered = [0usize; 2];
    let mut count = 0;
    for seed in 201..=210 {
        let config = nav_grade(seed);
        let c = characterise(&config, 2, 12.0 * 3600.0);
        for r in &c.sensors {
            let truth = truth_of(&config, r.sensor);
            let estimates = [r.white(), r.instability(), r.random_walk()];
            eprintln!(
                "seed {seed} {:8} white {:.4} ({:+.2} %) [{:.4}, {:.4}]  instability {:.4} [{:.4}, {:.4}] (truth {})  Tc {:.0} s  walk {:.4} [{:.4}, {:.4}] (truth {})",
                r.sensor.name(),
                estimates[0].value,
                (estimates[0].value / truth[0] - 1.0) * 100.0,
                estimates[0].low,
                estimates[0].high,
                estimates[1].value,
                estimates[1].low,
                estimates[1].high,
                truth[1],
                r.correlation_time_s().value,
                estimates[2].value,
                estimates[2].low,
                estimates[2].high,
                truth[2],
            );
            assert!(
                (estimates[0].value / truth[0] - 1.0).abs() < 0.10,
                "seed {seed} {}: white {:?} vs {}",
                r.sensor.name(),
                estimates[0],
                truth[0]
            );
            for k in 0..2 {
                covered[k] += usize::from(estimates[k + 1].contains(truth[k + 1]));
            }
            count += 1;
        }
    }
    eprintln!(
        "covered: bias instability {}/{count}, random walk {}/{count}",
        covered[0], covered[1]
    );
    assert!(covered[0] >= 26, "bias instability covered {}/{count}", covered[0]);
    assert!(covered[1] >= 26, "random walk covered {}/{count}", covered[1]);
}

/// Writes a static recording in the daemon's raw samples format (docs/JOURNAL.md).
fn write_raw_csv(path: &Path, config: &SimConfig, rate_hz: u32, duration_s: f64) {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(
        out,
        "seq,device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2,temperature_c,phase,slot,index"
    )
    .unwrap();
    let mut seq = 0u64;
    record(config, rate_hz, duration_s, |r| {
        writeln!(
            out,
            "{seq},{},{},{},{},25.0,dwelling,0,0",
            r.device_time_us, r.gyro_rad_s, r.accel_x_m_s2, r.accel_y_m_s2
        )
        .unwrap();
        seq += 1;
    });
    out.flush().unwrap();
}

/// The simulator's own parameters of `sensor` in the units `characterize` reports: white
/// (°/√h or µg/√Hz), bias instability (°/h or µg), random walk (°/h/√h or µg/√h).
fn truth_of(config: &SimConfig, sensor: Sensor) -> [f64; 3] {
    match sensor {
        Sensor::Gyro => [
            config.gyro.arw_deg_rt_h,
            config.gyro.bias_instability_dph,
            config.gyro.bias_random_walk_dph_rt_h,
        ],
        Sensor::AccelX | Sensor::AccelY => [
            config.accel.noise_ug_rt_hz,
            config.accel.bias_instability_ug,
            config.accel.bias_random_walk_ug_rt_h,
        ],
    }
}

fn northfinder(args: &[&str]) -> std::process::Output {
    Process::new(crate::common::BIN).args(args).output().unwrap()
}

#[test]
fn white_noise_allan_deviation_follows_the_closed_form() {
    // White rate noise of density N alone: σ(τ) = N/√τ exactly in expectation (IEEE 952), and
    // each octave's estimate is σ²·χ²_ν/ν with the white-FM ν. Every octave must sit inside
    // its two-sided 99.99 % chi-square band (13 octaves: a false alarm once in ~800 seeds).
    let mut config = SimConfig { seed: 7, ..SimConfig::default() };
    config.gyro.lsb_dph = 0.0;
    config.accel.lsb_ug = 0.0;
    let c = characterise(&config, 10, 7200.0);
    for r in &c.sensors {
        let density = if r.sensor == Sensor::Gyro {
            config.gyro.arw_deg_rt_h * 60.0 // °/√h → °/h·√s
        } else {
            config.accel.noise_ug_rt_hz
        };
        for (p, adev) in r.points.iter().zip(r.adev()) {
            let nu = northfinder::characterize::edf::overlapping_edf(
                northfinder::characterize::edf::NoiseType::WhiteFm,
                p.samples,
                p.m,
            );
            let chi = ChiSquared::new(nu).unwrap();
            let ratio = (adev / (density / p.tau_s.sqrt())).powi(2);
            let (low, high) = (chi.inverse_cdf(5e-5) / nu, chi.inverse_cdf(1.0 - 5e-5) / nu);
            assert!(
                (low..=high).contains(&ratio),
                "{} τ {} s: σ̂²/σ² = {ratio}, band [{low}, {high}]",
                r.sensor.name(),
                p.tau_s
            );
        }
        // And the fitted density: 7200 s at 10 Hz gives ν ≈ 48 000 at τ0, so N is known to
        // ~0.5 % (1 sigma); 3 % is > 5 sigma even with the other terms free.
        let truth = truth_of(&config, r.sensor)[0];
        assert!((r.white().value / truth - 1.0).abs() < 0.03, "{:?} vs {truth}", r.white());
    }
}

#[test]
fn allan_deviation_matches_allantools() {
    let Some(python) = std::env::var_os("NORTHFINDER_PYTHON") else {
        eprintln!(
            "skipped: NORTHFINDER_PYTHON is not set (.ci/run sets it to the target/pyref venv with allantools)"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("static.samples.csv");
    // 2^15 samples at 100 Hz: octaves m = 1 … 8192; above m = 1024 characterize thins the
    // cluster offsets (allan.rs), at and below it the estimator is the textbook one.
    write_raw_csv(&csv, &nav_grade(5), 100, 32768.0 / 100.0);
    let out = northfinder(&["characterize", "--input", csv.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let ours: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tau: Vec<f64> = serde_json::from_value(ours["allan"]["tau_s"].clone()).unwrap();
    let script = r#"
import json, sys
import numpy as np
import allantools
data = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1, usecols=(2, 3, 4))
taus = json.loads(sys.argv[2])
out = {}
for k, name in enumerate(["gyro", "accel_x", "accel_y"]):
    t, dev, err, n = allantools.oadev(data[:, k], rate=100.0, data_type="freq", taus=taus)
    out[name] = {"tau": list(t), "adev": list(dev)}
print(json.dumps(out))
"#;
    let reference = Process::new(python)
        .args(["-c", script, csv.to_str().unwrap(), &serde_json::to_string(&tau).unwrap()])
        .output()
        .unwrap();
    assert!(reference.status.success(), "{}", String::from_utf8_lossy(&reference.stderr));
    let reference: serde_json::Value = serde_json::from_slice(&reference.stdout).unwrap();
    let units = [
        ("gyro", "gyro_adev_dph", northfinder::units::DEG_PER_HOUR_RAD_S),
        ("accel_x", "accel_x_adev_ug", northfinder::units::MICRO_G_M_S2),
        ("accel_y", "accel_y_adev_ug", northfinder::units::MICRO_G_M_S2),
    ];
    let (mut worst_exact, mut worst_thinned): (f64, f64) = (0.0, 0.0);
    for (name, key, unit) in units {
        let theirs: Vec<f64> = serde_json::from_value(reference[name]["adev"].clone()).unwrap();
        let their_tau: Vec<f64> = serde_json::from_value(reference[name]["tau"].clone()).unwrap();
        let ours: Vec<f64> = serde_json::from_value(ours["allan"][key].clone()).unwrap();
        assert_eq!(their_tau.len(), tau.len(), "{name}: allantools kept {their_tau:?}");
        for ((t, a), b) in tau.iter().zip(&ours).zip(&theirs) {
            let relative = (a * unit / b - 1.0).abs();
            let m = (t * 100.0).round();
            if m <= 1024.0 {
                // The same sum in a different order: agreement to rounding. The CSV carries
                // shortest round-trip decimals, so both read the same numbers.
                assert!(relative < 1e-9, "{name} τ {t}: ours {a} vs allantools {b}");
                worst_exact = worst_exact.max(relative);
            } else {
                // Thinned: 1024 of the m cluster offsets, each sharing ≥ 99.9 % of its samples
                // with the skipped ones; the estimates differ by far less than their own
                // chi-square spread (≥ 30 % at these τ). 1 % is the bound asserted.
                assert!(relative < 0.01, "{name} τ {t}: ours {a} vs allantools {b}");
                worst_thinned = worst_thinned.max(relative);
            }
        }
    }
    eprintln!(
        "allantools agreement: m ≤ 1024 within {worst_exact:.1e}, thinned octaves within {worst_thinned:.1e}"
    );
}

#[test]
fn command_line_prints_the_contract_json_config_lines_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("static.samples.csv");
    write_raw_csv(&csv, &nav_grade(9), 10, 3600.0);
    let svg = dir.path().join("allan.svg");
    let out = northfinder(&[
        "characterize",
        "--input",
        csv.to_str().unwrap(),
        "--json",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["arw_deg_rt_h", "bias_instability_dph", "rate_random_walk_dph_rt_h"] {
        assert!(json["gyro"][key].is_f64(), "gyro.{key} in {json}");
    }
    for axis in ["accel_x", "accel_y"] {
        for key in ["noise_ug_rt_hz", "bias_instability_ug", "bias_random_walk_ug_rt_h"] {
            assert!(json[axis][key].is_f64(), "{axis}.{key}");
        }
    }
    let n = json["allan"]["tau_s"].as_array().unwrap().len();
    for key in ["gyro_adev_dph", "accel_x_adev_ug", "accel_y_adev_ug"] {
        assert_eq!(json["allan"][key].as_array().unwrap().len(), n, "{key}");
    }
    // 1 h at 10 Hz: octaves 0.1 s … 819.2 s (m ≤ N/4).
    assert_eq!(n, 14);
    let arw = json["gyro"]["arw_deg_rt_h"].as_f64().unwrap();
    assert!((arw / 0.002 - 1.0).abs() < 0.1, "{arw}");
    let plot = std::fs::read_to_string(&svg).unwrap();
    assert!(plot.starts_with("<svg") && plot.contains("accel_y") && plot.contains("</svg>"));

    let out = northfinder(&["characterize", "--input", csv.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for key in [
        "[sensors]",
        "gyro_arw_deg_rt_h = ",
        "gyro_bias_instability_dph = ",
        "gyro_bias_instability_correlation_time_s = ",
        "gyro_bias_random_walk_dph_rt_h = ",
        "accel_noise_ug_rt_hz = ",
        "accel_bias_instability_ug = ",
        "accel_bias_instability_correlation_time_s = ",
        "accel_bias_random_walk_ug_rt_h = ",
    ] {
        assert!(text.contains(key), "{key} missing from:\n{text}");
    }
}

#[test]
fn command_line_refuses_bad_input_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("gap.csv");
    let mut text = String::from("device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n");
    for i in 0..100u64 {
        // Sample 50 is missing: a gap the Allan deviation cannot bridge.
        if i != 50 {
            text += &format!("{},1e-6,0.001,0.002\n", i * 100_000);
        }
    }
    std::fs::write(&csv, text).unwrap();
    let out = northfinder(&["characterize", "--input", csv.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("gap.csv: line 52: 200000 µs since the previous sample"), "{err}");

    std::fs::write(&csv, "device_time_us,gyro_rad_s\n0,1\n").unwrap();
    let out = northfinder(&["characterize", "--input", csv.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 1: header lacks the required column `accel_x_m_s2`"), "{err}");

    std::fs::write(&csv, [0xff, 0xfe, b'\n']).unwrap();
    let out = northfinder(&["characterize", "--input", csv.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 1: not valid UTF-8"));

    let out = northfinder(&["characterize", "--input", "/nonexistent/x.csv"]);
    assert_eq!(out.status.code(), Some(2));
}
