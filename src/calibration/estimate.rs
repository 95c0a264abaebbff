//! The estimation steps of the calibration (SPEC §5), from a [`Log`] and its windows.
//!
//! Frames: force `u` and accelerometer voltages are in the tool frame (the accelerometer frames
//! are taken as the tool frame, paper (7)); positions and references in the world frame. The
//! gravity specific force of a static hold is `f = R_WTᵀ(−g_W)` (m/s², tool frame) from the
//! logged orientation. Uncertainties are standard errors (1σ).

use nalgebra::{DMatrix, DVector, Matrix4, Vector3, Vector4};

use super::file::{AccelerometerCalibration, Axes, AxisCalibration, Calibration, ObserverMatrices};
use super::segments::{self, ContactRecord, SegmentSource, Segmentation, StepRecord, Window};
use super::{CalibrationError, pose_label};
use crate::accel::{Accelerometer, AccelerometerFusion};
use crate::frames::{STANDARD_GRAVITY, gravity_world};
use crate::ident::{self, OeOptions, OeOrders};
use crate::log::Log;
use crate::lti::SisoSimulator;
use crate::observer::design::{lagged_acceleration_model, lagged_velocity_model};
use crate::observer::{AxisModel, AxisNoise, ObserverTuning, design_axis};

/// Choices of a calibration run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CalibrationSettings {
    /// Servo stiffness per world axis used when the log has no contact phase for that axis,
    /// N/m (the same for every axis).
    pub servo_stiffness_n_per_m: Option<f64>,
    /// Observer tuning the gains are designed with.
    pub tuning: ObserverTuning,
    /// Number of accelerometers the cell is known to carry; a log with another count is refused.
    pub expected_accelerometers: Option<usize>,
}

/// Where an axis's servo stiffness came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StiffnessSource {
    /// Measured in the contact phase.
    Contact,
    /// Given by the user (the log has no contact phase for the axis).
    Given,
}

/// How a calibration was obtained: windows and side results for the report.
#[derive(Clone, Debug, PartialEq)]
pub struct Provenance {
    /// The windows used.
    pub segmentation: Segmentation,
    /// Pose of each static hold (same order as `segmentation.statics`).
    pub static_poses: Vec<String>,
    /// Where each axis's servo stiffness came from.
    pub stiffness_source: [StiffnessSource; 3],
    /// The paper's two-pose mass (24), `|ū_z^B − ū_z^A| / g`, kg, when both poses are named.
    pub two_pose_mass_kg: Option<f64>,
    /// Static-hold noise of each accelerometer axis, m/s² (calibrated).
    pub accelerometer_noise_mps2: Vec<[f64; 3]>,
    /// Static-hold noise of the fused specific force per tool axis, m/s².
    pub fused_noise_mps2: [f64; 3],
    /// DC gain `G(1)` of each axis's identified model, and its standard error.
    pub dc_gain: [(f64, f64); 3],
    /// Reduced χ² of the mass/bias fit over the static holds.
    pub statics_chi2: f64,
}

/// Model disturbance = this factor × the RMS of the OE residual on the validation step. The
/// residual on a clean step under-states the model error the observer meets in operation
/// (other amplitudes, speeds, loads); 10× keeps the position channel from being trusted to the
/// encoder-noise level. An engineering choice, recorded here and in the report.
pub const MODEL_DISTURBANCE_FACTOR: f64 = 10.0;
/// Upper end of the sensor-lag search, s.
pub const MAX_LAG_S: f64 = 5e-3;
/// Noise floors that keep `R` positive definite for noise-free channels.
const POSITION_NOISE_FLOOR_M: f64 = 1e-9;
const ACCEL_NOISE_FLOOR_MPS2: f64 = 1e-6;
const FORCE_NOISE_FLOOR_N: f64 = 1e-6;
/// Variance floors of the least-squares weights (per sample).
const FORCE_VAR_FLOOR_N2: f64 = 1e-10;
const VOLT_VAR_FLOOR_V2: f64 = 1e-14;
/// Correlation below which an accelerometer channel counts as not responding to the step.
const DEAD_CORRELATION: f64 = 0.5;
/// Consecutive samples at a channel's extreme that count as saturation.
const SATURATION_RUN: usize = 3;
/// A noise ratio from which the report warns.
const NOISE_WARNING_RATIO: f64 = 2.0;

const AXIS_CHARS: [char; 3] = ['x', 'y', 'z'];

type V3 = Vector3<f64>;

/// Means and variances of one static hold.
#[derive(Clone, Debug)]
struct HoldStats {
    n: usize,
    force_mean: V3,
    force_var: V3,
    accel_mean: Vec<V3>,
    accel_var: Vec<V3>,
    position_var: V3,
    /// Mean of `R_WTᵀ(−g_W)` over the hold, tool frame, m/s².
    gravity: V3,
}

fn mean_var(w: &Window, f: impl Fn(usize) -> V3) -> (V3, V3) {
    let n = w.len() as f64;
    let mean = (w.start..w.end).map(&f).sum::<V3>() / n;
    let var = (w.start..w.end)
        .map(|k| {
            let d = f(k) - mean;
            d.component_mul(&d)
        })
        .sum::<V3>()
        / (n - 1.0).max(1.0);
    (mean, var)
}

fn hold_stats(log: &Log, w: &Window) -> HoldStats {
    let (force_mean, force_var) = mean_var(w, |k| log.force[k]);
    let (_, position_var) = mean_var(w, |k| log.position[k]);
    let (gravity, _) = mean_var(w, |k| {
        log.orientation[k].inverse_transform_vector(&(-gravity_world()))
    });
    let (accel_mean, accel_var) = log
        .accelerometers
        .iter()
        .map(|acc| mean_var(w, |k| acc[k]))
        .unzip();
    HoldStats {
        n: w.len(),
        force_mean,
        force_var,
        accel_mean,
        accel_var,
        position_var,
        gravity,
    }
}

/// Pooled within-hold variance over holds, weights `n − 1`.
fn pooled(holds: &[HoldStats], f: impl Fn(&HoldStats) -> V3) -> V3 {
    let dof: f64 = holds.iter().map(|s| (s.n as f64 - 1.0).max(0.0)).sum();
    holds
        .iter()
        .map(|s| f(s) * (s.n as f64 - 1.0).max(0.0))
        .sum::<V3>()
        / dof.max(1.0)
}

fn phase_of(log: &Log, row: usize) -> String {
    match &log.phase {
        Some(p) => log.phase_names[p[row] as usize].clone(),
        None => "(no phase column)".to_string(),
    }
}

/// Non-finite values, named by column, row and phase; then the log's own consistency checks.
fn check_log(log: &Log, settings: &CalibrationSettings) -> Result<(), CalibrationError> {
    let n = log.len();
    let lengths_ok = log.position_ref.len() == n
        && log.position.len() == n
        && log.orientation.len() == n
        && log.force.len() == n
        && log.accelerometers.iter().all(|a| a.len() == n)
        && log.phase.as_ref().is_none_or(|p| p.len() == n);
    if lengths_ok {
        let non_finite = |column: String, row: usize, value: f64| CalibrationError::NonFinite {
            phase: phase_of(log, row),
            column,
            row: row + 1,
            value,
        };
        let vectors: [(&str, &Vec<V3>); 3] = [
            ("pref", &log.position_ref),
            ("p", &log.position),
            ("f", &log.force),
        ];
        for k in 0..n {
            if !log.t[k].is_finite() {
                return Err(non_finite("t".into(), k, log.t[k]));
            }
            for (name, col) in vectors {
                if let Some(i) = col[k].iter().position(|v| !v.is_finite()) {
                    let column = if name == "f" {
                        format!("f{}", AXIS_CHARS[i])
                    } else {
                        format!("{name}_{}", AXIS_CHARS[i])
                    };
                    return Err(non_finite(column, k, col[k][i]));
                }
            }
            let q = log.orientation[k].as_ref();
            if let Some(i) = q.coords.iter().position(|v| !v.is_finite()) {
                return Err(non_finite("q".into(), k, q.coords[i]));
            }
            for (j, acc) in log.accelerometers.iter().enumerate() {
                if let Some(i) = acc[k].iter().position(|v| !v.is_finite()) {
                    return Err(non_finite(
                        format!("acc{}_{}", j + 1, AXIS_CHARS[i]),
                        k,
                        acc[k][i],
                    ));
                }
            }
        }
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

/// A channel that sits at its extreme value over several consecutive samples while it is not
/// noise-free (`noise_var > 0`) is saturated.
fn check_saturation(log: &Log, noise_var: &[V3]) -> Result<(), CalibrationError> {
    for (j, acc) in log.accelerometers.iter().enumerate() {
        for i in 0..3 {
            if noise_var[j][i] <= 0.0 {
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
                            axis: AXIS_CHARS[i],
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

/// Mass and bias by weighted least squares over the holds: `ū_wi = m f_wi + b_i`.
/// Returns `(m, b, cov 4×4 of [m, b], reduced χ²)`.
fn mass_and_bias(
    holds: &[HoldStats],
    windows: &[Window],
) -> Result<(f64, V3, Matrix4<f64>, f64), CalibrationError> {
    let phases = || {
        let mut names: Vec<&str> = windows.iter().map(|w| w.phase.as_str()).collect();
        names.dedup();
        names.join(", ")
    };
    let spread = (0..3)
        .map(|i| {
            let hi = holds.iter().map(|s| s.gravity[i]).fold(f64::MIN, f64::max);
            let lo = holds.iter().map(|s| s.gravity[i]).fold(f64::MAX, f64::min);
            hi - lo
        })
        .fold(0.0, f64::max);
    if holds.len() < 2 || spread < 0.5 * STANDARD_GRAVITY {
        return Err(CalibrationError::Degenerate {
            phase: phases(),
            reason: format!(
                "the static holds change the gravity seen by any tool axis by at most {spread:.2} \
                 m/s² (need ≥ {:.2}): a second pose with another axis vertical is missing, so \
                 mass and bias cannot be separated",
                0.5 * STANDARD_GRAVITY
            ),
        });
    }
    let mut normal = Matrix4::zeros();
    let mut rhs = Vector4::zeros();
    for s in holds {
        for i in 0..3 {
            let var = s.force_var[i].max(FORCE_VAR_FLOOR_N2) / s.n as f64;
            let mut a = Vector4::zeros();
            a[0] = s.gravity[i];
            a[1 + i] = 1.0;
            normal += a * a.transpose() / var;
            rhs += a * s.force_mean[i] / var;
        }
    }
    let cov = normal
        .try_inverse()
        .ok_or_else(|| CalibrationError::Degenerate {
            phase: phases(),
            reason: "mass and bias are not identifiable from the static holds".to_string(),
        })?;
    let theta = cov * rhs;
    let mut chi2 = 0.0;
    for s in holds {
        for i in 0..3 {
            let var = s.force_var[i].max(FORCE_VAR_FLOOR_N2) / s.n as f64;
            let r = s.force_mean[i] - theta[0] * s.gravity[i] - theta[1 + i];
            chi2 += r * r / var;
        }
    }
    let dof = (3 * holds.len()).saturating_sub(4).max(1) as f64;
    let chi2 = chi2 / dof;
    // Scatter between holds beyond their noise (settling, drift) widens the uncertainty.
    let cov = cov * chi2.max(1.0);
    Ok((
        theta[0],
        Vector3::new(theta[1], theta[2], theta[3]),
        cov,
        chi2,
    ))
}

/// Sensitivity of accelerometer `j`, tool axis `t` from the static holds, when their gravity
/// along `t` spans at least `g/2`: weighted least squares of `V̄_w = K f_wt + V_0`. Returns
/// `(K, se)`.
fn static_sensitivity(holds: &[HoldStats], j: usize, t: usize) -> Option<(f64, f64)> {
    let hi = holds.iter().map(|s| s.gravity[t]).fold(f64::MIN, f64::max);
    let lo = holds.iter().map(|s| s.gravity[t]).fold(f64::MAX, f64::min);
    if hi - lo < 0.5 * STANDARD_GRAVITY {
        return None;
    }
    let (mut sw, mut swx, mut swy, mut swxx, mut swxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for s in holds {
        let w = s.n as f64 / s.accel_var[j][t].max(VOLT_VAR_FLOOR_V2);
        let (x, y) = (s.gravity[t], s.accel_mean[j][t]);
        sw += w;
        swx += w * x;
        swy += w * y;
        swxx += w * x * x;
        swxy += w * x * y;
    }
    let det = sw * swxx - swx * swx;
    if det <= 0.0 {
        return None;
    }
    Some(((sw * swxy - swx * swy) / det, (sw / det).sqrt()))
}

/// Errors-in-variables slope of `φ = K y` through the origin (Deming regression), both signals
/// noisy with per-sample variances `var_phi` and `var_y`. Returns `(K, se(K), correlation)`.
fn deming_slope(phi: &[f64], y: &[f64], var_phi: f64, var_y: f64) -> (f64, f64, f64) {
    let n = phi.len() as f64;
    let syy: f64 = y.iter().map(|v| v * v).sum();
    let sff: f64 = phi.iter().map(|v| v * v).sum();
    let sfy: f64 = phi.iter().zip(y).map(|(a, b)| a * b).sum();
    let rho = if sff > 0.0 && syy > 0.0 {
        sfy / (sff * syy).sqrt()
    } else {
        0.0
    };
    let k = if var_y <= 0.0 || sfy == 0.0 {
        if syy > 0.0 { sfy / syy } else { 0.0 }
    } else {
        let lambda = var_phi / var_y;
        let d = sff - lambda * syy;
        (d + (d * d + 4.0 * lambda * sfy * sfy).sqrt()) / (2.0 * sfy)
    };
    let res: f64 = phi.iter().zip(y).map(|(a, b)| (a - k * b).powi(2)).sum();
    let signal = (syy - n * var_y).max(0.5 * syy).max(f64::MIN_POSITIVE);
    let se = (res / (n - 1.0).max(1.0) / signal).sqrt();
    (k, se, rho)
}

/// Golden-section minimum of `f` on `[lo, hi]` to `tol`.
fn golden_section(mut lo: f64, mut hi: f64, tol: f64, f: &mut impl FnMut(f64) -> f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = hi - r * (hi - lo);
    let mut x2 = lo + r * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    while hi - lo > tol {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - r * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + r * (hi - lo);
            f2 = f(x2);
        }
    }
    0.5 * (lo + hi)
}

/// One record for the lag fit: the model identified on it, its reference (offset removed) and
/// the measured acceleration (dynamic part, m/s²).
#[derive(Clone)]
struct LagRecord {
    oe_b: [f64; 3],
    oe_f: [f64; 3],
    reference: Vec<f64>,
    force_acc: Vec<f64>,
    accel_acc: Vec<f64>,
}

/// Sensor lag (s) whose lagged model accelerations, driven by each record's reference, best
/// match the measured ones (`measured(record)`) in least squares, summed over the records.
fn fit_lag(
    records: &[LagRecord],
    h: f64,
    measured: impl Fn(&LagRecord) -> &[f64],
) -> Result<f64, CalibrationError> {
    // Check each model once, so that the search's objective cannot fail.
    for (i, r) in records.iter().enumerate() {
        lagged_acceleration_model(r.oe_b, r.oe_f, h, 0.0).map_err(|source| {
            CalibrationError::Design {
                axis: AXIS_CHARS[i],
                source,
            }
        })?;
    }
    let len = records.iter().map(|r| r.reference.len()).max().unwrap_or(0);
    let mut out = vec![0.0; len];
    let mut cost = |lag: f64| -> f64 {
        let mut total = 0.0;
        for r in records {
            let out = &mut out[..r.reference.len()];
            let Ok(model) = lagged_acceleration_model(r.oe_b, r.oe_f, h, lag) else {
                return f64::INFINITY;
            };
            let Ok(mut sim) = SisoSimulator::new(&model) else {
                return f64::INFINITY;
            };
            if sim.run(&r.reference, out).is_err() {
                return f64::INFINITY;
            }
            total += out
                .iter()
                .zip(measured(r))
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
        }
        total
    };
    Ok(golden_section(0.0, MAX_LAG_S, 1e-7, &mut cost))
}

/// Ripple gain (1/s) of one sensor channel on one axis, with its standard error: on the
/// cruise of a constant-velocity sweep (rows `rows`, reference `reference` relative to its start),
/// the least-squares slope of the channel's residual against the identified model's lagged
/// acceleration, regressed on the model's lagged velocity. `measured` is the channel's
/// acceleration (m/s², dynamic part) over `rows`.
fn fit_ripple(
    log: &Log,
    rows: std::ops::Range<usize>,
    axis: usize,
    oe: ([f64; 3], [f64; 3]),
    h: f64,
    lag: f64,
    measured: &[f64],
) -> Result<(f64, f64), CalibrationError> {
    let design_err = |source| CalibrationError::Design {
        axis: AXIS_CHARS[axis],
        source,
    };
    let r0 = log.position_ref[rows.start][axis];
    let reference: Vec<f64> = rows
        .clone()
        .map(|k| log.position_ref[k][axis] - r0)
        .collect();
    let simulate = |model: crate::lti::StateSpace| -> Result<Vec<f64>, CalibrationError> {
        let mut out = vec![0.0; reference.len()];
        SisoSimulator::new(&model)
            .and_then(|mut sim| sim.run(&reference, &mut out))
            .map_err(|e| design_err(e.into()))?;
        Ok(out)
    };
    let acc = simulate(lagged_acceleration_model(oe.0, oe.1, h, lag).map_err(design_err)?)?;
    let vel = simulate(lagged_velocity_model(oe.0, oe.1, h, lag).map_err(design_err)?)?;
    // Cruise: the longest run of rows over which the reference advances by the same non-zero
    // step, from 0.1 s after it starts.
    let incr: Vec<f64> = reference.windows(2).map(|w| w[1] - w[0]).collect();
    let same = |a: f64, b: f64| a != 0.0 && (a - b).abs() <= 1e-9 * a.abs();
    let (mut best, mut run_start) = ((0, 0), 0);
    for i in 1..=incr.len() {
        if i == incr.len() || !same(incr[i], incr[i - 1]) {
            if i - run_start > best.1 - best.0 {
                best = (run_start, i);
            }
            run_start = i;
        }
    }
    let settle = (0.1 / h).round() as usize;
    let rows_used: Vec<usize> = (best.0 + 1 + settle..best.1).collect();
    let phase = format!("sweep_{}", AXIS_CHARS[axis]);
    if rows_used.len() < 10 {
        return Err(CalibrationError::Degenerate {
            phase,
            reason: "the sweep has no constant-velocity cruise to measure the ripple on".into(),
        });
    }
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for &i in &rows_used {
        let res = measured[i] - acc[i];
        sxy += res * vel[i];
        sxx += vel[i] * vel[i];
    }
    if sxx <= 0.0 {
        return Err(CalibrationError::Degenerate {
            phase,
            reason: "the model predicts no velocity on the sweep".into(),
        });
    }
    let gamma = sxy / sxx;
    let sse: f64 = rows_used
        .iter()
        .map(|&i| (measured[i] - acc[i] - gamma * vel[i]).powi(2))
        .sum();
    let se = (sse / (rows_used.len() as f64 - 1.0) / sxx).sqrt();
    Ok((gamma, se))
}

/// Fusion variances `P_j` of one tool axis from the pairwise difference variances in free
/// motion: `var(â_j − y) = P_u + P_j`, `var(â_j − â_k) = P_j + P_k` (`y` the force sensor's
/// inertial signal, `P_u` its own error variance), solved by least squares. The force sensor's
/// error is common to every `â_j − y`; attributing it to `P_u` keeps it out of the weights. With
/// one accelerometer `P_1 = var(â_1 − y)` (paper (28)). Each `P_j` is at least `floor_j`.
fn fusion_variances(diff_u: &[f64], diff_pair: &DMatrix<f64>, floor: &[f64]) -> Vec<f64> {
    let n = diff_u.len();
    if n == 1 {
        return vec![diff_u[0].max(floor[0])];
    }
    let rows = n + n * (n - 1) / 2;
    let mut a = DMatrix::zeros(rows, n + 1);
    let mut d = DVector::zeros(rows);
    for j in 0..n {
        a[(j, 0)] = 1.0;
        a[(j, 1 + j)] = 1.0;
        d[j] = diff_u[j];
    }
    let mut r = n;
    for j in 0..n {
        for k in (j + 1)..n {
            a[(r, 1 + j)] = 1.0;
            a[(r, 1 + k)] = 1.0;
            d[r] = diff_pair[(j, k)];
            r += 1;
        }
    }
    let ata = a.transpose() * &a;
    let atd = a.transpose() * d;
    let x = ata
        .lu()
        .solve(&atd)
        .unwrap_or_else(|| DVector::zeros(n + 1));
    (0..n).map(|j| x[1 + j].max(floor[j])).collect()
}

fn variance_of(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let (n, s) = values
        .clone()
        .fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    if n < 2 {
        return 0.0;
    }
    let mean = s / n as f64;
    values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)
}

/// One accelerometer's readings of row `k`, gathered into `buf`.
fn gather(log: &Log, k: usize, buf: &mut Vec<V3>) {
    buf.clear();
    buf.extend(log.accelerometers.iter().map(|a| a[k]));
}

/// Dynamic part of the force sensor's inertial signal `(u − ū)/m` and of the fused calibrated
/// accelerometers `f̂ − f̄`, rotated to world axis `i`, over `rows` (m/s²); `ū`, `f̄` are the means
/// over the static window `pre`.
fn dynamic_accelerations(
    log: &Log,
    pre: &Window,
    rows: std::ops::Range<usize>,
    i: usize,
    mass: f64,
    fusion: &AccelerometerFusion,
) -> (Vec<f64>, Vec<f64>) {
    let mut buf = Vec::with_capacity(log.accelerometer_count());
    let mut fused = |k: usize| -> V3 {
        gather(log, k, &mut buf);
        // The count matches by construction (same log).
        fusion.fuse(&buf).unwrap_or_else(|_| V3::zeros())
    };
    let n_pre = pre.len() as f64;
    let u_pre = (pre.start..pre.end).map(|k| log.force[k]).sum::<V3>() / n_pre;
    let a_pre = (pre.start..pre.end).map(&mut fused).sum::<V3>() / n_pre;
    let force = rows
        .clone()
        .map(|k| (log.orientation[k] * ((log.force[k] - u_pre) / mass))[i])
        .collect();
    let accel = rows
        .map(|k| (log.orientation[k] * (fused(k) - a_pre))[i])
        .collect();
    (force, accel)
}

/// Everything identified for one world axis (before the observer design).
struct AxisFit {
    oe: ident::OeModel,
    fit_validation: f64,
    residual_rms: f64,
    dc_gain: (f64, f64),
    lag_record: LagRecord,
}

impl AxisFit {
    /// The identified `([b1, b2, b3], [f1, f2, f3])`.
    fn polynomials(&self) -> ([f64; 3], [f64; 3]) {
        let t = self.oe.parameters();
        ([t[0], t[1], t[2]], [t[3], t[4], t[5]])
    }
}

/// DC gain `B(1)/F(1)` and its standard error from the parameter covariance.
fn dc_gain(model: &ident::OeModel) -> (f64, f64) {
    let theta = model.parameters();
    let sb: f64 = theta[..3].iter().sum();
    let sf: f64 = 1.0 + theta[3..].iter().sum::<f64>();
    let g = sb / sf;
    let grad: Vec<f64> = (0..6)
        .map(|i| if i < 3 { 1.0 / sf } else { -sb / (sf * sf) })
        .collect();
    let mut var = 0.0;
    for i in 0..6 {
        for j in 0..6 {
            var += grad[i] * model.covariance[(i, j)] * grad[j];
        }
    }
    (g, var.max(0.0).sqrt())
}

fn identify_axis(
    log: &Log,
    step: &StepRecord,
    mass: f64,
    fusion: &AccelerometerFusion,
) -> Result<AxisFit, CalibrationError> {
    let i = step.axis;
    let phase = step.record.phase.clone();
    let ident_err = |source| CalibrationError::Ident {
        phase: phase.clone(),
        axis: AXIS_CHARS[i],
        source,
    };
    let (s0, end) = (step.record.start, step.record.end);
    let [j0, j1] = step.jumps;
    let p_pre = (step.pre.start..step.pre.end)
        .map(|k| log.position[k][i])
        .sum::<f64>()
        / step.pre.len() as f64;
    let r0 = log.position_ref[s0][i];
    let u: Vec<f64> = (s0..j1).map(|k| log.position_ref[k][i] - r0).collect();
    let y: Vec<f64> = (s0..j1).map(|k| log.position[k][i] - p_pre).collect();
    let oe = ident::oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).map_err(ident_err)?;
    // Validation: the step back, from rest on the first step's plateau.
    let v0 = j1 - (j1 - j0) / 2;
    let rv = log.position_ref[v0][i];
    let pv = (v0..j1).map(|k| log.position[k][i]).sum::<f64>() / (j1 - v0) as f64;
    let uv: Vec<f64> = (v0..end).map(|k| log.position_ref[k][i] - rv).collect();
    let yv: Vec<f64> = (v0..end).map(|k| log.position[k][i] - pv).collect();
    let yv_hat = oe.simulate(&uv).map_err(ident_err)?;
    let fit_validation = ident::fit_percent(&yv, &yv_hat).map_err(ident_err)?;
    let residual_rms = (yv
        .iter()
        .zip(&yv_hat)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / yv.len() as f64)
        .sqrt();

    // Lags: the whole record, the model driven by the reference from the record's start.
    let reference: Vec<f64> = (s0..end).map(|k| log.position_ref[k][i] - r0).collect();
    let (force_acc, accel_acc) = dynamic_accelerations(log, &step.pre, s0..end, i, mass, fusion);
    // The lags are sensor properties: they are fitted with the model identified on the whole
    // record (both steps), whose acceleration is more accurate than the one-step model's.
    let position: Vec<f64> = (s0..end).map(|k| log.position[k][i] - p_pre).collect();
    let full = ident::oe(
        &reference,
        &position,
        OeOrders::new(3, 3, 1),
        &OeOptions::default(),
    )
    .map_err(ident_err)?;
    let theta_full = full.parameters();
    let (full_b, full_f) = (
        [theta_full[0], theta_full[1], theta_full[2]],
        [theta_full[3], theta_full[4], theta_full[5]],
    );
    Ok(AxisFit {
        dc_gain: dc_gain(&oe),
        oe,
        fit_validation,
        residual_rms,
        lag_record: LagRecord {
            oe_b: full_b,
            oe_f: full_f,
            reference,
            force_acc,
            accel_acc,
        },
    })
}

/// Servo stiffness `K = F / (Δr − Δp / G(1))` (N/m) from a contact record, with its standard
/// error; `F` the contact force along the axis (bias removed, gravity compensated, world).
#[allow(clippy::too_many_arguments)]
fn servo_stiffness(
    log: &Log,
    c: &ContactRecord,
    mass: f64,
    mass_std: f64,
    bias: &V3,
    bias_std: &V3,
    dc: (f64, f64),
) -> Result<(f64, f64), CalibrationError> {
    let i = c.axis;
    let contact = |k: usize| {
        let q = &log.orientation[k];
        let f = q.inverse_transform_vector(&(-gravity_world()));
        q * (log.force[k] - bias - f * mass)
    };
    let (f_mean, f_var) = mean_var(&c.hold, contact);
    let (p_hold, p_hold_var) = mean_var(&c.hold, |k| log.position[k]);
    let (p_base, p_base_var) = mean_var(&c.baseline, |k| log.position[k]);
    let (r_hold, _) = mean_var(&c.hold, |k| log.position_ref[k]);
    let (r_base, _) = mean_var(&c.baseline, |k| log.position_ref[k]);
    let (g, g_std) = dc;
    let force = f_mean[i];
    let dp = p_hold[i] - p_base[i];
    let d = (r_hold[i] - r_base[i]) - dp / g;
    let k = force / d;
    if !(k.is_finite() && k > 0.0) {
        return Err(CalibrationError::Degenerate {
            phase: c.hold.phase.clone(),
            reason: format!(
                "contact force {force:.2} N against a servo deflection {d:.3e} m gives no \
                 positive stiffness"
            ),
        });
    }
    // Force: hold mean, and the bias and mass errors (tool axes mapped to world by |R|).
    let r = log.orientation[c.hold.start].to_rotation_matrix();
    let grav = log.orientation[c.hold.start].inverse_transform_vector(&(-gravity_world()));
    let mut f_sys = 0.0;
    for t in 0..3 {
        let w = r[(i, t)].abs();
        f_sys += (w * bias_std[t]).powi(2) + (w * grav[t] * mass_std).powi(2);
    }
    let f_std = (f_var[i] / c.hold.len() as f64 + f_sys).sqrt();
    let d_var = (p_hold_var[i] / c.hold.len() as f64 + p_base_var[i] / c.baseline.len() as f64)
        / (g * g)
        + (dp * g_std / (g * g)).powi(2);
    let k_std = ((f_std / d).powi(2) + (k * d_var.sqrt() / d).powi(2)).sqrt();
    Ok((k, k_std))
}

/// Runs the whole procedure on a recorded calibration log. Reads only measured signals.
pub fn calibrate(
    log: &Log,
    settings: &CalibrationSettings,
) -> Result<(Calibration, Provenance), CalibrationError> {
    check_log(log, settings)?;
    let seg = if log.phase.is_some() {
        segments::from_phases(log)?
    } else {
        segments::detect(log)?
    };
    let h = segments::sample_period(log);
    let n_acc = log.accelerometer_count();
    let holds: Vec<HoldStats> = seg.statics.iter().map(|w| hold_stats(log, w)).collect();
    let static_poses: Vec<String> = seg
        .statics
        .iter()
        .map(|w| pose_label(&segments::mean_orientation(log, w)))
        .collect();

    // Noise at rest.
    let force_var = pooled(&holds, |s| s.force_var);
    let position_var = pooled(&holds, |s| s.position_var);
    let volt_var: Vec<V3> = (0..n_acc)
        .map(|j| pooled(&holds, |s| s.accel_var[j]))
        .collect();
    check_saturation(log, &volt_var)?;

    // Mass and bias.
    let (mass, bias, cov_mb, statics_chi2) = mass_and_bias(&holds, &seg.statics)?;
    if !(mass.is_finite() && mass > 0.0) {
        return Err(CalibrationError::Degenerate {
            phase: "pose_a, pose_b".to_string(),
            reason: format!("the static holds give a non-positive tool mass {mass:.4} kg"),
        });
    }
    let mass_std = cov_mb[(0, 0)].sqrt();
    let bias_std = Vector3::new(
        cov_mb[(1, 1)].sqrt(),
        cov_mb[(2, 2)].sqrt(),
        cov_mb[(3, 3)].sqrt(),
    );
    let two_pose_mass_kg = {
        let find = |name: &str| seg.statics.iter().position(|w| w.phase == name);
        match (find("pose_a"), find("pose_b")) {
            (Some(a), Some(b)) if seg.source == SegmentSource::PhaseColumn => {
                Some((holds[b].force_mean.z - holds[a].force_mean.z).abs() / STANDARD_GRAVITY)
            }
            _ => None,
        }
    };

    // Sensitivities (25) on the dynamic part of the step that excites each tool axis.
    let step_rot: Vec<nalgebra::Matrix3<f64>> = seg
        .steps
        .iter()
        .map(|s| {
            segments::mean_orientation(log, &s.pre)
                .to_rotation_matrix()
                .into_inner()
        })
        .collect();
    let mut sens = vec![V3::zeros(); n_acc];
    let mut sens_std = vec![V3::zeros(); n_acc];
    for t in 0..3 {
        // Step whose world axis maps best onto tool axis t.
        let (si, align) = (0..3)
            .map(|s| (s, step_rot[s][(seg.steps[s].axis, t)].abs()))
            .fold((0, -1.0), |best, c| if c.1 > best.1 { c } else { best });
        let step = &seg.steps[si];
        if align < 0.9 {
            return Err(CalibrationError::Degenerate {
                phase: step.record.phase.clone(),
                reason: format!(
                    "no step moves along tool axis {} (best alignment {align:.2})",
                    AXIS_CHARS[t]
                ),
            });
        }
        let pre = &step.pre;
        let u_pre = (pre.start..pre.end).map(|k| log.force[k][t]).sum::<f64>() / pre.len() as f64;
        let rows = (step.jumps[0] - 1)..step.record.end;
        let y: Vec<f64> = rows
            .clone()
            .map(|k| (log.force[k][t] - u_pre) / mass)
            .collect();
        for j in 0..n_acc {
            let acc = &log.accelerometers[j];
            let v_pre = (pre.start..pre.end).map(|k| acc[k][t]).sum::<f64>() / pre.len() as f64;
            let phi: Vec<f64> = rows.clone().map(|k| acc[k][t] - v_pre).collect();
            let dead = |reason: String| CalibrationError::DeadChannel {
                phase: step.record.phase.clone(),
                accelerometer: j + 1,
                axis: AXIS_CHARS[t],
                reason,
            };
            if phi.iter().all(|&v| v == phi[0]) {
                return Err(dead("its output is constant through the step".to_string()));
            }
            let (k, se, rho) = deming_slope(&phi, &y, volt_var[j][t], force_var[t] / mass / mass);
            if rho < DEAD_CORRELATION || k.is_nan() || k <= 0.0 {
                return Err(dead(format!(
                    "its output does not follow the force sensor's inertial signal \
                     (correlation {rho:.2})"
                )));
            }
            let se_dyn = (se * se + (k * mass_std / mass).powi(2)).sqrt();
            // Axes whose gravity changes between the holds also give `K` from the statics:
            // weighted regression of the hold means on the gravity, combined by inverse
            // variance with the dynamic estimate.
            let (k, se_k) = match static_sensitivity(&holds, j, t) {
                Some((ks, ss)) => {
                    let (wd, ws) = (1.0 / (se_dyn * se_dyn), 1.0 / (ss * ss));
                    ((wd * k + ws * ks) / (wd + ws), (1.0 / (wd + ws)).sqrt())
                }
                None => (k, se_dyn),
            };
            sens[j][t] = k;
            sens_std[j][t] = se_k;
        }
    }

    // Offsets (19), (23): weighted mean over the holds of V̄ − K f.
    let mut offset = vec![V3::zeros(); n_acc];
    let mut offset_std = vec![V3::zeros(); n_acc];
    for j in 0..n_acc {
        for t in 0..3 {
            let (mut sw, mut swx) = (0.0, 0.0);
            for s in &holds {
                let g = s.gravity[t];
                let var = s.accel_var[j][t].max(VOLT_VAR_FLOOR_V2) / s.n as f64
                    + (g * sens_std[j][t]).powi(2);
                sw += 1.0 / var;
                swx += (s.accel_mean[j][t] - sens[j][t] * g) / var;
            }
            offset[j][t] = swx / sw;
            offset_std[j][t] = (1.0 / sw).sqrt();
        }
    }
    let accelerometers: Vec<Accelerometer> = (0..n_acc)
        .map(|j| Accelerometer::new(j + 1, sens[j], offset[j]))
        .collect::<Result<_, _>>()
        .map_err(|e| CalibrationError::Degenerate {
            phase: "step_x, step_y, step_z".to_string(),
            reason: e.to_string(),
        })?;
    // Calibrated static noise, (m/s²)².
    let acc_noise_var: Vec<V3> = (0..n_acc)
        .map(|j| volt_var[j].component_div(&sens[j].component_mul(&sens[j])))
        .collect();

    // Fusion variances (28) in free motion: every step record after its first jump.
    let mut p_fusion = vec![V3::zeros(); n_acc];
    for t in 0..3 {
        let mut diff_u = vec![0.0; n_acc];
        let mut pair = DMatrix::zeros(n_acc, n_acc);
        let rows = || {
            seg.steps
                .iter()
                .flat_map(|s| s.jumps[0]..s.record.end)
                .collect::<Vec<_>>()
        };
        let rows = rows();
        let cal = |j: usize, k: usize| {
            accelerometers[j].specific_force_tool(&log.accelerometers[j][k])[t]
        };
        for j in 0..n_acc {
            diff_u[j] = variance_of(
                rows.iter()
                    .map(|&k| cal(j, k) - (log.force[k][t] - bias[t]) / mass),
            );
            for l in (j + 1)..n_acc {
                pair[(j, l)] = variance_of(rows.iter().map(|&k| cal(j, k) - cal(l, k)));
            }
        }
        let floor: Vec<f64> = (0..n_acc)
            .map(|j| acc_noise_var[j][t].max(ACCEL_NOISE_FLOOR_MPS2.powi(2)))
            .collect();
        for (j, p) in fusion_variances(&diff_u, &pair, &floor)
            .into_iter()
            .enumerate()
        {
            p_fusion[j][t] = p;
        }
    }
    let fusion = AccelerometerFusion::new(accelerometers, &p_fusion).map_err(|e| {
        CalibrationError::Degenerate {
            phase: "step_x, step_y, step_z".to_string(),
            reason: e.to_string(),
        }
    })?;
    // Fused static noise per tool axis.
    let fused_holds: Vec<(V3, usize)> = seg
        .statics
        .iter()
        .map(|w| {
            let (_, var) = mean_var(w, |k| {
                let mut b = Vec::with_capacity(n_acc);
                gather(log, k, &mut b);
                fusion.fuse(&b).unwrap_or_else(|_| V3::zeros())
            });
            (var, w.len())
        })
        .collect();
    let dof: f64 = fused_holds.iter().map(|(_, n)| *n as f64 - 1.0).sum();
    let fused_var = fused_holds
        .iter()
        .map(|(v, n)| v * (*n as f64 - 1.0))
        .sum::<V3>()
        / dof.max(1.0);

    // Per world axis: OE, lags, stiffness, noise, observer.
    let mut axes = Vec::with_capacity(3);
    let mut stiffness_source = [StiffnessSource::Contact; 3];
    let mut dc_gains = [(1.0, 0.0); 3];
    let mut warnings = Vec::new();
    let fits: Vec<AxisFit> = seg
        .steps
        .iter()
        .map(|step| identify_axis(log, step, mass, &fusion))
        .collect::<Result<_, _>>()?;
    // One lag per sensor chain, from the three step records together.
    let lag_records: Vec<LagRecord> = fits.iter().map(|f| f.lag_record.clone()).collect();
    let force_lag = fit_lag(&lag_records, h, |r| &r.force_acc)?;
    let accel_lag = fit_lag(&lag_records, h, |r| &r.accel_acc)?;
    // Ripple gains per axis from the constant-velocity sweeps (zero, with a warning, without).
    let mut ripple = [((0.0, 0.0), (0.0, 0.0)); 3];
    let segments = log.segments();
    for (i, fit) in fits.iter().enumerate() {
        let name = format!("sweep_{}", AXIS_CHARS[i]);
        let Some(sweep) = segments.iter().find(|s| s.name == name) else {
            warnings.push(format!(
                "no {name} phase: the observer cannot correct the sensors' constant-velocity \
                 ripple on axis {} (expect a small velocity-proportional bias)",
                AXIS_CHARS[i]
            ));
            continue;
        };
        let pre = Window {
            phase: name.clone(),
            start: sweep.start.saturating_sub((0.3 / h).round() as usize),
            end: sweep.start,
        };
        let rows = sweep.start..sweep.end;
        let (force_acc, accel_acc) =
            dynamic_accelerations(log, &pre, rows.clone(), i, mass, &fusion);
        let oe = fit.polynomials();
        let force_gamma = fit_ripple(log, rows.clone(), i, oe, h, force_lag, &force_acc)?;
        let accel_gamma = fit_ripple(log, rows, i, oe, h, accel_lag, &accel_acc)?;
        ripple[i] = (force_gamma, accel_gamma);
    }
    for (i, fit) in fits.iter().enumerate() {
        dc_gains[i] = fit.dc_gain;
        let contact = seg.contacts.iter().find(|c| c.axis == i);
        let (k_servo, k_std) = match (contact, settings.servo_stiffness_n_per_m) {
            (Some(c), _) => {
                let (k, s) =
                    servo_stiffness(log, c, mass, mass_std, &bias, &bias_std, fit.dc_gain)?;
                (Some(k), Some(s))
            }
            (None, Some(_)) => {
                stiffness_source[i] = StiffnessSource::Given;
                (None, None)
            }
            (None, None) => {
                return Err(CalibrationError::StiffnessMissing {
                    axis: AXIS_CHARS[i],
                });
            }
        };
        let k_design = k_servo
            .or(settings.servo_stiffness_n_per_m)
            .unwrap_or(f64::NAN);
        // Tool axis that carries world axis i in this record's pose.
        let t = (0..3)
            .max_by(|&a, &b| {
                step_rot[i][(i, a)]
                    .abs()
                    .total_cmp(&step_rot[i][(i, b)].abs())
            })
            .unwrap_or(i);
        let noise = AxisNoise {
            position_std_m: position_var[i].sqrt().max(POSITION_NOISE_FLOOR_M),
            acceleration_std_mps2: fused_var[t].sqrt().max(ACCEL_NOISE_FLOOR_MPS2),
            force_std_n: force_var[t].sqrt().max(FORCE_NOISE_FLOOR_N),
            model_disturbance_std_m: (MODEL_DISTURBANCE_FACTOR * fit.residual_rms)
                .max(POSITION_NOISE_FLOOR_M),
        };
        let (oe_b, oe_f) = fit.polynomials();
        let model = AxisModel {
            sample_period: h,
            oe_b,
            oe_f,
            servo_stiffness: k_design,
            tool_mass: mass,
            force_sensor_lag: force_lag,
            accelerometer_lag: accel_lag,
            force_sensor_ripple: ripple[i].0.0,
            accelerometer_ripple: ripple[i].1.0,
        };
        let design = design_axis(&model, &noise, &settings.tuning).map_err(|source| {
            CalibrationError::Design {
                axis: AXIS_CHARS[i],
                source,
            }
        })?;
        if fit.fit_validation < 99.5 {
            warnings.push(format!(
                "axis {}: OE validation fit {:.3} % is below 99.5 %",
                AXIS_CHARS[i], fit.fit_validation
            ));
        }
        if stiffness_source[i] == StiffnessSource::Given {
            warnings.push(format!(
                "axis {}: no contact phase; the observer uses the given servo stiffness {:.4e} N/m",
                AXIS_CHARS[i], k_design
            ));
        }
        axes.push(AxisCalibration {
            oe_b,
            oe_f,
            oe_b_std: [fit.oe.std_dev[0], fit.oe.std_dev[1], fit.oe.std_dev[2]],
            oe_f_std: [fit.oe.std_dev[3], fit.oe.std_dev[4], fit.oe.std_dev[5]],
            oe_fit_percent: fit.fit_validation,
            oe_fit_estimation_percent: fit.oe.fit_percent,
            servo_stiffness_n_per_m: k_servo,
            servo_stiffness_std_n_per_m: k_std,
            force_sensor_lag_s: force_lag,
            accelerometer_lag_s: accel_lag,
            force_sensor_ripple_per_s: ripple[i].0.0,
            accelerometer_ripple_per_s: ripple[i].1.0,
            noise,
            observer: ObserverMatrices::from_design(&design),
        });
    }
    if statics_chi2 > 4.0 {
        warnings.push(format!(
            "static holds disagree beyond their noise (reduced χ² {statics_chi2:.1}); mass and \
             bias uncertainties are widened accordingly"
        ));
    }
    let accelerometer_noise_mps2: Vec<[f64; 3]> = acc_noise_var
        .iter()
        .map(|v| [v.x.sqrt(), v.y.sqrt(), v.z.sqrt()])
        .collect();
    if n_acc >= 2 {
        for t in 0..3 {
            for j in 0..n_acc {
                let others: Vec<f64> = (0..n_acc)
                    .filter(|&l| l != j)
                    .map(|l| accelerometer_noise_mps2[l][t])
                    .collect();
                let best = others.iter().copied().fold(f64::INFINITY, f64::min);
                let ratio = accelerometer_noise_mps2[j][t] / best;
                if ratio >= NOISE_WARNING_RATIO {
                    warnings.push(format!(
                        "accelerometer {} {} noise {:.1}× the others ({:.4} vs {:.4} m/s² at rest); \
                         fusion weight {:.2}",
                        j + 1,
                        AXIS_CHARS[t],
                        ratio,
                        accelerometer_noise_mps2[j][t],
                        best,
                        fusion.weights()[j][t]
                    ));
                }
            }
        }
    }
    let [x, y, z]: [AxisCalibration; 3] = axes
        .try_into()
        .map_err(|_| CalibrationError::Segmentation("three axes".to_string()))?;
    let robot_time_s = log.t[log.len() - 1] - log.t[0] + h;
    let calibration = Calibration {
        sample_period_s: h,
        mass_kg: mass,
        mass_std_kg: mass_std,
        force_bias_n: bias.into(),
        force_bias_std_n: bias_std.into(),
        force_noise_std_n: force_var.map(f64::sqrt).into(),
        robot_time_s,
        tuning: settings.tuning,
        accelerometer: (0..n_acc)
            .map(|j| AccelerometerCalibration {
                sensitivity_v_per_mps2: sens[j].into(),
                sensitivity_std_v_per_mps2: sens_std[j].into(),
                offset_v: offset[j].into(),
                offset_std_v: offset_std[j].into(),
                fusion_variance: p_fusion[j].into(),
                noise_std_v: volt_var[j].map(f64::sqrt).into(),
            })
            .collect(),
        axis: Axes { x, y, z },
        warnings,
    };
    let provenance = Provenance {
        segmentation: seg,
        static_poses,
        stiffness_source,
        two_pose_mass_kg,
        accelerometer_noise_mps2,
        fused_noise_mps2: fused_var.map(f64::sqrt).into(),
        dc_gain: dc_gains,
        statics_chi2,
    };
    Ok((calibration, provenance))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deming_recovers_slope_with_noisy_regressor() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise_y = Normal::new(0.0, 0.3).unwrap();
        let noise_phi = Normal::new(0.0, 0.01).unwrap();
        let k_true = 0.05;
        let n = 4000;
        let truth: Vec<f64> = (0..n).map(|k| 3.0 * (k as f64 * 0.05).sin()).collect();
        let y: Vec<f64> = truth.iter().map(|t| t + noise_y.sample(&mut rng)).collect();
        let phi: Vec<f64> = truth
            .iter()
            .map(|t| k_true * t + noise_phi.sample(&mut rng))
            .collect();
        let (k, se, _) = deming_slope(&phi, &y, 1e-4, 0.09);
        // Plain least squares of φ on y is attenuated by 4.5 / (4.5 + 0.09) ≈ 2 %.
        let ols = phi.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>()
            / y.iter().map(|b| b * b).sum::<f64>();
        assert!((ols / k_true - 1.0).abs() > 0.01, "ols {ols}");
        assert!(
            (k / k_true - 1.0).abs() < 4.0 * se / k_true + 1e-3,
            "k {k} se {se}"
        );
    }

    #[test]
    fn golden_section_finds_parabola_minimum() {
        let x = golden_section(0.0, 5e-3, 1e-9, &mut |x: f64| (x - 7.96e-4).powi(2));
        assert!((x - 7.96e-4).abs() < 1e-8);
    }

    #[test]
    fn fusion_variances_separate_common_error() {
        // True P: force 0.09, accelerometers 0.0036 and 0.0144.
        let (pu, p1, p2) = (0.09, 0.0036, 0.0144);
        let mut pair = DMatrix::zeros(2, 2);
        pair[(0, 1)] = p1 + p2;
        let p = fusion_variances(&[pu + p1, pu + p2], &pair, &[1e-6, 1e-6]);
        assert!(
            (p[0] - p1).abs() < 1e-12 && (p[1] - p2).abs() < 1e-12,
            "{p:?}"
        );
    }
}
