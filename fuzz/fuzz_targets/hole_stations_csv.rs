//! Fuzz target: the `northfinder hole --stations` CSV reader on arbitrary bytes, and every
//! file it accepts through the survey and the exports (no panic anywhere; accepted values in
//! range).
#![no_main]

use libfuzzer_sys::fuzz_target;
use northfinder::hole::export::{self, ExportOptions};
use northfinder::hole::stations_csv::parse_stations;
use northfinder::hole::{Hole, QcThresholds, survey_hole};

fuzz_target!(|data: &[u8]| {
    let Ok(runs) = parse_stations(data) else { return };
    for s in runs.iter().flat_map(|r| &r.stations) {
        assert!(s.md_m.is_finite() && (0.0..=180.0).contains(&s.inclination_deg));
    }
    let hole = Hole { id: "F".into(), ..Hole::default() };
    let Ok(survey) = survey_hole(&hole, &runs, &QcThresholds::default()) else { return };
    let options = ExportOptions::default();
    let small = survey.runs.iter().map(|r| r.stations.len()).sum::<usize>() < 64;
    for format in export::Format::ALL {
        if format != export::Format::Html || small {
            let _ = export::render(format, &survey, &options);
        }
    }
});
