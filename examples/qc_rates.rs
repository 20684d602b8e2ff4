//! QC rates: how often the hole QC fails an honest simulated hole or flags one of its
//! stations, and how often it catches a fault (an out-run azimuth bias, an in-run inclination
//! step), from the seeded Monte Carlo in `northfinder::hole::qc_rates` (docs/HOLE.md quotes
//! this table). Run with `cargo run --release --example qc_rates` (a few seconds).

use northfinder::hole::qc_rates::{Fault, measure};

/// Holes per case: a share near 2 % then has a standard error of 0.14 %.
const HOLES: usize = 10_000;

fn main() {
    println!("| case | holes | holes failing | holes warned or failing | stations flagged |");
    println!("| --- | --- | --- | --- | --- |");
    for (name, fault) in [
        ("honest", Fault::None),
        ("out-run azimuth +2σ", Fault::OutRunAzimuthBias { sigmas: 2.0 }),
        ("out-run azimuth +3σ", Fault::OutRunAzimuthBias { sigmas: 3.0 }),
        ("in-run inclination step 4σ", Fault::InRunInclinationStep { sigmas: 4.0 }),
        ("in-run inclination step 5σ", Fault::InRunInclinationStep { sigmas: 5.0 }),
        ("in-run inclination step 6σ", Fault::InRunInclinationStep { sigmas: 6.0 }),
    ] {
        let r = measure(HOLES, 16, fault);
        println!(
            "| {name} | {} | {:.2} % | {:.2} % | {:.2} % of {} |",
            r.holes,
            100.0 * r.fail_share(),
            100.0 * r.holes_flagged as f64 / r.holes.max(1) as f64,
            100.0 * r.station_flag_share(),
            r.stations
        );
    }
}
