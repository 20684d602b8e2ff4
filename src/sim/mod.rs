//! The simulated sonde: physics, motor, faults, and a pseudo-terminal front. STUB.
