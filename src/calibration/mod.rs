//! The self-calibration procedure (SPEC §5, paper §III.A) and the calibration file it writes.

pub mod file;

pub use file::{
    AccelerometerCalibration, Axes, AxisCalibration, Calibration, CalibrationFileError,
    ObserverMatrices,
};
