//! Step: sensitivities and mounting (paper (25), SPEC §5 step 6). Each accelerometer reads
//! `V = S f + V_0` for the tool-frame specific force `f`, with `S = diag(K_g) R_TAᵀ`: its
//! sensitivity per axis and its mounting rotation `R_TA` (accelerometer frame → tool frame; the
//! paper assumes the identity, a real mount is off by a few tens of mrad).
//!
//! Each row `t` of `S` and the offset `V_0t` (four unknowns) are one weighted least-squares
//! solve of three kinds of evidence, in information form:
//!
//! - the static holds: `V̄_t = S_t · f + V_0t` at each pose's gravity `f` (three poses: three
//!   equations, and one direction — all of `S_t` against `V_0t` — they leave open);
//! - the diagonal `S_tt` on the dynamic part of the step record that moves along tool axis `t`
//!   (static means before the step subtracted): an errors-in-variables slope against the force
//!   sensor's inertial signal `u/m` (this closes the open direction);
//! - the cross-axis `S_ta` (`t ≠ a`): what the diagonal leaves of axis `t`'s dynamic output,
//!   regressed on `u/m` along the other two tool axes over the step records that move along them,
//!   the regressors' noise taken off their Gram matrix (errors in variables).
//!
//! The holds, averaged over seconds at a full `g` of change, carry most of the cross-axis
//! information; the diagonal alone would read a misalignment's `S_ta g_a` in the hold means as
//! sensitivity and offset (a 0.02 rad mount: 1.8 % and 0.17 m/s²). `K_g` are then the rows'
//! norms and `R_TA` the rotation nearest to the normalised rows (polar factor); what is left
//! (axes not orthogonal) is noise for a rotated rigid part. The offsets and every standard
//! error come from the same solve's covariance.

use nalgebra::{Matrix2, Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};

use super::CalibrationError;
use super::noise::{HoldStats, RestNoise, VOLT_VAR_FLOOR_V2};
use super::segments::{self, Segmentation, StepRecord};
use super::statics::Statics;
use crate::frames::Axis;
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

/// Sensitivities, mountings and offsets of every accelerometer.
#[derive(Clone, Debug)]
pub(super) struct Sensitivities {
    /// `K_g` of each accelerometer per axis of its own frame, V/(m/s²).
    pub value: Vec<V3>,
    /// Their standard errors.
    pub std: Vec<V3>,
    /// Mounting `R_TA` of each accelerometer (accelerometer frame → tool frame).
    pub mounting: Vec<UnitQuaternion<f64>>,
    /// Standard errors of each mounting's small rotation about the tool axes x, y, z, rad.
    pub mounting_std_rad: Vec<V3>,
    /// Zero offset `V_0` of each accelerometer per axis, V (solved with `S`).
    pub offset: Vec<V3>,
    /// Their standard errors.
    pub offset_std: Vec<V3>,
    /// Covariance of each accelerometer's `[K_x, K_y, K_z, θ_x, θ_y, θ_z, V0_x, V0_y, V0_z]`
    /// (V/(m/s²), rad, V; `θ` the small rotation of the mounting about the tool axes).
    pub covariance: Vec<nalgebra::SMatrix<f64, 9, 9>>,
}

/// The parameters of one accelerometer, `x = (K_g, θ, V_0)`: sensitivities (V/(m/s²)), the
/// mounting as a rotation vector `R_TA = exp([θ]×)` (rad), offsets (V).
type Params = nalgebra::SVector<f64, 9>;

/// `S = diag(K_g) R_TAᵀ` of parameters `x`.
fn sensitivity_matrix(x: &Params) -> Matrix3<f64> {
    let r_ta = Rotation3::new(Vector3::new(x[3], x[4], x[5]));
    Matrix3::from_diagonal(&Vector3::new(x[0], x[1], x[2])) * r_ta.matrix().transpose()
}

/// The evidence on one accelerometer: whitened residuals of the parameters `x`.
struct Evidence<'a> {
    holds: &'a [HoldStats],
    j: usize,
    /// Dynamic diagonal slopes `S_tt` with their standard errors.
    diagonal: [Estimate; 3],
    /// Per row `t`: dynamic cross-axis slopes `(S_ta, S_tb)` (`a, b` in turn after `t`) and the
    /// Cholesky factor `L` of their information matrix (`Lᵀ (S − β)` whitens).
    cross: [(Vector2<f64>, Matrix2<f64>); 3],
}

impl Evidence<'_> {
    fn rows(&self) -> usize {
        3 * self.holds.len() + 3 + 6
    }

    /// Whitened residuals at `x` into `out` (length [`Evidence::rows`]).
    fn residuals(&self, x: &Params, out: &mut nalgebra::DVector<f64>) {
        let s = sensitivity_matrix(x);
        let offset = Vector3::new(x[6], x[7], x[8]);
        let mut r = 0;
        for hold in self.holds {
            let model = s * hold.gravity + offset;
            for t in 0..3 {
                let sd = (hold.accel_var[self.j][t].max(VOLT_VAR_FLOOR_V2) / hold.n as f64).sqrt();
                out[r] = (hold.accel_mean[self.j][t] - model[t]) / sd;
                r += 1;
            }
        }
        for t in 0..3 {
            let d = &self.diagonal[t];
            out[r] = (s[(t, t)] - d.value) / d.std_err;
            r += 1;
        }
        for t in 0..3 {
            let (a, b) = ((t + 1) % 3, (t + 2) % 3);
            let (beta, l) = &self.cross[t];
            let w = l.transpose() * (Vector2::new(s[(t, a)], s[(t, b)]) - beta);
            out[r] = w[0];
            out[r + 1] = w[1];
            r += 2;
        }
    }
}

/// Gauss–Newton on the whitened residuals of `evidence` from `x0`: the estimate and its
/// covariance `(JᵀJ)⁻¹`; `None` if the normal equations are singular.
fn solve(evidence: &Evidence, x0: Params) -> Option<(Params, nalgebra::SMatrix<f64, 9, 9>)> {
    let m = evidence.rows();
    let mut x = x0;
    let mut r0 = nalgebra::DVector::zeros(m);
    let mut r1 = nalgebra::DVector::zeros(m);
    let mut rm = nalgebra::DVector::zeros(m);
    let mut jac = nalgebra::DMatrix::zeros(m, 9);
    let mut cov = nalgebra::SMatrix::<f64, 9, 9>::zeros();
    for _ in 0..8 {
        evidence.residuals(&x, &mut r0);
        for c in 0..9 {
            // Central differences; the scale of each parameter: K ~ x, θ ~ 1e-3 rad, V_0 ~ 1 V.
            let step = if c < 3 {
                1e-6 * x[c].abs().max(1e-9)
            } else {
                1e-7
            };
            let mut xp = x;
            xp[c] += step;
            evidence.residuals(&xp, &mut r1);
            let mut xm = x;
            xm[c] -= step;
            evidence.residuals(&xm, &mut rm);
            jac.set_column(c, &((&r1 - &rm) / (2.0 * step)));
        }
        let jtj: nalgebra::SMatrix<f64, 9, 9> = (jac.transpose() * &jac)
            .fixed_view::<9, 9>(0, 0)
            .into_owned();
        let jtr: nalgebra::SVector<f64, 9> =
            (jac.transpose() * &r0).fixed_rows::<9>(0).into_owned();
        cov = jtj.try_inverse()?;
        // r(x + δ) ≈ r + J δ = 0 in the least-squares sense.
        let delta = -(cov * jtr);
        x += delta;
        if delta
            .iter()
            .zip(x.iter())
            .all(|(d, v)| d.abs() <= 1e-12 * v.abs().max(1e-6))
        {
            break;
        }
    }
    Some((x, cov))
}

/// The sensitivities, mountings and offsets of the log's accelerometers.
pub(super) fn sensitivities(
    log: &Log,
    seg: &Segmentation,
    poses: &StepPoses,
    holds: &[HoldStats],
    noise: &RestNoise,
    statics: &Statics,
) -> Result<Sensitivities, CalibrationError> {
    let n_acc = log.accelerometer_count();
    let exciting = [
        exciting_step(seg, poses, 0)?,
        exciting_step(seg, poses, 1)?,
        exciting_step(seg, poses, 2)?,
    ];
    let mut sens = Sensitivities {
        value: Vec::with_capacity(n_acc),
        std: Vec::with_capacity(n_acc),
        mounting: Vec::with_capacity(n_acc),
        mounting_std_rad: Vec::with_capacity(n_acc),
        offset: Vec::with_capacity(n_acc),
        offset_std: Vec::with_capacity(n_acc),
        covariance: Vec::with_capacity(n_acc),
    };
    for j in 0..n_acc {
        let mut diagonal = [Estimate::new(0.0, 0.0); 3];
        for (t, d) in diagonal.iter_mut().enumerate() {
            *d = dynamic_sensitivity(log, exciting[t], j, t, noise, statics)?;
        }
        let mut cross = [(Vector2::zeros(), Matrix2::zeros()); 3];
        for (t, c) in cross.iter_mut().enumerate() {
            let (beta, info) =
                cross_sensitivities(log, &exciting, j, t, diagonal[t].value, noise, statics)?;
            let l = info
                .cholesky()
                .map(|c| c.l())
                .unwrap_or_else(Matrix2::zeros);
            *c = (beta, l);
        }
        let evidence = Evidence {
            holds,
            j,
            diagonal,
            cross,
        };
        // Start: aligned, the dynamic sensitivities, the offsets the holds then give.
        let mut x0 = Params::zeros();
        for t in 0..3 {
            x0[t] = diagonal[t].value;
            let (mut sw, mut swy) = (0.0, 0.0);
            for hold in holds {
                let w = hold.n as f64;
                sw += w;
                swy += w * (hold.accel_mean[j][t] - x0[t] * hold.gravity[t]);
            }
            x0[6 + t] = swy / sw;
        }
        let degenerate = |what: &str| CalibrationError::Degenerate {
            phase: exciting[0].record.phase.clone(),
            reason: format!("accelerometer {}: {what}", j + 1),
        };
        let (x, cov) = solve(&evidence, x0).ok_or_else(|| {
            degenerate(
                "the holds and steps do not determine its sensitivities, mounting and offsets",
            )
        })?;
        if !x.iter().all(|v| v.is_finite()) || (0..3).any(|t| x[t] <= 0.0) {
            return Err(degenerate(
                "its fitted sensitivities are not positive (an axis's sign or mounting is reversed)",
            ));
        }
        let se = |i: usize| cov[(i, i)].max(0.0).sqrt();
        sens.value.push(Vector3::new(x[0], x[1], x[2]));
        sens.std.push(Vector3::new(se(0), se(1), se(2)));
        sens.mounting
            .push(UnitQuaternion::from_scaled_axis(Vector3::new(
                x[3], x[4], x[5],
            )));
        sens.mounting_std_rad
            .push(Vector3::new(se(3), se(4), se(5)));
        sens.offset.push(Vector3::new(x[6], x[7], x[8]));
        sens.offset_std.push(Vector3::new(se(6), se(7), se(8)));
        sens.covariance.push(cov);
    }
    Ok(sens)
}

/// Dynamic evidence on the cross-axis entries `(S_ta, S_tb)` of accelerometer `j`'s row `t`
/// (`a, b` the other two tool axes, in turn after `t`): the slopes and their information
/// matrix (inverse covariance). The dynamic output that the diagonal `diagonal · u_t/m` leaves
/// is regressed on `u/m` along `a` and `b` over the two step records that move along them. The
/// regressors carry the force sensor's noise; its variance is taken off their Gram matrix, so
/// the slopes are not attenuated.
fn cross_sensitivities(
    log: &Log,
    exciting: &[&StepRecord; 3],
    j: usize,
    t: usize,
    diagonal: f64,
    noise: &RestNoise,
    statics: &Statics,
) -> Result<(Vector2<f64>, Matrix2<f64>), CalibrationError> {
    let mass = statics.mass.value;
    let acc = &log.accelerometers[j];
    let (a, b) = ((t + 1) % 3, (t + 2) % 3);
    let mut gram = Matrix2::zeros();
    let mut cross = Vector2::zeros();
    let mut rr = 0.0;
    let mut n = 0usize;
    for &step in &[exciting[a], exciting[b]] {
        let pre = &step.pre;
        let np = pre.len() as f64;
        let u_pre = (pre.start..pre.end).map(|k| log.force[k]).sum::<V3>() / np;
        let v_pre = (pre.start..pre.end).map(|k| acc[k][t]).sum::<f64>() / np;
        let rows = (step.jumps[0] - 1)..step.record.end;
        for (force, volts) in log.force[rows.clone()].iter().zip(&acc[rows]) {
            let f = (force - u_pre) / mass;
            let x = Vector2::new(f[a], f[b]);
            let r = volts[t] - v_pre - diagonal * f[t];
            gram += x * x.transpose();
            cross += x * r;
            rr += r * r;
            n += 1;
        }
    }
    let var = |i: usize| noise.force_var[i] / (mass * mass);
    let corrected = gram - Matrix2::new(var(a), 0.0, 0.0, var(b)) * n as f64;
    let degenerate = || CalibrationError::Degenerate {
        phase: exciting[a].record.phase.clone(),
        reason: format!(
            "accelerometer {} axis {}: the steps along tool axes {} and {} do not determine its \
             cross-axis sensitivity (their motion is below the force sensor's noise)",
            j + 1,
            Axis::ALL[t],
            Axis::ALL[a],
            Axis::ALL[b]
        ),
    };
    if corrected.determinant() <= 0.0 || corrected[(0, 0)] <= 0.0 {
        return Err(degenerate());
    }
    let inv = corrected.try_inverse().ok_or_else(degenerate)?;
    let beta = inv * cross;
    let ss = (rr - 2.0 * beta.dot(&cross) + (beta.transpose() * gram * beta)[(0, 0)]).max(0.0);
    let resid_var = ss / n.saturating_sub(2).max(1) as f64;
    if resid_var.is_nan() || resid_var <= 0.0 {
        return Err(degenerate());
    }
    Ok((beta, corrected / resid_var))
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
