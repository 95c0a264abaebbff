//! Step: fusion (paper (28), SPEC §5 step 7). The calibrated accelerometers, their fusion
//! variances `P_ij` from free motion and the fused specific force's noise at rest (tool frame,
//! m/s²).

use std::ops::Range;

use nalgebra::{DMatrix, DVector, Vector3};

use super::CalibrationError;
use super::noise::RestNoise;
use super::offsets::Offsets;
use super::segments::Segmentation;
use super::sensitivities::Sensitivities;
use super::statics::Statics;
use crate::accel::{AccelError, Accelerometer, AccelerometerFusion};
use crate::log::Log;
use crate::stats::{mean_var, pooled_variance, variance_of};

type V3 = Vector3<f64>;

/// Noise floor of a calibrated accelerometer axis, m/s², that keeps variances positive for
/// noise-free channels.
pub(super) const ACCEL_NOISE_FLOOR_MPS2: f64 = 1e-6;

/// The calibrated accelerometers and their fusion.
#[derive(Clone, Debug)]
pub(super) struct Fusion {
    /// The inverse-covariance fusion of the calibrated accelerometers.
    pub fusion: AccelerometerFusion,
    /// Fusion variance `P` of each accelerometer per tool axis, (m/s²)².
    pub variances: Vec<V3>,
    /// Calibrated noise at rest of each accelerometer per tool axis, (m/s²)².
    pub accel_noise_var: Vec<V3>,
    /// Noise at rest of the fused specific force per tool axis, (m/s²)².
    pub fused_var: V3,
}

/// Phase names of the step records, for messages.
fn steps_phase(seg: &Segmentation) -> String {
    let names: Vec<&str> = seg.steps.iter().map(|s| s.record.phase.as_str()).collect();
    names.join(", ")
}

/// The fused specific force (tool frame, m/s²) of the rows `rows`; `phase` names them in an
/// error.
pub(super) fn fused_readings(
    log: &Log,
    fusion: &AccelerometerFusion,
    rows: Range<usize>,
    phase: &str,
) -> Result<Vec<V3>, CalibrationError> {
    let mut volts = Vec::with_capacity(log.accelerometer_count());
    rows.map(|k| {
        volts.clear();
        volts.extend(log.accelerometers.iter().map(|a| a[k]));
        fusion
            .fuse(&volts)
            .map_err(|source| CalibrationError::Accelerometers {
                phase: phase.to_string(),
                source,
            })
    })
    .collect()
}

/// The fusion of the accelerometers calibrated by `sens` and `offsets`.
pub(super) fn fusion(
    log: &Log,
    seg: &Segmentation,
    noise: &RestNoise,
    sens: &Sensitivities,
    offsets: &Offsets,
    statics: &Statics,
) -> Result<Fusion, CalibrationError> {
    let accel_err = |source: AccelError| CalibrationError::Accelerometers {
        phase: steps_phase(seg),
        source,
    };
    let n_acc = log.accelerometer_count();
    let accelerometers: Vec<Accelerometer> = (0..n_acc)
        .map(|j| {
            Accelerometer::new(j + 1, sens.value[j], offsets.value[j])
                .map(|a| a.with_mounting(sens.mounting[j]))
        })
        .collect::<Result<_, _>>()
        .map_err(accel_err)?;
    let accel_noise_var: Vec<V3> = (0..n_acc)
        .map(|j| noise.volt_var[j].component_div(&sens.value[j].component_mul(&sens.value[j])))
        .collect();
    let variances = free_motion_variances(log, seg, &accelerometers, &accel_noise_var, statics)?;
    let fusion = AccelerometerFusion::new(accelerometers, &variances).map_err(accel_err)?;
    let fused_holds = seg
        .statics
        .iter()
        .map(|w| {
            let fused = fused_readings(log, &fusion, w.start..w.end, &w.phase)?;
            let (_, var) = mean_var(0..fused.len(), |k| fused[k]);
            Ok((var, w.len()))
        })
        .collect::<Result<Vec<_>, CalibrationError>>()?;
    Ok(Fusion {
        fusion,
        variances,
        accel_noise_var,
        fused_var: pooled_variance(fused_holds.into_iter()),
    })
}

/// Fusion variances of every accelerometer per tool axis in free motion: every step record
/// after its first jump.
fn free_motion_variances(
    log: &Log,
    seg: &Segmentation,
    accelerometers: &[Accelerometer],
    accel_noise_var: &[V3],
    statics: &Statics,
) -> Result<Vec<V3>, CalibrationError> {
    let n_acc = accelerometers.len();
    let (mass, bias) = (statics.mass.value, statics.bias);
    let rows: Vec<usize> = seg
        .steps
        .iter()
        .flat_map(|s| s.jumps[0]..s.record.end)
        .collect();
    let mut p_fusion = vec![V3::zeros(); n_acc];
    for t in 0..3 {
        let mut diff_u = vec![0.0; n_acc];
        let mut pair = DMatrix::zeros(n_acc, n_acc);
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
            .map(|j| accel_noise_var[j][t].max(ACCEL_NOISE_FLOOR_MPS2.powi(2)))
            .collect();
        let p = fusion_variances(&diff_u, &pair, &floor).ok_or_else(|| {
            CalibrationError::Degenerate {
                phase: steps_phase(seg),
                reason: "the fusion variances are not identifiable from the pairwise \
                         differences of the accelerometers and the force sensor"
                    .to_string(),
            }
        })?;
        for (j, p) in p.into_iter().enumerate() {
            p_fusion[j][t] = p;
        }
    }
    Ok(p_fusion)
}

/// Fusion variances `P_j` of one tool axis from the pairwise difference variances in free
/// motion: `var(â_j − y) = P_u + P_j`, `var(â_j − â_k) = P_j + P_k` (`y` the force sensor's
/// inertial signal, `P_u` its own error variance), solved by least squares. The force sensor's
/// error is common to every `â_j − y`; attributing it to `P_u` keeps it out of the weights. With
/// one accelerometer `P_1 = var(â_1 − y)` (paper (28)). Each `P_j` is at least `floor_j`.
/// `None` when the normal equations are singular.
fn fusion_variances(diff_u: &[f64], diff_pair: &DMatrix<f64>, floor: &[f64]) -> Option<Vec<f64>> {
    let n = diff_u.len();
    if n == 1 {
        return Some(vec![diff_u[0].max(floor[0])]);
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
    let x = ata.lu().solve(&atd)?;
    Some((0..n).map(|j| x[1 + j].max(floor[j])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fusion_variances_separate_common_error() {
        // True P: force 0.09, accelerometers 0.0036 and 0.0144.
        let (pu, p1, p2) = (0.09, 0.0036, 0.0144);
        let mut pair = DMatrix::zeros(2, 2);
        pair[(0, 1)] = p1 + p2;
        let p = fusion_variances(&[pu + p1, pu + p2], &pair, &[1e-6, 1e-6]).unwrap();
        assert!(
            (p[0] - p1).abs() < 1e-12 && (p[1] - p2).abs() < 1e-12,
            "{p:?}"
        );
    }
}
