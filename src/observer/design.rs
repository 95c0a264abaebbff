//! Design of the per-axis observer: the augmented model, `Q`/`R`, Riccati gains and the Newton
//! constraint (SPEC §4; derivation in `docs/observer.md`).
//!
//! State `s` (7), per world axis:
//! `[x1, x2, x3, a_u, a_a, F, d]` — the identified robot model's state (a realisation of the
//! OE model from position reference to position, m), the model's acceleration as seen through the
//! force sensor's lag (`a_u`, m/s²) and through the accelerometers' lag (`a_a`, m/s²), the contact
//! force `F` (N, a random walk) and a slowly varying position offset `d` (m, a random walk) that
//! absorbs the model's static and lag errors in position.
//!
//! Measurements `z` (3): position `p = C x + d` (m), fused kinematic acceleration `â = a_a`
//! (m/s²), gravity-compensated force `u' = m a_u + F` (N).
//! Input: the position reference `r` (m); the contact force loads the servo as an equivalent
//! reference offset `v = r − F/K` (`K` the servo stiffness, N/m).
//!
//! On an axis with a compliant tool mount ([`ToolMount`], the paper's Optidrive between the
//! sensor and the tool body) the two lag states are the mount's deflection `s` (m, the measured
//! flange ahead of the tool body) and its rate `ṡ` (m/s): `s̈ = ÿ − ω² s − 2ζω ṡ + F/m`, the
//! tool body's acceleration `â = ω² s + 2ζω ṡ − F/m` and the force sensor, on the flange side,
//! reads the mount's force `u' = m (ω² s + 2ζω ṡ)` (`docs/observer.md` §2, "A compliant tool
//! mount").

use std::ops::Range;

use nalgebra::{Complex, DMatrix, Matrix3, RowVector3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::lti::matrix::{to_dynamic, to_static};
use crate::lti::{LtiError, StateSpace, TransferFunction};
use crate::riccati::{self, RiccatiError};

/// Number of states of the identified robot model (OE(3,3,1)).
pub const MODEL_ORDER: usize = 3;
/// The identified robot model's states `x1..x3`: the first [`MODEL_ORDER`] entries of the state.
pub const ROBOT_STATES: Range<usize> = 0..MODEL_ORDER;
/// Index of the model acceleration seen through the force sensor's lag, `a_u`.
pub const FORCE_SENSOR_ACC_STATE: usize = 3;
/// Index of the model acceleration seen through the accelerometers' lag, `a_a`.
pub const ACCELEROMETER_ACC_STATE: usize = 4;
/// States of the robot-and-sensor model (the robot's and the two lagged accelerations), the
/// first entries of the state; the contact force and the offset follow.
pub const MODEL_STATES: usize = 5;
/// Observer state dimension.
pub const STATES: usize = 7;
/// Number of measurements (position, acceleration, force).
pub const MEASUREMENTS: usize = 3;

/// Index of the contact force in the state.
pub const FORCE_STATE: usize = 5;
/// Index of the position offset in the state.
pub const OFFSET_STATE: usize = 6;
/// Index of the position measurement in `z`.
pub const POSITION_MEASUREMENT: usize = 0;
/// Index of the kinematic acceleration measurement in `z`.
pub const ACCELERATION_MEASUREMENT: usize = 1;
/// Index of the force measurement in `z`.
pub const FORCE_MEASUREMENT: usize = 2;

/// Names of the state entries, in order.
pub const STATE_NAMES: [&str; STATES] = [
    "x1",
    "x2",
    "x3",
    "acc_force_sensor",
    "acc_accelerometer",
    "contact_force",
    "position_offset",
];
/// Names of the state entries on an axis with a compliant tool mount: the two lag states are
/// the mount's deflection and rate.
pub const MOUNT_STATE_NAMES: [&str; STATES] = [
    "x1",
    "x2",
    "x3",
    "tool_mount_deflection",
    "tool_mount_rate",
    "contact_force",
    "position_offset",
];
/// Index of the tool mount's deflection `s` (m) on an axis with a mount.
pub const MOUNT_DEFLECTION_STATE: usize = 3;
/// Index of the tool mount's deflection rate `ṡ` (m/s) on an axis with a mount.
pub const MOUNT_RATE_STATE: usize = 4;
/// Names of the measurements, in order.
pub const MEASUREMENT_NAMES: [&str; MEASUREMENTS] = ["position", "acceleration", "force"];

/// Square state matrix.
pub type StateMatrix = SMatrix<f64, STATES, STATES>;
/// State vector.
pub type StateVector = SVector<f64, STATES>;
/// Measurement matrix (3 × 7).
pub type OutputMatrix = SMatrix<f64, MEASUREMENTS, STATES>;
/// Gain matrix (7 × 3).
pub type GainMatrix = SMatrix<f64, STATES, MEASUREMENTS>;

/// Errors of the observer design.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// A parameter is out of its domain.
    #[error("observer parameter {name} = {value} is invalid: {reason}")]
    BadParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// The identified model cannot be turned into the continuous model the design needs.
    #[error("robot model: {0}")]
    Model(#[from] LtiError),
    /// The Riccati equation has no acceptable solution.
    #[error("observer gains: {0}")]
    Riccati(#[from] RiccatiError),
    /// Stored matrices do not have the shapes of this observer.
    #[error("observer matrix {name} must be {rows}×{cols}")]
    Shape {
        name: &'static str,
        rows: usize,
        cols: usize,
    },
    /// The designed observer is not stable.
    #[error("observer pole {pole} is outside the unit circle")]
    Unstable { pole: Complex<f64> },
    /// A stored design disagrees with what its own parameters give.
    #[error("observer.{key}: {reason}")]
    Inconsistent { key: &'static str, reason: String },
}

/// The identified robot model of one world axis: OE(3,3,1) from position reference to
/// position (m → m, nk = 1). Stored in the calibration file under these names.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotModel {
    /// OE numerator `[b1, b2, b3]`: `B(q) = b1 q⁻¹ + b2 q⁻² + b3 q⁻³`.
    pub oe_b: [f64; 3],
    /// OE denominator `[f1, f2, f3]`: `F(q) = 1 + f1 q⁻¹ + f2 q⁻² + f3 q⁻³`.
    pub oe_f: [f64; 3],
}

/// The two sensors' signal chains along one world axis, as the observer models them. Stored in
/// the calibration file under the names with units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorChannels {
    /// First-order lag of the force sensor's signal chain, s.
    #[serde(rename = "force_sensor_lag_s")]
    pub force_sensor_lag: f64,
    /// First-order lag of the accelerometers' signal chain, s.
    #[serde(rename = "accelerometer_lag_s")]
    pub accelerometer_lag: f64,
    /// Ripple gain of the force sensor's channel, 1/s: what the sensor samples while the robot
    /// moves at constant velocity `ẏ`, beyond what the identified model predicts, is
    /// `γ_u ẏ` (m/s²). Calibrated on the constant-velocity sweeps; zero when not calibrated.
    #[serde(default, rename = "force_sensor_ripple_per_s")]
    pub force_sensor_ripple: f64,
    /// Ripple gain of the accelerometers' channel, 1/s (as `force_sensor_ripple`).
    #[serde(default, rename = "accelerometer_ripple_per_s")]
    pub accelerometer_ripple: f64,
}

/// A compliance between the measured position (the flange) and the tool body along one world
/// axis: the paper's Optidrive between the wrist sensor and the tool, or any mode that makes the
/// tool body lag the flange as a mass on a spring–damper. The tool body (mass `m`) on a mount
/// of stiffness `k = m ω²` and damping `c = 2 ζ ω m` follows the flange's acceleration `ÿ`
/// through `(2ζω s + ω²) / (s² + 2ζω s + ω²)`. Identified by calibration from the steps
/// (`src/calibration/tool_mount.rs`); stored under `[axis.*.tool_mount]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolMount {
    /// Natural frequency of the tool body on the mount, `ω / 2π`, Hz.
    pub natural_freq_hz: f64,
    /// Damping ratio `ζ` of the tool body on the mount.
    pub damping_ratio: f64,
}

impl ToolMount {
    /// `ω`, rad/s.
    pub fn omega(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.natural_freq_hz
    }

    /// The mount's stiffness `k = m ω²` for a tool of mass `mass` (kg), N/m.
    pub fn stiffness_n_per_m(&self, mass: f64) -> f64 {
        mass * self.omega().powi(2)
    }

    /// The mount's damping `c = 2 ζ ω m`, N·s/m.
    pub fn damping_ns_per_m(&self, mass: f64) -> f64 {
        2.0 * self.damping_ratio * self.omega() * mass
    }
}

/// What the observer design of one axis starts from: the identified robot model, the sensor
/// channels, and the cell's sample period, tool mass and servo stiffness.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisModel {
    /// Sample period `h`, s.
    pub sample_period: f64,
    /// The identified robot model (position reference → position).
    pub robot: RobotModel,
    /// Servo stiffness `K`, N/m: the contact-force → motion coupling `v = r − F/K`; `+∞` for
    /// none (a servo with integral action holds its position under load).
    pub servo_stiffness: f64,
    /// Tool mass `m`, kg.
    pub tool_mass: f64,
    /// The force sensor's and the accelerometers' signal chains.
    pub sensors: SensorChannels,
    /// Largest motion of this axis during another axis's identification step, as a fraction of
    /// that step: 0 for a decoupled servo, the per-axis model's error where the servo is
    /// cross-coupled; `+∞` when not measured.
    pub cross_axis_motion: f64,
    /// RMS output error of the identified robot model on the validation step, m (the step not
    /// used for fitting); `+∞` when not measured.
    pub validation_residual_m: f64,
    /// A compliant mount between the flange and the tool body along this axis, if calibration
    /// found one: its states replace the sensors' lag states (the sensor lags and ripple gains
    /// are then not used on this axis).
    pub tool_mount: Option<ToolMount>,
}

/// Noise levels of one axis, measured in calibration (standard deviations per sample).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisNoise {
    /// Position measurement noise, m.
    pub position_std_m: f64,
    /// Fused acceleration noise, m/s².
    pub acceleration_std_mps2: f64,
    /// Force sensor noise, N.
    pub force_std_n: f64,
    /// Model disturbance as an equivalent position-reference error per sample, m (from the
    /// identification residuals).
    pub model_disturbance_std_m: f64,
}

/// Settings of the observer that are choices, not measurements. Defaults are documented in
/// `docs/observer.md`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObserverTuning {
    /// Random-walk intensity of the contact force in steady operation, N²/s. Lower: less noise,
    /// slower tracking of slow force changes.
    pub force_rate_steady_n2_per_s: f64,
    /// Random-walk intensity of the contact force during a detected transient, N²/s.
    pub force_rate_transient_n2_per_s: f64,
    /// Model disturbance during a transient, as a multiple of the calibrated one (the model
    /// does not know the impact; the accelerometers do).
    pub transient_disturbance_factor: f64,
    /// Random-walk intensity of the position offset, m²/s.
    pub position_offset_rate_m2_per_s: f64,
    /// Random-walk intensity of the position offset in steady operation where the robot model
    /// does not hold in contact ([`model_holds_in_contact`]), m²/s: a real arm's static error
    /// changes along the path (its payload sag and stiffness vary with the pose), which the
    /// exact model class's walk cannot follow (`docs/observer.md` §8, "Following a sag that
    /// changes along the path").
    pub position_offset_rate_inexact_m2_per_s: f64,
    /// A transient starts when the force innovation exceeds this many standard deviations.
    pub transient_threshold_sigma: f64,
    /// How long a transient lasts after the last innovation above threshold, s.
    pub transient_hold_s: f64,
    /// Largest cross-axis motion (a fraction of the step, [`AxisModel::cross_axis_motion`]) at
    /// which the per-axis robot model is trusted through a change of an established contact
    /// force: a transient triggered in contact then raises only the force's random walk
    /// (`docs/observer.md` §3).
    pub decoupled_cross_motion_max: f64,
    /// Largest validation residual of the robot model ([`AxisModel::validation_residual_m`]), in
    /// standard deviations of the position noise, at which the model is taken as exact: only an
    /// exact, decoupled model is trusted through a change of the contact force.
    pub exact_model_residual_max: f64,
}

impl Default for ObserverTuning {
    fn default() -> Self {
        Self {
            force_rate_steady_n2_per_s: 2.5,
            force_rate_transient_n2_per_s: 10000.0,
            transient_disturbance_factor: 100.0,
            position_offset_rate_m2_per_s: 2.5e-12,
            position_offset_rate_inexact_m2_per_s: 2.5e-11,
            transient_threshold_sigma: 5.0,
            transient_hold_s: 0.1,
            decoupled_cross_motion_max: 0.01,
            exact_model_residual_max: 3.0,
        }
    }
}

/// Steady-state Kalman gains of one operating mode.
#[derive(Clone, Debug, PartialEq)]
pub struct GainSet {
    /// Process noise covariance per sample.
    pub q: StateMatrix,
    /// Filter-form Kalman gain `K = P Cᵀ (C P Cᵀ + R)⁻¹` (`P` the a-priori covariance).
    pub gain: GainMatrix,
    /// Innovation covariance `C P Cᵀ + R`.
    pub innovation_covariance: Matrix3<f64>,
    /// Newton constraint (27): added to the force-measurement entry of the force row of the
    /// gain when the estimate is formed (not in propagation), so the static gain from `u` to
    /// `F̂` is exactly 1. Zero to rounding for this design; see `docs/observer.md`.
    pub newton_correction: f64,
    /// Relative residual of the Riccati solution.
    pub riccati_residual: f64,
}

impl GainSet {
    /// Standard deviation of the force innovation these gains expect, N.
    pub fn force_innovation_std(&self) -> f64 {
        self.innovation_covariance[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)].sqrt()
    }
}

/// The complete discrete design of one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisObserverDesign {
    /// Sample period, s.
    pub sample_period: f64,
    /// Tool mass used in the measurement model, kg.
    pub tool_mass: f64,
    /// Servo stiffness of the contact coupling, N/m.
    pub servo_stiffness: f64,
    /// State transition.
    pub a: StateMatrix,
    /// Input (position reference) vector.
    pub b: StateVector,
    /// Measurement matrix.
    pub c: OutputMatrix,
    /// Measurement noise covariance.
    pub r: Matrix3<f64>,
    /// Gains in steady operation.
    pub steady: GainSet,
    /// Gains during a contact transient.
    pub transient: GainSet,
    /// A transient starts (or is extended) when the force innovation exceeds this many standard
    /// deviations of the innovation expected by the gains that are running.
    pub transient_threshold_sigma: f64,
    /// Samples a transient lasts after the last trigger.
    pub transient_hold_samples: u32,
    /// Whether the robot model is trusted through a change of an established contact force
    /// ([`model_holds_in_contact`]: the servo measured decoupled and its model exact): the
    /// contact force acts on the servo's mechanics, and a transient triggered in contact keeps
    /// the calibrated model disturbance and raises only the force's random walk.
    pub model_holds_in_contact: bool,
    /// Whether the axis models a compliant tool mount ([`ToolMount`]): states 3 and 4 are then
    /// the mount's deflection and rate, not the sensors' lagged accelerations.
    pub tool_mount: bool,
    /// Model steady state per unit of equivalent reference `v`: `(I − Φ)⁻¹ Γ` over the first five
    /// states (used to start the observer at rest).
    pub rest_state_per_input: SVector<f64, MODEL_STATES>,
}

impl AxisObserverDesign {
    /// What the accelerometers sample beyond the measured position's acceleration while the
    /// robot cruises, per unit of velocity (1/s): the held reference's ripple
    /// ([`held_reference_ripple`], here from the discrete design itself) with the calibrated
    /// ripple gain. Under a reference ramp the model and lag states settle on `x_k = p + k q`,
    /// `(I − Φ) q = Γ h v`, `(I − Φ) p = −q`, and the accelerometers' lag state holds `p_a`. 0
    /// where the model has a pole at rest (no steady cruise).
    pub fn accelerometer_cruise_ripple(&self) -> f64 {
        let h = self.sample_period;
        let phi: SMatrix<f64, MODEL_STATES, MODEL_STATES> = self
            .a
            .fixed_view::<MODEL_STATES, MODEL_STATES>(0, 0)
            .into_owned();
        let gamma: SVector<f64, MODEL_STATES> = self.b.fixed_rows::<MODEL_STATES>(0).into_owned();
        let lu = (SMatrix::<f64, MODEL_STATES, MODEL_STATES>::identity() - phi).lu();
        let Some(q) = lu.solve(&(gamma * h)) else {
            return 0.0;
        };
        let Some(p) = lu.solve(&(-q)) else {
            return 0.0;
        };
        let velocity: f64 = (0..MODEL_ORDER).map(|j| self.c[(0, j)] * q[j]).sum::<f64>() / h;
        let sampled: f64 = (0..MODEL_STATES).map(|j| self.c[(1, j)] * p[j]).sum();
        let ripple = sampled / velocity;
        if ripple.is_finite() { ripple } else { 0.0 }
    }

    /// The part of `F̂_obs − F̂_nf` the model predicts from its state `s` before the measurements
    /// (N): `F − (C_u − m C_a) s`, the force the state holds minus the naive-fused estimate its
    /// predicted measurements give. With lagged sensors this is their lag difference
    /// `m (a_a − a_u)`; with a tool mount both sensors see the tool body and it is zero.
    #[inline]
    pub fn sensor_lag_difference(&self, s: &StateVector) -> f64 {
        if self.tool_mount {
            0.0
        } else {
            self.tool_mass * (s[ACCELEROMETER_ACC_STATE] - s[FORCE_SENSOR_ACC_STATE])
        }
    }

    /// The row `w` of the innovations that the transient trigger tests, `w ν`: the force
    /// reading's own innovation with lagged sensors (`w = e_u`); with a tool mount that of the
    /// naive-fused reading `u' − m â` (`w = e_u − m e_a`), since a contact force's change moves
    /// the tool body (the accelerometers) at once and the mount's force only as it deflects.
    /// `w C e_F = 1` either way.
    pub fn force_innovation_row(&self) -> RowVector3<f64> {
        if self.tool_mount {
            RowVector3::new(0.0, -self.tool_mass, 1.0)
        } else {
            RowVector3::new(0.0, 0.0, 1.0)
        }
    }

    /// The identified robot model in the observer's coordinates, `(Φ, Γ, C)` of
    /// `x⁺ = Φ x + Γ r`, `y = C x` (m) over the [`ROBOT_STATES`].
    pub fn robot_model(&self) -> (Matrix3<f64>, Vector3<f64>, RowVector3<f64>) {
        (
            self.a
                .fixed_view::<MODEL_ORDER, MODEL_ORDER>(0, 0)
                .into_owned(),
            self.b.fixed_rows::<MODEL_ORDER>(0).into_owned(),
            self.c.fixed_view::<1, MODEL_ORDER>(0, 0).into_owned(),
        )
    }
}

/// Continuous augmented model (5 states `[x, a_u, a_a]`, input `v`) from the OE model.
fn continuous_augmented(model: &AxisModel) -> Result<StateSpace, DesignError> {
    let h = model.sample_period;
    let [b1, b2, b3] = model.robot.oe_b;
    let [f1, f2, f3] = model.robot.oe_f;
    let tf = TransferFunction::new(vec![0.0, b1, b2, b3], vec![1.0, f1, f2, f3], h)?;
    let cont = tf.to_state_space().d2c_zoh()?;
    let (ac, bc, cc) = (cont.a(), cont.b(), cont.c());
    // Acceleration of the model output: ÿ = C A² x + C A B v (C B = 0 for a model of relative
    // degree ≥ 2; kept general); velocity ẏ = C A x + C B v. Both vanish at rest (A x + B v = 0).
    let ca = cc * ac * ac;
    let da = (cc * ac * bc)[(0, 0)];
    let cv = cc * ac;
    let dv = (cc * bc)[(0, 0)];
    let n = MODEL_ORDER;
    let mut a = DMatrix::zeros(MODEL_STATES, MODEL_STATES);
    let mut b = DMatrix::zeros(MODEL_STATES, 1);
    a.view_mut((0, 0), (n, n)).copy_from(ac);
    b.view_mut((0, 0), (n, 1)).copy_from(bc);
    match model.tool_mount {
        // Each sensor sees ÿ + γ ẏ through its first-order lag τ.
        None => {
            for (row, tau, ripple) in sensor_lag_states(model) {
                for j in ROBOT_STATES {
                    a[(row, j)] = (ca[(0, j)] + ripple * cv[(0, j)]) / tau;
                }
                a[(row, row)] = -1.0 / tau;
                b[(row, 0)] = (da + ripple * dv) / tau;
            }
        }
        // The mount's deflection behind the flange: s̈ = ÿ − ω² s − 2ζω ṡ (+ F/m, the force's
        // column, `augmented_model`).
        Some(mount) => {
            let (w, z) = (mount.omega(), mount.damping_ratio);
            let (s, rate) = (MOUNT_DEFLECTION_STATE, MOUNT_RATE_STATE);
            a[(s, rate)] = 1.0;
            for j in ROBOT_STATES {
                a[(rate, j)] = ca[(0, j)];
            }
            a[(rate, s)] = -w * w;
            a[(rate, rate)] = -2.0 * z * w;
            b[(rate, 0)] = da;
        }
    }
    let mut c = DMatrix::zeros(1, MODEL_STATES);
    c.view_mut((0, 0), (1, n)).copy_from(cc);
    Ok(StateSpace::continuous(a, b, c, DMatrix::zeros(1, 1))?)
}

/// The sensors' lag states of the augmented model: `(state, lag τ (s, at least
/// [`MIN_LAG_S`]), ripple gain γ (1/s))` of the force sensor and of the accelerometers, each
/// seeing `ÿ + γ ẏ` through its first-order lag.
fn sensor_lag_states(model: &AxisModel) -> [(usize, f64, f64); 2] {
    let s = &model.sensors;
    [
        (
            FORCE_SENSOR_ACC_STATE,
            s.force_sensor_lag.max(MIN_LAG_S),
            s.force_sensor_ripple,
        ),
        (
            ACCELEROMETER_ACC_STATE,
            s.accelerometer_lag.max(MIN_LAG_S),
            s.accelerometer_ripple,
        ),
    ]
}

/// What each sensor samples while the robot cruises at constant velocity under a position
/// reference held for `hold` s (a staircase, one step per hold), per unit velocity, 1/s:
/// `[force sensor, accelerometers]`, each sampled at the instants the reference steps.
///
/// A held reference makes the servo's acceleration ripple within each hold (it averages to
/// zero); a sensor's lag and the sampling phase leave a constant part of it in the samples,
/// roughly ∝ `hold²` for a servo of relative degree 3. The identified model, discretised at its
/// own period `h`, predicts this ripple for a hold of `h` (plus the calibrated ripple gains'
/// `γ ẏ`). Computed from the continuous augmented model discretised at `hold`: under a ramp of
/// steps `v·hold` its state settles on `x_k = p + k q`, `q = (I − Φ)⁻¹ Γ v hold`, `p = −(I −
/// Φ)⁻¹ q`; the sensors' lag states of `p` are the readings.
pub fn held_reference_ripple(model: &AxisModel, hold: f64) -> Result<[f64; 2], DesignError> {
    check("reference hold (s)", hold, true)?;
    let held = continuous_augmented(model)?.c2d_zoh(hold)?;
    let i_minus_phi = DMatrix::identity(MODEL_STATES, MODEL_STATES) - held.a();
    let lu = i_minus_phi.lu();
    let integrator = || DesignError::BadParameter {
        name: "reference hold (s)",
        value: hold,
        reason: "the robot model has a pole at rest (an integrator): no cruise ripple",
    };
    let per_step = lu.solve(&(held.b() * hold)).ok_or_else(integrator)?;
    let offset = -lu.solve(&per_step).ok_or_else(integrator)?;
    let [(u_row, ..), (a_row, ..)] = sensor_lag_states(model);
    Ok([offset[(u_row, 0)], offset[(a_row, 0)]])
}

/// The model of an axis whose log was recorded with the reference held `source_hold` s and
/// resampled onto the model's period `h` (each new reference the mean of the source's over its
/// hold): the same model, with each sensor's ripple gain shifted by `ρ(source_hold) − ρ(h)`
/// ([`held_reference_ripple`]), so that the observer, fed a reference held `h`, expects in
/// cruise what the sensors sampled under the source's shorter hold. Without the shift the
/// difference reads as a constant force while cruising (0.39 N at 300 mm/s from 2 ms on the
/// default cell, `docs/reliability.md`).
pub fn for_reference_hold(model: &AxisModel, source_hold: f64) -> Result<AxisModel, DesignError> {
    let own = held_reference_ripple(model, model.sample_period)?;
    let source = held_reference_ripple(model, source_hold)?;
    let mut shifted = model.clone();
    shifted.sensors.force_sensor_ripple += source[0] - own[0];
    shifted.sensors.accelerometer_ripple += source[1] - own[1];
    Ok(shifted)
}

/// The contact force's input column of the continuous augmented model where the force acts on
/// the servo's mechanics rather than through its whole reference response. The identified
/// `G(s) = n(s) / ((s + a)(s² + b s + c))` with one real pole `a` (the reference's prefilter:
/// `τ ṙ_f = r − r_f`) and a stable complex pair (the servo's mass–spring–damper `M p̈ = K (r_f −
/// p) − D ṗ − F`); the force then reaches the position as `−(G(0)/K) c / (s² + b s + c)`, with no
/// prefilter lag, and the same static deflection `G(0) F / K` as the equivalent reference offset
/// `v = r − F/K`. The column `β` of the robot states is the one whose transfer function from the
/// force is that: its numerator `−(G(0) c / K)(s + a)` gives the Markov parameters `C β = 0`,
/// `C A β = n₁`, `C A² β = n₂ − d₁ n₁`, solved through the observability matrix. The sensors'
/// lag states see the force's part `C A β F` of the model acceleration. `None` when the model has
/// no such pole structure (three real poles, an unstable pole) or is not observable.
fn contact_force_column(model: &AxisModel, cont: &StateSpace) -> Option<DMatrix<f64>> {
    let k = model.servo_stiffness;
    if !k.is_finite() {
        // No static coupling (a servo with integral action): the force does not move the model.
        return Some(DMatrix::zeros(MODEL_STATES, 1));
    }
    let n = MODEL_ORDER;
    let ac = cont.a().view((0, 0), (n, n)).into_owned();
    let bc = cont.b().view((0, 0), (n, 1)).into_owned();
    let cc = cont.c().view((0, 0), (1, n)).into_owned();
    if !ac.iter().all(|v| v.is_finite()) {
        return None;
    }
    // Iterations capped: a corrupt model gives `None`, never a hang.
    let eig =
        nalgebra::linalg::Schur::try_new(ac.clone(), f64::EPSILON, 100 * n)?.complex_eigenvalues();
    let real: Vec<f64> = eig
        .iter()
        .filter(|z| z.im.abs() <= 1e-9 * z.norm())
        .map(|z| z.re)
        .collect();
    let pair = eig.iter().find(|z| z.im.abs() > 1e-9 * z.norm())?;
    if real.len() != 1 || real[0] >= 0.0 || pair.re >= 0.0 {
        return None;
    }
    let a_pole = -real[0];
    let (bq, cq) = (-2.0 * pair.re, pair.norm_sqr());
    let g0 = -(cc.clone() * ac.clone().try_inverse()? * bc)[(0, 0)];
    let n1 = -g0 * cq / k;
    let n2 = -g0 * cq * a_pole / k;
    let d1 = a_pole + bq;
    let h = nalgebra::DVector::from_vec(vec![0.0, n1, n2 - d1 * n1]);
    let mut o = DMatrix::zeros(n, n);
    o.row_mut(0).copy_from(&cc.row(0));
    o.row_mut(1).copy_from(&(cc.clone() * &ac).row(0));
    o.row_mut(2).copy_from(&(cc.clone() * &ac * &ac).row(0));
    let beta = o.lu().solve(&h)?;
    let mut col = DMatrix::zeros(MODEL_STATES, 1);
    for i in 0..n {
        col[(i, 0)] = beta[i];
    }
    let caf = (cc.clone() * &ac * &beta)[(0, 0)];
    let cf = (cc * &beta)[(0, 0)];
    match model.tool_mount {
        None => {
            for (row, tau, ripple) in sensor_lag_states(model) {
                col[(row, 0)] = (caf + ripple * cf) / tau;
            }
        }
        Some(_) => col[(MOUNT_RATE_STATE, 0)] = caf + 1.0 / model.tool_mass,
    }
    Some(col)
}

/// The identified model's acceleration as a sensor with first-order lag `lag` (s) sees it: a
/// discrete model (period `h`) from the position reference (m) to that acceleration (m/s²).
/// Calibration fits the force sensor's and the accelerometers' lags with it.
pub fn lagged_acceleration_model(
    oe_b: [f64; 3],
    oe_f: [f64; 3],
    h: f64,
    lag: f64,
) -> Result<StateSpace, DesignError> {
    lagged_sensor_model(oe_b, oe_f, h, lag, 0.0)
}

/// The tool body's acceleration on a compliant mount behind the identified model's flange, in
/// free motion: a discrete model (period `h`) from the position reference (m) to
/// `(2ζω s + ω²)/(s² + 2ζω s + ω²) ÿ` (m/s²). Calibration fits the mount with it.
pub fn mounted_acceleration_model(
    oe_b: [f64; 3],
    oe_f: [f64; 3],
    h: f64,
    mount: ToolMount,
) -> Result<StateSpace, DesignError> {
    let cont = continuous_augmented(&kinematic_model(oe_b, oe_f, h, 0.0, 0.0, Some(mount)))?;
    let (w, z) = (mount.omega(), mount.damping_ratio);
    let mut c = DMatrix::zeros(1, MODEL_STATES);
    c[(0, MOUNT_DEFLECTION_STATE)] = w * w;
    c[(0, MOUNT_RATE_STATE)] = 2.0 * z * w;
    let body = StateSpace::continuous(cont.a().clone(), cont.b().clone(), c, DMatrix::zeros(1, 1))?;
    Ok(body.c2d_zoh(h)?)
}

/// The identified model's velocity through a first-order lag `lag` (s): a discrete model from
/// the position reference (m) to it (m/s). Calibration regresses the sensors' constant-velocity
/// residual on it to find the ripple gains.
pub fn lagged_velocity_model(
    oe_b: [f64; 3],
    oe_f: [f64; 3],
    h: f64,
    lag: f64,
) -> Result<StateSpace, DesignError> {
    // ÿ + γ ẏ is linear in γ: the velocity channel is the difference of two sensor models.
    let with = lagged_sensor_model(oe_b, oe_f, h, lag, 1.0)?;
    let without = lagged_sensor_model(oe_b, oe_f, h, lag, 0.0)?;
    let n = with.n_states();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, 0), (n, n)).copy_from(with.a());
    a.view_mut((n, n), (n, n)).copy_from(without.a());
    let mut b = DMatrix::zeros(2 * n, 1);
    b.view_mut((0, 0), (n, 1)).copy_from(with.b());
    b.view_mut((n, 0), (n, 1)).copy_from(without.b());
    let mut c = DMatrix::zeros(1, 2 * n);
    c.view_mut((0, 0), (1, n)).copy_from(with.c());
    c.view_mut((0, n), (1, n)).copy_from(&(-without.c()));
    Ok(StateSpace::discrete(a, b, c, DMatrix::zeros(1, 1), h)?)
}

/// The lagged `ÿ + γ ẏ` of the identified model, discrete, from the position reference.
fn lagged_sensor_model(
    oe_b: [f64; 3],
    oe_f: [f64; 3],
    h: f64,
    lag: f64,
    ripple: f64,
) -> Result<StateSpace, DesignError> {
    let cont = continuous_augmented(&kinematic_model(oe_b, oe_f, h, lag, ripple, None))?;
    let mut c = DMatrix::zeros(1, MODEL_STATES);
    c[(0, FORCE_SENSOR_ACC_STATE)] = 1.0;
    let lagged =
        StateSpace::continuous(cont.a().clone(), cont.b().clone(), c, DMatrix::zeros(1, 1))?;
    Ok(lagged.c2d_zoh(h)?)
}

/// The axis model of the identified robot model's kinematics alone (unit mass and stiffness,
/// both sensor chains with lag `lag` and ripple gain `ripple`, or the tool body on `mount`),
/// for the calibration's models of what the sensors see in free motion.
fn kinematic_model(
    oe_b: [f64; 3],
    oe_f: [f64; 3],
    h: f64,
    lag: f64,
    ripple: f64,
    mount: Option<ToolMount>,
) -> AxisModel {
    AxisModel {
        sample_period: h,
        robot: RobotModel { oe_b, oe_f },
        servo_stiffness: 1.0,
        tool_mass: 1.0,
        sensors: SensorChannels {
            force_sensor_lag: lag,
            accelerometer_lag: lag,
            force_sensor_ripple: ripple,
            accelerometer_ripple: ripple,
        },
        cross_axis_motion: f64::INFINITY,
        validation_residual_m: f64::INFINITY,
        tool_mount: mount,
    }
}

/// Smallest sensor lag modelled, s (a lag of zero is a lag too short to matter).
const MIN_LAG_S: f64 = 1e-6;

fn check(name: &'static str, value: f64, positive: bool) -> Result<(), DesignError> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(DesignError::BadParameter {
            name,
            value,
            reason: if positive {
                "must be finite and > 0"
            } else {
                "must be finite and ≥ 0"
            },
        })
    }
}

fn validate(
    model: &AxisModel,
    noise: &AxisNoise,
    tuning: &ObserverTuning,
) -> Result<(), DesignError> {
    check("sample_period_s", model.sample_period, true)?;
    for (name, v) in [("oe_b", model.robot.oe_b), ("oe_f", model.robot.oe_f)] {
        for x in v {
            check(name, x.abs(), false)?;
        }
    }
    // K = +∞: no static contact coupling (a servo with integral action).
    if model.servo_stiffness != f64::INFINITY {
        check("servo_stiffness_n_per_m", model.servo_stiffness, true)?;
    }
    check("mass_kg", model.tool_mass, true)?;
    let sensors = &model.sensors;
    check("force_sensor_lag_s", sensors.force_sensor_lag, false)?;
    check("accelerometer_lag_s", sensors.accelerometer_lag, false)?;
    check(
        "force_sensor_ripple_per_s",
        sensors.force_sensor_ripple.abs(),
        false,
    )?;
    check(
        "accelerometer_ripple_per_s",
        sensors.accelerometer_ripple.abs(),
        false,
    )?;
    check("position_std_m", noise.position_std_m, true)?;
    check("acceleration_std_mps2", noise.acceleration_std_mps2, true)?;
    check("force_std_n", noise.force_std_n, true)?;
    check(
        "model_disturbance_std_m",
        noise.model_disturbance_std_m,
        true,
    )?;
    check(
        "force_rate_steady_n2_per_s",
        tuning.force_rate_steady_n2_per_s,
        true,
    )?;
    check(
        "force_rate_transient_n2_per_s",
        tuning.force_rate_transient_n2_per_s,
        true,
    )?;
    check(
        "transient_disturbance_factor",
        tuning.transient_disturbance_factor,
        true,
    )?;
    check(
        "position_offset_rate_m2_per_s",
        tuning.position_offset_rate_m2_per_s,
        true,
    )?;
    check(
        "position_offset_rate_inexact_m2_per_s",
        tuning.position_offset_rate_inexact_m2_per_s,
        true,
    )?;
    check(
        "transient_threshold_sigma",
        tuning.transient_threshold_sigma,
        true,
    )?;
    check("transient_hold_s", tuning.transient_hold_s, false)?;
    check(
        "decoupled_cross_motion_max",
        tuning.decoupled_cross_motion_max,
        false,
    )?;
    check(
        "exact_model_residual_max",
        tuning.exact_model_residual_max,
        false,
    )?;
    if let Some(mount) = &model.tool_mount {
        check("tool_mount.natural_freq_hz", mount.natural_freq_hz, true)?;
        check("tool_mount.damping_ratio", mount.damping_ratio, true)?;
        // The mount's mode must be one the sampling resolves.
        if mount.natural_freq_hz >= 0.25 / model.sample_period {
            return Err(DesignError::BadParameter {
                name: "tool_mount.natural_freq_hz",
                value: mount.natural_freq_hz,
                reason: "must be below a quarter of the sampling rate",
            });
        }
    }
    // +∞: not measured.
    for (name, value) in [
        ("cross_axis_motion", model.cross_axis_motion),
        ("validation_residual_m", model.validation_residual_m),
    ] {
        if value.is_nan() || value < 0.0 {
            return Err(DesignError::BadParameter {
                name,
                value,
                reason: "must be ≥ 0 (+inf when not measured)",
            });
        }
    }
    Ok(())
}

/// The discrete augmented model `(A, B, C)` of one axis and its rest state per unit input; the
/// contact force acts on the servo's mechanics when `force_on_mechanics`
/// ([`contact_force_column`]), otherwise as the equivalent reference offset `−F/K`.
pub fn augmented_model(
    model: &AxisModel,
    force_on_mechanics: bool,
) -> Result<
    (
        StateMatrix,
        StateVector,
        OutputMatrix,
        SVector<f64, MODEL_STATES>,
    ),
    DesignError,
> {
    let h = model.sample_period;
    let cont = continuous_augmented(model)?;
    let force_column = if force_on_mechanics {
        Some(contact_force_column(model, &cont).ok_or(DesignError::BadParameter {
            name: "model_holds_in_contact",
            value: f64::NAN,
            reason: "the robot model has no complex pole pair and one real pole for the contact \
                     force to act on",
        })?)
    } else {
        None
    };
    // With a tool mount the force also pushes the tool body on its mount (`+F/m` on `s̈`): the
    // equivalent reference offset's column `−B/K` gets that entry, and both discretise together.
    let force_column = match (force_column, model.tool_mount) {
        (None, Some(_)) => {
            let mut col = cont.b() * (-1.0 / model.servo_stiffness);
            col[(MOUNT_RATE_STATE, 0)] += 1.0 / model.tool_mass;
            Some(col)
        }
        (col, _) => col,
    };
    let with_force = match &force_column {
        Some(bf) => {
            let mut b2 = DMatrix::zeros(MODEL_STATES, 2);
            b2.view_mut((0, 0), (MODEL_STATES, 1)).copy_from(cont.b());
            b2.view_mut((0, 1), (MODEL_STATES, 1)).copy_from(bf);
            StateSpace::continuous(cont.a().clone(), b2, cont.c().clone(), DMatrix::zeros(1, 2))?
        }
        None => cont.clone(),
    };
    let disc = with_force.c2d_zoh(h)?;
    let (phi, gamma) = (disc.a(), disc.b());
    let k = model.servo_stiffness;
    let mut a = StateMatrix::zeros();
    let mut b = StateVector::zeros();
    for i in 0..MODEL_STATES {
        for j in 0..MODEL_STATES {
            a[(i, j)] = phi[(i, j)];
        }
        a[(i, FORCE_STATE)] = if force_column.is_some() {
            gamma[(i, 1)]
        } else {
            -gamma[(i, 0)] / k
        };
        b[i] = gamma[(i, 0)];
    }
    a[(FORCE_STATE, FORCE_STATE)] = 1.0;
    a[(OFFSET_STATE, OFFSET_STATE)] = 1.0;
    let mut c = OutputMatrix::zeros();
    for j in ROBOT_STATES {
        c[(0, j)] = cont.c()[(0, j)];
    }
    c[(0, OFFSET_STATE)] = 1.0;
    match model.tool_mount {
        None => {
            c[(1, ACCELEROMETER_ACC_STATE)] = 1.0;
            c[(FORCE_MEASUREMENT, FORCE_SENSOR_ACC_STATE)] = model.tool_mass;
            c[(FORCE_MEASUREMENT, FORCE_STATE)] = 1.0;
        }
        // The tool body's acceleration `(k s + c ṡ − F)/m`; the sensor reads the mount's force.
        Some(mount) => {
            let (w, z, m) = (mount.omega(), mount.damping_ratio, model.tool_mass);
            c[(1, MOUNT_DEFLECTION_STATE)] = w * w;
            c[(1, MOUNT_RATE_STATE)] = 2.0 * z * w;
            c[(1, FORCE_STATE)] = -1.0 / m;
            c[(FORCE_MEASUREMENT, MOUNT_DEFLECTION_STATE)] = m * w * w;
            c[(FORCE_MEASUREMENT, MOUNT_RATE_STATE)] = 2.0 * z * w * m;
        }
    }
    // Rest state of the model for a unit equivalent reference.
    let i_minus_phi = DMatrix::identity(MODEL_STATES, MODEL_STATES) - phi;
    let rest = i_minus_phi
        .lu()
        .solve(gamma)
        .ok_or(DesignError::Model(LtiError::InfiniteDcGain))?;
    Ok((a, b, c, to_static(&rest)))
}

/// Process noise covariance per sample for model disturbance `sigma_w` (m) and the random-walk
/// intensities of force (N²/s) and position offset (m²/s).
fn process_noise(
    b: &StateVector,
    h: f64,
    sigma_w: f64,
    force_rate: f64,
    offset_rate: f64,
) -> StateMatrix {
    let mut q = StateMatrix::zeros();
    for i in 0..MODEL_STATES {
        for j in 0..MODEL_STATES {
            q[(i, j)] = sigma_w * sigma_w * b[i] * b[j];
        }
    }
    q[(FORCE_STATE, FORCE_STATE)] = force_rate * h;
    q[(OFFSET_STATE, OFFSET_STATE)] = offset_rate * h;
    q
}

/// Static (DC) gains of the observer's force estimate from its four inputs `[r, p, â, u']`,
/// for a gain set (with its Newton correction).
pub fn static_gains(
    a: &StateMatrix,
    b: &StateVector,
    c: &OutputMatrix,
    gains: &GainSet,
) -> Result<[f64; 4], DesignError> {
    // Predictor form: s⁺ = A(I − KC) s + A K z + B r; F̂ = e_Fᵀ(I − KC) s + (e_Fᵀ K + δ e_uᵀ) z.
    let k = &gains.gain;
    let ikc = StateMatrix::identity() - k * c;
    let closed = a * ikc;
    let lhs = StateMatrix::identity() - closed;
    let lu = lhs.lu();
    let mut out = [0.0; 4];
    // Input columns: r → B, z_j → A K e_j.
    let ak = a * k;
    for (idx, out_v) in out.iter_mut().enumerate() {
        let col: StateVector = if idx == 0 {
            *b
        } else {
            ak.column(idx - 1).into_owned()
        };
        let s = lu.solve(&col).ok_or(DesignError::Unstable {
            pole: Complex::new(1.0, 0.0),
        })?;
        let mut g = (ikc * s)[FORCE_STATE];
        if idx > 0 {
            g += k[(FORCE_STATE, idx - 1)];
            if idx - 1 == FORCE_MEASUREMENT {
                g += gains.newton_correction;
            }
        }
        *out_v = g;
    }
    Ok(out)
}

/// Poles of the observer's error dynamics `A (I − K C)` (z-plane); NaN poles if the matrix is
/// not finite or its Schur decomposition does not converge (iterations capped: a loaded file's
/// extreme entries must not hang the loader).
pub fn observer_poles(a: &StateMatrix, c: &OutputMatrix, gain: &GainMatrix) -> Vec<Complex<f64>> {
    let closed = a * (StateMatrix::identity() - gain * c);
    let failed = || vec![Complex::new(f64::NAN, f64::NAN); STATES];
    if !closed.iter().all(|v| v.is_finite()) {
        return failed();
    }
    match nalgebra::linalg::Schur::try_new(closed, f64::EPSILON, 100 * STATES) {
        Some(schur) => schur.complex_eigenvalues().iter().copied().collect(),
        None => failed(),
    }
}

fn gain_set(
    a: &StateMatrix,
    b: &StateVector,
    c: &OutputMatrix,
    q: StateMatrix,
    r: &Matrix3<f64>,
) -> Result<GainSet, DesignError> {
    let kal = riccati::kalman_discrete(
        &to_dynamic(a),
        &to_dynamic(c),
        &to_dynamic(&q),
        &to_dynamic(r),
    )?;
    let gain: GainMatrix = to_static(&kal.filter_gain);
    let innovation = c * to_static::<STATES, STATES>(&kal.prior_covariance) * c.transpose() + r;
    let mut set = GainSet {
        q,
        gain,
        innovation_covariance: innovation,
        newton_correction: 0.0,
        riccati_residual: kal.relative_residual,
    };
    apply_newton_constraint(a, b, c, &mut set)?;
    Ok(set)
}

/// Newton's-law constraint (paper (15), (27)): set the correction so that the static gain from the
/// force reading to `F̂` is exactly 1. It acts on the output only, so the poles do not move.
pub fn apply_newton_constraint(
    a: &StateMatrix,
    b: &StateVector,
    c: &OutputMatrix,
    set: &mut GainSet,
) -> Result<(), DesignError> {
    set.newton_correction = 0.0;
    let g = static_gains(a, b, c, set)?;
    set.newton_correction = 1.0 - g[1 + FORCE_MEASUREMENT];
    Ok(())
}

/// Whether the per-axis robot model is trusted through a change of an established contact
/// force: decoupled (its axis moved by no more than `tuning.decoupled_cross_motion_max` of
/// another axis's identification step), exact (its validation residual within
/// `tuning.exact_model_residual_max` standard deviations of the position noise), with a static
/// servo stiffness (the force's column is the static deflection `F/K` spread over the servo's
/// dynamics; a servo with integral action, `K = ∞`, has none, and its dynamic yield to the
/// force is not in the model), and with the real pole and complex pair the force acts between
/// (`docs/observer.md` §2).
pub fn model_holds_in_contact(
    model: &AxisModel,
    noise: &AxisNoise,
    tuning: &ObserverTuning,
) -> bool {
    model.servo_stiffness.is_finite()
        && model.cross_axis_motion <= tuning.decoupled_cross_motion_max
        && model.validation_residual_m <= tuning.exact_model_residual_max * noise.position_std_m
        && continuous_augmented(model)
            .ok()
            .and_then(|cont| contact_force_column(model, &cont))
            .is_some()
}

/// The position offset's random-walk intensity in steady operation, m²/s: the exact model
/// class's where the model holds in contact, otherwise the faster one of a real arm's
/// pose-dependent static error. The transient design keeps the former: with the model
/// disturbance raised ×100 a free offset on top lets its states drift (`docs/observer.md` §3).
fn steady_offset_rate(tuning: &ObserverTuning, holds_in_contact: bool) -> f64 {
    if holds_in_contact {
        tuning.position_offset_rate_m2_per_s
    } else {
        tuning.position_offset_rate_inexact_m2_per_s
    }
}

/// Designs the discrete observer of one axis (the design that runs).
pub fn design_axis(
    model: &AxisModel,
    noise: &AxisNoise,
    tuning: &ObserverTuning,
) -> Result<AxisObserverDesign, DesignError> {
    validate(model, noise, tuning)?;
    let h = model.sample_period;
    let holds_in_contact = model_holds_in_contact(model, noise, tuning);
    let (a, b, c, rest) = augmented_model(model, holds_in_contact)?;
    let r = Matrix3::from_diagonal(&nalgebra::Vector3::new(
        noise.position_std_m.powi(2),
        noise.acceleration_std_mps2.powi(2),
        noise.force_std_n.powi(2),
    ));
    let q_steady = process_noise(
        &b,
        h,
        noise.model_disturbance_std_m,
        tuning.force_rate_steady_n2_per_s,
        steady_offset_rate(tuning, holds_in_contact),
    );
    let q_transient = process_noise(
        &b,
        h,
        noise.model_disturbance_std_m * tuning.transient_disturbance_factor,
        tuning.force_rate_transient_n2_per_s,
        tuning.position_offset_rate_m2_per_s,
    );
    let steady = gain_set(&a, &b, &c, q_steady, &r)?;
    let transient = gain_set(&a, &b, &c, q_transient, &r)?;
    for set in [&steady, &transient] {
        if let Some(p) = observer_poles(&a, &c, &set.gain)
            .into_iter()
            .find(|p| p.norm().is_nan() || p.norm() >= 1.0)
        {
            return Err(DesignError::Unstable { pole: p });
        }
    }
    Ok(AxisObserverDesign {
        sample_period: h,
        tool_mass: model.tool_mass,
        servo_stiffness: model.servo_stiffness,
        a,
        b,
        c,
        r,
        steady,
        transient,
        transient_threshold_sigma: tuning.transient_threshold_sigma,
        transient_hold_samples: (tuning.transient_hold_s / h).round() as u32,
        model_holds_in_contact: holds_in_contact,
        tool_mount: model.tool_mount.is_some(),
        rest_state_per_input: rest,
    })
}

/// Relative tolerance of [`verify_stored_design`]: stored values are written with 17 significant
/// digits, and recomputing the Riccati solution agrees to ~1e-12; an edit shows far above this.
const STORED_DESIGN_TOLERANCE: f64 = 1e-6;

/// Checks a design read from a file against what can be recomputed from the file's own
/// parameters (`model`): every entry finite; the robot model stable; `a`, `b`, `c` and the rest
/// state those of the augmented model; `r` symmetric positive definite, `q` symmetric positive
/// semi-definite; each gain set the Riccati solution of `(a, c, q, r)` with its innovation
/// covariance and Newton correction; the error dynamics stable.
pub fn verify_stored_design(
    model: &AxisModel,
    stored: &AxisObserverDesign,
) -> Result<(), DesignError> {
    let inconsistent =
        |key: &'static str, reason: String| DesignError::Inconsistent { key, reason };
    // Entry by entry: within STORED_DESIGN_TOLERANCE of itself, or of 1e-9 × the matrix's
    // largest entry (recomputation rounding on the small entries).
    let close = |key: &'static str, got: &[f64], want: &[f64]| -> Result<(), DesignError> {
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let excess = got
            .iter()
            .zip(want)
            .map(|(g, w)| (g - w).abs() / (STORED_DESIGN_TOLERANCE * w.abs() + 1e-9 * scale))
            .fold(
                0.0f64,
                |m, e| if e.is_nan() { f64::INFINITY } else { m.max(e) },
            );
        if got.iter().all(|v| v.is_finite()) && excess <= 1.0 {
            Ok(())
        } else {
            Err(inconsistent(
                key,
                format!(
                    "does not match what the file's robot model, sensors and noise give (an \
                     entry differs by {excess:.3e} × its tolerance); the file was edited or is \
                     corrupt: calibrate again"
                ),
            ))
        }
    };
    let f = &model.robot.oe_f;
    if let Some(root) = crate::lti::poly_roots(&[1.0, f[0], f[1], f[2]])
        .ok()
        .and_then(|r| r.into_iter().find(|z| z.norm() >= 1.0))
    {
        return Err(inconsistent(
            "oe_f",
            format!("the robot model is unstable (pole {root} outside the unit circle)"),
        ));
    }
    if stored.tool_mount != model.tool_mount.is_some() {
        return Err(inconsistent(
            "tool_mount",
            "the observer's states and the axis's tool mount disagree".to_string(),
        ));
    }
    let (a, b, c, rest) = augmented_model(model, stored.model_holds_in_contact)?;
    close("a", stored.a.as_slice(), a.as_slice())?;
    close("b", stored.b.as_slice(), b.as_slice())?;
    close("c", stored.c.as_slice(), c.as_slice())?;
    close(
        "rest_state_per_input",
        stored.rest_state_per_input.as_slice(),
        rest.as_slice(),
    )?;
    let r = &stored.r;
    if (r - r.transpose()).abs().max() > STORED_DESIGN_TOLERANCE * r.abs().max()
        || r.cholesky().is_none()
    {
        return Err(inconsistent(
            "r",
            "must be symmetric positive definite".to_string(),
        ));
    }
    let sets = [
        (
            &stored.steady,
            ["q", "gain", "innovation_covariance", "newton_correction"],
        ),
        (
            &stored.transient,
            [
                "transient_q",
                "transient_gain",
                "transient_innovation_covariance",
                "transient_newton_correction",
            ],
        ),
    ];
    for (set, [q_key, gain_key, innovation_key, newton_key]) in sets {
        let q = &set.q;
        // Iterations capped: extreme entries give NaN (refused), never a hang.
        let q_eig = if q.iter().all(|v| v.is_finite()) {
            nalgebra::linalg::SymmetricEigen::try_new(*q, f64::EPSILON, 100 * STATES)
                .map_or(f64::NAN, |e| e.eigenvalues.min())
        } else {
            f64::NAN
        };
        if (q - q.transpose()).abs().max() > STORED_DESIGN_TOLERANCE * q.abs().max()
            || q_eig.is_nan()
            || q_eig < -STORED_DESIGN_TOLERANCE * q.abs().max()
        {
            return Err(inconsistent(
                q_key,
                "must be symmetric positive semi-definite".to_string(),
            ));
        }
        let again = gain_set(&stored.a, &stored.b, &stored.c, *q, r)
            .map_err(|e| inconsistent(gain_key, format!("cannot be recomputed: {e}")))?;
        close(gain_key, set.gain.as_slice(), again.gain.as_slice())?;
        close(
            innovation_key,
            set.innovation_covariance.as_slice(),
            again.innovation_covariance.as_slice(),
        )?;
        if let Some(pole) = observer_poles(&stored.a, &stored.c, &set.gain)
            .into_iter()
            .find(|p| p.norm().is_nan() || p.norm() >= 1.0)
        {
            return Err(inconsistent(
                gain_key,
                format!("gives unstable error dynamics (pole {pole})"),
            ));
        }
        let newton_difference = (set.newton_correction - again.newton_correction).abs();
        if newton_difference.is_nan() || newton_difference > STORED_DESIGN_TOLERANCE {
            return Err(inconsistent(
                newton_key,
                format!(
                    "is {} but the gains give {}",
                    set.newton_correction, again.newton_correction
                ),
            ));
        }
    }
    Ok(())
}

/// The paper's continuous design (13)–(14), discretised for comparison: continuous Kalman gain
/// on the continuous augmented model with intensities `Q/h`, `R·h`, then the observer
/// `ṡ = (A − K C) s + B r + K z` held over each sample (ZOH). Returns the discrete observer as
/// a state-space model with inputs `[r, p, â, u']` and output `F̂`, and its continuous gain.
pub fn design_axis_continuous(
    model: &AxisModel,
    noise: &AxisNoise,
    tuning: &ObserverTuning,
) -> Result<(StateSpace, DMatrix<f64>), DesignError> {
    validate(model, noise, tuning)?;
    let h = model.sample_period;
    let cont = continuous_augmented(model)?;
    let k_servo = model.servo_stiffness;
    let holds_in_contact = model_holds_in_contact(model, noise, tuning);
    let force_column = holds_in_contact
        .then(|| contact_force_column(model, &cont))
        .flatten();
    let mut a = DMatrix::zeros(STATES, STATES);
    let mut b = DMatrix::zeros(STATES, 1);
    a.view_mut((0, 0), (MODEL_STATES, MODEL_STATES))
        .copy_from(cont.a());
    for i in 0..MODEL_STATES {
        a[(i, FORCE_STATE)] = match &force_column {
            Some(column) => column[(i, 0)],
            None => -cont.b()[(i, 0)] / k_servo,
        };
        b[(i, 0)] = cont.b()[(i, 0)];
    }
    let (_, _, c, _) = augmented_model(model, holds_in_contact)?;
    let c = to_dynamic(&c);
    // Continuous intensities equivalent to the per-sample covariances of the discrete design.
    let bv: StateVector = to_static(&b);
    let mut q = to_dynamic(&process_noise(
        &bv,
        1.0,
        noise.model_disturbance_std_m,
        tuning.force_rate_steady_n2_per_s,
        steady_offset_rate(tuning, holds_in_contact),
    ));
    // Model disturbance per sample (m of reference over h) → intensity (m² s).
    q.view_mut((0, 0), (MODEL_STATES, MODEL_STATES))
        .scale_mut(h);
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
        noise.position_std_m.powi(2) * h,
        noise.acceleration_std_mps2.powi(2) * h,
        noise.force_std_n.powi(2) * h,
    ]));
    let kal = riccati::kalman_continuous(&a, &c, &q, &r)?;
    let k = kal.gain;
    let a_obs = &a - &k * &c;
    let mut b_obs = DMatrix::zeros(STATES, 4);
    b_obs.view_mut((0, 0), (STATES, 1)).copy_from(&b);
    b_obs.view_mut((0, 1), (STATES, 3)).copy_from(&k);
    let mut c_obs = DMatrix::zeros(1, STATES);
    c_obs[(0, FORCE_STATE)] = 1.0;
    let obs = StateSpace::continuous(a_obs, b_obs, c_obs, DMatrix::zeros(1, 4))?;
    Ok((obs.c2d_zoh(h)?, k))
}

/// The paper's cell for one axis, as reference models for examples, tests and benchmarks (not
/// part of the estimation path).
pub mod paper_cell {
    use super::*;

    /// OE(3,3,1) polynomials `([b1, b2, b3], [f1, f2, f3])` of the ZOH discretisation (period
    /// `h`, s) of the SPEC §7 servo `ωn²/((s² + 2ζωn s + ωn²)(τs + 1))`.
    pub fn servo_oe(h: f64, natural_freq_hz: f64, zeta: f64, tau: f64) -> ([f64; 3], [f64; 3]) {
        let wn = 2.0 * std::f64::consts::PI * natural_freq_hz;
        let a2 = 2.0 * zeta * wn + 1.0 / tau;
        let a1 = wn * wn + 2.0 * zeta * wn / tau;
        let a0 = wn * wn / tau;
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -a0, -a1, -a2]);
        let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 3, &[a0, 0.0, 0.0]);
        let ss = StateSpace::continuous(a, b, c, DMatrix::zeros(1, 1))
            .and_then(|s| s.c2d_zoh(h))
            .expect("the reference servo discretises");
        let tf = TransferFunction::from_state_space(&ss).expect("SISO");
        let (bq, fq) = (tf.b(), tf.f());
        ([bq[1], bq[2], bq[3]], [fq[1], fq[2], fq[3]])
    }

    /// The paper's cell for one axis at 4 ms: 8 Hz servo, ζ = 0.7, 8 ms prefilter, 60 kg, 13 kg
    /// tool, 200 Hz force-sensor and 500 Hz accelerometer lags.
    pub fn example_model(h: f64, tool_mass: f64) -> AxisModel {
        let (oe_b, oe_f) = servo_oe(h, 8.0, 0.7, 0.008);
        AxisModel {
            sample_period: h,
            robot: RobotModel { oe_b, oe_f },
            servo_stiffness: 60.0 * (2.0 * std::f64::consts::PI * 8.0f64).powi(2),
            tool_mass,
            sensors: SensorChannels {
                force_sensor_lag: 1.0 / (2.0 * std::f64::consts::PI * 200.0),
                accelerometer_lag: 1.0 / (2.0 * std::f64::consts::PI * 500.0),
                force_sensor_ripple: 0.0,
                accelerometer_ripple: 0.0,
            },
            cross_axis_motion: 0.0,
            validation_residual_m: 1e-6,
            tool_mount: None,
        }
    }

    /// Noise of the paper's cell (fused accelerometers).
    pub fn example_noise() -> AxisNoise {
        AxisNoise {
            position_std_m: 1e-6,
            acceleration_std_mps2: 0.05,
            force_std_n: 0.2,
            model_disturbance_std_m: 1e-5,
        }
    }

    /// The design of [`example_model`] at 4 ms with default tuning.
    pub fn example_design() -> AxisObserverDesign {
        design_axis(
            &example_model(0.004, 13.0),
            &example_noise(),
            &ObserverTuning::default(),
        )
        .expect("the example designs")
    }
}
