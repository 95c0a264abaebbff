//! Motion programs that drive a [`crate::cell::RobotCell`].
