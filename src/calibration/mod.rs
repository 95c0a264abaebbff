//! The self-calibration procedure (SPEC §5, paper §III.A) and the calibration file it writes.
//!
//! [`calibrate`] takes a recorded calibration [`Log`] (never ground truth) and returns a
//! [`Calibration`]; [`calibrate_cell`] drives a [`RobotCell`] with the
//! [`program::CalibrationProgram`] motion program, records the run with [`LogBuilder`] and calibrates
//! that log, through the same code. The pipeline ([`estimate`]), one private module per step:
//!
//! 1. windows ([`segments`]): static holds in two or more poses, one step record per world axis,
//!    optionally one contact record per axis; the log is checked first (`checks`);
//! 2. noise (`noise`): means and variances of every static hold, pooled over the holds;
//! 3. statics (`statics`): mass `m` and force bias `b` by weighted least squares over every
//!    static hold, `ū_w = m f_w + b` with `f_w = R_wᵀ(−g_W)` from the logged orientation (the
//!    paper's (24) with two poses is the minimal case);
//! 4. sensitivities and mountings (`sensitivities`, (25)): per accelerometer its sensitivities
//!    `K_g`, its mounting rotation `R_TA` and its offsets in one weighted least-squares solve of
//!    the static holds (`V̄ = diag(K_g) R_TAᵀ f + V_0`), the dynamic part of each step (static
//!    means before the step subtracted: errors-in-variables slopes against the force sensor's
//!    `u/m`, on and across the axes);
//! 5. offsets (`offsets`, (19), (23)): the solve's `V_0`, referred to the holds' mean gravity;
//! 6. fusion (`fusion`): variances `P_ij` (28) in free motion;
//! 7. robot models (`robot_models`): per world axis OE(3,3,1) from position reference to
//!    position (26) on the first step, validated on the step back;
//! 8. lags (`lags`): the force sensor's and the accelerometers' lags, one per sensor chain,
//!    each fitted (golden section on `[0, 5 ms]`) over the three step records together, with
//!    the model identified on each whole record (both steps); per axis first whether its step
//!    shows a compliant tool mount (`tool_mount`), whose axis the lag fits then leave out;
//! 9. ripple (`ripple`): per axis the sensor chains' ripple gains on a constant-velocity sweep;
//! 10. stiffness (`stiffness`): per axis the servo stiffness from the contact hold (or given);
//! 11. observer design (`observer_design`): per axis the noise levels and [`design_axis`];
//! 12. lever arms (`lever_arm`): per accelerometer where it sits on the tool, from the
//!     rotational specific force of the reorientations;
//! 13. lone drift (`lone_drift`): per accelerometer the scale of the online lone-drift test, the
//!     designed observer run over the log with that accelerometer alone.

mod checks;
use crate::frames::Axis;

pub mod budget;
pub mod estimate;
pub mod file;
mod fusion;
pub mod information;
mod lags;
mod lever_arm;
pub mod live;
mod lone_drift;
mod noise;
mod observer_design;
mod offsets;
pub mod report;
mod ripple;
mod robot_models;
pub mod segments;
mod sensitivities;
mod statics;
mod stiffness;
mod tool_mount;

pub use budget::{BudgetAxis, BudgetState, ForceBudget, force_budget};
pub use estimate::{CalibrationSettings, Provenance, StiffnessSource, calibrate};
pub use file::{
    AccelerometerCalibration, Axes, AxisCalibration, Calibration, CalibrationFileError,
    ChainAlignmentCalibration, KinematicReference, ObserverMatrices, SensorLags,
    ToolMountCalibration,
};
pub use live::{CalibrationRun, calibrate_cell, run_program_and_calibrate};
pub use report::render_report;
pub use ripple::AxisRipple;
pub use segments::{ContactRecord, SegmentSource, Segmentation, StepRecord, Window};

#[cfg(doc)]
use crate::{cell::RobotCell, log::Log, log::LogBuilder, observer::design_axis, program};

/// Why a calibration failed. Each names the cause and, where it applies, the phase.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The log is malformed (lengths, time, quaternions).
    #[error("calibration log: {0}")]
    Log(#[from] crate::log::LogError),
    /// A value is NaN or infinite.
    #[error("phase {phase}: non-finite value {value} in column `{column}` at data row {row}")]
    NonFinite {
        phase: String,
        column: String,
        row: usize,
        value: f64,
    },
    /// The log has a different number of accelerometers than expected.
    #[error(
        "accelerometer count: the log has {found} accelerometer(s), the calibration expects \
         {expected}"
    )]
    AccelerometerCount { expected: usize, found: usize },
    /// A phase the procedure needs is absent.
    #[error("phase {phase} is missing from the log: the calibration needs it")]
    MissingPhase { phase: String },
    /// The robot did not move where the procedure needs motion.
    #[error("phase {phase}: the robot never moved: {reason}")]
    NoMotion { phase: String, reason: String },
    /// An accelerometer channel does not respond.
    #[error("phase {phase}: accelerometer {accelerometer} axis {axis} is dead: {reason}")]
    DeadChannel {
        phase: String,
        accelerometer: usize,
        axis: Axis,
        reason: String,
    },
    /// An accelerometer channel sits at a rail.
    #[error(
        "phase {phase}: accelerometer {accelerometer} axis {axis} is saturated at {value} V \
         ({samples} consecutive samples at its extreme)"
    )]
    Saturated {
        phase: String,
        accelerometer: usize,
        axis: Axis,
        value: f64,
        samples: usize,
    },
    /// A force-sensor channel sits at a constant extreme value (clipped).
    #[error(
        "phase {phase}: force column `{column}` is saturated at {value} N: {samples} consecutive \
         samples at its extreme, data rows {first_row}–{last_row} (the sensor was clipped: \
         recalibrate with a larger measuring range or a lighter load)"
    )]
    ForceSaturated {
        phase: String,
        column: String,
        value: f64,
        samples: usize,
        first_row: usize,
        last_row: usize,
    },
    /// An isolated sample far from its neighbours.
    #[error(
        "phase {phase}: column `{column}` has an isolated spike at data row {row}: {value} against \
         {neighbours} around it (more than {threshold:.3e} away; repair or remove the sample)"
    )]
    Spike {
        phase: String,
        column: String,
        row: usize,
        value: f64,
        neighbours: f64,
        threshold: f64,
    },
    /// The time column is not in seconds.
    #[error(
        "column `t`: the sample period is {h} (median step), so `t` is not in seconds{hint}: the \
         log format wants seconds (SPEC §8)"
    )]
    TimeUnits { h: f64, hint: String },
    /// Sensor channels disagree in sign or are swapped.
    #[error("phase {phase}: {diagnosis}")]
    ChannelMap { phase: String, diagnosis: String },
    /// The data cannot determine a parameter.
    #[error("phase {phase}: {reason}")]
    Degenerate { phase: String, reason: String },
    /// Calibrated accelerometer parameters are unusable, or the fusion of the calibrated
    /// accelerometers failed on the log's readings.
    #[error("phase {phase}: {source}")]
    Accelerometers {
        phase: String,
        source: crate::accel::AccelError,
    },
    /// The OE identification failed.
    #[error("phase {phase}: OE identification of axis {axis}: {source}")]
    Ident {
        phase: String,
        axis: Axis,
        source: crate::ident::IdentError,
    },
    /// The observer cannot be designed from the calibrated parameters.
    #[error("observer design of axis {axis}: {source}")]
    Design {
        axis: Axis,
        source: crate::observer::DesignError,
    },
    /// No contact phase for an axis and no servo stiffness was given.
    #[error(
        "phase contact_{axis} is missing and no servo stiffness was given: the contact coupling \
         cannot be identified from free motion (give --servo-stiffness N_PER_M)"
    )]
    StiffnessMissing { axis: Axis },
    /// A setting is invalid.
    #[error("calibration setting {name}: {reason}")]
    Setting { name: &'static str, reason: String },
    /// The robot cell failed during the live run.
    #[error("calibration run: {0}")]
    Cell(#[from] crate::cell::CellError),
    /// The motion program failed during the live run.
    #[error("calibration run: {0}")]
    Program(#[from] crate::program::ProgramError),
}

/// Pose name of an orientation for reports: `A` (tool x vertical), `B` (tool z vertical) or
/// the rotation angle from pose B.
pub fn pose_label(q: &nalgebra::UnitQuaternion<f64>) -> String {
    let up = q.inverse_transform_vector(&nalgebra::Vector3::z());
    if up.x.abs() > 0.99 {
        "A (tool x vertical)".to_string()
    } else if up.z.abs() > 0.99 {
        "B (tool z vertical)".to_string()
    } else {
        format!("tool-frame up = ({:.2}, {:.2}, {:.2})", up.x, up.y, up.z)
    }
}
