//! Live calibration: drive a [`RobotCell`] with the calibration motion program, record the run
//! into a [`Log`] and calibrate that log with [`calibrate`] — the same code path as a recorded
//! log.

use super::CalibrationError;
use super::estimate::{CalibrationSettings, Provenance, calibrate};
use super::file::Calibration;
use crate::cell::{RobotCell, Sample};
use crate::log::{Log, LogBuilder};
use crate::program::{self, CalibrationOptions, MotionProgram};

/// A live calibration: the calibration, how it was obtained, and the recorded log.
#[derive(Clone, Debug)]
pub struct CalibrationRun {
    /// The result.
    pub calibration: Calibration,
    /// Windows and side results.
    pub provenance: Provenance,
    /// The recorded run (measured signals only).
    pub log: Log,
}

/// Runs `program` on `cell`, recording every row, then calibrates the recording.
pub fn run_program_and_calibrate<C: RobotCell, P: MotionProgram>(
    cell: &mut C,
    program: &mut P,
    settings: &CalibrationSettings,
) -> Result<CalibrationRun, CalibrationError> {
    let mut probe = Sample::zeros(cell.accelerometer_count());
    cell.read(&mut probe)?;
    let mut builder = LogBuilder::new(cell.accelerometer_count(), probe.torque.is_some());
    program::run(cell, program, |_, sample, command, phase| {
        builder.push(sample, command, phase.name())?;
        Ok::<(), CalibrationError>(())
    })?;
    let log = builder.finish();
    let (calibration, provenance) = calibrate(&log, settings)?;
    Ok(CalibrationRun {
        calibration,
        provenance,
        log,
    })
}

/// Builds the [`program::CalibrationProgram`] program from the cell's current reading and runs
/// [`run_program_and_calibrate`]. With contact phases the cell must have its screens where the
/// program expects them ([`MotionProgram::screens`]).
///
/// On the simulated cell (feature `sim`), without contact phases, so with a given servo
/// stiffness:
///
/// ```
/// use forcefuse::calibration::{CalibrationSettings, calibrate_cell};
/// use forcefuse::program::CalibrationOptions;
/// use forcefuse::scenario::Scenario;
/// use forcefuse::sim::Simulator;
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let scenario = Scenario::paper_default();
/// let mut cell = Simulator::new(&scenario, &[])?; // no screens: no contact phases
/// let options = CalibrationOptions { contact: false, ..CalibrationOptions::default() };
/// let settings = CalibrationSettings {
///     servo_stiffness_n_per_m: Some(151_000.0),
///     ..CalibrationSettings::default()
/// };
/// let run = calibrate_cell(&mut cell, &options, &settings)?;
/// assert!((run.calibration.mass_kg / scenario.tool.mass_kg - 1.0).abs() < 0.002);
/// let observer = run.calibration.observer()?; // ready for the control loop
/// # let _ = observer;
/// # Ok(())
/// # }
/// ```
pub fn calibrate_cell<C: RobotCell>(
    cell: &mut C,
    options: &CalibrationOptions,
    settings: &CalibrationSettings,
) -> Result<CalibrationRun, CalibrationError> {
    let mut start = Sample::zeros(cell.accelerometer_count());
    cell.read(&mut start)?;
    let mut program = program::CalibrationProgram::new(&start, cell.sample_period(), options)?;
    run_program_and_calibrate(cell, &mut program, settings)
}
