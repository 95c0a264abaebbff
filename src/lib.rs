//! # forcefuse
//!
//! A self-calibrating 3D contact-force observer for a robot manipulator carrying a wrist
//! force/torque sensor and one or more accelerometers on its tool.
//!
//! The crate is laid out one module per concept of the specification:
//!
//! | module | concept |
//! |---|---|
//! | [`frames`] | frames, rotations, gravity, specific force |
//! | [`lti`] | linear time-invariant models: state space, `B(q)/F(q)` polynomials, zero-order hold |
//! | [`ident`] | output-error (OE) identification by the prediction-error method |
//! | [`riccati`] | continuous and discrete algebraic Riccati equations, Kalman and LQR gains |
//! | [`accel`] | accelerometer model and inverse-covariance fusion |
//! | [`cell`] | the robot-cell interface that the calibration and experiments drive |
//! | [`scenario`] | the simulated cell's scenario file |
//! | [`sim`] | the simulated robot cell (one implementation of [`cell::RobotCell`]) |
//! | [`phase`] | the programs' phases: the protocol of a log's `phase` column |
//! | [`program`] | motion programs (calibration, free/contact motion) |
//! | [`log`] | CSV logs: the contract between tools |
//! | [`calibration`] | the self-calibration procedure |
//! | [`observer`] | the 3D contact-force observer and its baselines |
//! | [`control`] | impedance control with the observer in the loop |
//! | [`experiment`] | the paper's experiments on a cell |
//! | [`metrics`] | how an observer is judged (RMS per phase, noise, onset delay) |
//! | [`report`] | figures and the Markdown report |
//!
//! Estimation code ([`calibration`], [`observer`]) knows nothing of the simulator: it reads
//! [`log::Log`] data or drives a [`cell::RobotCell`].

pub mod accel;
pub mod calibration;
pub mod cell;
pub mod control;
#[cfg(feature = "report")]
pub mod demo;
#[cfg(feature = "sim")]
pub mod experiment;
pub mod frames;
pub mod ident;
pub mod log;
pub mod lti;
pub mod metrics;
pub mod observer;
pub mod phase;
pub mod program;
#[cfg(feature = "report")]
pub mod report;
pub mod riccati;
#[cfg(feature = "sim")]
pub mod scenario;
#[cfg(feature = "sim")]
pub mod sim;
pub mod stats;
