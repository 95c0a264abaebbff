//! Checks of the log before any estimation: non-finite values, consistency, settings, and (once
//! the noise at rest is known) saturated accelerometer channels.

use nalgebra::Vector3;

use super::CalibrationError;
use super::estimate::CalibrationSettings;
use crate::frames::Axis;
use crate::log::Log;
use crate::log::columns;

type V3 = Vector3<f64>;

/// Fewest consecutive samples at a channel's extreme that count as saturation.
const SATURATION_RUN: usize = 3;

/// Chance, per log and channel, that a healthy channel's two extremes repeat long enough to be
/// called saturated (the at-rail run, [`rail_run`]).
const RAIL_FALSE_ALARM: f64 = 1e-6;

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
            let column: Vec<f64> = acc.iter().map(|v| v[i]).collect();
            let hi = column.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lo = column.iter().copied().fold(f64::INFINITY, f64::min);
            let min_run = rail_run(&column);
            for rail in [hi, lo] {
                let mut run = 0usize;
                for (k, &v) in column.iter().enumerate() {
                    run = if v == rail { run + 1 } else { 0 };
                    if run >= min_run {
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

/// Largest median time step of a log in seconds; a larger one means `t` is in another unit.
const MAX_SAMPLE_PERIOD_S: f64 = 0.1;

/// The time column must be in seconds: a median step above 0.1 s (10 Hz) is refused, with the
/// unit it most likely is.
pub(super) fn check_time_units(log: &Log) -> Result<(), CalibrationError> {
    if log.len() < 2 {
        return Ok(());
    }
    let mut steps: Vec<f64> = log.t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let h = steps[steps.len() / 2];
    if h > MAX_SAMPLE_PERIOD_S {
        let hint = if (0.1..=100.0).contains(&h) {
            format!(" (a step of {h} looks like milliseconds: divide `t` by 1000)")
        } else if (100.0..=1e5).contains(&h) {
            format!(" (a step of {h} looks like microseconds: divide `t` by 1e6)")
        } else {
            String::new()
        };
        return Err(CalibrationError::TimeUnits { h, hint });
    }
    Ok(())
}

/// How far (in robust noise standard deviations of the first difference) a sample must sit from
/// its neighbours to be a spike, besides [`SPIKE_SPAN_FACTOR`].
const SPIKE_SIGMAS: f64 = 1e3;
/// … and how many times the column's central span (0.1 % to 99.9 % quantile).
const SPIKE_SPAN_FACTOR: f64 = 10.0;

/// An isolated force sample far outside the column's range: more than `SPIKE_SIGMAS` robust
/// noise standard deviations and `SPIKE_SPAN_FACTOR` central spans from the mean of its two
/// neighbours on each side. Physical forces of the procedure (steps, contact) stay within the
/// column's span; a corrupted sample does not.
pub(super) fn check_force_spikes(log: &Log) -> Result<(), CalibrationError> {
    let n = log.len();
    if n < 5 {
        return Ok(());
    }
    for i in 0..3 {
        let x: Vec<f64> = log.force.iter().map(|f| f[i]).collect();
        let mut sorted = x.clone();
        sorted.sort_by(f64::total_cmp);
        let q = |p: f64| sorted[((n - 1) as f64 * p).round() as usize];
        let span = q(0.999) - q(0.001);
        let mut diffs: Vec<f64> = x.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
        diffs.sort_by(f64::total_cmp);
        // Median absolute first difference of Gaussian noise of std σ is 0.954·σ.
        let sigma = diffs[diffs.len() / 2] / 0.954;
        let threshold = SPIKE_SIGMAS * sigma + SPIKE_SPAN_FACTOR * span;
        for k in 0..n {
            let neighbours: Vec<f64> = [k.wrapping_sub(2), k.wrapping_sub(1), k + 1, k + 2]
                .into_iter()
                .filter(|&m| m < n)
                .map(|m| x[m])
                .collect();
            let mut nb = neighbours;
            nb.sort_by(f64::total_cmp);
            let centre = if nb.len().is_multiple_of(2) {
                0.5 * (nb[nb.len() / 2 - 1] + nb[nb.len() / 2])
            } else {
                nb[nb.len() / 2]
            };
            if (x[k] - centre).abs() > threshold {
                return Err(CalibrationError::Spike {
                    phase: phase_of(log, k),
                    column: columns::force(Axis::ALL[i]).to_string(),
                    row: k + 1,
                    value: x[k],
                    neighbours: centre,
                    threshold,
                });
            }
        }
    }
    Ok(())
}

/// A force channel that sits at its extreme value over several consecutive samples while it
/// is not noise-free at rest (`force_var > 0`, N²) was clipped: the error names the column, the
/// value and the first such run of rows.
pub(super) fn check_force_saturation(log: &Log, force_var: &V3) -> Result<(), CalibrationError> {
    for i in 0..3 {
        if force_var[i] <= 0.0 {
            continue;
        }
        let column: Vec<f64> = log.force.iter().map(|f| f[i]).collect();
        let hi = column.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = column.iter().copied().fold(f64::INFINITY, f64::min);
        let plateau = plateau_run(&column);
        let min_rail_run = rail_run(&column);
        let mut k = 0;
        while k < column.len() {
            let start = k;
            let value = column[k];
            while k < column.len() && column[k] == value {
                k += 1;
            }
            let run = k - start;
            let at_rail = value == hi || value == lo;
            if (at_rail && run >= min_rail_run) || plateau.is_some_and(|p| run >= p) {
                return Err(CalibrationError::ForceSaturated {
                    phase: phase_of(log, start),
                    column: columns::force(Axis::ALL[i]).to_string(),
                    value,
                    samples: run,
                    first_row: start + 1,
                    last_row: k,
                });
            }
        }
    }
    Ok(())
}

/// Shortest run of equal consecutive samples, at any value, that a noisy force channel shows by
/// chance with probability below 1e-6 over the whole column (at least 8): from the fraction
/// `p` of equal consecutive pairs (median over blocks of 100 samples, so that a plateau does
/// not raise it), the least `L` with `n·p^(L−1) < 1e-6`. None when `p ≥ 0.5` (the quantum is
/// too coarse for the noise: a plateau cannot be told from a quiet signal).
fn plateau_run(column: &[f64]) -> Option<usize> {
    let fractions = block_repeat_fractions(column);
    let p = *fractions.get(fractions.len() / 2)?;
    if p >= 0.5 {
        return None;
    }
    let n = column.len() as f64;
    let mut run = 8usize;
    while n * p.powi(run as i32 - 1) >= 1e-6 {
        run += 1;
    }
    Some(run)
}

/// The fraction of equal consecutive pairs of a channel in each block of 100 samples, sorted
/// (empty for a column shorter than a block).
fn block_repeat_fractions(column: &[f64]) -> Vec<f64> {
    const BLOCK: usize = 100;
    let mut fractions: Vec<f64> = column
        .chunks(BLOCK)
        .filter(|c| c.len() == BLOCK)
        .map(|c| c.windows(2).filter(|w| w[0] == w[1]).count() as f64 / (BLOCK - 1) as f64)
        .collect();
    fractions.sort_by(f64::total_cmp);
    fractions
}

/// Shortest run at a channel's extreme (its highest or lowest value) that counts as saturation:
/// at least [`SATURATION_RUN`], and long enough that a healthy channel, repeating a reading with
/// chance `p`, shows it at either extreme with probability below [`RAIL_FALSE_ALARM`]: the least
/// `L` with `2 p^(L−1) < RAIL_FALSE_ALARM`. `p` is the mean fraction of equal consecutive pairs
/// over the channel's blocks of 100 samples, the twentieth with the most repeats left out (a
/// short clipped or quiet stretch does not raise it; a median would read the 0.3 % of a finely
/// quantised channel as 0). Three samples alone called a healthy accelerometer saturated at
/// the flat peak of a step, where its quantised readings repeated by chance (1 in ≈ 100 runs
/// of the random calibration test; p = 0.35 % there, so 4 samples now).
fn rail_run(column: &[f64]) -> usize {
    let fractions = block_repeat_fractions(column);
    let kept = &fractions[..fractions.len() - fractions.len() / 20];
    let p = if kept.is_empty() {
        0.0
    } else {
        kept.iter().sum::<f64>() / kept.len() as f64
    };
    if p <= 0.0 {
        return SATURATION_RUN;
    }
    let mut run = SATURATION_RUN;
    while 2.0 * p.powi(run as i32 - 1) >= RAIL_FALSE_ALARM && run < column.len() {
        run += 1;
    }
    run
}

/// An accelerometer channel whose output never changes over the whole log is dead (checked
/// before saturation: a constant output is at its own extreme).
pub(super) fn check_dead(log: &Log) -> Result<(), CalibrationError> {
    for (j, acc) in log.accelerometers.iter().enumerate() {
        for i in 0..3 {
            let first = acc[0][i];
            if acc.iter().all(|v| v[i] == first) {
                return Err(CalibrationError::DeadChannel {
                    phase: "(every phase)".to_string(),
                    accelerometer: j + 1,
                    axis: Axis::ALL[i],
                    reason: format!(
                        "its output is {first} V on every one of the {} rows (a dead channel: \
                         check its supply and wiring)",
                        log.len()
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Correlation of two equally long series (0 when either is constant).
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa > 0.0 && sbb > 0.0 {
        sab / (saa * sbb).sqrt()
    } else {
        0.0
    }
}

/// Correlation above which two channels follow each other.
const FOLLOWS: f64 = 0.9;
/// Correlation below which a channel does not follow.
const IGNORES: f64 = 0.5;

/// On each step record, the force axis the step excites most must be followed, with positive
/// correlation, by the same axis of every accelerometer. Diagnoses: the force channel's sign
/// reversed (every accelerometer's axis follows with correlation ≈ −1), one accelerometer
/// axis's sign reversed, or two accelerometer axes swapped (its axis does not follow but
/// another does).
pub(super) fn check_channel_map(
    log: &Log,
    steps: &[super::segments::StepRecord],
) -> Result<(), CalibrationError> {
    for step in steps {
        let rows = step.record.start..step.record.end;
        if rows.len() < 10 {
            continue;
        }
        let force: [Vec<f64>; 3] =
            std::array::from_fn(|i| rows.clone().map(|k| log.force[k][i]).collect());
        let variance = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>()
        };
        let t = (0..3)
            .max_by(|&a, &b| variance(&force[a]).total_cmp(&variance(&force[b])))
            .unwrap_or(0);
        let phase = step.record.phase.clone();
        let mut reversed = Vec::new();
        let mut problems = Vec::new();
        for (j, acc) in log.accelerometers.iter().enumerate() {
            let channels: [Vec<f64>; 3] =
                std::array::from_fn(|i| rows.clone().map(|k| acc[k][i]).collect());
            let rho: [f64; 3] = std::array::from_fn(|i| correlation(&channels[i], &force[t]));
            let axis = Axis::ALL[t];
            if rho[t] <= -FOLLOWS {
                reversed.push(j);
                problems.push(format!(
                    "accelerometer {} axis {axis} follows force column `{}` with the opposite \
                     sign (correlation {:.2}): its sign or mounting is reversed",
                    j + 1,
                    columns::force(axis),
                    rho[t]
                ));
            } else if rho[t].abs() < IGNORES
                && let Some(other) = (0..3).find(|&i| i != t && rho[i].abs() >= FOLLOWS)
            {
                problems.push(format!(
                    "accelerometer {} axis {axis} does not follow force column `{}` \
                         (correlation {:.2}) but its axis {} does ({:.2}): its channels {axis} and \
                         {} are swapped (check the column order acc{}_x acc{}_y acc{}_z)",
                    j + 1,
                    columns::force(axis),
                    rho[t],
                    Axis::ALL[other],
                    rho[other],
                    Axis::ALL[other],
                    j + 1,
                    j + 1,
                    j + 1
                ));
            }
        }
        if !log.accelerometers.is_empty() && reversed.len() == log.accelerometers.len() {
            let axis = Axis::ALL[t];
            return Err(CalibrationError::ChannelMap {
                phase,
                diagnosis: format!(
                    "force column `{}` has the opposite sign of every accelerometer's axis {axis} \
                     (all {} follow it with correlation ≤ −{FOLLOWS}): the force sensor's {axis} \
                     sign is reversed (check its wiring or the log's sign convention, SPEC §8)",
                    columns::force(axis),
                    reversed.len()
                ),
            });
        }
        if !problems.is_empty() {
            return Err(CalibrationError::ChannelMap {
                phase,
                diagnosis: problems.join("; "),
            });
        }
    }
    Ok(())
}
