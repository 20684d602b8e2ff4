//! Survey sequencer: a pure state machine (events in, commands out). STUB.
