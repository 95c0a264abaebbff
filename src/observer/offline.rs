//! Offline estimation: the observer and every baseline of SPEC §9 run over a recorded
//! [`Log`], row by row, exactly as they would run online (the offline observer reproduces the
//! online estimate of an experiment log to the last bit).

use nalgebra::Vector3;

use super::baselines::{Baseline, BaselineKind};
use super::monitor::EstimatorOutput;
use super::runtime::{ContactForceEstimator, EstimatorError, EstimatorInput, ForceObserver};
use crate::log::Log;
use crate::lti::LtiError;

/// Names of the online-estimate columns of an experiment log (tool frame, N).
pub const ESTIMATE_COLUMNS: [&str; 3] = ["fx_hat", "fy_hat", "fz_hat"];

/// Named estimate series: `(estimator name, estimate per row, tool frame, N)`.
pub type NamedEstimates = Vec<(&'static str, Vec<Vector3<f64>>)>;

/// Errors of offline estimation.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The log does not carry the observer's accelerometers.
    #[error("the log has {log} accelerometers, the calibration {observer}")]
    AccelerometerCount {
        /// Accelerometers in the log.
        log: usize,
        /// Accelerometers of the observer's sensor model.
        observer: usize,
    },
    /// The log is sampled at another period than the calibration's: the observer's model and
    /// gains hold for one sample period only.
    #[error(
        "the log is sampled every {log_s:.6} s but the calibration was made at {calibration_s:.6} s: \
         calibrate at the log's sample period (or resample the log to the calibration's)"
    )]
    SamplePeriod {
        /// The log's sample period, s.
        log_s: f64,
        /// The calibration's, s.
        calibration_s: f64,
    },
    /// The log's time column is unusable.
    #[error(transparent)]
    Timing(#[from] crate::log::LogError),
    /// A baseline cannot be built.
    #[error(transparent)]
    Baseline(#[from] LtiError),
    /// An estimator rejected a row.
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
}

/// Every estimator of SPEC §9 run offline over a log: `observer` first (from its current
/// state), then the baselines on its sensor model and sample period, each as
/// `(name, estimate per row, tool frame, N)`.
///
/// On a simulated experiment (feature `sim`), position controlled, against a screen across x:
///
/// ```
/// use forcefuse::{Axis, Calibration, Phase, estimate_offline};
/// use forcefuse::program::{FreeContact, FreeContactOptions};
/// use forcefuse::scenario::Scenario;
/// use forcefuse::sim::simulate;
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// # let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/data/calibration.toml"));
/// // A calibration of the default simulated cell, and an experiment on that cell.
/// let calibration = Calibration::load(path)?;
/// let options = FreeContactOptions::new(Axis::X);
/// let run = simulate(&Scenario::paper_default(), |start, h| FreeContact::new(start, h, &options))?;
/// let estimates = estimate_offline(&run.log, calibration.observer()?)?;
/// let (name, observer) = &estimates[0];
/// assert_eq!(*name, "observer");
/// // In the contact hold the estimate follows the true contact force (only tests read truth).
/// let segments = run.log.segments();
/// let hold = segments.iter().find(|s| s.name == Phase::ContactHold.name()).unwrap();
/// let k = (hold.start + hold.end) / 2;
/// assert!(run.truth.contact_force[k].norm() > 5.0);
/// assert!((observer[k] - run.truth.contact_force[k]).norm() < 1.0);
/// # Ok(())
/// # }
/// ```
pub fn estimate_offline(
    log: &Log,
    observer: ForceObserver,
) -> Result<NamedEstimates, OfflineError> {
    estimate_offline_resampled(log, observer, &[])
}

/// [`estimate_offline`] over a resampled log whose rows flagged in `interpolated` (one per row,
/// or empty: none) carry signals interpolated between samples, not sampled
/// (`log::resample::Resampled::interpolated`): the observer coasts through them while its model
/// predicts the force ([`ForceObserver::interpolated_output`]); the baselines take them as any
/// other row.
pub fn estimate_offline_resampled(
    log: &Log,
    observer: ForceObserver,
    interpolated: &[bool],
) -> Result<NamedEstimates, OfflineError> {
    let sensors = observer.sensors().clone();
    let expected = sensors.fusion.accelerometers().len();
    if log.accelerometer_count() != expected {
        return Err(OfflineError::AccelerometerCount {
            log: log.accelerometer_count(),
            observer: expected,
        });
    }
    let h = observer.sample_period();
    check_sample_period(log, h)?;
    let mut estimators: Vec<Box<dyn ContactForceEstimator>> = vec![Box::new(observer)];
    for kind in BaselineKind::ALL {
        estimators.push(Box::new(Baseline::new(kind, sensors.clone(), h)?));
    }
    let mut out: NamedEstimates = Vec::with_capacity(estimators.len());
    for est in &mut estimators {
        out.push((
            est.name(),
            run_estimator_resampled(log, est.as_mut(), interpolated)?,
        ));
    }
    Ok(out)
}

/// Relative difference between a log's sample period and the calibration's above which the
/// log is refused (timestamp jitter and clock drift stay far below it).
pub const SAMPLE_PERIOD_TOLERANCE: f64 = 0.01;

/// Checks that `log` is sampled every `h` s (within [`SAMPLE_PERIOD_TOLERANCE`]).
pub fn check_sample_period(log: &Log, h: f64) -> Result<(), OfflineError> {
    if let Some(period) = log.timing()?.sample_period_s
        && ((period / h - 1.0).abs().is_nan() || (period / h - 1.0).abs() > SAMPLE_PERIOD_TOLERANCE)
    {
        return Err(OfflineError::SamplePeriod {
            log_s: period,
            calibration_s: h,
        });
    }
    Ok(())
}

/// Runs one estimator over every row of a log (from its current state): the estimate per row,
/// tool frame, N.
pub fn run_estimator(
    log: &Log,
    estimator: &mut dyn ContactForceEstimator,
) -> Result<Vec<Vector3<f64>>, EstimatorError> {
    run_estimator_resampled(log, estimator, &[])
}

/// [`run_estimator`] with the rows flagged in `interpolated` (or none, if empty) given to
/// [`ContactForceEstimator::estimate_interpolated`].
fn run_estimator_resampled(
    log: &Log,
    estimator: &mut dyn ContactForceEstimator,
    interpolated: &[bool],
) -> Result<Vec<Vector3<f64>>, EstimatorError> {
    each_row(log, interpolated, |row, interpolated| {
        if interpolated {
            estimator.estimate_interpolated(row)
        } else {
            estimator.estimate(row)
        }
    })
}

/// Runs the observer over every row of a log (from its current state): its whole output per
/// row (estimate, trust per world axis, status flags). The estimates are those
/// [`estimate_offline`] gives.
pub fn run_observer(
    log: &Log,
    observer: &mut ForceObserver,
) -> Result<Vec<EstimatorOutput>, EstimatorError> {
    run_observer_resampled(log, observer, &[])
}

/// [`run_observer`] coasting through the rows flagged in `interpolated` (or none, if empty), as
/// [`estimate_offline_resampled`] does.
pub fn run_observer_resampled(
    log: &Log,
    observer: &mut ForceObserver,
    interpolated: &[bool],
) -> Result<Vec<EstimatorOutput>, EstimatorError> {
    each_row(log, interpolated, |row, interpolated| {
        if interpolated {
            observer.interpolated_output(row)
        } else {
            observer.step_output(row)
        }
    })
}

/// `f` on every row of `log` in order, with whether `interpolated` flags it (none if empty):
/// the results, or the first error.
fn each_row<T>(
    log: &Log,
    interpolated: &[bool],
    mut f: impl FnMut(&EstimatorInput<'_>, bool) -> Result<T, EstimatorError>,
) -> Result<Vec<T>, EstimatorError> {
    let mut out = Vec::with_capacity(log.len());
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    for k in 0..log.len() {
        let flagged = interpolated.get(k).copied().unwrap_or(false);
        out.push(f(&log_row(log, k, &mut volts), flagged)?);
    }
    Ok(out)
}

/// Row `k` of a log as an estimator sees it; `volts` (one entry per accelerometer) is filled with
/// the row's accelerometer outputs.
pub fn log_row<'a>(log: &'a Log, k: usize, volts: &'a mut [Vector3<f64>]) -> EstimatorInput<'a> {
    for (v, acc) in volts.iter_mut().zip(&log.accelerometers) {
        *v = acc[k];
    }
    EstimatorInput {
        t: log.t[k],
        position_ref: &log.position_ref[k],
        position: &log.position[k],
        orientation: &log.orientation[k],
        force: &log.force[k],
        accelerometers: volts,
    }
}
