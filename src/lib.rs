//! # forcefuse
//!
//! A self-calibrating 3D contact-force observer for a robot manipulator carrying a wrist
//! force/torque sensor and one or more accelerometers on its tool.
//!
//! ## In a control loop
//!
//! A calibration file (written by [`calibrate`] or `forcefuse calibrate`) gives the observer;
//! per sample, [`ForceObserver::update`] takes the readings and returns the contact force, and
//! [`ForceObserver::propagate`] takes the position reference sent for the coming period. Neither
//! allocates nor does I/O.
//!
//! ```
//! use forcefuse::{Calibration, EstimatorInput};
//! use nalgebra::{UnitQuaternion, Vector3};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/data/calibration.toml"));
//! let calibration = Calibration::load(path)?;
//! let mut observer = calibration.observer()?;
//!
//! // The tool at rest, pointing down (pose B), touching nothing: what its sensors read.
//! let orientation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
//! let specific_force = orientation.inverse_transform_vector(&Vector3::new(0.0, 0.0, 9.81));
//! let force = specific_force * calibration.mass_kg + Vector3::from(calibration.force_bias_n);
//! let accelerometers: Vec<Vector3<f64>> = calibration
//!     .accelerometer
//!     .iter()
//!     .map(|a| {
//!         Vector3::from_fn(|i, _| a.offset_v[i] + a.sensitivity_v_per_mps2[i] * specific_force[i])
//!     })
//!     .collect();
//! let position = Vector3::new(0.8, 0.0, 0.6);
//!
//! for k in 0..250 {
//!     let input = EstimatorInput {
//!         t: k as f64 * 0.004,
//!         position_ref: &position,
//!         position: &position,
//!         orientation: &orientation,
//!         force: &force,
//!         accelerometers: &accelerometers,
//!     };
//!     let (contact_tool, _contact_world) = observer.update(&input)?;
//!     // … the force controller uses `contact_tool` and sends the next reference:
//!     observer.propagate(&position);
//!     assert!(contact_tool.norm() < 0.5, "no contact, so no contact force");
//! }
//! # Ok(())
//! # }
//! ```
//!
//! ## Layout
//!
//! One module per concept of the specification:
//!
//! | module | concept |
//! |---|---|
//! | [`frames`] | frames, rotations, gravity, specific force, [`Axis`] |
//! | [`lti`] | linear time-invariant models: state space, `B(q)/F(q)`, zero-order hold, filters |
//! | [`ident`] | output-error (OE) identification by the prediction-error method |
//! | [`riccati`] | continuous and discrete algebraic Riccati equations, Kalman and LQR gains |
//! | [`stats`] | small statistics helpers of the calibration |
//! | [`accel`] | accelerometer model and inverse-covariance fusion |
//! | [`cell`] | the robot-cell interface ([`RobotCell`]) that the calibration and experiments drive |
//! | [`phase`] | the motion programs' phases: the protocol of a log's `phase` column |
//! | [`program`] | motion programs (calibration, free/contact motion) |
//! | [`plan`] | plans (what a controller executes), cell descriptions, the guard rule's executor |
//! | [`log`] | CSV logs: the contract between tools |
//! | [`calibration`] | the self-calibration procedure and the calibration file |
//! | [`observer`] | the 3D contact-force observer, its baselines, offline estimation |
//! | [`control`] | impedance control with the observer in the loop |
//! | [`metrics`] | how an observer is judged (RMS per phase, noise, onset delay) |
//! | `bag` | ROS 2 bags in: CDR, MCAP and sqlite3 readers, alignment onto the log's grid (feature `ros2`) |
//! | `scenario`, `sim` | the simulated cell (feature `sim`) |
//! | `experiment` | the paper's experiments on the simulated cell (feature `sim`) |
//! | `demo`, `report` | the demo pipeline; figures and Markdown reports (feature `report`) |
//! | `study` | Monte Carlo error analysis of the calibration, `forcefuse study` (feature `cli`) |
//!
//! Estimation code ([`calibration`], [`observer`]) knows nothing of the simulator: it reads
//! [`Log`] data or drives a [`RobotCell`].
//!
//! ## Features
//!
//! - `sim`: the simulated cell and experiments (adds `rand`, `rand_chacha`, `rand_distr`);
//! - `report`: figures, reports and the demo (adds `plotters`, `dejavu`, `serde_json`; implies
//!   `sim`);
//! - `ros2`: reading ROS 2 bags, module `bag` (adds `mcap`, `rusqlite` with its bundled
//!   SQLite, `zstd`);
//! - `cli` (default): the `forcefuse` command-line tool (adds `clap`, `indicatif`, `anyhow`,
//!   `libc`, `rayon`; implies `report` and `ros2`).
//!
//! With `default-features = false` the crate is the core above (models, identification,
//! Riccati, accelerometers, calibration, observer, control, logs, metrics) on `nalgebra`,
//! `serde`, `toml`, `csv`, `realfft` and `thiserror` alone.

pub mod accel;
#[cfg(feature = "ros2")]
pub mod bag;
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
pub mod plan;
pub mod program;
#[cfg(feature = "report")]
pub mod report;
pub mod riccati;
#[cfg(feature = "sim")]
pub mod scenario;
#[cfg(feature = "sim")]
pub mod sim;
pub mod stats;
#[cfg(feature = "cli")]
pub mod study;

pub use calibration::{
    Calibration, CalibrationError, CalibrationSettings, calibrate, calibrate_cell,
};
pub use cell::{CellError, Command, Plane, RobotCell, Sample};
pub use control::{ImpedanceController, ImpedanceSettings};
pub use frames::Axis;
pub use log::{Log, LogBuilder, read_log};
pub use observer::{EstimatorInput, EstimatorOutput, ForceObserver, Status, estimate_offline};
pub use phase::Phase;
pub use plan::{CellDescription, Plan, PlanError, PlanExecutor};
