//! The commands as processes: `solve` and `plan` ([`solve`]), `run --once` ([`run`]), the
//! `journal` command ([`journal`]), `watch` and the live `ctl survey --wait` ([`watch`]),
//! `characterize` ([`characterize`]), refusals that say what to do ([`refusals`]) and output
//! nobody can read ([`output`]).

mod characterize;
mod journal;
mod output;
mod refusals;
mod run;
mod solve;
mod watch;
