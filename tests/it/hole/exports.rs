//! The hole's exports against reference software (LAS read back by lasio, WITSML validated by
//! komle-plus's schema bindings, the HTML report rendered in headless Chromium) and the
//! `northfinder hole` command's formats and errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use northfinder::hole::export::{self, ExportOptions};
use northfinder::hole::{Hole, QcThresholds, survey_hole};
use serde_json::Value;

use super::{northfinder, python, run_script};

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

fn example_path() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docs/examples/hole-stations.csv")
        .display()
        .to_string()
}

/// Every format from the command line; the CSV listing parsed back equals the JSON; the
/// collar + survey pair lands in two files; tie-on flags move the trajectory.
/// The numeric columns of a station, in the JSON and the CSV alike.
const STATION_KEYS: [&str; 11] = [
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
];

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
    for key in STATION_KEYS {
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
        for key in STATION_KEYS {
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
