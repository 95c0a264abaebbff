//! The calibration file (SPEC §8, TOML): what the calibration procedure produces and the
//! observer, the experiments and other tools read. Extra keys are tolerated when reading.

use std::ops::{Index, IndexMut};
use std::path::Path;

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::accel::{AccelError, Accelerometer, AccelerometerFusion};
use crate::frames::Axis;
use crate::lti::matrix::{from_rows, to_rows};
use crate::observer::design::{
    AxisObserverDesign, GainSet, MEASUREMENT_NAMES, MEASUREMENTS, MODEL_STATES, MOUNT_STATE_NAMES,
    STATE_NAMES, STATES, ToolMount, for_reference_hold, model_holds_in_contact,
    verify_stored_design,
};
use crate::observer::{
    AxisModel, AxisNoise, DesignError, ForceObserver, ObserverTuning, RobotModel, SensorChannels,
    SensorModel, design_axis,
};

/// Errors reading, writing or using a calibration file.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationFileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// The file is not valid TOML for a calibration.
    #[error("{path}: {source}")]
    Parse {
        path: String,
        source: Box<toml::de::Error>,
    },
    /// Writing would overwrite an existing file.
    #[error("{path} exists; pass --force to overwrite it")]
    Exists { path: String },
    /// A value is out of its domain.
    #[error("calibration key {key}: {reason}")]
    Invalid { key: String, reason: String },
    /// Accelerometer parameters are unusable.
    #[error(transparent)]
    Accelerometer(#[from] AccelError),
    /// The observer cannot be built.
    #[error(transparent)]
    Design(#[from] DesignError),
}

/// Largest lever-arm coordinate a calibration file may give an accelerometer, m.
const MAX_LEVER_ARM_M: f64 = 2.0;

/// One calibrated accelerometer (paper (8), (28)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccelerometerCalibration {
    /// Sensitivity `K_g` per axis, V/(m/s²).
    pub sensitivity_v_per_mps2: [f64; 3],
    /// Standard uncertainty of the sensitivity, V/(m/s²).
    #[serde(default)]
    pub sensitivity_std_v_per_mps2: [f64; 3],
    /// Zero offset `V_0` per axis, V.
    pub offset_v: [f64; 3],
    /// Standard uncertainty of the offset, V.
    #[serde(default)]
    pub offset_std_v: [f64; 3],
    /// Fusion variance `P_ij` per axis, (m/s²)²: variance of the calibrated signal against the
    /// force sensor's inertial signal in free motion.
    pub fusion_variance: [f64; 3],
    /// Output noise at rest per axis, V.
    #[serde(default)]
    pub noise_std_v: [f64; 3],
    /// Mounting `R_TA` (accelerometer frame → tool frame) as roll, pitch, yaw, rad:
    /// `R_TA = R_z(yaw) R_y(pitch) R_x(roll)`, the scenario's convention. Absent: aligned.
    #[serde(default)]
    pub mounting_rpy_rad: [f64; 3],
    /// Standard uncertainty of the mounting's small rotation about the tool axes x, y, z, rad.
    #[serde(default)]
    pub mounting_std_rad: [f64; 3],
    /// The scale of the online lone-drift test per own axis (`docs/observer.md` §10): the
    /// largest windowed mean of this accelerometer's normalised difference from the robot
    /// model's predicted specific force over the calibration log (standard deviations). Absent
    /// (a file from before): the test runs only where the model is exact and decoupled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_disagreement_max: Option<[f64; 3]>,
    /// Where the accelerometer sits on the tool relative to the point whose specific force the
    /// force sensor's inertial signal measures (the tool's centre of mass), tool frame, m: its
    /// lever arm, identified from the reorientations of the calibration log
    /// (`calibration::lever_arm`). Where the centre of mass is at the tool-frame origin (the
    /// simulator's cells) it is the scenario's `position_m`. Absent: not determined by the log
    /// (or a file from before), taken as zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever_arm_m: Option<[f64; 3]>,
    /// Standard uncertainty of the lever arm per tool axis, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever_arm_std_m: Option<[f64; 3]>,
}

impl AccelerometerCalibration {
    /// The mounting `R_TA` (accelerometer frame → tool frame).
    pub fn mounting(&self) -> UnitQuaternion<f64> {
        let [roll, pitch, yaw] = self.mounting_rpy_rad;
        UnitQuaternion::from_euler_angles(roll, pitch, yaw)
    }
}

/// The observer design of one axis as stored: the discrete design actually used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObserverMatrices {
    /// Which Kalman gain `gain` is: `"filter"` (`K = P Cᵀ (C P Cᵀ + R)⁻¹`).
    pub form: String,
    /// Names of the state entries.
    #[serde(default)]
    pub states: Vec<String>,
    /// Names of the measurements.
    #[serde(default)]
    pub measurements: Vec<String>,
    /// State transition, n×n.
    pub a: Vec<Vec<f64>>,
    /// Input vector (position reference), n.
    pub b: Vec<f64>,
    /// Measurement matrix, p×n.
    pub c: Vec<Vec<f64>>,
    /// Process noise covariance, n×n.
    pub q: Vec<Vec<f64>>,
    /// Measurement noise covariance, p×p.
    pub r: Vec<Vec<f64>>,
    /// Kalman gain, n×p, from the Riccati solution of `(a, c, q, r)`.
    pub gain: Vec<Vec<f64>>,
    /// Newton constraint (27) on the force entry of the output, see `docs/observer.md`.
    pub newton_correction: f64,
    /// Innovation covariance of the steady gains, p×p.
    pub innovation_covariance: Vec<Vec<f64>>,
    /// Innovation covariance of the transient gains, p×p.
    pub transient_innovation_covariance: Vec<Vec<f64>>,
    /// Process noise covariance during a contact transient, n×n.
    pub transient_q: Vec<Vec<f64>>,
    /// Kalman gain during a contact transient, n×p, Riccati solution of `(a, c, transient_q, r)`.
    pub transient_gain: Vec<Vec<f64>>,
    /// Newton constraint of the transient gains.
    pub transient_newton_correction: f64,
    /// A transient starts when the force innovation exceeds this many of its expected standard
    /// deviations (of the gains running).
    pub transient_threshold_sigma: f64,
    /// Samples a transient lasts.
    pub transient_hold_samples: u32,
    /// Whether the robot model is trusted through a change of an established contact force
    /// (`cross_axis_motion` within the tuning's `decoupled_cross_motion_max`); absent: no.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub model_holds_in_contact: bool,
    /// Whether states 3 and 4 are a compliant tool mount's deflection and rate (the axis's
    /// `tool_mount`), not the sensors' lagged accelerations; absent: no.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub tool_mount: bool,
    /// Servo stiffness the design used, N/m.
    pub servo_stiffness_n_per_m: f64,
    /// Model rest state per unit of equivalent reference (first five states).
    pub rest_state_per_input: Vec<f64>,
    /// Relative residual of the steady Riccati solution.
    #[serde(default)]
    pub riccati_residual: f64,
}

/// A compliant tool mount as calibrated on one world axis ([`ToolMount`]), with the evidence it
/// was chosen on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolMountCalibration {
    /// Natural frequency of the tool body on the mount, Hz.
    pub natural_freq_hz: f64,
    /// Damping ratio of the tool body on the mount.
    pub damping_ratio: f64,
    /// RMS residual of the sensors' accelerations in the identification steps with the mount,
    /// as a fraction of the residual with the rigid tool's sensor lags (the model-structure
    /// choice: a mount is kept below `tool_mount::MOUNT_RESIDUAL_RATIO_MAX`).
    pub residual_ratio: f64,
}

impl ToolMountCalibration {
    /// The mount the observer models.
    pub fn mount(&self) -> ToolMount {
        ToolMount {
            natural_freq_hz: self.natural_freq_hz,
            damping_ratio: self.damping_ratio,
        }
    }
}

/// Everything calibrated for one world axis. In the file the robot model's and the sensor
/// channels' keys sit in this table itself (`oe_b`, …, `force_sensor_lag_s`, …).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisCalibration {
    /// The identified robot model (`oe_b`, `oe_f`).
    #[serde(flatten)]
    pub robot: RobotModel,
    /// Standard deviations of `oe_b`.
    #[serde(default)]
    pub oe_b_std: [f64; 3],
    /// Standard deviations of `oe_f`.
    #[serde(default)]
    pub oe_f_std: [f64; 3],
    /// Validation fit on a step not used for fitting, %.
    pub oe_fit_percent: f64,
    /// Fit on the estimation step, %.
    #[serde(default)]
    pub oe_fit_estimation_percent: f64,
    /// Servo stiffness from the contact phase, N/m; absent when the log has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_stiffness_n_per_m: Option<f64>,
    /// Its standard uncertainty, N/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_stiffness_std_n_per_m: Option<f64>,
    /// The contact phase showed no static deflection under the contact force (the servo has
    /// integral action): no stiffness to measure, the observer's `servo_stiffness_n_per_m` is
    /// `inf` (no static contact coupling).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub servo_integral_action: bool,
    /// The sensors' lags and ripple gains (`force_sensor_lag_s`, `accelerometer_lag_s`,
    /// `force_sensor_ripple_per_s`, `accelerometer_ripple_per_s`).
    #[serde(flatten)]
    pub sensors: SensorChannels,
    /// Standard uncertainty of `force_sensor_ripple_per_s`, 1/s; absent without a sweep phase,
    /// on a tool-mount axis, or in files from before it was stored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_sensor_ripple_std_per_s: Option<f64>,
    /// Standard uncertainty of `accelerometer_ripple_per_s`, 1/s (as the force sensor's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accelerometer_ripple_std_per_s: Option<f64>,
    /// Largest motion of this axis during another axis's identification step, as a fraction of
    /// that step (0 for a decoupled servo); absent in files from before it was measured (the
    /// model is then not trusted through contact-force changes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_axis_motion: Option<f64>,
    /// RMS output error of the robot model on the validation step, m; absent in files from
    /// before it was stored (the model is then not trusted through contact-force changes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_residual_m: Option<f64>,
    /// A compliant mount between the flange and the tool body along this axis, where the
    /// calibration found one (`[axis.*.tool_mount]`); absent: the tool is rigid on the flange.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_mount: Option<ToolMountCalibration>,
    /// Noise levels the observer was designed for.
    pub noise: AxisNoise,
    /// The discrete observer design actually used.
    pub observer: ObserverMatrices,
}

/// The three axes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Axes<T> {
    /// World x.
    pub x: T,
    /// World y.
    pub y: T,
    /// World z.
    pub z: T,
}

impl<T> Axes<T> {
    /// The value of each axis from `f`, called in order x, y, z.
    pub fn from_fn(mut f: impl FnMut(Axis) -> T) -> Self {
        let x = f(Axis::X);
        let y = f(Axis::Y);
        let z = f(Axis::Z);
        Self { x, y, z }
    }

    /// `f` of each axis's value, called in order x, y, z.
    pub fn map<U>(self, mut f: impl FnMut(T) -> U) -> Axes<U> {
        let x = f(self.x);
        let y = f(self.y);
        let z = f(self.z);
        Axes { x, y, z }
    }

    /// References to the values.
    pub fn each_ref(&self) -> Axes<&T> {
        Axes {
            x: &self.x,
            y: &self.y,
            z: &self.z,
        }
    }

    /// The axes in order x, y, z.
    pub fn as_array(&self) -> [&T; 3] {
        [&self.x, &self.y, &self.z]
    }

    /// Each axis with its value, in order x, y, z.
    pub fn iter(&self) -> impl Iterator<Item = (Axis, &T)> {
        Axis::ALL.into_iter().zip(self.as_array())
    }
}

impl<T> Index<Axis> for Axes<T> {
    type Output = T;
    fn index(&self, axis: Axis) -> &T {
        match axis {
            Axis::X => &self.x,
            Axis::Y => &self.y,
            Axis::Z => &self.z,
        }
    }
}

impl<T> IndexMut<Axis> for Axes<T> {
    fn index_mut(&mut self, axis: Axis) -> &mut T {
        match axis {
            Axis::X => &mut self.x,
            Axis::Y => &mut self.y,
            Axis::Z => &mut self.z,
        }
    }
}

impl<T> From<[T; 3]> for Axes<T> {
    fn from([x, y, z]: [T; 3]) -> Self {
        Self { x, y, z }
    }
}

impl<T> From<Axes<T>> for [T; 3] {
    fn from(a: Axes<T>) -> Self {
        [a.x, a.y, a.z]
    }
}

/// A calibration file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Sample period `h`, s.
    pub sample_period_s: f64,
    /// Tool mass `m`, kg.
    pub mass_kg: f64,
    /// Its standard uncertainty, kg.
    #[serde(default)]
    pub mass_std_kg: f64,
    /// Force-sensor bias `b`, tool frame, N.
    pub force_bias_n: [f64; 3],
    /// Its standard uncertainty, N.
    #[serde(default)]
    pub force_bias_std_n: [f64; 3],
    /// Force-sensor noise at rest per tool axis, N.
    #[serde(default)]
    pub force_noise_std_n: [f64; 3],
    /// Robot time of the calibration motion program, s.
    #[serde(default)]
    pub robot_time_s: f64,
    /// Observer settings the gains were designed with.
    #[serde(default)]
    pub tuning: ObserverTuning,
    /// One entry per accelerometer, in log order.
    pub accelerometer: Vec<AccelerometerCalibration>,
    /// Per world axis.
    pub axis: Axes<AxisCalibration>,
    /// The lone-drift test's kinematic reference (the accelerometers against the measured
    /// position), calibrated against the position rather than the robot model; absent in files
    /// written before it was and where the position does not show the tool's motion (the fit
    /// ran to its bound).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kinematic_reference: Option<KinematicReference>,
    /// The sensor chains' own lags, calibrated against the measured position rather than the
    /// robot model; the observer restores them while a contact changes. Absent in files
    /// written before they were and where the position does not show the tool's motion (a
    /// fit ran to its bound or left more than 10 % of the signal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_lags: Option<SensorLags>,
    /// The accelerometers' chain's delay after the force sensor's, which the observer aligns out
    /// of contact. Absent in files written before it was and where the fit did not explain the
    /// chains (it ran to its bound or left more than 10 % of the signal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chain_alignment: Option<ChainAlignmentCalibration>,
    /// Things a person should know about this calibration.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// What the lone-drift test's kinematic reference takes out of the accelerometers before it
/// compares them with the measured position's acceleration (`docs/observer.md` §10).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KinematicReference {
    /// The accelerometers' first-order lag against the measured position's acceleration, s
    /// (fitted on the identification steps).
    pub accelerometer_lag_s: f64,
    /// Per world axis, what the accelerometers sample beyond the position's acceleration while
    /// cruising, per unit of velocity, 1/s (fitted on the sweeps).
    pub accelerometer_ripple_per_s: [f64; 3],
}

/// The sensor chains' first-order lags against the measured position's acceleration (fitted on
/// the identification steps, independent of the robot model): the sensors' own, through which
/// the force sensor also reads the contact force (`docs/observer.md` §3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorLags {
    /// The force sensor's chain, s.
    pub force_sensor_s: f64,
    /// The fused accelerometers' chain, s.
    pub accelerometer_s: f64,
}

/// The sensor chains' relative delay (fitted on the identification steps, where both sensors
/// read the same free motion; independent of the robot model and of the measured position): the
/// observer reads the earlier chain that much late out of contact (`docs/observer.md` §3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainAlignmentCalibration {
    /// How much later the fused accelerometers read the tool's motion than the force sensor,
    /// s (negative: earlier).
    pub accelerometers_after_force_sensor_s: f64,
    /// The fit's RMS residual over the RMS of the accelerometers' smoothed signal.
    pub residual_fraction: f64,
}

/// A stored matrix, checked: `R` rows of `C` finite entries.
fn matrix<const R: usize, const C: usize>(
    name: &'static str,
    v: &[Vec<f64>],
) -> Result<SMatrix<f64, R, C>, DesignError> {
    from_rows::<R, C>(v)
        .filter(|m| m.iter().all(|x| x.is_finite()))
        .ok_or(DesignError::Shape {
            name,
            rows: R,
            cols: C,
        })
}

fn vector<const N: usize>(name: &'static str, v: &[f64]) -> Result<SVector<f64, N>, DesignError> {
    matrix::<N, 1>(name, &v.iter().map(|&x| vec![x]).collect::<Vec<_>>())
}

impl ObserverMatrices {
    /// The stored form of a design.
    pub fn from_design(d: &AxisObserverDesign) -> Self {
        Self {
            form: "filter".into(),
            states: if d.tool_mount {
                MOUNT_STATE_NAMES.iter().map(|s| s.to_string()).collect()
            } else {
                STATE_NAMES.iter().map(|s| s.to_string()).collect()
            },
            measurements: MEASUREMENT_NAMES.iter().map(|s| s.to_string()).collect(),
            a: to_rows(&d.a),
            b: d.b.iter().copied().collect(),
            c: to_rows(&d.c),
            q: to_rows(&d.steady.q),
            r: to_rows(&d.r),
            gain: to_rows(&d.steady.gain),
            newton_correction: d.steady.newton_correction,
            innovation_covariance: to_rows(&d.steady.innovation_covariance),
            transient_q: to_rows(&d.transient.q),
            transient_gain: to_rows(&d.transient.gain),
            transient_newton_correction: d.transient.newton_correction,
            transient_innovation_covariance: to_rows(&d.transient.innovation_covariance),
            transient_threshold_sigma: d.transient_threshold_sigma,
            transient_hold_samples: d.transient_hold_samples,
            model_holds_in_contact: d.model_holds_in_contact,
            tool_mount: d.tool_mount,
            servo_stiffness_n_per_m: d.servo_stiffness,
            rest_state_per_input: d.rest_state_per_input.iter().copied().collect(),
            riccati_residual: d.steady.riccati_residual,
        }
    }

    /// The design back from its stored form (shapes checked).
    pub fn to_design(
        &self,
        sample_period: f64,
        tool_mass: f64,
    ) -> Result<AxisObserverDesign, DesignError> {
        if self.form != "filter" {
            return Err(DesignError::BadParameter {
                name: "observer.form",
                value: f64::NAN,
                reason: "only the \"filter\" form is implemented",
            });
        }
        let r: Matrix3<f64> = matrix::<MEASUREMENTS, MEASUREMENTS>("r", &self.r)?;
        Ok(AxisObserverDesign {
            sample_period,
            tool_mass,
            servo_stiffness: self.servo_stiffness_n_per_m,
            a: matrix::<STATES, STATES>("a", &self.a)?,
            b: vector::<STATES>("b", &self.b)?,
            c: matrix::<MEASUREMENTS, STATES>("c", &self.c)?,
            r,
            steady: GainSet {
                q: matrix::<STATES, STATES>("q", &self.q)?,
                gain: matrix::<STATES, MEASUREMENTS>("gain", &self.gain)?,
                innovation_covariance: matrix::<MEASUREMENTS, MEASUREMENTS>(
                    "innovation_covariance",
                    &self.innovation_covariance,
                )?,
                newton_correction: self.newton_correction,
                riccati_residual: self.riccati_residual,
            },
            transient: GainSet {
                q: matrix::<STATES, STATES>("transient_q", &self.transient_q)?,
                gain: matrix::<STATES, MEASUREMENTS>("transient_gain", &self.transient_gain)?,
                innovation_covariance: matrix::<MEASUREMENTS, MEASUREMENTS>(
                    "transient_innovation_covariance",
                    &self.transient_innovation_covariance,
                )?,
                newton_correction: self.transient_newton_correction,
                riccati_residual: 0.0,
            },
            transient_threshold_sigma: self.transient_threshold_sigma,
            transient_hold_samples: self.transient_hold_samples,
            model_holds_in_contact: self.model_holds_in_contact,
            tool_mount: self.tool_mount,
            rest_state_per_input: vector::<MODEL_STATES>(
                "rest_state_per_input",
                &self.rest_state_per_input,
            )?,
        })
    }
}

impl Calibration {
    /// Reads a calibration file.
    pub fn load(path: &Path) -> Result<Self, CalibrationFileError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationFileError::Io {
            path: p.clone(),
            source,
        })?;
        let cal: Calibration = toml::from_str(&text).map_err(|e| CalibrationFileError::Parse {
            path: p,
            source: Box::new(e),
        })?;
        cal.validate()?;
        Ok(cal)
    }

    /// The TOML text of this calibration.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a calibration always serialises")
    }

    /// Writes the calibration; refuses to overwrite an existing file unless `force`.
    pub fn save(&self, path: &Path, force: bool) -> Result<(), CalibrationFileError> {
        let p = path.display().to_string();
        if path.exists() && !force {
            return Err(CalibrationFileError::Exists { path: p });
        }
        std::fs::write(path, self.to_toml())
            .map_err(|source| CalibrationFileError::Io { path: p, source })
    }

    /// Checks the values every consumer relies on.
    pub fn validate(&self) -> Result<(), CalibrationFileError> {
        let bad = |key: &str, reason: &str| {
            Err(CalibrationFileError::Invalid {
                key: key.into(),
                reason: reason.into(),
            })
        };
        if !(self.sample_period_s.is_finite() && self.sample_period_s > 0.0) {
            return bad("sample_period_s", "must be finite and > 0");
        }
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0) {
            return bad("mass_kg", "must be finite and > 0");
        }
        if self.force_bias_n.iter().any(|x| !x.is_finite()) {
            return bad("force_bias_n", "must be finite");
        }
        if self.accelerometer.is_empty() {
            return bad("accelerometer", "at least one accelerometer is needed");
        }
        let within_search =
            |lag: f64| lag.is_finite() && (0.0..=super::estimate::MAX_LAG_S).contains(&lag);
        let outside_search = format!(
            "must be finite, within 0 … {} s (the calibration's lag search)",
            super::estimate::MAX_LAG_S
        );
        if let Some(l) = &self.sensor_lags {
            if !within_search(l.force_sensor_s) {
                return bad("sensor_lags.force_sensor_s", &outside_search);
            }
            if !within_search(l.accelerometer_s) {
                return bad("sensor_lags.accelerometer_s", &outside_search);
            }
        }
        if let Some(c) = &self.chain_alignment {
            let bound = super::lags::relative_delay_bound(self.sample_period_s);
            let d = c.accelerometers_after_force_sensor_s;
            if !(d.is_finite() && d.abs() <= bound) {
                return bad(
                    "chain_alignment.accelerometers_after_force_sensor_s",
                    &format!(
                        "must be finite, within ±{bound} s (the calibration's search at this \
                         sample period)"
                    ),
                );
            }
            let r = c.residual_fraction;
            if !(r.is_finite() && r >= 0.0) {
                return bad(
                    "chain_alignment.residual_fraction",
                    "must be finite and not negative",
                );
            }
        }
        if let Some(k) = &self.kinematic_reference {
            if !within_search(k.accelerometer_lag_s) {
                return bad("kinematic_reference.accelerometer_lag_s", &outside_search);
            }
            if k.accelerometer_ripple_per_s.iter().any(|x| !x.is_finite()) {
                return bad(
                    "kinematic_reference.accelerometer_ripple_per_s",
                    "must be finite",
                );
            }
        }
        for (axis, a) in self.axis.iter() {
            if let Some(t) = &a.tool_mount {
                let ok = |v: f64| v.is_finite() && v > 0.0;
                if !(ok(t.natural_freq_hz) && ok(t.damping_ratio) && ok(t.residual_ratio)) {
                    return bad(
                        &format!("axis.{axis}.tool_mount"),
                        "natural_freq_hz, damping_ratio and residual_ratio must be finite and > 0",
                    );
                }
            }
        }
        self.sensor_model()?;
        self.verify_observer_designs()
    }

    /// The stored observer of every axis against what the file's own parameters give
    /// ([`verify_stored_design`]); an edited or corrupt design is refused with its key.
    fn verify_observer_designs(&self) -> Result<(), CalibrationFileError> {
        for (axis, a) in self.axis.iter() {
            let design = a.observer.to_design(self.sample_period_s, self.mass_kg)?;
            let model = self.axis_model(axis, a.observer.servo_stiffness_n_per_m);
            // The flag against what the file's cross-axis motion, validation residual, noise and
            // tuning give. A flag that claims a decoupled, exact servo on an edited robot model
            // is left to the design check, which names the model's key.
            let t = &self.tuning;
            let decoupled_and_exact = model.servo_stiffness.is_finite()
                && model.cross_axis_motion <= t.decoupled_cross_motion_max
                && model.validation_residual_m
                    <= t.exact_model_residual_max * a.noise.position_std_m;
            let edited = if design.model_holds_in_contact {
                !decoupled_and_exact
            } else {
                model_holds_in_contact(&model, &a.noise, t)
            };
            if edited {
                return Err(CalibrationFileError::Invalid {
                    key: format!("axis.{axis}.observer.model_holds_in_contact"),
                    reason: format!(
                        "is {} but the axis's servo stiffness ({} N/m), cross_axis_motion ({}) \
                         and validation_residual_m ({} m, position noise {} m) against the \
                         tuning's decoupled_cross_motion_max ({}) and exact_model_residual_max \
                         ({}) give {}: the file was edited; calibrate again",
                        design.model_holds_in_contact,
                        model.servo_stiffness,
                        model.cross_axis_motion,
                        model.validation_residual_m,
                        a.noise.position_std_m,
                        t.decoupled_cross_motion_max,
                        t.exact_model_residual_max,
                        !design.model_holds_in_contact
                    ),
                });
            }
            match verify_stored_design(&model, &design) {
                Ok(()) => {}
                Err(DesignError::Inconsistent { key, reason }) => {
                    return Err(CalibrationFileError::Invalid {
                        key: format!("axis.{axis}.{key}"),
                        reason,
                    });
                }
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }

    /// Calibrated sensors: mass, bias, accelerometers and their fusion.
    pub fn sensor_model(&self) -> Result<SensorModel, CalibrationFileError> {
        let mut accs = Vec::with_capacity(self.accelerometer.len());
        let mut variances = Vec::with_capacity(self.accelerometer.len());
        for (j, a) in self.accelerometer.iter().enumerate() {
            if let Some(v) = a.mounting_rpy_rad.iter().find(|v| !v.is_finite()) {
                return Err(CalibrationFileError::Invalid {
                    key: format!("accelerometer {} mounting_rpy_rad", j + 1),
                    reason: format!("{v} is not a finite angle (rad)"),
                });
            }
            if let Some(v) = a
                .model_disagreement_max
                .iter()
                .flatten()
                .find(|v| !(v.is_finite() && **v >= 0.0))
            {
                return Err(CalibrationFileError::Invalid {
                    key: format!("accelerometer {} model_disagreement_max", j + 1),
                    reason: format!(
                        "{v} is not a finite, non-negative number of standard deviations"
                    ),
                });
            }
            if let Some(v) = a
                .lever_arm_m
                .iter()
                .flatten()
                .find(|v| !(v.is_finite() && v.abs() <= MAX_LEVER_ARM_M))
            {
                return Err(CalibrationFileError::Invalid {
                    key: format!("accelerometer {} lever_arm_m", j + 1),
                    reason: format!(
                        "{v} is not a finite coordinate within {MAX_LEVER_ARM_M} m of the centre of mass"
                    ),
                });
            }
            accs.push(
                Accelerometer::new(
                    j + 1,
                    Vector3::from(a.sensitivity_v_per_mps2),
                    Vector3::from(a.offset_v),
                )?
                .with_mounting(a.mounting())
                .with_lever_arm(a.lever_arm_m.map_or_else(Vector3::zeros, Vector3::from)),
            );
            variances.push(Vector3::from(a.fusion_variance));
        }
        Ok(SensorModel {
            mass: self.mass_kg,
            force_bias: Vector3::from(self.force_bias_n),
            fusion: AccelerometerFusion::new(accs, &variances)?,
        })
    }

    /// One note per axis whose servo stiffness was given, not measured (no contact phase in
    /// the calibration log): what the observer's contact coupling then rests on.
    pub fn stiffness_notes(&self) -> Vec<String> {
        Axis::ALL
            .iter()
            .zip(self.axis.as_array())
            .filter(|(_, a)| a.servo_stiffness_n_per_m.is_none())
            .map(|(name, a)| {
                if a.servo_integral_action {
                    format!(
                        "axis {name}: no static deflection under the contact force (the servo has \
                         integral action); the observer has no static contact coupling (K = inf)"
                    )
                } else {
                    format!(
                        "axis {name}: servo stiffness not measured (no contact phase); the observer \
                         uses the given {:.4e} N/m",
                        a.observer.servo_stiffness_n_per_m
                    )
                }
            })
            .collect()
    }

    /// The model the observer design of `axis` starts from: its robot model and sensor
    /// channels, this file's sample period and tool mass, and servo stiffness `servo_stiffness`
    /// (N/m).
    pub fn axis_model(&self, axis: Axis, servo_stiffness: f64) -> AxisModel {
        let a = &self.axis[axis];
        AxisModel {
            sample_period: self.sample_period_s,
            robot: a.robot,
            servo_stiffness,
            tool_mass: self.mass_kg,
            sensors: a.sensors,
            cross_axis_motion: a.cross_axis_motion.unwrap_or(f64::INFINITY),
            validation_residual_m: a.validation_residual_m.unwrap_or(f64::INFINITY),
            tool_mount: a.tool_mount.map(|t| t.mount()),
        }
    }

    /// The observer as stored in the file.
    pub fn observer(&self) -> Result<ForceObserver, CalibrationFileError> {
        let h = self.sample_period_s;
        let m = self.mass_kg;
        let [x, y, z] = self.axis.as_array();
        Ok(self.with_channel_scales(ForceObserver::new(
            self.sensor_model()?,
            [
                x.observer.to_design(h, m)?,
                y.observer.to_design(h, m)?,
                z.observer.to_design(h, m)?,
            ],
        )))
    }

    /// `observer` with this file's lone-drift scales (`model_disagreement_max`), where the servo
    /// was measured decoupled on every axis. On a coupled servo the per-axis model's prediction
    /// errs with the other axes' motion, by more than the calibration's steps show (a 300 mm/s
    /// approach along y moves x by 5 % of it on the coupled cell): the test then runs only as
    /// on a file without scales, where the model is exact (never, for a coupled servo).
    fn with_channel_scales(&self, mut observer: ForceObserver) -> ForceObserver {
        let limit = self.tuning.decoupled_cross_motion_max;
        let decoupled = self
            .axis
            .as_array()
            .iter()
            .all(|a| a.cross_axis_motion.is_some_and(|c| c <= limit));
        let scales: Vec<_> = self
            .accelerometer
            .iter()
            .map(|a| a.model_disagreement_max.filter(|_| decoupled))
            .collect();
        observer.set_lone_drift_scales(&scales);
        if let Some(std) = self.acceleration_reference_std() {
            // A ripple gain without its standard error (a file from before they were stored)
            // leaves the axis's correction off; an axis without ripple gains has no such error.
            let error = |gain: f64, std: Option<f64>| match std {
                Some(std) => std,
                None if gain == 0.0 => 0.0,
                None => f64::INFINITY,
            };
            let ripple = self.axis.as_array().map(|a| {
                let f = error(
                    a.sensors.force_sensor_ripple,
                    a.force_sensor_ripple_std_per_s,
                );
                let g = error(
                    a.sensors.accelerometer_ripple,
                    a.accelerometer_ripple_std_per_s,
                );
                f.hypot(g)
            });
            observer.set_bias_reference(std, ripple);
        }
        if let Some(l) = &self.sensor_lags {
            observer.set_sensor_lags(l.force_sensor_s, l.accelerometer_s);
        }
        if let Some(c) = &self.chain_alignment {
            observer.set_chain_alignment(c.accelerometers_after_force_sensor_s);
        }
        let bound = 0.99 * super::estimate::MAX_LAG_S;
        if let Some(k) = &self.kinematic_reference {
            observer.set_kinematic_reference(
                k.accelerometer_lag_s,
                nalgebra::Vector3::from(k.accelerometer_ripple_per_s),
            );
        } else if self
            .axis
            .as_array()
            .iter()
            .any(|a| a.sensors.force_sensor_lag >= bound || a.sensors.accelerometer_lag >= bound)
        {
            observer.without_kinematic_reference();
        }
        observer
    }

    /// The fused accelerometers' calibrated error at low frequency, one standard deviation
    /// (m/s²), bounded over the tool axes and orientations: per tool axis `i` and accelerometer
    /// `j` the offset's `σ_V0 / K`, the sensitivity's `g σ_K / K` (at most gravity's specific
    /// force), and the mounting's `g √(σ_θk² + σ_θl²)` (rotations about the two other axes),
    /// combined with the fusion weights `w_ij = P_ij⁻¹ / Σ_j P_ij⁻¹` as independent errors
    /// (their correlations within one solve, mostly negative, left out: a bound). The
    /// observer's correction of a biased model acceleration needs the accelerometers to
    /// disagree with the model beyond it. `None` where the file has no standard errors.
    fn acceleration_reference_std(&self) -> Option<f64> {
        let g = crate::frames::gravity_world().norm();
        let has_errors = self.accelerometer.iter().any(|a| {
            a.offset_std_v
                .iter()
                .chain(&a.sensitivity_std_v_per_mps2)
                .any(|&v| v > 0.0)
        });
        if !has_errors || self.accelerometer.is_empty() {
            return None;
        }
        let variance = (0..3)
            .map(|i| {
                let total: f64 = self
                    .accelerometer
                    .iter()
                    .map(|a| 1.0 / a.fusion_variance[i])
                    .sum();
                self.accelerometer
                    .iter()
                    .map(|a| {
                        let w = 1.0 / a.fusion_variance[i] / total;
                        let k = a.sensitivity_v_per_mps2[i];
                        let mounting: f64 = (0..3)
                            .filter(|&l| l != i)
                            .map(|l| a.mounting_std_rad[l].powi(2))
                            .sum();
                        let own = (a.offset_std_v[i] / k).powi(2)
                            + (g * a.sensitivity_std_v_per_mps2[i] / k).powi(2)
                            + g * g * mounting;
                        w * w * own
                    })
                    .sum::<f64>()
            })
            .fold(0.0, f64::max);
        variance.is_finite().then(|| variance.sqrt())
    }

    /// The observer for a log recorded every `log_period_s` s and resampled onto this file's
    /// period. From a shorter period (downsampled: each new reference is the mean of the
    /// source's over its hold) every axis is redesigned with its sensors' ripple gains shifted
    /// for the source's shorter reference hold ([`for_reference_hold`]); the sensors sampled the
    /// servo's ripple under that hold, which the stored model, discretised at this file's
    /// period, does not predict. Otherwise the stored observer: upsampled, each new row holds
    /// the source's reference as it was, which the model sees as it is.
    pub fn observer_for_log_period(
        &self,
        log_period_s: f64,
    ) -> Result<ForceObserver, CalibrationFileError> {
        if !(log_period_s.is_finite() && log_period_s > 0.0 && log_period_s < self.sample_period_s)
        {
            return self.observer();
        }
        self.designed_observer(&self.tuning, 1.0, |model| {
            for_reference_hold(model, log_period_s)
        })
    }

    /// An observer redesigned from the calibrated parameters, with every axis's servo
    /// stiffness scaled by `stiffness_scale` (1 = as calibrated) and the given tuning.
    pub fn redesigned_observer(
        &self,
        tuning: &ObserverTuning,
        stiffness_scale: f64,
    ) -> Result<ForceObserver, CalibrationFileError> {
        self.designed_observer(tuning, stiffness_scale, |model| Ok(model.clone()))
    }

    /// Every axis designed again with `tuning`, from its calibrated model with the servo
    /// stiffness scaled by `stiffness_scale` and then changed by `adapt`.
    fn designed_observer(
        &self,
        tuning: &ObserverTuning,
        stiffness_scale: f64,
        adapt: impl Fn(&AxisModel) -> Result<AxisModel, DesignError>,
    ) -> Result<ForceObserver, CalibrationFileError> {
        let design = |axis: Axis| {
            let a = &self.axis[axis];
            let k = a.observer.servo_stiffness_n_per_m * stiffness_scale;
            design_axis(&adapt(&self.axis_model(axis, k))?, &a.noise, tuning)
        };
        let designs = [design(Axis::X)?, design(Axis::Y)?, design(Axis::Z)?];
        Ok(self.with_channel_scales(ForceObserver::new(self.sensor_model()?, designs)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_index_map_and_convert_in_axis_order() {
        let mut a = Axes::from_fn(|axis| axis.index() * 10);
        assert_eq!((a[Axis::X], a[Axis::Y], a[Axis::Z]), (0, 10, 20));
        a[Axis::Y] = 11;
        assert_eq!(a.each_ref().map(|v| v + 1), Axes::from([1, 12, 21]));
        let pairs: Vec<_> = a.iter().map(|(axis, v)| (axis, *v)).collect();
        assert_eq!(pairs, [(Axis::X, 0), (Axis::Y, 11), (Axis::Z, 20)]);
        assert_eq!(<[usize; 3]>::from(a), [0, 11, 20]);
    }
}
