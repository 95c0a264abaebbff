//! Impedance control with the observer in the loop (paper (30)–(31), SPEC §6).
