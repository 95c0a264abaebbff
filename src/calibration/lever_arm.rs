//! Step: where each accelerometer sits on the tool, its lever arm `r` from the point whose
//! specific force the force sensor's inertial signal measures (the tool's centre of mass; tool
//! frame, m), from the reorientations of the calibration log. In free motion the force sensor
//! reads `m f_c` (`f_c` the specific force at the centre of mass) and an accelerometer at `r`
//! from it reads `f_c + α × r + ω × (ω × r)` (tool frame: the body angular velocity `ω`, rad/s,
//! and acceleration `α`, rad/s²). Their difference carries no gravity and no translation: the
//! holds cannot show `r` (`ω = α = 0`), the reorientations can. With the sensitivities, offsets,
//! mounting, mass and bias of the steps before, each sample of a reorientation gives three
//! linear equations in `r`:
//!
//! ```text
//! f_k − (u_k − b) / m + (τ_u − τ_a) ω_k × f_k = ([α_k]× + [ω_k]×²) r + [ω_k]× s
//! ```
//!
//! `f_k` the accelerometer's calibrated reading, `u_k` the force reading, `τ_u`, `τ_a` the
//! calibrated lags of the two sensor chains (the force sensor lags the turning gravity vector by
//! `τ_u − τ_a` more, `ḟ ≈ −ω × f`). `ω` and `α` come from the measured orientations by central
//! differences over `±m` samples (10 ms). The accelerometer samples the instantaneous `α`, not
//! the differences' mean: an orientation servo tracking a reference held over each sample period
//! accelerates in a ripple within the period whose sampled part is proportional to the angular
//! velocity (as a held position reference's, `observer::design::held_reference_ripple`), hence
//! the free `s` (`γ r` for a sampled ripple `γ ω`; without it the lever arm of the
//! accelerometer-position world comes out 11 mm off along x, 7 of its standard errors). The
//! tool-frame origin's own motion is not needed (differencing the measured positions twice
//! took the arm's lever arms 35 mm off along z: its joint servo's vibration). The least-squares
//! solution and its standard errors are the result; the errors are heteroscedasticity- and
//! autocorrelation-consistent (Newey–West, Bartlett weights over 4 stencils: the stencils make
//! neighbouring rows correlated). Where the reorientations do not determine `r` (no rotation,
//! or about one axis only), its standard error says so and no lever arm is written.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

use super::file::Calibration;
use crate::log::Log;

/// A lever arm: position and standard errors, tool frame, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LeverArm {
    pub position: Vector3<f64>,
    pub std: Vector3<f64>,
}

/// Half-width of the difference stencils, s.
const STENCIL_S: f64 = 0.01;

/// A sample enters where the tool turns at least this fast (rad/s) or accelerates its turn at
/// least this much (rad/s²): the rotational specific force is then above the noise of one
/// sample at a lever arm of a few centimetres.
const MIN_RATE_RAD_PER_S: f64 = 0.2;
const MIN_ANGULAR_ACCELERATION_RAD_PER_S2: f64 = 1.0;

/// Least samples of rotation for a solution.
const MIN_SAMPLES: usize = 50;

/// A lever arm is written only where every coordinate is known to this (m): beyond it the
/// reorientations do not determine it.
const MAX_STD_M: f64 = 0.01;

/// The skew matrix `[v]×` with `[v]× x = v × x`.
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Body angular velocity (tool frame, rad/s) over `from → to`: the rotation vector of
/// `R_fromᵀ R_to` over the time between (the same in either frame: a rotation leaves its axis).
fn body_rate(from: &UnitQuaternion<f64>, to: &UnitQuaternion<f64>, dt: f64) -> Vector3<f64> {
    (from.inverse() * to).scaled_axis() / dt
}

/// One sample's three equations: its row index in the log, the regressor
/// `[[α]× + [ω]×², [ω]×]` of `(r, s)` and the left-hand side.
type Row = (usize, SMatrix<f64, 3, 6>, Vector3<f64>);

/// The rows of every free-motion sample of `log` where the tool turns, per accelerometer (log
/// order), and the stencil half-width `m` (samples).
fn equations(calibration: &Calibration, log: &Log) -> Option<(Vec<Vec<Row>>, usize)> {
    let h = calibration.sample_period_s;
    let sensors = calibration.sensor_model().ok()?;
    let accelerometers = sensors.fusion.accelerometers();
    if accelerometers.len() != log.accelerometer_count() {
        return None;
    }
    let lag = |f: fn(&crate::observer::design::SensorChannels) -> f64| {
        calibration
            .axis
            .iter()
            .map(|(_, a)| f(&a.sensors))
            .sum::<f64>()
            / 3.0
    };
    let lag_difference = lag(|s| s.force_sensor_lag) - lag(|s| s.accelerometer_lag);
    let m = ((STENCIL_S / h).round() as usize).max(1);
    let n = log.len();
    let span = m as f64 * h;
    let in_contact = |k: usize| {
        log.phase.as_ref().is_some_and(|p| {
            log.phase_names
                .get(p[k] as usize)
                .is_some_and(|name| name.starts_with("contact"))
        })
    };
    let mut out = vec![Vec::new(); accelerometers.len()];
    if n <= 2 * m {
        return Some((out, m));
    }
    for k in m..n - m {
        if in_contact(k) {
            continue;
        }
        let (before, at, after) = (
            &log.orientation[k - m],
            &log.orientation[k],
            &log.orientation[k + m],
        );
        let w_in = body_rate(before, at, span);
        let w_out = body_rate(at, after, span);
        let omega = (w_in + w_out) / 2.0;
        let alpha = (w_out - w_in) / span;
        if omega.norm() < MIN_RATE_RAD_PER_S && alpha.norm() < MIN_ANGULAR_ACCELERATION_RAD_PER_S2 {
            continue;
        }
        let force_sensor = (log.force[k] - sensors.force_bias) / sensors.mass;
        let w = skew(&omega);
        let mut regressor = SMatrix::<f64, 3, 6>::zeros();
        regressor
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(skew(&alpha) + w * w));
        regressor.fixed_view_mut::<3, 3>(0, 3).copy_from(&w);
        for (j, acc) in accelerometers.iter().enumerate() {
            let f = acc.specific_force_tool(&log.accelerometers[j][k]);
            let lhs = f - force_sensor + omega.cross(&f) * lag_difference;
            if lhs.iter().all(|v| v.is_finite()) && regressor.iter().all(|v| v.is_finite()) {
                out[j].push((k, regressor, lhs));
            }
        }
    }
    Some((out, m))
}

/// Per accelerometer (log order) its lever arm, `None` where the log's reorientations do not
/// determine it (fewer than [`MIN_SAMPLES`] samples of rotation, or a standard error above
/// [`MAX_STD_M`] on some coordinate).
pub(super) fn lever_arms(calibration: &Calibration, log: &Log) -> Vec<Option<LeverArm>> {
    let n = calibration.accelerometer.len();
    let Some((all, m)) = equations(calibration, log) else {
        return vec![None; n];
    };
    all.iter().map(|rows| solve(rows, 4 * m)).collect()
}

/// Least squares over the rows `(k, A_k, y_k)`: `x = (Σ AᵀA)⁻¹ Σ Aᵀy` with `x = (r, s)`; its
/// covariance `N⁻¹ S N⁻¹` (`N = Σ AᵀA`) with `S` the Newey–West estimate over `lags` samples of
/// the scores `g_k = A_kᵀ e_k` (`e_k` the residuals); the lever arm is `r`.
fn solve(rows: &[Row], lags: usize) -> Option<LeverArm> {
    if rows.len() < MIN_SAMPLES {
        return None;
    }
    let mut normal = SMatrix::<f64, 6, 6>::zeros();
    let mut rhs = SVector::<f64, 6>::zeros();
    for (_, a, y) in rows {
        normal += a.transpose() * a;
        rhs += a.transpose() * y;
    }
    let chol = normal.cholesky()?;
    let x = chol.solve(&rhs);
    let scores: Vec<(usize, SVector<f64, 6>)> = rows
        .iter()
        .map(|(k, a, y)| (*k, a.transpose() * (y - a * x)))
        .collect();
    let mut meat = SMatrix::<f64, 6, 6>::zeros();
    for (i, (k, g)) in scores.iter().enumerate() {
        meat += g * g.transpose();
        // Earlier rows within `lags` samples of this one (rows are in sample order).
        for (l, g_l) in scores[..i]
            .iter()
            .rev()
            .take_while(|(kl, _)| k - kl <= lags)
        {
            let weight = 1.0 - (k - l) as f64 / (lags + 1) as f64;
            meat += (g * g_l.transpose() + g_l * g.transpose()) * weight;
        }
    }
    let inverse = chol.inverse();
    let covariance = inverse * meat * inverse;
    let position: Vector3<f64> = x.fixed_rows::<3>(0).into_owned();
    let std = Vector3::from_fn(|i, _| covariance[(i, i)].sqrt());
    let determined = std.iter().all(|s| s.is_finite() && *s <= MAX_STD_M)
        && position.iter().all(|v| v.is_finite());
    determined.then_some(LeverArm { position, std })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The regressor reproduces the rotational specific force `α × r + ω × (ω × r)`.
    #[test]
    fn the_regressor_is_the_rotational_specific_force() {
        let omega = Vector3::new(0.3, -1.2, 0.7);
        let alpha = Vector3::new(-2.0, 0.5, 1.5);
        let r = Vector3::new(0.05, -0.02, 0.15);
        let w = skew(&omega);
        let lhs = (skew(&alpha) + w * w) * r;
        let rhs = alpha.cross(&r) + omega.cross(&omega.cross(&r));
        assert!((lhs - rhs).norm() < 1e-14);
    }

    /// A rotation about one axis cannot show the lever arm's component along it: no solution.
    #[test]
    fn a_turn_about_one_axis_does_not_determine_the_lever_arm() {
        let r = Vector3::new(0.05, 0.0, 0.15);
        let rows: Vec<_> = (0..200)
            .map(|k| {
                let t = k as f64 * 0.004;
                let omega = Vector3::new(0.0, 0.0, (3.0 * t).sin());
                let alpha = Vector3::new(0.0, 0.0, 3.0 * (3.0 * t).cos());
                let w = skew(&omega);
                let rotational = skew(&alpha) + w * w;
                let mut a = SMatrix::<f64, 3, 6>::zeros();
                a.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotational);
                a.fixed_view_mut::<3, 3>(0, 3).copy_from(&w);
                let noise =
                    Vector3::new((k as f64 * 1.7).sin(), (k as f64 * 2.3).cos(), 0.0) * 0.05;
                (k, a, rotational * r + noise)
            })
            .collect();
        assert!(solve(&rows, 12).is_none());
    }
}
