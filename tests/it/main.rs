//! The integration tests, one binary (each test binary is a separate link, and linking is the
//! slow step on the 2-core CI machine). One module per area; [`common`] holds what they share.

mod common;

mod characterize;
mod config_journal;
mod control;
mod daemon_e2e;
mod drift;
mod drift_daemon;
mod hole;
mod hole_daemon;
mod link;
mod operator;
mod protocol;
mod simulator;
mod solve_cli;
mod solver;
mod static_recording;
