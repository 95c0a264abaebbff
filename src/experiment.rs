//! The paper's experiments (SPEC §6): free motion, contact transition, motion in contact.
