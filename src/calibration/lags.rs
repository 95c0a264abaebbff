//! Step: lags. The force sensor's and the accelerometers' signal-chain lags (s), one per
//! chain, each fitted by golden section on `[0, MAX_LAG_S]` over the three step records
//! together: the lag whose lagged model acceleration, driven by each record's reference, best
//! matches the chain's measured acceleration in least squares. The models are those identified
//! on each whole record (both steps). An axis whose record shows a compliant tool mount
//! ([`super::tool_mount`]) is left out of the lag fits: its chains see the mount, not a lag.

use std::ops::Range;

use super::CalibrationError;
use super::estimate::MAX_LAG_S;
use super::fusion::{Fusion, fused_readings};
use super::robot_models::{OePolynomials, RobotModels};
use super::segments::{Segmentation, Window};
use super::tool_mount::MountFit;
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
    /// Lag of the accelerometers' chain against the measured position's acceleration (not the
    /// identified model's), where that fit lies inside the search bound: what the lone-drift
    /// test's kinematic reference compares the accelerometers with.
    pub accelerometer_against_position_s: Option<f64>,
    /// Lag of the force sensor's chain against the measured position's acceleration on the
    /// rigid axes' records, where that fit lies inside the search bound: the sensor's own lag,
    /// which the contact force goes through too (the robot model's errors do not enter it).
    pub force_sensor_against_position_s: Option<f64>,
    /// The accelerometers' chain against the measured position on the rigid axes' records
    /// alone, where that fit lies inside the bound: the lag the observer restores with the
    /// force sensor's.
    pub accelerometer_on_rigid_axes_against_position_s: Option<f64>,
    /// The accelerometers' chain's delay after the force sensor's, where the fit explains the
    /// chains ([`relative_delay`]): what the observer aligns out of contact.
    pub relative_delay: Option<RelativeDelay>,
}

/// The binomial smoother both signals pass through in the position-referenced fit: the second
/// difference of the position is noisy, and the same linear smoothing on both sides leaves
/// their lag as it is.
const SMOOTHER: [f64; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// Measured accelerations of the two sensor chains along one world axis, m/s² (dynamic part).
#[derive(Clone)]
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
#[derive(Clone)]
pub(super) struct LagRecord {
    /// The world axis the record steps.
    pub axis: Axis,
    /// The robot model identified on the whole record.
    pub model: OePolynomials,
    /// The position reference along the axis, its first value removed, m.
    pub reference: Vec<f64>,
    /// The chains' measured accelerations, m/s².
    pub measured: ChainAccelerations,
    /// The measured position's acceleration, central second difference, m/s² (zero at the
    /// record's two ends).
    position_acceleration: Vec<f64>,
}

/// The step records of `seg` with the models of `models` (each identified on its whole
/// record).
pub(super) fn step_records(
    log: &Log,
    seg: &Segmentation,
    models: &RobotModels,
    fusion: &Fusion,
    mass: f64,
    h: f64,
) -> Result<Vec<LagRecord>, CalibrationError> {
    seg.steps
        .iter()
        .zip(&models.axes)
        .map(|(step, fit)| {
            let (i, s0, end) = (step.axis.index(), step.record.start, step.record.end);
            let r0 = log.position_ref[s0][i];
            Ok(LagRecord {
                axis: step.axis,
                model: fit.whole_record,
                reference: (s0..end).map(|k| log.position_ref[k][i] - r0).collect(),
                measured: dynamic_accelerations(log, &step.pre, s0..end, i, mass, fusion)?,
                position_acceleration: position_acceleration(log, s0..end, i, h),
            })
        })
        .collect()
}

/// The lags of the two sensor chains from the step records ([`step_records`], with the models
/// identified before the mounts: the rigid axes' are the same), leaving out the axes with a tool
/// mount (`mounts`, by world axis). The position-referenced fit of the lone-drift test's
/// kinematic reference uses every record (it does not use the model); the sensor lags the
/// observer restores are fitted against the position on the rigid axes' records (on a mount's
/// axis the position is the flange's, not the tool body's).
pub(super) fn lags(
    records: &[LagRecord],
    h: f64,
    mounts: &[Option<MountFit>; 3],
) -> Result<Lags, CalibrationError> {
    let against_position = position_lag(records, h, accelerometer_chain);
    let rigid: Vec<LagRecord> = records
        .iter()
        .filter(|r| mounts[r.axis.index()].is_none())
        .cloned()
        .collect();
    // Without a mount the rigid records are all of them, and the accelerometers' fit is the
    // kinematic reference's.
    let (force_against_position, accelerometer_against_position) = if rigid.is_empty() {
        (None, None)
    } else if rigid.len() == records.len() {
        (
            position_lag(records, h, force_sensor_chain),
            against_position,
        )
    } else {
        (
            position_lag(&rigid, h, force_sensor_chain),
            position_lag(&rigid, h, accelerometer_chain),
        )
    };
    let shared_lag = |chain: fn(&LagRecord) -> &[f64]| -> Result<f64, CalibrationError> {
        if rigid.is_empty() {
            Ok(0.0)
        } else {
            fit_lag(&rigid, h, chain)
        }
    };
    Ok(Lags {
        force_sensor_s: shared_lag(force_sensor_chain)?,
        accelerometer_s: shared_lag(accelerometer_chain)?,
        accelerometer_against_position_s: against_position,
        force_sensor_against_position_s: force_against_position,
        accelerometer_on_rigid_axes_against_position_s: accelerometer_against_position,
        relative_delay: relative_delay(records, h),
    })
}

/// The accelerometers' chain's delay after the force sensor's, fitted on the step records
/// (s; negative: the accelerometers read first), with the RMS residual of the fit as a fraction
/// of the RMS of the chain it explains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct RelativeDelay {
    /// `Δ = τ_a − τ_u`, s.
    pub delay_s: f64,
    /// RMS residual over RMS signal.
    pub residual_fraction: f64,
}

/// Largest RMS residual of the relative-delay fit, as a fraction of the smoothed accelerometer
/// chain's RMS, at which the two chains are taken to read the same motion (a choice): both
/// read the tool body's acceleration in free motion whatever the robot does, so only noise,
/// the chains' filters and the calibration's scale errors are left. Measured: see
/// `docs/observer.md` §3.
pub(super) const RELATIVE_DELAY_RESIDUAL_MAX: f64 = 0.1;

/// The bound of the relative-delay search, s: two sample periods of latency and a millisecond
/// of filtering on either chain, at least 10 ms, within the history the observer's alignment
/// holds.
pub(crate) fn relative_delay_bound(h: f64) -> f64 {
    (2.0 * h + 2e-3)
        .max(10e-3)
        .min(crate::observer::alignment::ALIGNMENT_MAX_SAMPLES as f64 * h)
}

/// The accelerometers' delay after the force sensor on the step records: the shift `Δ` (s)
/// that best lays the force sensor's inertial signal `(u − ū)/m` over the fused accelerometers'
/// `f̂ − f̄`, both smoothed by [`SMOOTHER`], in least squares over all records (a grid of half
/// a sample over `± relative_delay_bound`, then golden section around its best).
/// Model-free and position-free: in free motion both sensors read the tool body's acceleration
/// (on a compliant mount too: the sensor carries the tool body), so a structural mode, an
/// integrator or an arm's coupling does not enter it. `None` where every record is too short,
/// the fit runs to the bound or leaves more than [`RELATIVE_DELAY_RESIDUAL_MAX`] of the signal.
pub(super) fn relative_delay(records: &[LagRecord], h: f64) -> Option<RelativeDelay> {
    let bound = relative_delay_bound(h);
    // Rows a shift within the bound can reach on both sides.
    let margin = (bound / h).ceil() as usize + 2;
    let smoothed_chains: Vec<(Vec<f64>, Vec<f64>)> = records
        .iter()
        .filter(|r| {
            let n = r.measured.force_sensor.len();
            n >= 4 * SMOOTHER.len() && n > 2 * margin + 5
        })
        .map(|r| {
            let smooth = |x: &[f64]| (2..x.len() - 2).map(|k| smoothed(x, k)).collect();
            (
                smooth(&r.measured.force_sensor),
                smooth(&r.measured.accelerometer),
            )
        })
        .collect();
    if smoothed_chains.is_empty() {
        return None;
    }
    let cost = |delay: f64| -> f64 {
        let shift = delay / h;
        smoothed_chains
            .iter()
            .map(|(u, a)| {
                (margin..a.len() - margin)
                    .map(|k| {
                        // The force chain at t − Δ, linear between samples.
                        let x = k as f64 - shift;
                        let i = x.floor();
                        let f = x - i;
                        let i = i as usize;
                        let e = a[k] - ((1.0 - f) * u[i] + f * u[i + 1]);
                        e * e
                    })
                    .sum::<f64>()
            })
            .sum()
    };
    // Half a sample between grid points: the binomial smoother passes a quarter of the signal
    // at a quarter of the sampling rate and less above, so the cost's minima are wider.
    let step = h / 2.0;
    let steps = (bound / step).floor() as i64;
    let (best, _) = (-steps..=steps)
        .map(|n| {
            let d = n as f64 * step;
            (d, cost(d))
        })
        .min_by(|x, y| x.1.total_cmp(&y.1))?;
    let delay = golden_section(
        (best - step).max(-bound),
        (best + step).min(bound),
        1e-6,
        &mut |d: f64| cost(d),
    );
    let signal: f64 = smoothed_chains
        .iter()
        .map(|(_, a)| {
            a[margin..a.len() - margin]
                .iter()
                .map(|x| x * x)
                .sum::<f64>()
        })
        .sum();
    let residual_fraction = (cost(delay) / signal).sqrt();
    (delay.abs() < 0.99 * bound
        && residual_fraction.is_finite()
        && residual_fraction <= RELATIVE_DELAY_RESIDUAL_MAX)
        .then_some(RelativeDelay {
            delay_s: delay,
            residual_fraction,
        })
}

/// The force sensor's chain of a record.
fn force_sensor_chain(r: &LagRecord) -> &[f64] {
    &r.measured.force_sensor
}

/// The accelerometers' chain of a record.
fn accelerometer_chain(r: &LagRecord) -> &[f64] {
    &r.measured.accelerometer
}

/// The two sensor chains of a record.
const CHAINS: [fn(&LagRecord) -> &[f64]; 2] = [force_sensor_chain, accelerometer_chain];

/// Both chains' residual on one record against the model acceleration through the same lag
/// `lag` (s): an upper bound of [`rigid_cost`] (which takes each chain's best lag).
pub(super) fn cost_at_lag(record: &LagRecord, h: f64, lag: f64) -> Result<f64, CalibrationError> {
    let one = std::slice::from_ref(record);
    let mut out = vec![0.0; record.reference.len()];
    let mut total = 0.0;
    for chain in CHAINS {
        total += lag_cost(one, h, lag, &chain, &mut out)?;
    }
    Ok(total)
}

/// The rigid tool's residual on one record: the sum over both chains of the squared
/// difference to the lagged model acceleration, each chain at its own best lag on this record.
pub(super) fn rigid_cost(record: &LagRecord, h: f64) -> Result<f64, CalibrationError> {
    let one = std::slice::from_ref(record);
    let mut out = vec![0.0; record.reference.len()];
    let mut total = 0.0;
    for chain in CHAINS {
        let lag = fit_lag(one, h, chain)?;
        total += lag_cost(one, h, lag, &chain, &mut out)?;
    }
    Ok(total)
}

/// Largest RMS residual of the position-referenced lag fit, as a fraction of the RMS of the
/// smoothed chain acceleration it explains, at which the measured position is taken to show
/// the tool's motion (a choice). Measured (accelerometer chain): 4.0 % on the default cell,
/// 3.8 % with servo integral action, 5.3 % with a 2 ms accelerometer latency, 4.9 % with
/// dropped samples; 12.6 % on the PyBullet arm, 65 % with the compliant tool mount, 73–80 %
/// with a structural mode between motor and flange (the position is not the tool's there).
const POSITION_FIT_RESIDUAL_MAX: f64 = 0.1;

/// The measured position's acceleration along world axis `i` over `rows`, m/s²: the central
/// second difference, zero on the first and last row.
pub(super) fn position_acceleration(log: &Log, rows: Range<usize>, i: usize, h: f64) -> Vec<f64> {
    let (start, end) = (rows.start, rows.end);
    rows.map(|k| {
        if k == start || k + 1 == end {
            0.0
        } else {
            (log.position[k + 1][i] - 2.0 * log.position[k][i] + log.position[k - 1][i]) / (h * h)
        }
    })
    .collect()
}

/// The chain lag (s) whose lagged measured-position acceleration best matches the chain's
/// measured acceleration, both smoothed by [`SMOOTHER`], in least squares over the records
/// (golden section on `[0, MAX_LAG_S]`). Independent of the identified model: on a rigid tool
/// the position's acceleration is the tool's whatever the servo does (an integrator the
/// third-order model misses, say); where the position is not the tool's (a compliant mount, a
/// structural mode between motor and flange) the fit runs to the bound.
fn position_lag(
    records: &[LagRecord],
    h: f64,
    measured: impl Fn(&LagRecord) -> &[f64],
) -> Option<f64> {
    let len = records.iter().map(|r| r.reference.len()).max().unwrap_or(0);
    let mut lagged = vec![0.0; len];
    let lag = golden_section(0.0, MAX_LAG_S, 1e-7, &mut |lag: f64| {
        position_lag_cost(records, h, lag, &measured, &mut lagged)
    });
    let residual = position_lag_cost(records, h, lag, &measured, &mut lagged);
    let signal: f64 = records
        .iter()
        .filter(|r| r.position_acceleration.len() >= 2 * SMOOTHER.len())
        .map(|r| {
            let m = measured(r);
            (3..m.len() - 3)
                .map(|k| smoothed(m, k).powi(2))
                .sum::<f64>()
        })
        .sum();
    (lag < 0.99 * MAX_LAG_S && residual <= POSITION_FIT_RESIDUAL_MAX.powi(2) * signal)
        .then_some(lag)
}

/// `x` smoothed by [`SMOOTHER`] at row `k` (at least two rows inside `x`).
fn smoothed(x: &[f64], k: usize) -> f64 {
    SMOOTHER
        .iter()
        .enumerate()
        .map(|(n, w)| w * x[k + n - 2])
        .sum()
}

/// Sum over the records of the squared difference between the smoothed measured chain
/// acceleration and the smoothed, lagged position acceleration (the first-order lag `lag`
/// exact for an acceleration linear between samples). Rows whose smoothing window reaches the
/// record's ends (no second difference there) are left out; `lagged` is scratch of the
/// longest record's length.
fn position_lag_cost(
    records: &[LagRecord],
    h: f64,
    lag: f64,
    measured: &impl Fn(&LagRecord) -> &[f64],
    lagged: &mut [f64],
) -> f64 {
    let (phi, slope_gain) = if lag > 0.0 {
        let phi = (-h / lag).exp();
        (phi, 1.0 - (lag / h) * (1.0 - phi))
    } else {
        (0.0, 1.0)
    };
    let mut total = 0.0;
    for r in records {
        let a = &r.position_acceleration;
        if a.len() < 2 * SMOOTHER.len() {
            continue;
        }
        let y = &mut lagged[..a.len()];
        y[0] = a[0];
        for k in 1..a.len() {
            y[k] = phi * y[k - 1] + (1.0 - phi) * a[k - 1] + slope_gain * (a[k] - a[k - 1]);
        }
        let m = measured(r);
        for k in 3..a.len() - 3 {
            let e = smoothed(m, k) - smoothed(y, k);
            total += e * e;
        }
    }
    total
}

/// Sum over the records of the squared difference between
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
    for r in records {
        let design_err = |source| CalibrationError::Design {
            axis: r.axis,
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
    for r in records {
        let (b, f) = r.model;
        lagged_acceleration_model(b, f, h, 0.0).map_err(|source| CalibrationError::Design {
            axis: r.axis,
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
