//! The daemon: survey triggers, the sequencer driven over the device, the journal. STUB.
