//! Step: statics. Tool mass `m` and force-sensor bias `b` (tool frame) by weighted least
//! squares over every static hold, `ū_w = m f_w + b` with `f_w = R_wᵀ(−g_W)` (SPEC §5 steps
//! 2–5, generalised to any number of poses); the paper's two-pose mass (24) for the report.

use nalgebra::{Matrix4, Vector3, Vector4};

use super::CalibrationError;
use super::noise::HoldStats;
use super::segments::{SegmentSource, Segmentation, Window};
use crate::frames::STANDARD_GRAVITY;
use crate::phase::{Phase, Pose};
use crate::stats::Estimate;

type V3 = Vector3<f64>;

/// Variance floor of a force sample in the least-squares weights, N².
const FORCE_VAR_FLOOR_N2: f64 = 1e-10;

/// Mass and bias from the static holds.
#[derive(Clone, Debug)]
pub(super) struct Statics {
    /// Tool mass, kg.
    pub mass: Estimate,
    /// Force-sensor bias, tool frame, N.
    pub bias: V3,
    /// Standard error of the bias, N.
    pub bias_std: V3,
    /// Covariance of `[m, b_x, b_y, b_z]` (kg, N), the standard errors' squares on its diagonal.
    pub cov: Matrix4<f64>,
    /// Reduced χ² of the fit.
    pub chi2: f64,
    /// The paper's two-pose mass (24), `|ū_z^B − ū_z^A| / g`, kg, when both poses are named.
    pub two_pose_mass_kg: Option<f64>,
}

/// Mass and bias of the static holds `holds` (statistics of `seg.statics`, same order).
pub(super) fn statics(
    holds: &[HoldStats],
    seg: &Segmentation,
) -> Result<Statics, CalibrationError> {
    let fit = mass_and_bias(holds, &seg.statics)?;
    let mass = fit.theta[0];
    if !(mass.is_finite() && mass > 0.0) {
        return Err(CalibrationError::Degenerate {
            phase: format!("{}, {}", Phase::Hold(Pose::A), Phase::Hold(Pose::B)),
            reason: format!("the static holds give a non-positive tool mass {mass:.4} kg"),
        });
    }
    let cov = fit.cov;
    let find = |pose: Pose| {
        let name = Phase::Hold(pose).name();
        seg.statics.iter().position(|w| w.phase == name)
    };
    let two_pose_mass_kg = match (find(Pose::A), find(Pose::B)) {
        (Some(a), Some(b)) if seg.source == SegmentSource::PhaseColumn => {
            Some((holds[b].force_mean.z - holds[a].force_mean.z).abs() / STANDARD_GRAVITY)
        }
        _ => None,
    };
    Ok(Statics {
        mass: Estimate::new(mass, cov[(0, 0)].sqrt()),
        bias: Vector3::new(fit.theta[1], fit.theta[2], fit.theta[3]),
        bias_std: Vector3::new(cov[(1, 1)].sqrt(), cov[(2, 2)].sqrt(), cov[(3, 3)].sqrt()),
        chi2: fit.chi2,
        cov,
        two_pose_mass_kg,
    })
}

/// The weighted least-squares fit of `[m, b]`.
struct MassBiasFit {
    /// `[m, b_x, b_y, b_z]`, kg and N.
    theta: Vector4<f64>,
    /// Covariance of `theta`, widened by the reduced χ² when it exceeds 1.
    cov: Matrix4<f64>,
    /// Reduced χ².
    chi2: f64,
}

/// Per-sample variance of the hold mean of force axis `i`, N².
fn mean_force_var(s: &HoldStats, i: usize) -> f64 {
    s.force_var[i].max(FORCE_VAR_FLOOR_N2) / s.n as f64
}

/// Weighted least squares of `ū_wi = m f_wi + b_i` over the holds.
fn mass_and_bias(holds: &[HoldStats], windows: &[Window]) -> Result<MassBiasFit, CalibrationError> {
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
            let var = mean_force_var(s, i);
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
            let r = s.force_mean[i] - theta[0] * s.gravity[i] - theta[1 + i];
            chi2 += r * r / mean_force_var(s, i);
        }
    }
    let dof = (3 * holds.len()).saturating_sub(4).max(1) as f64;
    let chi2 = chi2 / dof;
    let cov = cov * widening(chi2, dof);
    Ok(MassBiasFit { theta, cov, chi2 })
}

/// Upper-tail normal quantile of [`widening`]'s test (5 %).
const CHI2_TEST_Z: f64 = 1.645;

/// The factor the noise-only covariance is widened by for a reduced χ² `chi2` on `dof`
/// degrees of freedom. Scatter between holds beyond their noise (settling, drift) widens the
/// uncertainty by `chi2`, but only when `chi2` is significantly above 1 (above its 95 %
/// quantile, Wilson–Hilferty): a reduced χ² drawn from the noise alone scatters around 1
/// (±0.38 on the default program's 14 degrees of freedom), and widening by every draw above 1
/// made the standard errors ≈ 7 % pessimistic on average (Monte Carlo of
/// `docs/error-analysis.md`).
fn widening(chi2: f64, dof: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    let quantile = (1.0 - a + CHI2_TEST_Z * a.sqrt()).powi(3);
    if chi2 > quantile { chi2 } else { 1.0 }
}
