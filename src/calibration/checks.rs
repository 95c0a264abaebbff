//! Checks of the log before any estimation: non-finite values, consistency, settings, and (once
//! the noise at rest is known) saturated accelerometer channels.

use nalgebra::Vector3;

use super::CalibrationError;
use super::estimate::CalibrationSettings;
use crate::frames::Axis;
use crate::log::Log;
use crate::log::columns;

type V3 = Vector3<f64>;

/// Consecutive samples at a channel's extreme that count as saturation.
const SATURATION_RUN: usize = 3;

/// Phase name of data row `row` (0-based), for messages.
pub(super) fn phase_of(log: &Log, row: usize) -> String {
    match &log.phase {
        Some(p) => log.phase_names[p[row] as usize].clone(),
        None => "(no phase column)".to_string(),
    }
}

/// Non-finite values, named by column, row and phase; then the log's own consistency checks,
/// the accelerometer count and the settings.
pub(super) fn check_log(log: &Log, settings: &CalibrationSettings) -> Result<(), CalibrationError> {
    let n = log.len();
    let lengths_ok = log.position_ref.len() == n
        && log.position.len() == n
        && log.orientation.len() == n
        && log.force.len() == n
        && log.accelerometers.iter().all(|a| a.len() == n)
        && log.phase.as_ref().is_none_or(|p| p.len() == n);
    if lengths_ok {
        check_finite(log)?;
    }
    log.validate()?;
    if let Some(expected) = settings.expected_accelerometers
        && expected != log.accelerometer_count()
    {
        return Err(CalibrationError::AccelerometerCount {
            expected,
            found: log.accelerometer_count(),
        });
    }
    if let Some(k) = settings.servo_stiffness_n_per_m
        && !(k.is_finite() && k > 0.0)
    {
        return Err(CalibrationError::Setting {
            name: "servo_stiffness_n_per_m",
            reason: format!("must be finite and > 0, got {k}"),
        });
    }
    Ok(())
}

/// The first non-finite value of the log, row by row, named by its column. Columns must have
/// the log's length.
fn check_finite(log: &Log) -> Result<(), CalibrationError> {
    let non_finite = |column: String, row: usize, value: f64| CalibrationError::NonFinite {
        phase: phase_of(log, row),
        column,
        row: row + 1,
        value,
    };
    type Column = fn(Axis) -> &'static str;
    let vectors: [(Column, &Vec<V3>); 3] = [
        (columns::position_ref, &log.position_ref),
        (columns::position, &log.position),
        (columns::force, &log.force),
    ];
    for k in 0..log.len() {
        if !log.t[k].is_finite() {
            return Err(non_finite(columns::TIME.into(), k, log.t[k]));
        }
        for (column, col) in vectors {
            if let Some(i) = col[k].iter().position(|v| !v.is_finite()) {
                return Err(non_finite(column(Axis::ALL[i]).into(), k, col[k][i]));
            }
        }
        let q = log.orientation[k].as_ref();
        if let Some(i) = q.coords.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(columns::orientation(i).into(), k, q.coords[i]));
        }
        for (j, acc) in log.accelerometers.iter().enumerate() {
            if let Some(i) = acc[k].iter().position(|v| !v.is_finite()) {
                return Err(non_finite(
                    columns::accelerometer(j, Axis::ALL[i]),
                    k,
                    acc[k][i],
                ));
            }
        }
    }
    Ok(())
}

/// A channel that sits at its extreme value over several consecutive samples while it is not
/// noise-free (`volt_var > 0`, V², per accelerometer) is saturated.
pub(super) fn check_saturation(log: &Log, volt_var: &[V3]) -> Result<(), CalibrationError> {
    for (j, acc) in log.accelerometers.iter().enumerate() {
        for i in 0..3 {
            if volt_var[j][i] <= 0.0 {
                continue;
            }
            let hi = acc.iter().map(|v| v[i]).fold(f64::NEG_INFINITY, f64::max);
            let lo = acc.iter().map(|v| v[i]).fold(f64::INFINITY, f64::min);
            for rail in [hi, lo] {
                let mut run = 0usize;
                for (k, v) in acc.iter().enumerate() {
                    run = if v[i] == rail { run + 1 } else { 0 };
                    if run >= SATURATION_RUN {
                        return Err(CalibrationError::Saturated {
                            phase: phase_of(log, k),
                            accelerometer: j + 1,
                            axis: Axis::ALL[i],
                            value: rail,
                            samples: run,
                        });
                    }
                }
            }
        }
    }
    Ok(())
}
