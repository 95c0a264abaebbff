//! The self-calibration procedure (SPEC §5, paper §III.A).
