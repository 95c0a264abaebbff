//! Step: the scale of the online lone-drift test (`docs/observer.md` §10). The robot model's
//! predicted specific force finds a drift of the last accelerometer where the model's own error
//! is small; how small it is on this cell, the calibration log shows. The calibrated observer
//! runs over the whole log, and the largest windowed mean of each accelerometer's normalised
//! difference from the prediction is its `model_disagreement_max`. The log is healthy (its
//! checks passed) and holds steps, sweeps, reorientations and guarded contacts, the motions an
//! observer later sees. With two or more accelerometers the prediction is informed by all of
//! them: each one's difference is then at least what it shows once it is left alone (a
//! conservative scale), and one run serves them all.

use super::file::Calibration;
use crate::log::Log;
use crate::observer::log_row;

/// Per accelerometer (log order), the largest `|windowed mean|` of the lone-drift test per own
/// axis over `log`; `None` where the observer cannot run.
pub(super) fn model_disagreement(calibration: &Calibration, log: &Log) -> Vec<Option<[f64; 3]>> {
    let n = calibration.accelerometer.len();
    let run = || {
        let mut observer = calibration.observer().ok()?;
        observer.record_lone_disagreement();
        let mut volts = vec![Default::default(); log.accelerometer_count()];
        for k in 0..log.len() {
            observer.step_output(&log_row(log, k, &mut volts)).ok()?;
        }
        Some(observer)
    };
    match run() {
        Some(observer) => (0..n)
            .map(|j| observer.accelerometer_channels().lone_disagreement_max(j))
            .collect(),
        None => vec![None; n],
    }
}
