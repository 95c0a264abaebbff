//! Step: lags. The force sensor's and the accelerometers' signal-chain lags (s), one per
//! chain, each fitted by golden section on `[0, MAX_LAG_S]` over the three step records
//! together: the lag whose lagged model acceleration, driven by each record's reference, best
//! matches the chain's measured acceleration in least squares. The models are those identified
//! on each whole record (both steps).

use std::ops::Range;

use super::CalibrationError;
use super::estimate::MAX_LAG_S;
use super::fusion::{Fusion, fused_readings};
use super::robot_models::{OePolynomials, RobotModels};
use super::segments::{Segmentation, Window};
use crate::frames::Axis;
use crate::log::Log;
use crate::lti::SisoSimulator;
use crate::observer::design::lagged_acceleration_model;
use crate::stats::{golden_section, mean};

/// The two sensor chains' lags, s.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lags {
    /// Lag of the force sensor's chain.
    pub force_sensor_s: f64,
    /// Lag of the accelerometers' chain.
    pub accelerometer_s: f64,
}

/// Measured accelerations of the two sensor chains along one world axis, m/s² (dynamic part).
pub(super) struct ChainAccelerations {
    /// The force sensor's inertial signal `(u − ū)/m`.
    pub force_sensor: Vec<f64>,
    /// The fused calibrated accelerometers `f̂ − f̄`.
    pub accelerometer: Vec<f64>,
}

/// Dynamic part of the force sensor's inertial signal `(u − ū)/m` and of the fused calibrated
/// accelerometers `f̂ − f̄`, rotated to world axis `i`, over `rows` (m/s²); `ū`, `f̄` are the means
/// over the static window `pre`.
pub(super) fn dynamic_accelerations(
    log: &Log,
    pre: &Window,
    rows: Range<usize>,
    i: usize,
    mass: f64,
    fusion: &Fusion,
) -> Result<ChainAccelerations, CalibrationError> {
    let fused_pre = fused_readings(log, &fusion.fusion, pre.start..pre.end, &pre.phase)?;
    let fused = fused_readings(log, &fusion.fusion, rows.clone(), &pre.phase)?;
    let u_pre = mean(pre.start..pre.end, |k| log.force[k]);
    let a_pre = mean(0..fused_pre.len(), |k| fused_pre[k]);
    let force_sensor = rows
        .clone()
        .map(|k| (log.orientation[k] * ((log.force[k] - u_pre) / mass))[i])
        .collect();
    let accelerometer = rows
        .zip(&fused)
        .map(|(k, f)| (log.orientation[k] * (f - a_pre))[i])
        .collect();
    Ok(ChainAccelerations {
        force_sensor,
        accelerometer,
    })
}

/// One record for the lag fit: the model identified on it, its reference (offset removed) and
/// the chains' measured accelerations.
struct LagRecord {
    model: OePolynomials,
    reference: Vec<f64>,
    measured: ChainAccelerations,
}

/// The lags of the two sensor chains from the step records of `seg`.
pub(super) fn lags(
    log: &Log,
    seg: &Segmentation,
    models: &RobotModels,
    fusion: &Fusion,
    mass: f64,
    h: f64,
) -> Result<Lags, CalibrationError> {
    let records = seg
        .steps
        .iter()
        .zip(&models.axes)
        .map(|(step, fit)| {
            let (i, s0, end) = (step.axis.index(), step.record.start, step.record.end);
            let r0 = log.position_ref[s0][i];
            Ok(LagRecord {
                model: fit.whole_record,
                reference: (s0..end).map(|k| log.position_ref[k][i] - r0).collect(),
                measured: dynamic_accelerations(log, &step.pre, s0..end, i, mass, fusion)?,
            })
        })
        .collect::<Result<Vec<_>, CalibrationError>>()?;
    Ok(Lags {
        force_sensor_s: fit_lag(&records, h, |r| &r.measured.force_sensor)?,
        accelerometer_s: fit_lag(&records, h, |r| &r.measured.accelerometer)?,
    })
}

/// Sum over the records (record `i` along world axis `i`) of the squared difference between
/// the lagged model acceleration and `measured(record)`; `out` is scratch of the longest
/// record's length.
fn lag_cost(
    records: &[LagRecord],
    h: f64,
    lag: f64,
    measured: &impl Fn(&LagRecord) -> &[f64],
    out: &mut [f64],
) -> Result<f64, CalibrationError> {
    let mut total = 0.0;
    for (i, r) in records.iter().enumerate() {
        let design_err = |source| CalibrationError::Design {
            axis: Axis::ALL[i],
            source,
        };
        let out = &mut out[..r.reference.len()];
        let (b, f) = r.model;
        let model = lagged_acceleration_model(b, f, h, lag).map_err(design_err)?;
        SisoSimulator::new(&model)
            .and_then(|mut sim| sim.run(&r.reference, out))
            .map_err(|e| design_err(e.into()))?;
        total += out
            .iter()
            .zip(measured(r))
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>();
    }
    Ok(total)
}

/// Sensor lag (s) whose lagged model accelerations, driven by each record's reference, best
/// match the measured ones (`measured(record)`) in least squares, summed over the records. A
/// model that cannot be built or simulated at some lag fails the fit.
fn fit_lag(
    records: &[LagRecord],
    h: f64,
    measured: impl Fn(&LagRecord) -> &[f64],
) -> Result<f64, CalibrationError> {
    let len = records.iter().map(|r| r.reference.len()).max().unwrap_or(0);
    let mut out = vec![0.0; len];
    // Check each model once, then record the first failure of the search.
    for (i, r) in records.iter().enumerate() {
        let (b, f) = r.model;
        lagged_acceleration_model(b, f, h, 0.0).map_err(|source| CalibrationError::Design {
            axis: Axis::ALL[i],
            source,
        })?;
    }
    let mut failure = None;
    let lag = golden_section(0.0, MAX_LAG_S, 1e-7, &mut |lag: f64| {
        lag_cost(records, h, lag, &measured, &mut out).unwrap_or_else(|e| {
            failure.get_or_insert(e);
            f64::INFINITY
        })
    });
    match failure {
        Some(e) => Err(e),
        None => Ok(lag),
    }
}
