//! Device IO: the serial port and the codec, driven by tokio. STUB.
