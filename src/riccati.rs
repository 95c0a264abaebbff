//! Continuous and discrete algebraic Riccati equations; Kalman and LQR gains.
