//! The robot-cell interface (SPEC §7): what the calibration procedure and the experiments drive.
//!
//! A cell is sampled at a fixed period `h`. Each call to [`RobotCell::step`] applies one
//! [`Command`] (held constant over the coming period, zero-order hold) and returns the reading at
//! the end of that period. Nothing here is simulator-specific: the simulator (module `sim`,
//! feature `sim`) is one implementation; a real robot adapter is another.
//!
//! A robot adapter implements [`RobotCell`]: read the sensors, apply a command, advance one
//! period. A toy cell that holds its tool still, in pose B, touching nothing:
//!
//! ```
//! use forcefuse::{CellError, Command, RobotCell, Sample};
//! use nalgebra::{UnitQuaternion, Vector3};
//!
//! struct StillCell {
//!     t: f64,
//!     position: Vector3<f64>,
//! }
//!
//! impl RobotCell for StillCell {
//!     fn sample_period(&self) -> f64 {
//!         0.004
//!     }
//!     fn accelerometer_count(&self) -> usize {
//!         1
//!     }
//!     fn read(&mut self, out: &mut Sample) -> Result<(), CellError> {
//!         let orientation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
//!         let specific_force = orientation.inverse_transform_vector(&Vector3::new(0.0, 0.0, 9.81));
//!         out.t = self.t;
//!         out.position = self.position;
//!         out.orientation = orientation;
//!         out.force = specific_force * 13.0; // a 13 kg tool, no sensor bias
//!         out.torque = None;
//!         // Refill in place: a loop that reuses `out` does not allocate.
//!         out.accelerometers[0] = Vector3::repeat(2.5) + specific_force * 0.05;
//!         Ok(())
//!     }
//!     fn step(&mut self, command: &Command, out: &mut Sample) -> Result<(), CellError> {
//!         if !command.position_ref.iter().all(|v| v.is_finite()) {
//!             return Err(CellError::InvalidCommand { t: self.t, reason: "non-finite".into() });
//!         }
//!         self.t += self.sample_period();
//!         self.position = command.position_ref; // a perfectly stiff servo
//!         self.read(out)
//!     }
//! }
//!
//! let mut cell = StillCell { t: 0.0, position: Vector3::new(0.8, 0.0, 0.6) };
//! let mut sample = Sample::zeros(cell.accelerometer_count());
//! cell.read(&mut sample)?;
//! let command = Command { position_ref: sample.position, orientation_ref: sample.orientation };
//! cell.step(&command, &mut sample)?;
//! assert_eq!(sample.t, 0.004);
//! assert!((sample.force.z + 13.0 * 9.81).abs() < 1e-9);
//! # Ok::<(), CellError>(())
//! ```

use nalgebra::{UnitQuaternion, Vector3};

/// A screen where a program expects one: a plane in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// A point of the plane, world, m.
    pub point: Vector3<f64>,
    /// Normal pointing into free space, world (unit length once given to the simulator).
    pub normal: Vector3<f64>,
}

/// What the controller sends to the robot for one sample period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Position reference of the tool-frame origin, world frame, m.
    pub position_ref: Vector3<f64>,
    /// Orientation reference `R_WT` of the tool. The robot follows it with its own settling.
    pub orientation_ref: UnitQuaternion<f64>,
}

/// One reading of the cell's sensors at time `t`.
///
/// The accelerometer vector is sized once (to the cell's accelerometer count) and then refilled in
/// place, so a control loop that reuses one `Sample` does not allocate.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Time since the start of the program, s.
    pub t: f64,
    /// Measured position of the tool-frame origin, world frame, m.
    pub position: Vector3<f64>,
    /// Measured orientation `R_WT` (tool → world).
    pub orientation: UnitQuaternion<f64>,
    /// Force-sensor reading, tool frame, N: raw, bias included (force applied by the sensor on the
    /// tool).
    pub force: Vector3<f64>,
    /// Torque-sensor reading, tool frame, N·m, when the sensor provides torques.
    pub torque: Option<Vector3<f64>>,
    /// Accelerometer outputs, V, one entry per accelerometer, each in its own frame `A_j`.
    pub accelerometers: Vec<Vector3<f64>>,
}

impl Sample {
    /// An all-zero sample with room for `accelerometer_count` accelerometers.
    pub fn zeros(accelerometer_count: usize) -> Self {
        Self {
            t: 0.0,
            position: Vector3::zeros(),
            orientation: UnitQuaternion::identity(),
            force: Vector3::zeros(),
            torque: None,
            accelerometers: vec![Vector3::zeros(); accelerometer_count],
        }
    }
}

/// Errors a cell reports.
#[derive(Debug, thiserror::Error)]
pub enum CellError {
    /// The command cannot be executed (non-finite value, outside the workspace, …).
    #[error("invalid command at t = {t:.4} s: {reason}")]
    InvalidCommand { t: f64, reason: String },
    /// The cell's hardware (or its simulation) failed.
    #[error("cell failure at t = {t:.4} s: {reason}")]
    Failure { t: f64, reason: String },
}

/// A position-controlled robot with a wrist force sensor and accelerometers on its tool.
pub trait RobotCell {
    /// Sample period `h`, s.
    fn sample_period(&self) -> f64;
    /// Number of accelerometers on the tool.
    fn accelerometer_count(&self) -> usize;
    /// Fill `out` with the reading at the current instant, without advancing time.
    fn read(&mut self, out: &mut Sample) -> Result<(), CellError>;
    /// Apply `command` over the next sample period, advance time by `h`, and fill `out` with the
    /// reading at the end of the period. Must not allocate once `out` is sized.
    fn step(&mut self, command: &Command, out: &mut Sample) -> Result<(), CellError>;
}
