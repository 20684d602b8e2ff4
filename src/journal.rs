//! STUB laid down with the crate skeleton: the durable JSON-lines survey journal.
