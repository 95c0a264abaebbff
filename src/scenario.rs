//! The simulated cell's scenario file (SPEC §7).
