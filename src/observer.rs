//! The 3D contact-force observer (SPEC §4) and the baselines of SPEC §9.
