//! The survey journal: its format, fixtures and crash safety ([`format`]) and the daemon's
//! journal in use, with the hole index ([`daemon`]).

mod daemon;
mod format;
mod full_disk;
mod ids;
