//! Step: stiffness (SPEC §5 step 8). Per world axis the servo stiffness `K` (N/m) from the
//! axis's contact record, `K = F / (Δr − Δp / G(1))` with `F` the contact force along the axis
//! (bias removed, gravity compensated, world frame); without a contact record the stiffness the
//! user gave.
//!
//! A servo with integral action has no static deflection: under the held contact force its
//! deflection `r − p` decays over the hold instead of standing at `F/K`. That is detected (the
//! deflection at the end of the hold below a quarter of that at its start, the start's well above
//! the position noise) and reported, and the observer is designed without a static contact
//! coupling (`K = ∞`) instead of with the absurd or negative `F/d` that the left-over deflection
//! and the model's DC-gain error would give.

use super::CalibrationError;
use super::estimate::{CalibrationSettings, StiffnessSource};
use super::robot_models::RobotModels;
use super::segments::{ContactRecord, Segmentation};
use super::statics::Statics;
use crate::frames::Axis;
use crate::frames::gravity_world;
use crate::log::Log;
use crate::phase::Phase;
use crate::stats::{Estimate, mean_var};

/// The servo stiffness of one world axis.
#[derive(Clone, Copy, Debug)]
pub(super) struct AxisStiffness {
    /// Measured in the contact record, N/m; `None` when the stiffness was given.
    pub measured: Option<Estimate>,
    /// The stiffness the observer is designed with, N/m.
    pub design_n_per_m: f64,
    /// Where it came from.
    pub source: StiffnessSource,
}

/// The servo stiffness of the three world axes.
#[derive(Clone, Copy, Debug)]
pub(super) struct Stiffness {
    /// World x, y, z.
    pub axes: [AxisStiffness; 3],
    /// With one contact loading every axis: the largest cross-axis motion the identification
    /// steps show, as a fraction of the step (axis stepped, axis moved, fraction), when it
    /// exceeds [`CROSS_COUPLING_WARNING`]; the stiffnesses then carry that coupling.
    pub cross_coupling: Option<(Axis, Axis, f64)>,
}

/// Cross-axis motion in a step, as a fraction of the step, above which one press loading every
/// axis is reported as not separating the axes' stiffnesses.
pub(super) const CROSS_COUPLING_WARNING: f64 = 0.01;

/// The servo stiffness of every axis, from its contact record or the settings.
pub(super) fn stiffness(
    log: &Log,
    seg: &Segmentation,
    models: &RobotModels,
    statics: &Statics,
    settings: &CalibrationSettings,
) -> Result<Stiffness, CalibrationError> {
    let axis = |i: usize| -> Result<AxisStiffness, CalibrationError> {
        let contact = seg.contacts.iter().find(|c| c.axis.index() == i);
        match (contact, settings.servo_stiffness_n_per_m) {
            (Some(c), _) if deflection_decays(log, c) => Ok(AxisStiffness {
                measured: None,
                design_n_per_m: f64::INFINITY,
                source: StiffnessSource::NoStaticCompliance,
            }),
            (Some(c), _) => {
                let k = servo_stiffness(log, c, statics, models.axes[i].dc_gain)?;
                Ok(AxisStiffness {
                    measured: Some(k),
                    design_n_per_m: k.value,
                    source: StiffnessSource::Contact,
                })
            }
            (None, Some(given)) => Ok(AxisStiffness {
                measured: None,
                design_n_per_m: given,
                source: StiffnessSource::Given,
            }),
            (None, None) => Err(CalibrationError::StiffnessMissing { axis: Axis::ALL[i] }),
        }
    };
    let all_axes = seg
        .contacts
        .iter()
        .any(|c| c.hold.phase == Phase::ContactAll.name());
    let cross_coupling = all_axes
        .then(|| models.cross_motion.worst())
        .filter(|c| c.2 > CROSS_COUPLING_WARNING);
    Ok(Stiffness {
        axes: [axis(0)?, axis(1)?, axis(2)?],
        cross_coupling,
    })
}

/// Fraction of the deflection at the start of the contact hold below which the deflection at
/// its end counts as gone (integral action). A servo without integral action holds its
/// deflection `F/K` (the default cell: 0.81 of the start's, the approach's tracking lag settling
/// in the first part); one with integral action at 5 /s keeps 0.006 of it after the 1.2 s hold.
const DEFLECTION_DECAY: f64 = 0.25;

/// Decay rate (1/s) of the deflection over the second half of the contact hold above which it
/// counts as integral action. There the approach's tracking lag has settled and a servo without
/// integral action holds `F/K` to within the position noise (on the never-worse worlds,
/// coupled, flex-mode and compliant-mount ones included: |rate| < 0.01 /s); under integral
/// action the deflection decays at about the integral gain times `K / (K + k_screen)`
/// (0.98–1.5 /s at a gain of 1.4 /s). A slow integrator leaves more than [`DEFLECTION_DECAY`]
/// of the start's deflection after the hold, and the left-over deflection gave "no positive
/// stiffness".
const INTEGRAL_DECAY_RATE_PER_S: f64 = 0.2;

/// Whether the servo's deflection `r − p` along the record's axis decays over the contact hold
/// (integral action): either the mean over the hold's last fifth is below [`DEFLECTION_DECAY`]
/// of the mean over its first fifth, which stands at least 5 standard errors of the position
/// noise clear of zero (a fast integrator), or from the hold's third fifth to its last the
/// deflection falls at more than [`INTEGRAL_DECAY_RATE_PER_S`], by at least 5 standard errors
/// (a slow one).
fn deflection_decays(log: &Log, c: &ContactRecord) -> bool {
    let i = c.axis.index();
    let n = c.hold.len() / 5;
    if n < 2 {
        return false;
    }
    let fifth = |f: usize| {
        let rows = c.hold.start + f * n..c.hold.start + (f + 1) * n;
        let (mean, var) = mean_var(rows, |k| log.position_ref[k] - log.position[k]);
        (mean[i], (var[i] / n as f64).sqrt())
    };
    let (start, _) = fifth(0);
    let (middle, middle_se) = fifth(2);
    let (end, end_se) = fifth(4);
    let fast = start.abs() > 5.0 * end_se && end.abs() < DEFLECTION_DECAY * start.abs();
    let span = log.t[c.hold.start + 4 * n] - log.t[c.hold.start + 2 * n];
    let fall = (middle - end) * middle.signum();
    let slow = middle.abs() > 5.0 * middle_se
        && fall > 5.0 * middle_se.hypot(end_se)
        && fall > middle.abs() * (1.0 - (-INTEGRAL_DECAY_RATE_PER_S * span).exp());
    fast || slow
}

/// Servo stiffness from a contact record, with its standard error from the force's noise, the
/// bias's and mass's errors, the positions' noise and the DC gain `dc`'s error.
fn servo_stiffness(
    log: &Log,
    c: &ContactRecord,
    statics: &Statics,
    dc: Estimate,
) -> Result<Estimate, CalibrationError> {
    let i = c.axis.index();
    let (mass, mass_std) = (statics.mass.value, statics.mass.std_err);
    let (bias, bias_std) = (&statics.bias, &statics.bias_std);
    let hold = || c.hold.start..c.hold.end;
    let baseline = || c.baseline.start..c.baseline.end;
    let contact = |k: usize| {
        let q = &log.orientation[k];
        let f = q.inverse_transform_vector(&(-gravity_world()));
        q * (log.force[k] - bias - f * mass)
    };
    let (f_mean, f_var) = mean_var(hold(), contact);
    let (p_hold, p_hold_var) = mean_var(hold(), |k| log.position[k]);
    let (p_base, p_base_var) = mean_var(baseline(), |k| log.position[k]);
    let (r_hold, _) = mean_var(hold(), |k| log.position_ref[k]);
    let (r_base, _) = mean_var(baseline(), |k| log.position_ref[k]);
    let (g, g_std) = (dc.value, dc.std_err);
    let force = f_mean[i];
    let dp = p_hold[i] - p_base[i];
    let d = (r_hold[i] - r_base[i]) - dp / g;
    let k = force / d;
    if !(k.is_finite() && k > 0.0) {
        let all_axes = c.hold.phase == Phase::ContactAll.name();
        return Err(CalibrationError::Degenerate {
            phase: c.hold.phase.clone(),
            reason: if all_axes {
                format!(
                    "axis {}: contact force {force:.2} N against a servo deflection {d:.3e} m \
                     gives no positive stiffness: one press loading every axis gives each \
                     axis's stiffness only for a servo without cross-coupling (a coupled \
                     servo deflects each axis under the others' forces too); give screens \
                     across each axis (one contact phase per axis)",
                    c.axis
                )
            } else {
                format!(
                    "contact force {force:.2} N against a servo deflection {d:.3e} m gives no \
                     positive stiffness (a servo with integral action, whose deflection decays \
                     over the hold, is detected as such when the hold is long enough for it to \
                     decay)"
                )
            },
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
    Ok(Estimate::new(k, k_std))
}
