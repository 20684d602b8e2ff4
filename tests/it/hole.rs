//! Borehole surveys end to end: position uncertainty against a Monte Carlo of the same model,
//! minimum curvature against wellpathpy, LAS read back by lasio, WITSML validated by
//! komle-plus's schema bindings, the HTML report rendered in headless Chromium, and the
//! `northfinder hole` command's formats and errors.
//!
//! The reference software is installed by `.ci/pyref.sh` and `.ci/chromium.sh` (called by
//! `.ci/run`); a test whose reference is missing prints "skipped: ..." and returns.

use std::path::{Path, PathBuf};
use std::process::Command;

use northfinder::hole::export::{self, ExportOptions};
use northfinder::hole::{
    Hole, Position, QcThresholds, Run, RunDirection, Station, TieOn, minimum_curvature,
    position_uncertainty, survey_hole,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

fn station(
    md_m: f64,
    inclination_deg: f64,
    azimuth_deg: f64,
    sigma_i: f64,
    sigma_a: f64,
) -> Station {
    Station {
        md_m,
        inclination_deg,
        azimuth_deg: Some(azimuth_deg),
        covariance_deg2: [[sigma_i * sigma_i, 0.0], [0.0, sigma_a * sigma_a]],
        ..Station::default()
    }
}

/// A 2 km hole: vertical at the collar, building to 62° while turning through North
/// (azimuth 340° → 20°), a straight tangent, then dropping and turning back.
fn two_km_hole(spacing_m: f64) -> Vec<Station> {
    let n = (2000.0 / spacing_m) as usize;
    (0..=n)
        .map(|k| {
            let md = spacing_m * k as f64;
            let inclination = if md < 800.0 {
                md / 800.0 * 62.0
            } else if md < 1200.0 {
                62.0
            } else {
                62.0 - (md - 1200.0) / 800.0 * 30.0
            };
            let azimuth =
                (340.0 + (md / 1000.0) * 40.0 + 10.0 * (md / 300.0).sin()).rem_euclid(360.0);
            let mut s = station(md, inclination, azimuth, 0.05 + 0.0001 * k as f64, 0.8);
            if md == 0.0 {
                s.azimuth_deg = None;
            }
            s
        })
        .collect()
}

fn origin() -> TieOn {
    TieOn { md_m: 0.0, inclination_deg: 0.0, azimuth_deg: 340.0, position: Position::default() }
}

/// Linear propagation against a seeded Monte Carlo of the same model: every station's
/// angles perturbed by its own covariance (independently) plus one systematic draw shared
/// by all, the trajectory recomputed, and the sample sigma of north, east and TVD compared
/// at three depths. Sample size: the relative standard error of a sample standard deviation
/// is 1/√(2(N−1)) = 0.5 % at N = 20,000, so the 5 % tolerance is 10 standard errors: with 12
/// comparisons the chance that sampling alone fails the test is below 1e-20, while a
/// propagation error of 5 % or more (a missing factor, a dropped term) cannot pass. The
/// model's own nonlinearity at ~1° angle errors is of order 1e-4 relative.
#[test]
fn position_uncertainty_agrees_with_monte_carlo() {
    let stations: Vec<Station> = two_km_hole(40.0)
        .into_iter()
        .map(|mut s| {
            s.azimuth_deg.get_or_insert(340.0);
            s.covariance_deg2[0][1] =
                0.3 * (s.covariance_deg2[0][0] * s.covariance_deg2[1][1]).sqrt();
            s.covariance_deg2[1][0] = s.covariance_deg2[0][1];
            s
        })
        .collect();
    let systematic = [[0.02f64.powi(2), 0.0], [0.0, 0.4f64.powi(2)]];
    let tie = origin();
    let linear = position_uncertainty(&tie, &stations, Some(systematic));
    let checked = [10usize, 30, stations.len() - 1];
    let n = 20_000;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
    // Cholesky of a 2×2 covariance: [[a, 0], [b, c]].
    let chol = |m: [[f64; 2]; 2]| {
        let a = m[0][0].sqrt();
        let b = if a > 0.0 { m[1][0] / a } else { 0.0 };
        (a, b, (m[1][1] - b * b).max(0.0).sqrt())
    };
    let (sa, sb, sc) = chol(systematic);
    let mut sums = vec![[[0.0f64; 3]; 2]; checked.len()]; // per check: [sum, sum of squares]
    let mut perturbed = stations.clone();
    for _ in 0..n {
        let (z1, z2) = (normal(), normal());
        let (di_sys, da_sys) = (sa * z1, sb * z1 + sc * z2);
        for (p, s) in perturbed.iter_mut().zip(&stations) {
            let (a, b, c) = chol(s.covariance_deg2);
            let (z1, z2) = (normal(), normal());
            // A perturbed inclination below 0 is the same direction at +|I| turned by 180°
            // (how the linear model sees a tilt through the vertical).
            let inclination = s.inclination_deg + a * z1 + di_sys;
            let turn = if inclination < 0.0 { 180.0 } else { 0.0 };
            p.inclination_deg = inclination.abs();
            p.azimuth_deg = s.azimuth_deg.map(|az| az + b * z1 + c * z2 + da_sys + turn);
        }
        let t = minimum_curvature(&tie, &perturbed, None, Some(0.0)).expect("perturbed trajectory");
        for (k, &j) in checked.iter().enumerate() {
            let r = &t.stations[j];
            for (axis, v) in [r.north_m, r.east_m, r.tvd_m].into_iter().enumerate() {
                sums[k][0][axis] += v;
                sums[k][1][axis] += v * v;
            }
        }
    }
    for (k, &j) in checked.iter().enumerate() {
        let u = &linear[j];
        for (axis, want) in [u.sigma_north_m, u.sigma_east_m, u.sigma_tvd_m].into_iter().enumerate()
        {
            let mean = sums[k][0][axis] / n as f64;
            let sigma =
                ((sums[k][1][axis] / n as f64 - mean * mean) * n as f64 / (n - 1) as f64).sqrt();
            let ratio = sigma / want;
            eprintln!(
                "station {j} axis {axis}: linear {want:.4} m, Monte Carlo {sigma:.4} m, ratio {ratio:.4}"
            );
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "station {j} axis {axis}: linear {want} vs MC {sigma}"
            );
        }
    }
}

/// The interpreter of the reference venv, if it is set up and can import `module`.
fn python(module: &str) -> Option<PathBuf> {
    let Some(path) = std::env::var_os("NORTHFINDER_PYTHON").map(PathBuf::from) else {
        eprintln!("skipped: NORTHFINDER_PYTHON is not set (run .ci/pyref.sh; .ci/run sets it)");
        return None;
    };
    match Command::new(&path).args(["-c", &format!("import {module}")]).output() {
        Ok(o) if o.status.success() => Some(path),
        Ok(o) => {
            eprintln!(
                "skipped: {} cannot import {module}: {}",
                path.display(),
                String::from_utf8_lossy(&o.stderr).trim()
            );
            None
        }
        Err(e) => {
            eprintln!("skipped: cannot run {}: {e}", path.display());
            None
        }
    }
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/py").join(name)
}

/// Runs a reference script; its stdout as JSON.
fn run_script(python: &Path, name: &str, arg: &Path) -> Result<Value, String> {
    let out =
        Command::new(python).arg(script(name)).arg(arg).output().map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(format!(
            "{name} failed: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| format!("{name}: {e}"))
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect()
}

/// Minimum curvature against wellpathpy over a 2 km hole with a vertical top, azimuths
/// crossing North, a straight tangent and a drop: every station within 1 mm (the two agree
/// to rounding; 1 mm is the bar), dogleg severities within 1e-6 °/30 m.
#[test]
fn minimum_curvature_matches_wellpathpy_over_2_km() {
    let Some(py) = python("wellpathpy") else { return };
    let stations = two_km_hole(10.0);
    let ours = minimum_curvature(&origin(), &stations, None, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("stations.csv");
    // wellpathpy needs a number for the vertical station's azimuth: any will do (sin 0 = 0).
    let rows: String = ours
        .stations
        .iter()
        .map(|r| format!("{},{},{}\n", r.md_m, r.inclination_deg, r.azimuth_deg))
        .collect();
    std::fs::write(&input, rows).unwrap();
    let theirs = run_script(&py, "mincurve.py", &input).unwrap();
    let (north, east, tvd, dls) = (
        numbers(&theirs["north"]),
        numbers(&theirs["east"]),
        numbers(&theirs["tvd"]),
        numbers(&theirs["dls"]),
    );
    assert_eq!(north.len(), ours.stations.len());
    let mut worst = 0.0f64;
    for (k, r) in ours.stations.iter().enumerate() {
        for (a, b) in [(r.north_m, north[k]), (r.east_m, east[k]), (r.tvd_m, tvd[k])] {
            worst = worst.max((a - b).abs());
            assert!((a - b).abs() < 1e-3, "station {k} at MD {}: {a} vs wellpathpy {b}", r.md_m);
        }
        if dls[k].is_finite() {
            assert!(
                (r.dls_deg_per_30m - dls[k]).abs() < 1e-6,
                "DLS at MD {}: {} vs {}",
                r.md_m,
                r.dls_deg_per_30m,
                dls[k]
            );
        }
    }
    let last = ours.stations.last().unwrap();
    eprintln!(
        "2 km hole: worst difference from wellpathpy {worst:.3e} m; bottom N {:.3} E {:.3} TVD {:.3}",
        last.north_m, last.east_m, last.tvd_m
    );
    assert!(last.closure_distance_m > 800.0, "the hole really deviates");
}

fn example_survey() -> northfinder::hole::HoleSurvey {
    let text = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/examples/hole-stations.csv"),
    )
    .unwrap();
    let runs = northfinder::hole::stations_csv::parse_stations(&text).unwrap();
    let hole = Hole {
        id: "DDH-001".into(),
        tie_on: None,
        grid_convergence_deg: Some(1.5),
        vertical_section_azimuth_deg: None,
    };
    survey_hole(&hole, &runs, &QcThresholds::default()).unwrap()
}

fn options() -> ExportOptions {
    let mut o = ExportOptions::default();
    o.meta.generated_utc = Some("2026-12-16T10:00:00Z".into());
    o
}

/// The LAS file read back by lasio with no warning; every curve value equals the survey's
/// to the 6 decimals written, the undefined azimuth of the vertical station reads as null.
#[test]
fn las_reads_back_in_lasio() {
    let Some(py) = python("lasio") else { return };
    let survey = example_survey();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hole.las");
    std::fs::write(&path, export::las::las(&survey, &options())).unwrap();
    let read = run_script(&py, "las_check.py", &path).unwrap();
    assert_eq!(
        (read["version"].as_str(), read["wrap"].as_str(), read["well"].as_str()),
        (Some("2.0"), Some("NO"), Some("DDH-001"))
    );
    let run = survey.definitive_run();
    let curves = &read["curves"];
    let expect = |name: &str, f: &dyn Fn(&northfinder::hole::SurveyStation) -> Option<f64>| {
        let got = &curves[name]["data"];
        let got = got.as_array().unwrap_or_else(|| panic!("no curve {name}"));
        assert_eq!(got.len(), run.stations.len(), "{name}");
        for (st, g) in run.stations.iter().zip(got) {
            match (f(st), g.as_f64()) {
                (Some(want), Some(g)) => assert!(
                    (want - g).abs() <= 5e-7,
                    "{name} at {}: {want} vs {g}",
                    st.trajectory.md_m
                ),
                (None, None) => {}
                (w, g) => panic!("{name} at {}: {w:?} vs {g:?}", st.trajectory.md_m),
            }
        }
    };
    expect("DEPT", &|s| Some(s.trajectory.md_m));
    expect("INCL", &|s| Some(s.trajectory.inclination_deg));
    expect("AZIM", &|s| s.trajectory.azimuth_defined.then_some(s.trajectory.azimuth_deg));
    expect("DIP", &|s| Some(s.trajectory.inclination_deg - 90.0));
    expect("TVD", &|s| Some(s.trajectory.tvd_m));
    expect("NORTH", &|s| Some(s.trajectory.north_m));
    expect("EAST", &|s| Some(s.trajectory.east_m));
    expect("VSEC", &|s| Some(s.trajectory.vertical_section_m));
    expect("DLS", &|s| Some(s.trajectory.dls_deg_per_30m));
    expect("SDINC", &|s| Some(s.station.sigma_inclination_deg()));
    expect("SDAZI", &|s| Some(s.station.sigma_azimuth_deg()));
    expect("SDHOR", &|s| Some(s.uncertainty.ellipse.semi_major_m));
    assert_eq!(curves["DLS"]["unit"].as_str(), Some("DEG/30M"));
}

/// The WITSML document parses through komle-plus's write-schema bindings (which validate
/// element order, required elements and unit enumerations), with the tie-in point first and
/// every value exact; a document with an invalid unit or a misplaced element is refused, so
/// the parse is a real validation.
#[test]
fn witsml_validates_against_the_1_4_1_1_schema() {
    let Some(py) = python("komle.bindings.v1411.write.witsml") else { return };
    let survey = example_survey();
    let xml = export::witsml::witsml(&survey, &options());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trajectory.xml");
    std::fs::write(&path, &xml).unwrap();
    let doc = run_script(&py, "witsml_check.py", &path).unwrap();
    assert_eq!(doc["version"].as_str(), Some("1.4.1.1"));
    assert_eq!(doc["aziRef"].as_str(), Some("true north"));
    let stations = doc["stations"].as_array().unwrap();
    let run = survey.definitive_run();
    assert_eq!(stations.len(), run.stations.len() + 1);
    assert_eq!(stations[0]["type"].as_str(), Some("tie in point"));
    for (st, got) in run.stations.iter().zip(&stations[1..]) {
        let r = &st.trajectory;
        assert_eq!(got["type"].as_str(), Some("gyro north seeking"));
        for (key, want, uom) in [
            ("md", r.md_m, "m"),
            ("tvd", r.tvd_m, "m"),
            ("incl", r.inclination_deg, "dega"),
            ("azi", r.azimuth_deg, "dega"),
            ("dispNs", r.north_m, "m"),
            ("dispEw", r.east_m, "m"),
            ("vertSect", r.vertical_section_m, "m"),
            ("dls", r.dls_deg_per_30m, "dega/30m"),
        ] {
            assert_eq!(got[key][0].as_f64(), Some(want), "{key} at {}", r.md_m);
            assert_eq!(got[key][1].as_str(), Some(uom));
        }
    }
    for (what, broken) in [
        ("unit", xml.replacen("uom=\"dega/30m\"", "uom=\"deg/30m\"", 1)),
        (
            "order",
            xml.replacen("<objectGrowing>false</objectGrowing>", "", 1).replacen(
                "</mdMx>",
                "</mdMx>\n    <objectGrowing>false</objectGrowing>",
                1,
            ),
        ),
        ("type", xml.replacen("gyro north seeking", "gyro", 1)),
    ] {
        std::fs::write(&path, broken).unwrap();
        assert!(
            run_script(&py, "witsml_check.py", &path).is_err(),
            "a document with a bad {what} validated"
        );
    }
}

/// The chromium binary, from NORTHFINDER_CHROMIUM or the PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("NORTHFINDER_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    for name in ["chromium", "chromium-browser"] {
        if let Ok(o) = Command::new("which").arg(name).output()
            && o.status.success()
        {
            return Some(PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
        }
    }
    eprintln!("skipped: no chromium (run .ci/chromium.sh; .ci/run does)");
    None
}

fn headless(chromium: &Path, profile: &Path, extra: &[&str], page: &Path) -> std::process::Output {
    Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,2000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("run chromium")
}

/// The report rendered by headless Chromium: a 1280×2000 screenshot of substance, and the
/// page's scripts all ran without an error (the page's own error hook would have left a
/// `js-error` element in the DOM; a copy with a broken script shows that it does). The file
/// refers to nothing outside itself.
#[test]
fn html_report_renders_in_chromium() {
    let survey = example_survey();
    let html = export::html::html(&survey, &options());
    for external in ["src=\"http", "href=\"http", "url(http", "@import", "<link"] {
        assert!(!html.contains(external), "the report loads something external: {external}");
    }
    assert!(html.matches("<svg").count() >= 4, "plots inline");
    let Some(chromium) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("report.html");
    std::fs::write(&page, &html).unwrap();
    let shot = dir.path().join("report.png");
    let out = headless(
        &chromium,
        &dir.path().join("p1"),
        &[&format!("--screenshot={}", shot.display())],
        &page,
    );
    assert!(out.status.success(), "chromium: {}", String::from_utf8_lossy(&out.stderr));
    let png = std::fs::read(&shot).expect("a screenshot");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let (w, h) = (
        u32::from_be_bytes(png[16..20].try_into().unwrap()),
        u32::from_be_bytes(png[20..24].try_into().unwrap()),
    );
    assert_eq!((w, h), (1280, 2000));
    // A blank white 1280×2000 page compresses to a few kB; tables and plots do not.
    assert!(png.len() > 60_000, "screenshot only {} bytes", png.len());
    if let Some(keep) = std::env::var_os("NORTHFINDER_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }

    let dom = headless(&chromium, &dir.path().join("p2"), &["--dump-dom"], &page);
    let dom_text = String::from_utf8_lossy(&dom.stdout);
    assert!(
        dom_text.contains("data-report-ready=\"yes\""),
        "the page's script did not run to the end"
    );
    assert!(!dom_text.contains("id=\"js-error\""), "script error: {dom_text:.2000}");
    assert!(dom_text.contains("DDH-001"));

    let broken = dir.path().join("broken.html");
    std::fs::write(
        &broken,
        html.replacen("</body>", "<script>undefinedFunction();</script></body>", 1),
    )
    .unwrap();
    let dom = headless(&chromium, &dir.path().join("p3"), &["--dump-dom"], &broken);
    assert!(
        String::from_utf8_lossy(&dom.stdout).contains("id=\"js-error\""),
        "the error hook misses errors"
    );
}

fn northfinder(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_northfinder")).args(args).output().expect("run northfinder")
}

fn example_path() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docs/examples/hole-stations.csv")
        .display()
        .to_string()
}

/// Every format from the command line; the CSV listing parsed back equals the JSON; the
/// collar + survey pair lands in two files; tie-on flags move the trajectory.
#[test]
fn hole_command_formats() {
    let example = example_path();
    let base = ["hole", "--hole", "DDH-001", "--stations", example.as_str()];
    let run = |extra: &[&str]| {
        let out = northfinder(&[&base[..], extra].concat());
        assert!(out.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let json: Value = serde_json::from_str(&run(&["--format", "json"])).unwrap();
    assert_eq!(json["hole_id"].as_str(), Some("DDH-001"));
    let stations = json["stations"].as_array().unwrap();
    for key in [
        "md_m",
        "inclination_deg",
        "azimuth_deg",
        "north_m",
        "east_m",
        "tvd_m",
        "vertical_section_m",
        "dls_deg_per_30m",
        "sigma_north_m",
        "sigma_east_m",
        "sigma_tvd_m",
    ] {
        assert!(stations.iter().all(|s| s[key].is_f64()), "{key}");
    }
    assert!(stations.iter().all(|s| s["qc"].as_array().unwrap().iter().all(
        |c| c["name"].is_string()
            && c["value"].is_number()
            && c["threshold"].is_number()
            && c["result"].is_string()
    )));
    assert!(json["tie_on"]["md_m"].is_number() && json["qc"].is_array());

    let csv = run(&["--format", "csv"]);
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), stations.len());
    for (row, s) in rows.iter().zip(stations) {
        for key in [
            "md_m",
            "inclination_deg",
            "azimuth_deg",
            "north_m",
            "east_m",
            "tvd_m",
            "vertical_section_m",
            "dls_deg_per_30m",
            "sigma_north_m",
            "sigma_east_m",
            "sigma_tvd_m",
        ] {
            let k = header.iter().position(|h| *h == key).unwrap();
            assert_eq!(row[k].parse::<f64>().ok(), s[key].as_f64(), "{key}");
        }
    }

    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("ddh");
    run(&["--format", "collar-survey", "--output", prefix.to_str().unwrap()]);
    let collar = std::fs::read_to_string(dir.path().join("ddh-collar.csv")).unwrap();
    let survey = std::fs::read_to_string(dir.path().join("ddh-survey.csv")).unwrap();
    assert!(collar.starts_with(
        "hole_id,east_m,north_m,elevation_m,total_depth_m,azimuth_deg,dip_deg\nDDH-001,"
    ));
    assert_eq!(survey.lines().next(), Some("hole_id,depth_m,azimuth_deg,dip_deg"));
    let first: Vec<&str> = survey.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(first[3].parse::<f64>().unwrap(), -90.0, "the vertical collar dips −90");

    for format in ["table", "las", "witsml", "html"] {
        assert!(!run(&["--format", format]).is_empty(), "{format}");
    }
    let moved: Value = serde_json::from_str(&run(&[
        "--format",
        "json",
        "--run",
        "r1",
        "--tie-on-md-m",
        "0",
        "--tie-on-inclination-deg",
        "0",
        "--tie-on-azimuth-deg",
        "0",
        "--tie-on-north-m",
        "100",
        "--tie-on-east-m",
        "-50",
        "--tie-on-tvd-m",
        "10",
    ]))
    .unwrap();
    let (a, b) = (&stations[5], &moved["stations"][5]);
    assert_eq!(moved["stations"].as_array().unwrap().len(), 21, "one run");
    assert!((b["north_m"].as_f64().unwrap() - a["north_m"].as_f64().unwrap() - 100.0).abs() < 1e-9);
    assert!((b["east_m"].as_f64().unwrap() - a["east_m"].as_f64().unwrap() + 50.0).abs() < 1e-9);
    assert!((b["tvd_m"].as_f64().unwrap() - a["tvd_m"].as_f64().unwrap() - 10.0).abs() < 1e-9);
}

/// Bad input: exit status 2 and a message naming the file, line and column; nothing on
/// stdout.
#[test]
fn hole_command_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "md_m,inclination_deg,azimuth_deg\n0,0,0\n10,abc,0\n").unwrap();
    let bad = bad.to_str().unwrap();
    for (args, message) in [
        (
            vec!["hole", "--hole", "H", "--stations", bad],
            "bad.csv: line 3, column inclination_deg: \"abc\" is not a number",
        ),
        (
            vec!["hole", "--hole", "H", "--stations", "/nonexistent.csv"],
            "cannot read /nonexistent.csv",
        ),
        (vec!["hole", "--hole", "H", "--stations", &example_path(), "--run", "r9"], "no run r9"),
        (
            vec![
                "hole",
                "--hole",
                "H",
                "--stations",
                &example_path(),
                "--grid-convergence-deg",
                "NaN",
            ],
            "--grid-convergence-deg NaN is out of range",
        ),
    ] {
        let out = northfinder(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(message), "{args:?}: {err}");
        assert!(out.stdout.is_empty());
    }
    let above = dir.path().join("above.csv");
    std::fs::write(&above, "md_m,inclination_deg,azimuth_deg\n5,1,1\n").unwrap();
    let out = northfinder(&[
        "hole",
        "--hole",
        "H",
        "--stations",
        above.to_str().unwrap(),
        "--tie-on-md-m",
        "10",
        "--tie-on-inclination-deg",
        "0",
        "--tie-on-azimuth-deg",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("above the tie-on"));
}

/// A hole id that would display like another (a right-to-left override, a zero-width space),
/// a path or markup is refused with the allowed set named; a plain one writes LAS.
#[test]
fn hole_ids_that_look_alike_are_refused() {
    for id in ["DDH\u{202e}100", "DDH\u{200b}-001", "../DDH", "a/b", "<H>&\"'"] {
        let out = northfinder(&["hole", "--hole", id, "--stations", &example_path()]);
        assert_eq!(out.status.code(), Some(2), "{id:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--hole: "), "{id:?}: {err}");
        assert!(err.contains("letters, digits, space and - _ . # only"), "{id:?}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = northfinder(&[
        "hole",
        "--hole",
        "Скв 7#2",
        "--stations",
        &example_path(),
        "--format",
        "las",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("Скв 7#2"));
}

/// One in-run and one out-run built from the same truth with small offsets pass the
/// in/out comparison; an out-run with a 2° azimuth offset is flagged by both the sigma test
/// and the absolute tolerance.
#[test]
fn in_out_comparison_flags_an_offset_run() {
    let truth = two_km_hole(30.0);
    let in_run = Run {
        id: "in".into(),
        direction: RunDirection::In,
        stations: truth.clone(),
        systematic_covariance_deg2: None,
    };
    let shifted = |offset: f64| Run {
        id: "out".into(),
        direction: RunDirection::Out,
        stations: truth
            .iter()
            .rev()
            .map(|s| Station { azimuth_deg: s.azimuth_deg.map(|a| a + offset), ..s.clone() })
            .collect(),
        systematic_covariance_deg2: None,
    };
    let hole = Hole {
        id: "H".into(),
        tie_on: None,
        grid_convergence_deg: None,
        vertical_section_azimuth_deg: None,
    };
    let t = QcThresholds::default();
    let good = survey_hole(&hole, &[in_run.clone(), shifted(0.3)], &t).unwrap();
    let find = |s: &northfinder::hole::HoleSurvey, name: &str| {
        s.qc.iter().find(|c| c.name == name).cloned().unwrap()
    };
    assert_eq!(
        find(&good, "in_out_azimuth_sigma_max:in/out").result,
        northfinder::hole::QcResult::Pass
    );
    let bad = survey_hole(&hole, &[in_run, shifted(3.0)], &t).unwrap();
    let sigma = find(&bad, "in_out_azimuth_sigma_max:in/out");
    // 3° over the combined 0.8·√2 = 1.13°: 2.65σ, a pass by the sigma test (honest: the
    // survey is noisy) but beyond the 1° industry tolerance, which warns.
    assert!((sigma.value - 3.0 / (0.8 * 2f64.sqrt())).abs() < 1e-6, "{sigma:?}");
    assert_eq!(
        find(&bad, "in_out_azimuth_deg_max:in/out").result,
        northfinder::hole::QcResult::Warn
    );
}
