//! Accelerometer model (paper (8)) and inverse-covariance fusion (paper (9), (28)).
//!
//! Per accelerometer `j` and axis `i` of its own frame `A_j`:
//! `V_ij = K_gij · f_Aj,i + V_0ij` (V), `f_Aj` the specific force (m/s²) in `A_j`. The inverse
//! `f̂_Aj = K_gj⁻¹ (V_j − V_0j)` is rotated into the tool frame by the mounting rotation `R_TAj`.
//! Fusion per tool axis weights accelerometer `j` by `1 / P_ij`, where `P_ij` is the variance of
//! its calibrated axis-`i` signal against the force sensor's inertial signal, measured in free
//! motion during calibration: `â_i = Σ_j (â_ij / P_ij) / Σ_j (1 / P_ij)`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Errors in accelerometer parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AccelError {
    /// No accelerometer was given.
    #[error("at least one accelerometer is needed")]
    NoAccelerometer,
    /// A sensitivity is zero, negative or not finite.
    #[error(
        "accelerometer {index} axis {axis}: sensitivity {value} V/(m/s²) must be finite and > 0"
    )]
    BadSensitivity {
        index: usize,
        axis: char,
        value: f64,
    },
    /// An offset is not finite.
    #[error("accelerometer {index} axis {axis}: offset {value} V must be finite")]
    BadOffset {
        index: usize,
        axis: char,
        value: f64,
    },
    /// A fusion variance is zero, negative or not finite.
    #[error(
        "accelerometer {index} axis {axis}: fusion variance {value} (m/s²)² must be finite and > 0"
    )]
    BadVariance {
        index: usize,
        axis: char,
        value: f64,
    },
    /// The number of voltage vectors does not match the number of accelerometers.
    #[error("expected {expected} accelerometer readings, got {found}")]
    CountMismatch { expected: usize, found: usize },
}

const AXES: [char; 3] = ['x', 'y', 'z'];

/// One calibrated accelerometer: the inverse of model (8).
#[derive(Clone, Debug, PartialEq)]
pub struct Accelerometer {
    /// Sensitivity `K_g` per axis of the accelerometer frame, V/(m/s²).
    pub sensitivity: Vector3<f64>,
    /// Zero offset `V_0` per axis, V.
    pub offset: Vector3<f64>,
    /// Mounting rotation `R_TA` (accelerometer frame → tool frame); set with
    /// [`Accelerometer::with_mounting`].
    mounting: UnitQuaternion<f64>,
    /// `1 / K_g` per axis, (m/s²)/V (precomputed: the real-time path multiplies).
    inverse_sensitivity: Vector3<f64>,
    /// `R_TA` as a matrix, `None` for the identity (precomputed).
    mounting_matrix: Option<Matrix3<f64>>,
    /// Where it sits on the tool relative to the tool's centre of mass, tool frame, m (its
    /// lever arm `r`: it reads the rotational specific force `α × r + ω × (ω × r)` on top of the
    /// centre of mass's, which the force sensor's inertial signal measures).
    lever_arm: Vector3<f64>,
}

impl Accelerometer {
    /// A validated accelerometer with identity mounting; `index` (from 1) names it in errors.
    pub fn new(
        index: usize,
        sensitivity: Vector3<f64>,
        offset: Vector3<f64>,
    ) -> Result<Self, AccelError> {
        for i in 0..3 {
            let k = sensitivity[i];
            if !(k.is_finite() && k > 0.0) {
                return Err(AccelError::BadSensitivity {
                    index,
                    axis: AXES[i],
                    value: k,
                });
            }
            if !offset[i].is_finite() {
                return Err(AccelError::BadOffset {
                    index,
                    axis: AXES[i],
                    value: offset[i],
                });
            }
        }
        Ok(Self {
            sensitivity,
            offset,
            mounting: UnitQuaternion::identity(),
            inverse_sensitivity: sensitivity.map(|k| 1.0 / k),
            mounting_matrix: None,
            lever_arm: Vector3::zeros(),
        })
    }

    /// Mounting rotation `R_TA`.
    pub fn mounting(&self) -> UnitQuaternion<f64> {
        self.mounting
    }

    /// The same accelerometer mounted with rotation `r_ta` (accelerometer frame → tool frame).
    pub fn with_mounting(mut self, r_ta: UnitQuaternion<f64>) -> Self {
        self.mounting = r_ta;
        self.mounting_matrix =
            (r_ta.angle() != 0.0).then(|| r_ta.to_rotation_matrix().into_inner());
        self
    }

    /// The same accelerometer at lever arm `r` from the tool's centre of mass (tool frame, m).
    pub fn with_lever_arm(mut self, r: Vector3<f64>) -> Self {
        self.lever_arm = r;
        self
    }

    /// Its lever arm from the tool's centre of mass (tool frame, m).
    pub fn lever_arm(&self) -> Vector3<f64> {
        self.lever_arm
    }

    /// Specific force in the tool frame, m/s², from this accelerometer's output `volts` (V).
    #[inline]
    pub fn specific_force_tool(&self, volts: &Vector3<f64>) -> Vector3<f64> {
        let f_a = (volts - self.offset).component_mul(&self.inverse_sensitivity);
        match &self.mounting_matrix {
            Some(r) => r * f_a,
            None => f_a,
        }
    }
}

/// Inverse-covariance fusion of several calibrated accelerometers (paper (28)).
#[derive(Clone, Debug, PartialEq)]
pub struct AccelerometerFusion {
    accelerometers: Vec<Accelerometer>,
    /// Normalised weights per accelerometer and tool axis (each axis sums to 1 over `j`).
    weights: Vec<Vector3<f64>>,
    /// Variance of the fused estimate per tool axis, (m/s²)², assuming independent errors.
    fused_variance: Vector3<f64>,
}

impl AccelerometerFusion {
    /// Fusion with weights `1 / P_ij` from each accelerometer's variances `P_j` ((m/s²)², per
    /// tool axis).
    pub fn new(
        accelerometers: Vec<Accelerometer>,
        variances: &[Vector3<f64>],
    ) -> Result<Self, AccelError> {
        if accelerometers.is_empty() {
            return Err(AccelError::NoAccelerometer);
        }
        if variances.len() != accelerometers.len() {
            return Err(AccelError::CountMismatch {
                expected: accelerometers.len(),
                found: variances.len(),
            });
        }
        let mut total = Vector3::<f64>::zeros();
        for (j, p) in variances.iter().enumerate() {
            for i in 0..3 {
                if !(p[i].is_finite() && p[i] > 0.0) {
                    return Err(AccelError::BadVariance {
                        index: j + 1,
                        axis: AXES[i],
                        value: p[i],
                    });
                }
                total[i] += 1.0 / p[i];
            }
        }
        let weights = variances
            .iter()
            .map(|p| Vector3::from_fn(|i, _| (1.0 / p[i]) / total[i]))
            .collect();
        Ok(Self {
            accelerometers,
            weights,
            fused_variance: total.map(|s| 1.0 / s),
        })
    }

    /// The accelerometers, in log order.
    pub fn accelerometers(&self) -> &[Accelerometer] {
        &self.accelerometers
    }

    /// Normalised fusion weights per accelerometer and tool axis.
    pub fn weights(&self) -> &[Vector3<f64>] {
        &self.weights
    }

    /// Variance of the fused specific force per tool axis, (m/s²)².
    pub fn fused_variance(&self) -> Vector3<f64> {
        self.fused_variance
    }

    /// Fused specific force in the tool frame, m/s², from every accelerometer's output (V).
    /// Allocation-free; `volts.len()` must equal the accelerometer count.
    #[inline]
    pub fn fuse(&self, volts: &[Vector3<f64>]) -> Result<Vector3<f64>, AccelError> {
        if volts.len() != self.accelerometers.len() {
            return Err(AccelError::CountMismatch {
                expected: self.accelerometers.len(),
                found: volts.len(),
            });
        }
        let mut f = Vector3::zeros();
        for ((acc, w), v) in self.accelerometers.iter().zip(&self.weights).zip(volts) {
            f += acc.specific_force_tool(v).component_mul(w);
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acc(k: f64, v0: f64) -> Accelerometer {
        Accelerometer::new(1, Vector3::repeat(k), Vector3::repeat(v0)).unwrap()
    }

    #[test]
    fn inverse_model_recovers_specific_force() {
        let a = Accelerometer::new(
            1,
            Vector3::new(0.05, 0.1, 0.02),
            Vector3::new(2.5, 2.4, 2.6),
        )
        .unwrap();
        let f = Vector3::new(1.0, -2.0, 9.81);
        let v = a.offset + a.sensitivity.component_mul(&f);
        assert!((a.specific_force_tool(&v) - f).norm() < 1e-12);
    }

    #[test]
    fn mounting_rotation_is_applied() {
        let r_ta = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let a = acc(0.05, 2.5).with_mounting(r_ta);
        let f_a = Vector3::new(1.0, 2.0, 3.0);
        let v = a.offset + a.sensitivity.component_mul(&f_a);
        assert!((a.specific_force_tool(&v) - r_ta * f_a).norm() < 1e-12);
        assert_eq!(a.mounting(), r_ta);
    }

    #[test]
    fn weights_follow_inverse_variance_and_fused_variance_is_smaller() {
        let fusion = AccelerometerFusion::new(
            vec![acc(0.05, 2.5), acc(0.1, 2.5)],
            &[Vector3::repeat(0.01), Vector3::repeat(0.04)],
        )
        .unwrap();
        let w = fusion.weights();
        assert!((w[0].x - 0.8).abs() < 1e-12 && (w[1].x - 0.2).abs() < 1e-12);
        assert!((fusion.fused_variance().x - 0.008).abs() < 1e-12);
        // Two accelerometers reading the same specific force fuse to it.
        let f = Vector3::new(0.3, -0.2, 9.81);
        let volts: Vec<_> = fusion
            .accelerometers()
            .iter()
            .map(|a| a.offset + a.sensitivity.component_mul(&f))
            .collect();
        assert!((fusion.fuse(&volts).unwrap() - f).norm() < 1e-12);
    }

    #[test]
    fn bad_parameters_are_typed_errors() {
        assert!(matches!(
            Accelerometer::new(2, Vector3::new(0.05, 0.0, 0.05), Vector3::zeros()),
            Err(AccelError::BadSensitivity {
                index: 2,
                axis: 'y',
                ..
            })
        ));
        assert!(matches!(
            AccelerometerFusion::new(vec![acc(0.05, 2.5)], &[Vector3::new(1.0, f64::NAN, 1.0)]),
            Err(AccelError::BadVariance { .. })
        ));
        assert!(matches!(
            AccelerometerFusion::new(vec![], &[]),
            Err(AccelError::NoAccelerometer)
        ));
        let fusion =
            AccelerometerFusion::new(vec![acc(0.05, 2.5)], &[Vector3::repeat(1.0)]).unwrap();
        assert!(matches!(
            fusion.fuse(&[]),
            Err(AccelError::CountMismatch {
                expected: 1,
                found: 0
            })
        ));
    }
}
