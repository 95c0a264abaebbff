//! The force-error budget of a calibration: how far the observer's contact-force estimate is off
//! because of the calibrated parameters' errors, and how much of it comes from each parameter.
//!
//! First-order propagation of the standard errors (and of the covariances the estimator knows)
//! through the observer, for the tool held still or moving at constant velocity in an
//! orientation `R_WT` (the cruise and the steady contact of an experiment):
//!
//! - the per-axis observer (world axis `i`) sees the gravity-compensated force
//!   `u'_i = (R (u − b̂))_i + m̂ g_i` and the kinematic acceleration `â_i = (R f̂)_i + g_i`; a
//!   parameter error shifts them by `δu'_i = −(R δb)_i + g_i δm` and `δâ_i = (R δf̂)_i`;
//! - the observer is linear and time invariant: a constant shift of its measurements shifts its
//!   estimate by the DC gains `G_u`, `G_a` of its steady Kalman filter (computed from the
//!   design, not assumed), so `δF̂_Wi = G_u,i δu'_i + G_a,i δâ_i`, and the tool-frame estimate by
//!   `Rᵀ δF̂_W`;
//! - mass and bias come from one least-squares fit: their full covariance is used (the mass–bias
//!   term, usually negative, is reported on its own so that the parts add up);
//! - accelerometer `j` reads `f̂_j = R_TA diag(K)⁻¹ (V − V0)`; at the specific force `f` (tool
//!   frame) its parameters' errors move it by `δf̂_j = J_j δx_j`,
//!   `J_j = [−R_TA diag(f_a/K), −[f]×, −R_TA diag(K)⁻¹]` on `x = [K, θ, V0]` (`f_a = R_TAᵀ f`,
//!   `θ` the mounting's small rotation), and the fused force by `Σ_j W_j δf̂_j` (`W_j` the
//!   fusion weights per tool axis); each accelerometer's 9×9 covariance comes from its joint
//!   solve (`Provenance::accelerometer_covariance`). The parts: sensitivities, mountings and
//!   offsets (each block alone) and their correlations (the cross-block terms; the offsets and
//!   sensitivities of one solve are strongly anti-correlated where the holds pin `K f + V0`).
//!
//! - at a constant velocity `v_i` along world axis `i` the observer expects the sensor chains'
//!   ripple `γ_u v_i`, `γ_a v_i` (m/s²): a ripple gain's error acts as a constant measurement
//!   error `m δγ_u v_i` of the force and `δγ_a v_i` of the acceleration, through the same DC
//!   gains (zero at rest and in steady contact).
//!
//! - in steady contact with a force `F_i` along world axis `i` the robot deflects `F_i / K_i`
//!   while the observer's model expects `F_i / K̂_i`: a relative stiffness error `ρ` acts as a
//!   constant position-measurement error `F_i ρ / K_i`, through the position DC gain `G_p,i`.
//!
//! Neglected (second order or not known to the estimator): the small correlation of the dynamic
//! sensitivities with the mass, correlations between different accelerometers, and
//! the noise of the experiment itself (the budget is the part that a longer experiment does not
//! average away). In motion, the mass error also adds `δm · |a|` for a kinematic acceleration
//! `a` ([`ForceBudget::mass_std_kg`] per m/s²), and the sensitivity errors `m σ_K/K · |a|`.

use nalgebra::{Matrix3, Matrix4, SMatrix, UnitQuaternion, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use super::estimate::Provenance;
use super::file::Calibration;
use super::file::CalibrationFileError;
use crate::frames::gravity_world;
use crate::observer::design::{
    ACCELERATION_MEASUREMENT, AxisObserverDesign, FORCE_MEASUREMENT, FORCE_STATE,
    POSITION_MEASUREMENT, StateMatrix,
};

/// The variance contributions (N²) to the error of one tool axis of the force estimate; they
/// add up to [`BudgetAxis::total_var_n2`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BudgetAxis {
    /// From the mass's error alone, N².
    pub mass_n2: f64,
    /// From the force bias's errors alone, N².
    pub bias_n2: f64,
    /// Twice the mass–bias covariance term (negative when the fit anti-correlates them), N².
    pub mass_bias_n2: f64,
    /// From the accelerometers' offsets alone, N².
    pub offsets_n2: f64,
    /// From the accelerometers' sensitivities alone, N².
    pub sensitivities_n2: f64,
    /// From the accelerometers' mountings alone, N².
    #[serde(default)]
    pub mountings_n2: f64,
    /// The correlations of each accelerometer's sensitivities, mounting and offsets (the
    /// cross terms of its joint solve; negative where they compensate), N².
    #[serde(default)]
    pub accelerometer_correlations_n2: f64,
    /// From the ripple gains (force sensor's and accelerometers' chains) at the given
    /// velocity, N² (zero at rest).
    pub ripple_n2: f64,
    /// From the servo stiffnesses at the given contact force, N² (zero out of contact or when
    /// the stiffness was given, hence of unknown error).
    pub stiffness_n2: f64,
}

impl BudgetAxis {
    /// The whole variance, N².
    pub fn total_var_n2(&self) -> f64 {
        self.mass_n2
            + self.bias_n2
            + self.mass_bias_n2
            + self.offsets_n2
            + self.sensitivities_n2
            + self.mountings_n2
            + self.accelerometer_correlations_n2
            + self.ripple_n2
            + self.stiffness_n2
    }

    /// The predicted standard deviation of the force estimate's error, N.
    pub fn total_std_n(&self) -> f64 {
        self.total_var_n2().max(0.0).sqrt()
    }
}

/// The force-error budget at rest (or at constant velocity) in one orientation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForceBudget {
    /// Per tool axis x, y, z.
    pub axes: [BudgetAxis; 3],
    /// The DC gains `(G_a, G_u)` of each world axis's observer: from a constant kinematic
    /// acceleration error (N per m/s²) and from a constant force error (N per N).
    pub dc_gains: [(f64, f64); 3],
    /// The DC gain `G_p` of each world axis's observer from a constant position error, N/m.
    pub position_dc_gains: [f64; 3],
    /// The mass's standard error, kg: in motion it adds this many N per m/s² of acceleration.
    pub mass_std_kg: f64,
}

/// The tool's state the budget is made for: still, at constant velocity, or in steady contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BudgetState {
    /// Orientation `R_WT`.
    pub orientation: UnitQuaternion<f64>,
    /// Constant velocity, world, m/s (zero at rest and in steady contact).
    pub velocity_w: Vector3<f64>,
    /// Steady contact force, world, N (zero out of contact).
    pub contact_force_w: Vector3<f64>,
}

impl BudgetState {
    /// At rest in orientation `orientation`.
    pub fn at_rest(orientation: UnitQuaternion<f64>) -> Self {
        Self {
            orientation,
            velocity_w: Vector3::zeros(),
            contact_force_w: Vector3::zeros(),
        }
    }
}

/// The part of the observer's error that the calibration's errors cause, with the tool in the
/// state `state`.
pub fn force_budget(
    cal: &Calibration,
    prov: &Provenance,
    state: &BudgetState,
) -> Result<ForceBudget, CalibrationFileError> {
    let r_wt = &state.orientation;
    let velocity_w = &state.velocity_w;
    let observer = cal.observer()?;
    let dc_gains = observer.axes().each_ref().map(|a| dc_gains(a.design()));
    let position_dc_gains = observer
        .axes()
        .each_ref()
        .map(|a| dc_gain_of(a.design(), POSITION_MEASUREMENT));
    let stiffness = cal.axis.as_array().map(|a| {
        (
            a.observer.servo_stiffness_n_per_m,
            a.servo_stiffness_std_n_per_m.unwrap_or(0.0),
        )
    });
    let rot: Matrix3<f64> = r_wt.to_rotation_matrix().into_inner();
    let g = gravity_world();
    let f = r_wt.inverse_transform_vector(&(-g));
    let cov = Matrix4::from_fn(|r, c| prov.mass_bias_covariance[r][c]);
    let weights = observer.sensors().fusion.weights().to_vec();
    // Covariance of the fused specific force's error (tool frame) from each block of the
    // accelerometers' parameters: [sensitivities, mountings, offsets, cross-block terms].
    let mut acc = [Matrix3::<f64>::zeros(); 4];
    for (j, a) in cal.accelerometer.iter().enumerate() {
        let Some(c) = prov.accelerometer_covariance.get(j) else {
            continue;
        };
        let sigma = SMatrix::<f64, 9, 9>::from_fn(|r, k| c[r][k]);
        let r_ta = a.mounting().to_rotation_matrix().into_inner();
        let k = Vector3::from(a.sensitivity_v_per_mps2);
        let f_a = r_ta.transpose() * f;
        let w = Matrix3::from_diagonal(&weights[j]);
        let blocks = [
            -(w * r_ta * Matrix3::from_diagonal(&f_a.component_div(&k))),
            -(w * f.cross_matrix()),
            -(w * r_ta * Matrix3::from_diagonal(&k.map(|v| 1.0 / v))),
        ];
        let mut jac = SMatrix::<f64, 3, 9>::zeros();
        let mut alone = Matrix3::zeros();
        for (b, block) in blocks.iter().enumerate() {
            jac.fixed_view_mut::<3, 3>(0, 3 * b).copy_from(block);
            let part = block * sigma.fixed_view::<3, 3>(3 * b, 3 * b) * block.transpose();
            acc[b] += part;
            alone += part;
        }
        acc[3] += jac * sigma * jac.transpose() - alone;
    }
    let axes = std::array::from_fn(|k| {
        // δF̂_tool,k = Σ_i R_ik (G_u,i δu'_i + G_a,i δâ_i).
        let mut c = Vector4::<f64>::zeros(); // coefficients on [δm, δb_x, δb_y, δb_z]
        let mut d = Vector3::<f64>::zeros(); // coefficients on δf̂_t
        for i in 0..3 {
            let (ga, gu) = dc_gains[i];
            let w = rot[(i, k)];
            c[0] += w * gu * g[i];
            for t in 0..3 {
                c[1 + t] -= w * gu * rot[(i, t)];
                d[t] += w * ga * rot[(i, t)];
            }
        }
        let mass_n2 = c[0] * c[0] * cov[(0, 0)];
        let mut bias_n2 = 0.0;
        let mut mass_bias_n2 = 0.0;
        for t in 1..4 {
            mass_bias_n2 += 2.0 * c[0] * c[t] * cov[(0, t)];
            for s in 1..4 {
                bias_n2 += c[t] * c[s] * cov[(t, s)];
            }
        }
        let part = |m: &Matrix3<f64>| d.dot(&(m * d));
        // Ripple: world axis i's chains, independent across axes and chains.
        let mut ripple_n2 = 0.0;
        for i in 0..3 {
            if let Some(r) = prov.ripple[i] {
                let (ga, gu) = dc_gains[i];
                let w = rot[(i, k)] * velocity_w[i];
                ripple_n2 += (w * gu * cal.mass_kg * r.force_sensor.std_err).powi(2)
                    + (w * ga * r.accelerometer.std_err).powi(2);
            }
        }
        let mut stiffness_n2 = 0.0;
        for i in 0..3 {
            let (k_i, sk) = stiffness[i];
            let dp = state.contact_force_w[i] / k_i * (sk / k_i);
            stiffness_n2 += (rot[(i, k)] * position_dc_gains[i] * dp).powi(2);
        }
        BudgetAxis {
            ripple_n2,
            stiffness_n2,
            mass_n2,
            bias_n2,
            mass_bias_n2,
            sensitivities_n2: part(&acc[0]),
            mountings_n2: part(&acc[1]),
            offsets_n2: part(&acc[2]),
            accelerometer_correlations_n2: part(&acc[3]),
        }
    });
    Ok(ForceBudget {
        axes,
        dc_gains,
        position_dc_gains,
        mass_std_kg: cal.mass_std_kg,
    })
}

/// DC gains of an axis observer's force estimate `(G_a, G_u)`: its steady response to a
/// constant unit error of the acceleration and of the force measurement (reference and
/// position unchanged). With `M = A (I − K C)`, the a-priori state settles at
/// `s = (I − M)⁻¹ A K z`; the estimate is `[s + K (z − C s)]_F + n (z − C s)_u`.
pub fn dc_gains(design: &AxisObserverDesign) -> (f64, f64) {
    (
        dc_gain_of(design, ACCELERATION_MEASUREMENT),
        dc_gain_of(design, FORCE_MEASUREMENT),
    )
}

/// DC gain of the force estimate from measurement `index` (0 position, 1 acceleration,
/// 2 force), as [`dc_gains`]; NaN when the filter has no steady state.
pub fn dc_gain_of(design: &AxisObserverDesign, index: usize) -> f64 {
    let gains = &design.steady;
    let k = &gains.gain;
    let eye = StateMatrix::identity();
    let m = design.a * (eye - k * design.c);
    let Some(inv) = (eye - m).try_inverse() else {
        return f64::NAN;
    };
    let mut z = Vector3::zeros();
    z[index] = 1.0;
    let s = inv * design.a * k * z;
    let innovation = z - design.c * s;
    let post = s + k * innovation;
    post[FORCE_STATE] + gains.newton_correction * innovation[FORCE_MEASUREMENT]
}
