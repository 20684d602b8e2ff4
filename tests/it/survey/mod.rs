//! A survey end to end on the real path (the simulated sonde on a pty, the daemon's survey, its
//! journal judged against the simulator's truth): accuracy and faults ([`real_path`]), drift and
//! surveys to a target ([`drift`]), static recordings ([`static_recording`]).

mod drift;
mod real_path;
mod static_recording;
