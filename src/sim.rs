//! The simulated robot cell (SPEC §7), one implementation of [`crate::cell::RobotCell`].
