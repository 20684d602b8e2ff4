//! STUB laid down with the crate skeleton: the daemon's TOML configuration.
