//! Step: sensitivities (paper (25), SPEC §5 step 6). Each tool axis's sensitivity `K_g` of
//! every accelerometer, fitted on the dynamic part of the step record that moves along that
//! tool axis (static means before the step subtracted) as an errors-in-variables slope against
//! the force sensor's inertial signal `u/m`; combined with the static estimate where the holds
//! change the gravity along the axis.

use nalgebra::{Matrix3, Vector3};

use super::CalibrationError;
use super::noise::{HoldStats, RestNoise, VOLT_VAR_FLOOR_V2};
use super::segments::{self, Segmentation, StepRecord};
use super::statics::Statics;
use crate::frames::Axis;
use crate::frames::STANDARD_GRAVITY;
use crate::log::Log;
use crate::stats::{DemingFit, Estimate, deming_slope};

type V3 = Vector3<f64>;

/// Correlation below which an accelerometer channel counts as not responding to the step.
const DEAD_CORRELATION: f64 = 0.5;

/// The tool's orientation in each step record (mean over the hold before the step).
#[derive(Clone, Debug)]
pub(super) struct StepPoses {
    /// `R_WT` of the step records along world x, y, z.
    rotation: [Matrix3<f64>; 3],
}

impl StepPoses {
    /// The poses of the step records of `seg`.
    pub fn of(log: &Log, seg: &Segmentation) -> Self {
        let rotation = |s: &StepRecord| {
            segments::mean_orientation(log, &s.pre)
                .to_rotation_matrix()
                .into_inner()
        };
        StepPoses {
            rotation: [
                rotation(&seg.steps[0]),
                rotation(&seg.steps[1]),
                rotation(&seg.steps[2]),
            ],
        }
    }

    /// `|R_WT(world, tool)|` in the record of step `step`.
    fn alignment(&self, step: usize, world: usize, tool: usize) -> f64 {
        self.rotation[step][(world, tool)].abs()
    }

    /// Tool axis that carries world axis `i` in the step record along `i`.
    pub fn tool_axis(&self, i: usize) -> usize {
        (0..3)
            .max_by(|&a, &b| self.alignment(i, i, a).total_cmp(&self.alignment(i, i, b)))
            .unwrap_or(i)
    }
}

/// Sensitivities of every accelerometer, V/(m/s²), per tool axis.
#[derive(Clone, Debug)]
pub(super) struct Sensitivities {
    /// `K_g` of each accelerometer.
    pub value: Vec<V3>,
    /// Their standard errors.
    pub std: Vec<V3>,
}

/// The sensitivities of the log's accelerometers.
pub(super) fn sensitivities(
    log: &Log,
    seg: &Segmentation,
    poses: &StepPoses,
    holds: &[HoldStats],
    noise: &RestNoise,
    statics: &Statics,
) -> Result<Sensitivities, CalibrationError> {
    let n_acc = log.accelerometer_count();
    let mut sens = Sensitivities {
        value: vec![V3::zeros(); n_acc],
        std: vec![V3::zeros(); n_acc],
    };
    for t in 0..3 {
        let step = exciting_step(seg, poses, t)?;
        for j in 0..n_acc {
            let dynamic = dynamic_sensitivity(log, step, j, t, noise, statics)?;
            // Axes whose gravity changes between the holds also give `K` from the statics:
            // weighted regression of the hold means on the gravity, combined by inverse
            // variance with the dynamic estimate.
            let k = match static_sensitivity(holds, j, t) {
                Some(stat) => {
                    let wd = 1.0 / (dynamic.std_err * dynamic.std_err);
                    let ws = 1.0 / (stat.std_err * stat.std_err);
                    Estimate::new(
                        (wd * dynamic.value + ws * stat.value) / (wd + ws),
                        (1.0 / (wd + ws)).sqrt(),
                    )
                }
                None => dynamic,
            };
            sens.value[j][t] = k.value;
            sens.std[j][t] = k.std_err;
        }
    }
    Ok(sens)
}

/// The step record whose world axis maps best onto tool axis `t`; it must be aligned to 0.9.
fn exciting_step<'a>(
    seg: &'a Segmentation,
    poses: &StepPoses,
    t: usize,
) -> Result<&'a StepRecord, CalibrationError> {
    let (si, align) = (0..3)
        .map(|s| (s, poses.alignment(s, seg.steps[s].axis.index(), t)))
        .fold((0, -1.0), |best, c| if c.1 > best.1 { c } else { best });
    let step = &seg.steps[si];
    if align < 0.9 {
        return Err(CalibrationError::Degenerate {
            phase: step.record.phase.clone(),
            reason: format!(
                "no step moves along tool axis {} (best alignment {align:.2})",
                Axis::ALL[t]
            ),
        });
    }
    Ok(step)
}

/// Sensitivity of accelerometer `j`, tool axis `t` on the dynamic part of `step`, with its
/// standard error including the mass's.
fn dynamic_sensitivity(
    log: &Log,
    step: &StepRecord,
    j: usize,
    t: usize,
    noise: &RestNoise,
    statics: &Statics,
) -> Result<Estimate, CalibrationError> {
    let (mass, mass_std) = (statics.mass.value, statics.mass.std_err);
    let pre = &step.pre;
    let u_pre = (pre.start..pre.end).map(|k| log.force[k][t]).sum::<f64>() / pre.len() as f64;
    let rows = (step.jumps[0] - 1)..step.record.end;
    let y: Vec<f64> = rows
        .clone()
        .map(|k| (log.force[k][t] - u_pre) / mass)
        .collect();
    let acc = &log.accelerometers[j];
    let v_pre = (pre.start..pre.end).map(|k| acc[k][t]).sum::<f64>() / pre.len() as f64;
    let phi: Vec<f64> = rows.map(|k| acc[k][t] - v_pre).collect();
    let dead = |reason: String| CalibrationError::DeadChannel {
        phase: step.record.phase.clone(),
        accelerometer: j + 1,
        axis: Axis::ALL[t],
        reason,
    };
    if phi.iter().all(|&v| v == phi[0]) {
        return Err(dead("its output is constant through the step".to_string()));
    }
    let DemingFit {
        slope: k,
        std_err: se,
        correlation: rho,
    } = deming_slope(
        &phi,
        &y,
        noise.volt_var[j][t],
        noise.force_var[t] / mass / mass,
    );
    if rho < DEAD_CORRELATION || k.is_nan() || k <= 0.0 {
        return Err(dead(format!(
            "its output does not follow the force sensor's inertial signal \
             (correlation {rho:.2})"
        )));
    }
    Ok(Estimate::new(
        k,
        (se * se + (k * mass_std / mass).powi(2)).sqrt(),
    ))
}

/// Sensitivity of accelerometer `j`, tool axis `t` from the static holds, when their gravity
/// along `t` spans at least `g/2`: weighted least squares of `V̄_w = K f_wt + V_0`.
fn static_sensitivity(holds: &[HoldStats], j: usize, t: usize) -> Option<Estimate> {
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
    Some(Estimate::new(
        (sw * swxy - swx * swy) / det,
        (sw / det).sqrt(),
    ))
}
