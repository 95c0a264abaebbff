//! Step: robot models (paper (26), SPEC §5 step 6). Per world axis an OE(3,3,1) model from
//! position reference to position (m → m), identified on the first step of the axis's record and
//! validated on the step back; and the same model identified on the whole record (both steps),
//! whose acceleration the sensor-lag fit uses.

use super::CalibrationError;
use super::segments::{Segmentation, StepRecord};
use crate::frames::Axis;
use crate::ident::{self, OeModel, OeOptions, OeOrders};
use crate::log::Log;
use crate::stats::{Estimate, mean_var};

/// The duration over which the validation step's residual energy is expressed as an RMS, s:
/// the long program's validation window (half the first plateau and the hold after the step
/// back, 0.6 + 1.2 s), for which [`super::estimate::MODEL_DISTURBANCE_FACTOR`] was chosen.
/// A shorter window (the compact program's 0.6 s) is spread over this duration; a longer one
/// over its own.
pub(super) const VALIDATION_REFERENCE_S: f64 = 1.8;

/// OE polynomials `([b1, b2, b3], [f1, f2, f3])`.
pub(super) type OePolynomials = ([f64; 3], [f64; 3]);

/// The robot model of one world axis.
#[derive(Clone, Debug)]
pub(super) struct AxisModelFit {
    /// The model identified on the first step.
    pub oe: OeModel,
    /// Fit on the step back (validation), %.
    pub fit_validation: f64,
    /// RMS of the output error on the step back, m, over at least
    /// [`VALIDATION_REFERENCE_S`].
    pub residual_rms: f64,
    /// DC gain `G(1)` of `oe`.
    pub dc_gain: Estimate,
    /// The model identified on the whole record.
    pub whole_record: OePolynomials,
}

impl AxisModelFit {
    /// The polynomials of the model identified on the first step.
    pub fn polynomials(&self) -> OePolynomials {
        polynomials(&self.oe)
    }
}

/// The robot models of the three world axes.
#[derive(Clone, Debug)]
pub(super) struct RobotModels {
    /// World x, y, z.
    pub axes: [AxisModelFit; 3],
}

/// Identifies the robot model of each step record of `seg`.
pub(super) fn robot_models(log: &Log, seg: &Segmentation) -> Result<RobotModels, CalibrationError> {
    let [x, y, z] = &seg.steps;
    Ok(RobotModels {
        axes: [
            identify_axis(log, x)?,
            identify_axis(log, y)?,
            identify_axis(log, z)?,
        ],
    })
}

fn polynomials(oe: &OeModel) -> OePolynomials {
    let t = oe.parameters();
    ([t[0], t[1], t[2]], [t[3], t[4], t[5]])
}

/// DC gain `B(1)/F(1)` and its standard error from the parameter covariance.
fn dc_gain(model: &OeModel) -> Estimate {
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
    Estimate::new(g, var.max(0.0).sqrt())
}

fn identify_axis(log: &Log, step: &StepRecord) -> Result<AxisModelFit, CalibrationError> {
    let i = step.axis.index();
    let ident_err = |source| CalibrationError::Ident {
        phase: step.record.phase.clone(),
        axis: Axis::ALL[i],
        source,
    };
    let identify = |u: &[f64], y: &[f64]| {
        ident::oe(u, y, OeOrders::new(3, 3, 1), &OeOptions::default()).map_err(ident_err)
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
    let oe = identify(&u, &y)?;
    // Validation: the step back, from rest on the first step's plateau.
    let v0 = j1 - (j1 - j0) / 2;
    let rv = log.position_ref[v0][i];
    let pv = (v0..j1).map(|k| log.position[k][i]).sum::<f64>() / (j1 - v0) as f64;
    let uv: Vec<f64> = (v0..end).map(|k| log.position_ref[k][i] - rv).collect();
    let yv: Vec<f64> = (v0..end).map(|k| log.position[k][i] - pv).collect();
    let yv_hat = oe.simulate(&uv).map_err(ident_err)?;
    let fit_validation = ident::fit_percent(&yv, &yv_hat).map_err(ident_err)?;
    // The residual is the step's transient: its energy does not depend on how long the hold
    // after it lasts, but a per-row mean over the window does. It is spread over at least the
    // reference duration, so a short hold does not inflate the model disturbance.
    let h = (log.t[end - 1] - log.t[s0]) / (end - s0 - 1).max(1) as f64;
    let rows = (yv.len() as f64).max((VALIDATION_REFERENCE_S / h).round());
    let residual_rms = (yv
        .iter()
        .zip(&yv_hat)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / rows)
        .sqrt();
    // The whole record, the model driven by the reference from the record's start.
    let reference: Vec<f64> = (s0..end).map(|k| log.position_ref[k][i] - r0).collect();
    let position: Vec<f64> = (s0..end).map(|k| log.position[k][i] - p_pre).collect();
    let whole_record = polynomials(&identify(&reference, &position)?);
    // The output is referred to the pre-step rest position, itself a mean of noisy samples:
    // its error `e₀` is common to the whole record, outside the OE covariance, and moves the
    // plateau, so the DC gain by `e₀ / A` (`A` the step's amplitude).
    let (_, pre_var) = mean_var(step.pre.start..step.pre.end, |k| log.position[k]);
    let pre_var = pre_var[i];
    let amplitude = u.last().copied().unwrap_or(0.0);
    let dc = dc_gain(&oe);
    let dc = Estimate::new(
        dc.value,
        (dc.std_err.powi(2) + pre_var / (step.pre.len() as f64 * amplitude * amplitude)).sqrt(),
    );
    Ok(AxisModelFit {
        dc_gain: dc,
        oe,
        fit_validation,
        residual_rms,
        whole_record,
    })
}
