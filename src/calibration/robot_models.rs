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
/// over its own. Right for a residual that is the step's transient (our model class); a
/// residual that is noise over the whole window comes out smaller by `√(window / 1.8 s)` (the
/// paper cell's y and z with the compact program: 6.4 and 7.0 µm against 10.2 and 9.9).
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
    /// Real poles of the identified models (first step, whole record) that lay on the negative
    /// real axis and were mirrored to the positive one, numerator refitted (see
    /// [`admissible`]); empty when none did.
    pub mirrored_poles: Vec<f64>,
    /// Real poles of the identified models slower than their record (time constant longer than
    /// it) that were moved to the record's time constant, numerator refitted (see
    /// [`admissible`]); empty when none were.
    pub slowed_poles: Vec<f64>,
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
    /// How far the per-axis models are from decoupled.
    pub cross_motion: CrossMotion,
}

/// Cross-axis motion in the identification steps: `fraction[i][j]` is the largest motion of
/// world axis `j` (from where it rested before the step) during axis `i`'s step record, as a
/// fraction of that step's amplitude. Zero (to the noise) for a decoupled servo; on a
/// cross-coupled one, the error of the per-axis model on axis `j` per unit motion of axis `i`.
#[derive(Clone, Copy, Debug)]
pub(super) struct CrossMotion {
    pub fraction: [[f64; 3]; 3],
}

impl CrossMotion {
    /// Measures it on the step records of `seg`.
    fn measure(log: &Log, seg: &Segmentation) -> Self {
        let mut fraction = [[0.0f64; 3]; 3];
        for step in &seg.steps {
            let i = step.axis.index();
            let (pre, _) = mean_var(step.pre.start..step.pre.end, |k| log.position[k]);
            let [j0, _] = step.jumps;
            let amplitude = (log.position_ref[j0][i] - log.position_ref[j0 - 1][i]).abs();
            for j in (0..3).filter(|&j| j != i) {
                let peak = (step.record.start..step.record.end)
                    .map(|k| (log.position[k][j] - pre[j]).abs())
                    .fold(0.0, f64::max);
                if amplitude > 0.0 {
                    fraction[i][j] = fraction[i][j].max(peak / amplitude);
                }
            }
        }
        Self { fraction }
    }

    /// The largest motion of axis `moved` in another axis's step, a fraction of that step.
    pub fn of_axis(&self, moved: Axis) -> f64 {
        let j = moved.index();
        (0..3).map(|i| self.fraction[i][j]).fold(0.0, f64::max)
    }

    /// The largest entry: `(axis stepped, axis moved, fraction)`.
    pub fn worst(&self) -> (Axis, Axis, f64) {
        let mut worst = (Axis::X, Axis::Y, 0.0);
        for (i, row) in self.fraction.iter().enumerate() {
            for (j, &f) in row.iter().enumerate() {
                if i != j && f > worst.2 {
                    worst = (Axis::ALL[i], Axis::ALL[j], f);
                }
            }
        }
        worst
    }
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
        cross_motion: CrossMotion::measure(log, seg),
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
    identify_axis_with(log, step, |model, _, _| Some(model))
}

/// The robot model of `step`'s axis as [`identify_axis`], each fit refitted with its
/// continuous-time realisation of relative degree 3 ([`relative_degree_three`]): the model a
/// compliant tool mount's axis uses. `None` where that refit fails.
pub(super) fn smooth_axis_model(log: &Log, step: &StepRecord) -> Option<AxisModelFit> {
    let h = super::segments::sample_period(log);
    identify_axis_with(log, step, |model, u, y| {
        relative_degree_three(&model, u, y, h)
    })
    .ok()
}

/// [`identify_axis`] with each admissible fit passed through `refine` (on the fit's own input
/// and output); a refinement that gives `None` fails the identification.
fn identify_axis_with(
    log: &Log,
    step: &StepRecord,
    refine: impl Fn(OeModel, &[f64], &[f64]) -> Option<OeModel>,
) -> Result<AxisModelFit, CalibrationError> {
    let i = step.axis.index();
    let ident_err = |source| CalibrationError::Ident {
        phase: step.record.phase.clone(),
        axis: Axis::ALL[i],
        source,
    };
    let identify = |u: &[f64], y: &[f64]| {
        ident::oe(u, y, OeOrders::new(3, 3, 1), &OeOptions::default()).map_err(ident_err)
    };
    let refined = |model: OeModel, u: &[f64], y: &[f64]| {
        refine(model, u, y).ok_or_else(|| {
            ident_err(ident::IdentError::NotIdentifiable(
                "no model of relative degree 3 fits the step",
            ))
        })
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
    let mut adjusted = PoleAdjustments::default();
    let oe = refined(
        admissible(identify(&u, &y)?, &u, &y, &mut adjusted).map_err(ident_err)?,
        &u,
        &y,
    )?;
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
    let h = super::segments::sample_period(log);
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
    let whole = identify(&reference, &position)?;
    let whole_record = polynomials(&refined(
        admissible(whole, &reference, &position, &mut adjusted).map_err(ident_err)?,
        &reference,
        &position,
    )?);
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
        mirrored_poles: adjusted.mirrored,
        slowed_poles: adjusted.slowed,
    })
}

/// The numerator direction `n` (`b = g n`) for which the continuous-time realisation of
/// `n(q)/F(q)` (ZOH) has relative degree 3 (`C B = C A B = 0`): in the controllable canonical
/// form the continuous `C` is `b` itself, so `n = B_c × A_c B_c`, unit length. `None` where `F`
/// has no continuous-time image (a pole on the closed negative real axis) or `n` vanishes.
fn relative_degree_three_numerator(f: &[f64; 3], h: f64) -> Option<[f64; 3]> {
    let tf =
        crate::lti::TransferFunction::new(vec![0.0, 1.0, 0.0, 0.0], vec![1.0, f[0], f[1], f[2]], h)
            .ok()?;
    let cont = tf.to_state_space().d2c_zoh().ok()?;
    let b = nalgebra::Vector3::from_iterator(cont.b().iter().copied());
    let ab = nalgebra::Matrix3::from_iterator(cont.a().iter().copied()) * b;
    let n = b.cross(&ab);
    let norm = n.norm();
    (norm.is_finite() && norm > 0.0).then(|| [n[0] / norm, n[1] / norm, n[2] / norm])
}

/// `u` filtered by `1/F` and the three regressors `u_f[k − 1 − j]` combined with `n`: the
/// output of `n(q)/F(q)` (nk = 1) driven by `u`.
fn unit_response(n: &[f64; 3], f: &[f64; 3], u: &[f64], out: &mut [f64]) -> Option<()> {
    ident::simulate_tf(&[0.0, n[0], n[1], n[2]], &[1.0, f[0], f[1], f[2]], u, out).ok()
}

/// `model` refitted with its continuous-time realisation of relative degree 3: a servo whose
/// position follows a position reference with continuous velocity and acceleration (a
/// prefilter or interpolator ahead of a mass–spring–damper), as physics has it. The free OE
/// fit can put part of the response into a numerator whose continuous image has relative
/// degree 1 (on the paper cell's compliant axis `C B = −8.3 /s`): its samples fit, but its
/// velocity jumps with every reference step, and a tool body on a compliant mount, whose
/// damper follows the flange's velocity, would be driven by that artefact. Variable projection:
/// Nelder–Mead over `F` from `model`'s, the gain `g` of `b = g n(F)` by least squares. The
/// parameter covariance is `σ̂² (JᵀJ)⁻¹` over `(f1, f2, f3, g)` (numerical Jacobian of the
/// output) carried to `[b, f]`. `None` where no such model fits (every candidate unstable or
/// without a continuous image).
pub(super) fn relative_degree_three(
    model: &OeModel,
    u: &[f64],
    y: &[f64],
    h: f64,
) -> Option<OeModel> {
    let stable = |f: &[f64; 3]| {
        crate::lti::poly_roots(&[1.0, f[0], f[1], f[2]])
            .is_ok_and(|r| r.iter().all(|z| z.norm() < 1.0))
    };
    let mut out = vec![0.0; u.len()];
    // Least-squares gain and loss of `g n(F)/F` on (u, y).
    let fit = |f: &[f64; 3], out: &mut [f64]| -> Option<(f64, [f64; 3], f64)> {
        if !stable(f) {
            return None;
        }
        let n = relative_degree_three_numerator(f, h)?;
        unit_response(&n, f, u, out)?;
        let (yy, yn) = out
            .iter()
            .zip(y)
            .fold((0.0, 0.0), |(a, b), (o, v)| (a + o * o, b + o * v));
        if yy <= 0.0 {
            return None;
        }
        let g = yn / yy;
        let loss = out.iter().zip(y).map(|(o, v)| (g * o - v).powi(2)).sum();
        Some((g, n, loss))
    };
    let f0 = [model.f[1], model.f[2], model.f[3]];
    let (f, loss) = crate::stats::nelder_mead(
        &mut |f: &[f64; 3]| fit(f, &mut out).map_or(f64::INFINITY, |(_, _, l)| l),
        f0,
        [0.01, 0.01, 0.01],
        1e-14,
        4000,
    );
    if !loss.is_finite() {
        return None;
    }
    let (g, n, loss) = fit(&f, &mut out)?;
    let b = [g * n[0], g * n[1], g * n[2]];
    let y_hat: Vec<f64> = out.iter().map(|o| g * o).collect();
    // Covariance over θ = (f1, f2, f3, g) from the output's Jacobian, then to [b, f].
    let theta = [f[0], f[1], f[2], g];
    let output = |t: &[f64; 4], out: &mut [f64]| -> Option<()> {
        let ft = [t[0], t[1], t[2]];
        let n = relative_degree_three_numerator(&ft, h)?;
        unit_response(&n, &ft, u, out)?;
        out.iter_mut().for_each(|o| *o *= t[3]);
        Some(())
    };
    let params = |t: &[f64; 4]| -> Option<[f64; 6]> {
        let n = relative_degree_three_numerator(&[t[0], t[1], t[2]], h)?;
        Some([t[3] * n[0], t[3] * n[1], t[3] * n[2], t[0], t[1], t[2]])
    };
    let rows = u.len();
    let mut jac = nalgebra::DMatrix::<f64>::zeros(rows, 4);
    let mut dpar = nalgebra::DMatrix::<f64>::zeros(6, 4);
    let mut plus = vec![0.0; rows];
    let mut minus = vec![0.0; rows];
    for i in 0..4 {
        let d = 1e-6 * theta[i].abs().max(1e-3);
        let (mut tp, mut tm) = (theta, theta);
        tp[i] += d;
        tm[i] -= d;
        output(&tp, &mut plus)?;
        output(&tm, &mut minus)?;
        for k in 0..rows {
            jac[(k, i)] = (plus[k] - minus[k]) / (2.0 * d);
        }
        let (pp, pm) = (params(&tp)?, params(&tm)?);
        for j in 0..6 {
            dpar[(j, i)] = (pp[j] - pm[j]) / (2.0 * d);
        }
    }
    let dof = rows.saturating_sub(4).max(1) as f64;
    let noise_variance = loss / dof;
    let theta_cov = (jac.transpose() * &jac).try_inverse()? * noise_variance;
    let covariance = &dpar * theta_cov * dpar.transpose();
    let std_dev = (0..6).map(|i| covariance[(i, i)].max(0.0).sqrt()).collect();
    let mut smooth = model.clone();
    smooth.b = vec![0.0, b[0], b[1], b[2]];
    smooth.f = vec![1.0, f[0], f[1], f[2]];
    smooth.covariance = covariance;
    smooth.std_dev = std_dev;
    smooth.loss = loss / rows.max(1) as f64;
    smooth.noise_variance = noise_variance;
    smooth.fit_percent = ident::fit_percent(y, &y_hat).ok()?;
    Some(smooth)
}

/// Largest magnitude of a negative real pole that [`admissible`] mirrors: a mode that decays
/// to 10 % within a sample. A larger one is a real alternating mode, not a fitting artefact.
const MIRROR_MAX: f64 = 0.1;

/// Real poles [`admissible`] moved: mirrored off the negative real axis, or slowed to the
/// record's time constant.
#[derive(Debug, Default)]
struct PoleAdjustments {
    mirrored: Vec<f64>,
    slowed: Vec<f64>,
}

/// `model`, or, when one of its real poles lies on the negative real axis within
/// [`MIRROR_MAX`] of the origin, or on the positive real axis beyond the record's own time
/// constant (`p > e^{−1/N}`, `N` samples), the model with that pole moved and its numerator
/// refitted by least squares on `(u, y)` (with the poles fixed the output is linear in `B`);
/// where a pole was slowed, with the unit static gain of a servo with integral action.
///
/// A discrete real pole `p ≤ 0` is no zero-order-hold discretisation of a continuous-time
/// system (no real matrix logarithm), and the observer's design works in continuous time; a
/// pole of magnitude below 0.1 is a mode faster than the sample period, whose sign the data
/// hardly determine: it is mirrored to the positive axis. A mode slower than the record is not
/// determined by it either: a servo with slow integral action (1–2 /s) leaves one with a small
/// residue that the search can put anywhere up to the unit circle (1 − 1.2·10⁻¹⁰ on one axis
/// of a never-worse world), where it duplicates the observer's position-offset random walk and
/// no stabilising observer gain exists; it is moved to the record's time constant. Moved poles
/// are appended to `adjusted`.
fn admissible(
    model: OeModel,
    u: &[f64],
    y: &[f64],
    adjusted: &mut PoleAdjustments,
) -> Result<OeModel, ident::IdentError> {
    let Ok(roots) = crate::lti::poly_roots(&model.f) else {
        return Ok(model);
    };
    let slowest = (-1.0 / u.len().max(1) as f64).exp();
    let real = |r: &nalgebra::Complex<f64>| r.im.abs() <= 1e-12;
    let mirror = |r: &nalgebra::Complex<f64>| real(r) && r.re <= 0.0 && r.re >= -MIRROR_MAX;
    let slow = |r: &nalgebra::Complex<f64>| real(r) && r.re > slowest;
    if !roots.iter().any(|r| mirror(r) || slow(r)) {
        return Ok(model);
    }
    // F from the roots, the mirrored ones on the positive axis (a pole at 0 moves to a mode of
    // h/10), the slow ones at the record's time constant.
    let moved: Vec<nalgebra::Complex<f64>> = roots
        .iter()
        .map(|r| {
            if mirror(r) {
                nalgebra::Complex::new((-r.re).max((-10.0f64).exp()), 0.0)
            } else if slow(r) {
                nalgebra::Complex::new(slowest, 0.0)
            } else {
                *r
            }
        })
        .collect();
    let f = crate::lti::poly_from_roots(&moved);
    if f.len() != model.f.len() {
        return Ok(model);
    }
    // u filtered by 1/F, then y ≈ Σ_j b_j u_f[k − nk − j] (linear in B).
    let mut uf = vec![0.0; u.len()];
    ident::simulate_tf(&[1.0], &f, u, &mut uf)?;
    let nb = model.orders().nb;
    let nk = model.nk;
    let regressor = |k: usize, j: usize| if k >= nk + j { uf[k - nk - j] } else { 0.0 };
    let mut ata = nalgebra::DMatrix::<f64>::zeros(nb, nb);
    let mut aty = nalgebra::DVector::<f64>::zeros(nb);
    for (k, &yk) in y.iter().enumerate().take(u.len()) {
        for i in 0..nb {
            aty[i] += regressor(k, i) * yk;
            for j in 0..nb {
                ata[(i, j)] += regressor(k, i) * regressor(k, j);
            }
        }
    }
    // A slowed pole is a servo's integral action, which holds its reference exactly at rest:
    // the refit keeps the unit static gain, `B(1) = F(1)` (least squares with that one linear
    // constraint, by its Lagrange system). The record cannot show it (the true mode is slower
    // than the record), and left free the gain came out 2 % low on never-worse worlds, which
    // on a robot 0.8 m from its base is a 16 mm static error of the model's absolute position.
    let slowed = roots.iter().any(slow);
    let b = if slowed {
        let mut kkt = nalgebra::DMatrix::<f64>::zeros(nb + 1, nb + 1);
        kkt.view_mut((0, 0), (nb, nb)).copy_from(&ata);
        let mut rhs = nalgebra::DVector::<f64>::zeros(nb + 1);
        rhs.rows_mut(0, nb).copy_from(&aty);
        for i in 0..nb {
            kkt[(i, nb)] = 1.0;
            kkt[(nb, i)] = 1.0;
        }
        rhs[nb] = f.iter().sum();
        kkt.lu().solve(&rhs).map(|x| x.rows(0, nb).into_owned())
    } else {
        ata.lu().solve(&aty)
    };
    let Some(b) = b else {
        return Ok(model);
    };
    let mut refit = model.clone();
    refit.f = f;
    refit.b = std::iter::repeat_n(0.0, nk)
        .chain(b.iter().copied())
        .collect();
    let y_hat = refit.simulate(u)?;
    refit.loss = y
        .iter()
        .zip(&y_hat)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / y.len() as f64;
    refit.fit_percent = ident::fit_percent(y, &y_hat)?;
    for r in roots.iter().filter(|r| real(r)) {
        if mirror(r) {
            adjusted.mirrored.push(r.re);
        } else if slow(r) {
            adjusted.slowed.push(r.re);
        }
    }
    Ok(refit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{poly_from_roots, poly_roots};
    use nalgebra::Complex;

    /// A step and back, and the response of `B/F` to it, noise-free.
    fn record(b: &[f64], f: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let u: Vec<f64> = (0..300)
            .map(|k| if (50..175).contains(&k) { 0.01 } else { 0.0 })
            .collect();
        let mut y = vec![0.0; u.len()];
        ident::simulate_tf(b, f, &u, &mut y).unwrap();
        (u, y)
    }

    /// The continuous-time `C B` and `C A B` of `b(q)/F(q)` (ZOH image, nk = 1).
    fn markov(b: &[f64; 3], f: &[f64; 3], h: f64) -> (f64, f64) {
        let tf = crate::lti::TransferFunction::new(
            vec![0.0, b[0], b[1], b[2]],
            vec![1.0, f[0], f[1], f[2]],
            h,
        )
        .unwrap();
        let c = tf.to_state_space().d2c_zoh().unwrap();
        ((c.c() * c.b())[(0, 0)], (c.c() * c.a() * c.b())[(0, 0)])
    }

    /// A servo of relative degree 3 (the SPEC's prefilter and mass–spring–damper) is its own
    /// relative-degree-3 refit: from a free fit nudged off it (numerator and denominator 1 %
    /// off), the refit recovers its response to 1e-9 of the step and has `C B = C A B = 0`; the
    /// perturbed start itself has `C B ≠ 0`.
    #[test]
    fn the_relative_degree_three_refit_recovers_a_servo_and_has_no_reference_feedthrough() {
        let h = 0.004;
        let (b, f) = crate::observer::design::paper_cell::servo_oe(h, 8.0, 0.7, 0.008);
        let (u, y) = record(&[0.0, b[0], b[1], b[2]], &[1.0, f[0], f[1], f[2]]);
        let start = model(
            &[0.0, 1.01 * b[0], 0.99 * b[1], 1.01 * b[2]],
            &[1.0, 1.001 * f[0], f[1], f[2]],
        );
        let (cb0, _) = markov(
            &[start.b[1], start.b[2], start.b[3]],
            &[start.f[1], start.f[2], start.f[3]],
            h,
        );
        assert!(cb0.abs() > 1e-3, "the start has feedthrough: C B = {cb0}");
        let smooth = relative_degree_three(&start, &u, &y, h).expect("refits");
        let bs = [smooth.b[1], smooth.b[2], smooth.b[3]];
        let fs = [smooth.f[1], smooth.f[2], smooth.f[3]];
        let (cb, cab) = markov(&bs, &fs, h);
        let scale = (markov(&b, &f, h).1).abs().max(1.0);
        assert!(
            cb.abs() < 1e-9 && cab.abs() < 1e-9 * scale,
            "C B {cb}, C A B {cab}"
        );
        let mut y_hat = vec![0.0; u.len()];
        ident::simulate_tf(&smooth.b, &smooth.f, &u, &mut y_hat).unwrap();
        let worst = y
            .iter()
            .zip(&y_hat)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9 * 0.01, "worst output error {worst:.3e} m");
        assert!(smooth.std_dev.iter().all(|s| s.is_finite()));
    }

    fn model(b: &[f64], f: &[f64]) -> OeModel {
        OeModel {
            b: b.to_vec(),
            f: f.to_vec(),
            nk: 1,
            covariance: nalgebra::DMatrix::zeros(6, 6),
            std_dev: vec![0.0; 6],
            loss: 0.0,
            noise_variance: 0.0,
            fit_percent: 100.0,
            iterations: 0,
            stop_reason: ident::StopReason::LossTolerance,
        }
    }

    #[test]
    fn a_small_negative_real_pole_is_mirrored_and_the_numerator_refitted() {
        let c = |re: f64, im: f64| Complex::new(re, im);
        // The data: poles 0.86 ± 0.075i and +0.015 (a mode faster than the sample period).
        let f_true = poly_from_roots(&[c(0.86, 0.075), c(0.86, -0.075), c(0.015, 0.0)]);
        let b_true = [0.0, 0.0028, 0.0091, 0.0019];
        let (u, y) = record(&b_true, &f_true);
        // A fit that put the fast pole at −0.015, with the numerator that goes with it.
        let f_bad = poly_from_roots(&[c(0.86, 0.075), c(0.86, -0.075), c(-0.015, 0.0)]);
        let mut adjusted = PoleAdjustments::default();
        let fixed = admissible(model(&b_true, &f_bad), &u, &y, &mut adjusted).unwrap();
        let mirrored = &adjusted.mirrored;
        assert_eq!(mirrored.len(), 1);
        assert!(adjusted.slowed.is_empty());
        assert!((mirrored[0] + 0.015).abs() < 1e-9, "{mirrored:?}");
        let roots = poly_roots(&fixed.f).unwrap();
        assert!(
            roots.iter().all(|r| r.im.abs() > 1e-12 || r.re > 0.0),
            "{roots:?}"
        );
        // The refitted numerator reproduces the data: it is the true system.
        assert!(fixed.fit_percent > 99.999, "fit {}", fixed.fit_percent);
        for (b, t) in fixed.b.iter().zip(b_true) {
            assert!((b - t).abs() < 1e-9, "{:?}", fixed.b);
        }
    }

    #[test]
    fn a_real_alternating_pole_and_an_admissible_model_are_left_alone() {
        let c = |re: f64, im: f64| Complex::new(re, im);
        let b = [0.0, 0.0028, 0.0091, 0.0019];
        for pole in [-0.3, 0.3] {
            let f = poly_from_roots(&[c(0.86, 0.075), c(0.86, -0.075), c(pole, 0.0)]);
            let (u, y) = record(&b, &f);
            let mut adjusted = PoleAdjustments::default();
            let same = admissible(model(&b, &f), &u, &y, &mut adjusted).unwrap();
            assert!(adjusted.mirrored.is_empty() && adjusted.slowed.is_empty());
            assert_eq!(same.f, f);
        }
    }

    #[test]
    fn a_pole_slower_than_the_record_is_moved_to_its_time_constant() {
        let c = |re: f64, im: f64| Complex::new(re, im);
        // The data: a servo whose slow mode (integral action) has a time constant of 150
        // samples and a small residue, 3 % of a step (a zero at `z`, `(1 − 0.9934) / (1 − z)
        // = 0.97`): `B ∝ (0.0028 + 0.0091 q⁻¹)(1 − z q⁻¹)`, scaled to the unit static gain that
        // integral action holds.
        let f_true = poly_from_roots(&[c(0.86, 0.075), c(0.86, -0.075), c(0.9934, 0.0)]);
        let z = 1.0 - (1.0 - 0.9934) / 0.97;
        let b_shape = [0.0, 0.0028, 0.0091 - 0.0028 * z, -0.0091 * z];
        let gain = f_true.iter().sum::<f64>() / b_shape.iter().sum::<f64>();
        let b_true = b_shape.map(|b| b * gain);
        let (u, y) = record(&b_true, &f_true);
        // A fit that put the slow pole at 1 − 1.2e-10 (the numerator kept).
        let f_bad = poly_from_roots(&[c(0.86, 0.075), c(0.86, -0.075), c(1.0 - 1.2e-10, 0.0)]);
        let mut adjusted = PoleAdjustments::default();
        let fixed = admissible(model(&b_true, &f_bad), &u, &y, &mut adjusted).unwrap();
        assert_eq!(adjusted.slowed.len(), 1, "{adjusted:?}");
        assert!(adjusted.mirrored.is_empty());
        let slowest = (-1.0 / u.len() as f64).exp();
        let roots = poly_roots(&fixed.f).unwrap();
        assert!(
            roots.iter().all(|r| r.norm() <= slowest + 1e-12),
            "{roots:?}"
        );
        assert!(
            roots.iter().any(|r| (r.re - slowest).abs() < 1e-9),
            "{roots:?}"
        );
        // With the pole where the record can place it, the refitted model still explains most
        // of it (the true mode is slower than the record can show).
        assert!(fixed.fit_percent > 95.0, "fit {}", fixed.fit_percent);
        // And it keeps the servo's unit static gain, which the record alone does not show.
        let dc = fixed.b.iter().sum::<f64>() / fixed.f.iter().sum::<f64>();
        assert!((dc - 1.0).abs() < 1e-9, "static gain {dc}");
    }
}
