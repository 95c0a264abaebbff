//! Resampling a log onto another sample period (`forcefuse observe --resample`): the observer's
//! model and gains hold for the calibration's sample period only, so a log recorded at another
//! period is put on the calibration's grid first.
//!
//! The new grid is `t₀ + i·H`, `i = 0, 1, …`, from the log's first time stamp `t₀` up to its last
//! (`H` the target period). Per column:
//!
//! - **measured signals** (`p_*`, `fx fy fz`, `tx ty tz`, `acc*`, the sensors' own time stamps
//!   `t_force t_acc*`, any extra numeric column): when the log is finer than `H`
//!   (downsampling), the mean over the window `[τ − H/2, τ + H/2]` of the piecewise-linear
//!   interpolant of the samples (an anti-alias filter: a moving average of width `H`, which also
//!   averages the noise of the samples it spans; for an integer factor `m` the weights are
//!   `1/(2m), 1/m, …, 1/m, 1/(2m)` on `m + 1` samples, centred on `τ`, so no delay is added);
//!   when the log is as coarse as `H` or coarser (upsampling), linear interpolation at `τ`.
//!   Near the ends the window shrinks symmetrically (at the first and last instant it is the
//!   sample itself), so a linear signal is reproduced exactly everywhere.
//! - **orientation** (`qw qx qy qz`): the same weights on the sign-consistent quaternions
//!   (each sample's sign chosen to agree with the previous sample's), then normalised: a
//!   normalised linear interpolation (or mean). It equals slerp at the midpoint of two samples
//!   and differs from it by `O(θ³)` rad elsewhere, `θ` the rotation between neighbouring
//!   samples (a few mrad at most for a tool arm at 8 ms).
//! - **references** (`pref_*`, `qref_*`; zero-order hold: row `k`'s reference is applied from
//!   `t_k` until the next row): the mean of the held reference over the new hold interval
//!   `[τ, τ + H)` (quaternions as above). Where that interval lies within one source interval
//!   (upsampling by an integer factor) this is the last value at or before `τ`; when
//!   downsampling it keeps the reference's integral over each new interval, which is what moves
//!   the servo: the last value alone would hold the reference of `[τ, τ + h)` for all of
//!   `[τ, τ + H)`, a lag of `(H − h)/2` (1 ms from 2 ms to 4 ms; at 300 mm/s a reference 0.3 mm
//!   behind, which the observer reads as a force: docs/reliability.md has the numbers).
//! - **`phase`**: the last value at or before `τ`.
//! - **ground truth** (`true_*`, for scoring only; estimation never reads it): the value at `τ`,
//!   linear interpolation, exact where `τ` is a sample instant (every instant, for an integer
//!   downsampling factor), not window-averaged: the truth is what the estimate at `τ` is scored
//!   against.
//!
//! Errors: linear interpolation of a sinusoid of amplitude `A` and frequency `f` sampled every
//! `h` errs by at most `A (π f h)² / 2` between samples (`h²/8 · max |y''|`: 3.2 % of `A` at
//! 10 Hz and 8 ms, 0.8 % at 5 Hz); at the sample instants it is exact. The window mean is a
//! moving average of width `H`: gain `sinc(f H)` (−0.26 % at 10 Hz, H = 4 ms; 0.64 at the new
//! Nyquist frequency 125 Hz) with nulls at multiples of `1/H` (250 Hz, 500 Hz, …): exactly the
//! components that plain decimation (keeping every `m`-th sample) would fold onto 0 Hz. It is a
//! mild anti-alias filter — noise between 125 and 250 Hz is only partly removed — chosen because
//! it adds no delay and no ringing and keeps the sample instants.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::{Log, LogError, Truth};

/// A log resampled onto another sample period, with what was done.
#[derive(Clone, Debug, PartialEq)]
pub struct Resampled {
    /// The log on the new grid.
    pub log: Log,
    /// Its ground truth on the new grid, when the source had any.
    pub truth: Option<Truth>,
    /// The source log's sample period, s (least-squares, see [`Log::timing`]).
    pub source_period_s: f64,
    /// The new sample period, s.
    pub period_s: f64,
    /// How the measured signals were resampled.
    pub method: ResampleMethod,
    /// Per new row: whether its measured signals are interpolated between two source samples
    /// (upsampling, a row between the source's instants) rather than sampled. No sensor read
    /// them: an estimator that can predict should not take them as measurements
    /// (`observer::estimate_offline_resampled` coasts through them).
    pub interpolated: Vec<bool>,
}

/// How the measured signals are taken onto the new grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResampleMethod {
    /// Downsampling: the mean of the linear interpolant over a window of the new period.
    WindowMean,
    /// Upsampling (or equal periods): linear interpolation at each new instant.
    Linear,
}

impl ResampleMethod {
    /// A short description for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Self::WindowMean => "anti-alias mean over one new sample period",
            Self::Linear => "linear interpolation",
        }
    }
}

/// Errors of [`resample`].
#[derive(Debug, thiserror::Error)]
pub enum ResampleError {
    /// The target period is not a positive finite number.
    #[error("cannot resample onto a sample period of {0} s: it must be positive and finite")]
    Period(f64),
    /// The log is unusable (its time column above all).
    #[error(transparent)]
    Log(#[from] LogError),
    /// The log spans less than one new sample period.
    #[error(
        "the log is too short to resample: {rows} rows spanning {span_s} s, less than the two \
         samples of the new period {period_s} s need (record at least {period_s} s)"
    )]
    TooShort {
        /// Rows of the source log.
        rows: usize,
        /// Time from its first to its last row, s.
        span_s: f64,
        /// The new sample period, s.
        period_s: f64,
    },
    /// The orientation turns so fast that the mean of neighbouring quaternions is not a
    /// rotation.
    #[error(
        "data row {row}: the orientation ({columns}) turns by more than 90° within one sample \
         period around t = {t} s, it cannot be resampled (check the quaternion columns)"
    )]
    Orientation {
        /// Data row (from 1) of the last source sample at or before the new instant.
        row: usize,
        /// The new instant, s.
        t: f64,
        /// The quaternion's columns.
        columns: &'static str,
    },
}

/// Relative tolerance of "the same instant": a new instant within this fraction of the source
/// period from a sample is that sample.
const SAME_INSTANT: f64 = 1e-6;

/// The weights of the source rows that make one new sample: `(row, weight)`, summing to 1.
type Weights = Vec<(usize, f64)>;

/// Resample `log` (and its `truth`) onto the grid `t₀ + i·period_s` (see the module
/// documentation for what each column gets). A log of fewer than two new samples, a period that
/// is not positive, or a log that does not validate (time not increasing, a gap) is an error.
///
/// ```
/// use forcefuse::log::{Log, resample::{resample, ResampleMethod}};
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// // 2 ms samples of a force ramp, resampled onto 4 ms.
/// let n = 11;
/// let t: Vec<f64> = (0..n).map(|k| 0.002 * k as f64).collect();
/// let log = Log {
///     force: t.iter().map(|&t| Vector3::new(100.0 * t, 0.0, -120.0)).collect(),
///     position_ref: vec![Vector3::zeros(); n],
///     position: vec![Vector3::zeros(); n],
///     orientation: vec![UnitQuaternion::identity(); n],
///     accelerometers: vec![vec![Vector3::new(2.5, 2.5, 2.0); n]],
///     t,
///     ..Log::default()
/// };
/// let out = resample(&log, None, 0.004)?;
/// assert_eq!(out.method, ResampleMethod::WindowMean);
/// assert_eq!(out.log.len(), 6);
/// assert!((out.log.force[3].x - 100.0 * 0.012).abs() < 1e-12); // a ramp is kept exactly
/// # Ok::<(), forcefuse::log::resample::ResampleError>(())
/// ```
pub fn resample(
    log: &Log,
    truth: Option<&Truth>,
    period_s: f64,
) -> Result<Resampled, ResampleError> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(ResampleError::Period(period_s));
    }
    log.validate()?;
    if let Some(truth) = truth {
        truth.validate(log.len())?;
    }
    let n = log.len();
    let span_s = log.t[n - 1] - log.t[0];
    let source_period_s = match log.timing()?.sample_period_s {
        Some(h) if span_s >= period_s * (1.0 - SAME_INSTANT) => h,
        _ => {
            return Err(ResampleError::TooShort {
                rows: n,
                span_s,
                period_s,
            });
        }
    };
    let eps = SAME_INSTANT * source_period_s.min(period_s);
    let rows = ((span_s + eps) / period_s).floor() as usize + 1;
    let grid: Vec<f64> = (0..rows).map(|i| log.t[0] + i as f64 * period_s).collect();
    let method = if period_s > source_period_s * (1.0 + crate::observer::SAMPLE_PERIOD_TOLERANCE) {
        ResampleMethod::WindowMean
    } else {
        ResampleMethod::Linear
    };
    let at_instant: Vec<Weights> = grid.iter().map(|&tau| linear(&log.t, tau, eps)).collect();
    let measured: Vec<Weights> = match method {
        ResampleMethod::Linear => at_instant.clone(),
        ResampleMethod::WindowMean => grid
            .iter()
            .map(|&tau| window_mean(&log.t, tau, period_s, eps))
            .collect(),
    };
    let held: Vec<usize> = grid.iter().map(|&tau| last_at(&log.t, tau, eps)).collect();

    let vectors = |v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
        measured
            .iter()
            .map(|w| w.iter().map(|&(k, a)| v[k] * a).sum())
            .collect()
    };
    let scalars = |v: &[f64], weights: &[Weights]| -> Vec<f64> {
        weights
            .iter()
            .map(|w| w.iter().map(|&(k, a)| v[k] * a).sum())
            .collect()
    };
    let hold_weights: Vec<Weights> = grid
        .iter()
        .map(|&tau| hold_mean(&log.t, tau, period_s, source_period_s, eps))
        .collect();
    let hold = |v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
        hold_weights
            .iter()
            .map(|w| w.iter().map(|&(k, a)| v[k] * a).sum())
            .collect()
    };

    let consistent = sign_consistent(&log.orientation);
    let orientation = quaternion_mean(&consistent, &measured, &held, &grid, "qw qx qy qz")?;
    let orientation_ref = match &log.orientation_ref {
        Some(q_ref) => {
            let consistent = sign_consistent(q_ref);
            Some(quaternion_mean(
                &consistent,
                &hold_weights,
                &held,
                &grid,
                "qref_w qref_x qref_y qref_z",
            )?)
        }
        None => None,
    };

    let out = Log {
        position_ref: hold(&log.position_ref),
        position: vectors(&log.position),
        orientation,
        orientation_ref,
        force: vectors(&log.force),
        torque: log.torque.as_deref().map(vectors),
        accelerometers: log.accelerometers.iter().map(|a| vectors(a)).collect(),
        force_time: log.force_time.as_deref().map(|t| scalars(t, &measured)),
        accelerometer_time: log
            .accelerometer_time
            .iter()
            .map(|t| t.as_deref().map(|t| scalars(t, &measured)))
            .collect(),
        phase: log
            .phase
            .as_ref()
            .map(|p| held.iter().map(|&k| p[k]).collect()),
        phase_names: log.phase_names.clone(),
        extra: log
            .extra
            .iter()
            .map(|(name, v)| (name.clone(), scalars(v, &measured)))
            .collect(),
        t: grid,
    };
    let truth = truth.map(|tr| Truth {
        contact_force: at_instant
            .iter()
            .map(|w| w.iter().map(|&(k, a)| tr.contact_force[k] * a).sum())
            .collect(),
        columns: tr
            .columns
            .iter()
            .map(|(name, v)| (name.clone(), scalars(v, &at_instant)))
            .collect(),
    });
    out.validate()?;
    if let Some(tr) = &truth {
        tr.validate(out.len())?;
    }
    let interpolated = match method {
        ResampleMethod::Linear => at_instant.iter().map(|w| w.len() > 1).collect(),
        ResampleMethod::WindowMean => vec![false; out.len()],
    };
    Ok(Resampled {
        log: out,
        truth,
        source_period_s,
        period_s,
        method,
        interpolated,
    })
}

/// Index of the last sample at or before `tau` (within `eps`); `t` increases and `tau ≥ t[0]`.
fn last_at(t: &[f64], tau: f64, eps: f64) -> usize {
    t.partition_point(|&s| s <= tau + eps).saturating_sub(1)
}

/// The quaternions with each sign chosen to agree with the previous one's.
fn sign_consistent(q: &[UnitQuaternion<f64>]) -> Vec<Quaternion<f64>> {
    let mut out: Vec<Quaternion<f64>> = Vec::with_capacity(q.len());
    for q in q {
        let q = *q.quaternion();
        let q = match out.last() {
            Some(prev) if prev.dot(&q) < 0.0 => -q,
            _ => q,
        };
        out.push(q);
    }
    out
}

/// Per new instant, the normalised weighted sum of sign-consistent quaternions.
fn quaternion_mean(
    consistent: &[Quaternion<f64>],
    weights: &[Weights],
    held: &[usize],
    grid: &[f64],
    columns: &'static str,
) -> Result<Vec<UnitQuaternion<f64>>, ResampleError> {
    let mut out = Vec::with_capacity(weights.len());
    for (i, w) in weights.iter().enumerate() {
        let q = w
            .iter()
            .fold(Quaternion::new(0.0, 0.0, 0.0, 0.0), |sum, &(k, a)| {
                sum + consistent[k] * a
            });
        // Sign-consistent neighbours are within 180° of each other, so their mean has norm
        // ≥ 1/√2 unless the rotation within one window exceeds 90°.
        let norm = q.norm();
        if norm.is_nan() || norm < std::f64::consts::FRAC_1_SQRT_2 {
            return Err(ResampleError::Orientation {
                row: held[i] + 1,
                t: grid[i],
                columns,
            });
        }
        out.push(UnitQuaternion::new_normalize(q));
    }
    Ok(out)
}

/// Weights of the mean over `[tau, tau + width)` of the zero-order-hold signal (row `k` held
/// from `t_k` to `t_{k+1}`, the last row for one source period `h`).
fn hold_mean(t: &[f64], tau: f64, width: f64, h: f64, eps: f64) -> Weights {
    let n = t.len();
    let first = last_at(t, tau, eps);
    let (a, b) = (tau, tau + width);
    let mut weights: Weights = Vec::new();
    let mut total = 0.0;
    for k in first..n {
        let start = t[k].max(a);
        let end = if k + 1 < n { t[k + 1] } else { t[k] + h }.min(b);
        if t[k] >= b - eps {
            break;
        }
        if end > start {
            weights.push((k, end - start));
            total += end - start;
        }
    }
    if total <= 0.0 {
        return vec![(first, 1.0)];
    }
    for (_, w) in &mut weights {
        *w /= total;
    }
    weights
}

/// Linear-interpolation weights at `tau` (a sample within `eps` of `tau` is taken alone).
fn linear(t: &[f64], tau: f64, eps: f64) -> Weights {
    let k = last_at(t, tau, eps);
    if (t[k] - tau).abs() <= eps || k + 1 == t.len() {
        return vec![(k, 1.0)];
    }
    let alpha = ((tau - t[k]) / (t[k + 1] - t[k])).clamp(0.0, 1.0);
    vec![(k, 1.0 - alpha), (k + 1, alpha)]
}

/// Weights of the mean over `[tau − w, tau + w]` of the piecewise-linear interpolant of the
/// samples, `w = width/2` shrunk symmetrically to stay within `[t₀, t_last]`.
fn window_mean(t: &[f64], tau: f64, width: f64, eps: f64) -> Weights {
    let (first, last) = (t[0], t[t.len() - 1]);
    let w = (0.5 * width).min(tau - first).min(last - tau);
    if w <= eps {
        return linear(t, tau, eps);
    }
    let (a, b) = (tau - w, tau + w);
    let mut weights: Weights = Vec::new();
    let mut add = |k: usize, v: f64| match weights.last_mut() {
        Some((j, x)) if *j == k => *x += v,
        _ => weights.push((k, v)),
    };
    // Intervals [t_k, t_{k+1}] that overlap [a, b].
    let start = t.partition_point(|&s| s <= a).saturating_sub(1);
    for k in start..t.len() - 1 {
        let (t0, t1) = (t[k], t[k + 1]);
        if t0 >= b {
            break;
        }
        let (u, v) = (t0.max(a), t1.min(b));
        if v <= u {
            continue;
        }
        // ∫ over [u, v] of the interpolant = (v − u)·(its value at the midpoint).
        let beta = (0.5 * (u + v) - t0) / (t1 - t0);
        let share = (v - u) / (b - a);
        add(k, share * (1.0 - beta));
        add(k + 1, share * beta);
    }
    weights
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log_at(t: Vec<f64>, f: impl Fn(f64) -> f64) -> Log {
        let n = t.len();
        Log {
            position_ref: t.iter().map(|&s| Vector3::new(f(s), 0.0, 0.0)).collect(),
            position: t.iter().map(|&s| Vector3::new(f(s), 1.0, 0.0)).collect(),
            orientation: t
                .iter()
                .map(|&s| UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5 * s))
                .collect(),
            force: t.iter().map(|&s| Vector3::new(f(s), -2.0, 3.0)).collect(),
            accelerometers: vec![vec![Vector3::new(2.5, 2.5, 2.0); n]],
            phase: Some((0..n).map(|k| u16::from(k >= n / 2)).collect()),
            phase_names: vec!["one".into(), "two".into()],
            t,
            ..Log::default()
        }
    }

    fn grid(h: f64, n: usize) -> Vec<f64> {
        (0..n).map(|k| 0.25 + h * k as f64).collect()
    }

    #[test]
    fn a_ramp_is_kept_exactly_by_both_methods() {
        for (h, target, method) in [
            (0.001, 0.004, ResampleMethod::WindowMean),
            (0.002, 0.004, ResampleMethod::WindowMean),
            (0.008, 0.004, ResampleMethod::Linear),
            (0.003, 0.004, ResampleMethod::WindowMean),
        ] {
            let log = log_at(grid(h, 401), |s| 7.0 * s - 1.0);
            let out = resample(&log, None, target).unwrap();
            assert_eq!(out.method, method);
            let span = 400.0 * h;
            assert_eq!(out.log.len(), (span / target + 1e-6).floor() as usize + 1);
            for (k, &tau) in out.log.t.iter().enumerate() {
                assert!((tau - (0.25 + target * k as f64)).abs() < 1e-12);
                assert!(
                    (out.log.force[k].x - (7.0 * tau - 1.0)).abs() < 1e-9,
                    "{h} {k}"
                );
                assert!((out.log.position[k].x - (7.0 * tau - 1.0)).abs() < 1e-9);
                assert!((out.log.force[k].y + 2.0).abs() < 1e-12);
                let yaw = out.log.orientation[k].euler_angles().2;
                assert!((yaw - 0.5 * tau).abs() < 1e-6, "{yaw} {tau}");
            }
        }
    }

    #[test]
    fn upsampled_rows_between_the_source_samples_are_flagged_interpolated() {
        // 8 ms onto 4 ms: every second new row lies between two source samples.
        let out = resample(&log_at(grid(0.008, 11), |s| s), None, 0.004).unwrap();
        assert_eq!(out.interpolated.len(), out.log.len());
        for (k, &flag) in out.interpolated.iter().enumerate() {
            assert_eq!(flag, k % 2 == 1, "row {k}");
        }
        // Downsampling averages samples: no row is interpolated.
        let out = resample(&log_at(grid(0.002, 41), |s| s), None, 0.004).unwrap();
        assert!(out.interpolated.iter().all(|&f| !f));
    }

    #[test]
    fn the_reference_is_the_mean_of_its_hold_and_the_phase_is_held() {
        // A step of the reference at 0.25 + 0.010 s (row 5 of 2 ms).
        let log = log_at(grid(0.002, 41), |s| if s >= 0.2599 { 1.0 } else { 0.0 });
        let out = resample(&log, None, 0.004).unwrap();
        // New holds [0.25 + 0.004 i, + 0.004): the one from 0.258 holds 0 for 2 ms, then 1.
        let pref: Vec<f64> = out.log.position_ref.iter().map(|p| p.x).collect();
        assert_eq!(&pref[..4], &[0.0, 0.0, 0.5, 1.0]);
        // The phase switches at source row 20 (0.29 s) = new row 10.
        let phase = out.log.phase.unwrap();
        assert_eq!(phase[9], 0);
        assert_eq!(phase[10], 1);
        // The measured force at the step is averaged over ±2 ms (anti-alias).
        let f: Vec<f64> = out.log.force.iter().map(|f| f.x).collect();
        assert_eq!(&f[1..4], &[0.0, 0.25, 1.0]);
        // Upsampling from 8 ms: each new hold lies in one source hold, the last value.
        let log = log_at(grid(0.008, 21), |s| (100.0 * s).sin());
        let out = resample(&log, None, 0.004).unwrap();
        for (k, p) in out.log.position_ref.iter().enumerate() {
            assert_eq!(p.x, log.position_ref[k / 2].x);
        }
    }

    #[test]
    fn the_window_mean_removes_what_decimation_would_alias_to_0_hz() {
        // 250 Hz sampled at 1 ms: plain decimation to 4 ms reads 1 at every new instant (an
        // alias at 0 Hz); the window mean of width 4 ms removes it.
        let w = 2.0 * std::f64::consts::PI * 250.0;
        let log = log_at(grid(0.001, 801), |s| (w * (s - 0.25)).cos());
        let out = resample(&log, None, 0.004).unwrap();
        let inner = &out.log.force[2..out.log.len() - 2];
        let worst = inner.iter().map(|f| f.x.abs()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "{worst}");
    }

    #[test]
    fn truth_is_the_value_at_the_instant() {
        let log = log_at(grid(0.002, 21), |s| s);
        let truth = Truth {
            contact_force: log
                .t
                .iter()
                .map(|&s| Vector3::new((100.0 * s).sin(), 0.0, 0.0))
                .collect(),
            columns: vec![("true_m".into(), log.t.iter().map(|&s| s * s).collect())],
        };
        let out = resample(&log, Some(&truth), 0.004).unwrap();
        let tr = out.truth.unwrap();
        for (k, &tau) in out.log.t.iter().enumerate() {
            // Every new instant is a source instant: the truth is exact.
            assert_eq!(tr.contact_force[k].x, (100.0 * log.t[2 * k]).sin());
            assert_eq!(tr.columns[0].1[k], log.t[2 * k] * log.t[2 * k]);
            assert!((tau - log.t[2 * k]).abs() < 1e-12);
        }
    }

    #[test]
    fn dropped_samples_and_jitter_are_interpolated_over() {
        let mut t = grid(0.002, 101);
        t.remove(37);
        t[50] += 0.0002;
        let log = log_at(t, |s| 3.0 * s);
        let out = resample(&log, None, 0.004).unwrap();
        for (k, &tau) in out.log.t.iter().enumerate() {
            assert!((out.log.force[k].x - 3.0 * tau).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let log = log_at(grid(0.002, 2), |s| s);
        let err = resample(&log, None, 0.004).unwrap_err();
        assert!(
            matches!(err, ResampleError::TooShort { rows: 2, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("too short"), "{err}");
        let one = log_at(grid(0.002, 1), |s| s);
        assert!(matches!(
            resample(&one, None, 0.004),
            Err(ResampleError::TooShort { rows: 1, .. })
        ));
        let mut back = log_at(grid(0.002, 20), |s| s);
        back.t[7] = back.t[5];
        let err = resample(&back, None, 0.004).unwrap_err();
        assert!(err.to_string().contains("data row 8"), "{err}");
        for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                resample(&log_at(grid(0.002, 20), |s| s), None, h),
                Err(ResampleError::Period(_))
            ));
        }
    }

    #[test]
    fn opposite_quaternion_signs_are_made_consistent() {
        let mut log = log_at(grid(0.002, 41), |s| s);
        for (k, q) in log.orientation.iter_mut().enumerate() {
            if k % 2 == 1 {
                *q = UnitQuaternion::new_unchecked(-*q.quaternion());
            }
        }
        let out = resample(&log, None, 0.004).unwrap();
        for (k, &tau) in out.log.t.iter().enumerate() {
            let yaw = out.log.orientation[k].euler_angles().2;
            assert!((yaw - 0.5 * tau).abs() < 1e-6);
        }
    }
}
