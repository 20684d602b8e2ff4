//! A fixed number of solves of one case of the solver benchmark's `gls` workload
//! (`benches/support/gls_workload.rs`), for instruction counts that do not depend on the load
//! of the machine:
//!
//!     cargo build --release --example gls_profile
//!     valgrind --tool=callgrind --toggle-collect='*gls_profile*solve_all*' \
//!         target/release/examples/gls_profile full_covariance_drift_8_dwells_per_64 10
//!
//! counts only `solve_all` (REPEATS passes over the case's 64 captures); divide callgrind's
//! "Collected" total by 64 × REPEATS for instructions per solve. Without arguments it lists
//! the cases.

#[path = "../benches/support/gls_workload.rs"]
mod gls_workload;

use std::hint::black_box;

use northfinder::solver::{solve, solve_with};

#[inline(never)]
fn solve_all(case: &gls_workload::Case, repeats: usize) -> f64 {
    let cfg = gls_workload::config();
    let mut sum = 0.0;
    for _ in 0..repeats {
        for cap in &case.captures {
            let solution = match &case.model {
                Some(model) => solve_with(black_box(cap), &cfg, model),
                None => solve(black_box(cap), &cfg),
            };
            sum += black_box(solution.expect("the workload solves")).angles.heading_deg;
        }
    }
    sum
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cases = gls_workload::cases();
    let Some(name) = args.first() else {
        for case in &cases {
            println!("{}", case.name);
        }
        return;
    };
    let repeats = match args.get(1).map(|r| r.parse::<usize>()) {
        None => 1,
        Some(Ok(r)) => r,
        Some(Err(e)) => {
            eprintln!("repeats: {e}");
            std::process::exit(2);
        }
    };
    let Some(case) = cases.iter().find(|c| c.name == name) else {
        eprintln!("no case {name}; run without arguments for the list");
        std::process::exit(2);
    };
    let sum = solve_all(case, repeats);
    println!("{} solves of {name}, heading sum {sum:.9}", repeats * case.captures.len());
}
