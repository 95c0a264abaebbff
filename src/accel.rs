//! Accelerometer model (paper (8)) and inverse-covariance fusion (paper (9), (28)).
