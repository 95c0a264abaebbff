//! The calibration pipeline (SPEC §5): [`calibrate`] runs one function per step on a [`Log`]
//! and its windows, each returning a named result, then assembles the [`Calibration`] and its
//! [`Provenance`].
//!
//! Frames: force `u` and accelerometer voltages are in the tool frame (the accelerometer frames
//! are taken as the tool frame, paper (7)); positions and references in the world frame. The
//! gravity specific force of a static hold is `f = R_WTᵀ(−g_W)` (m/s², tool frame) from the
//! logged orientation. Uncertainties are standard errors (1σ).

use super::checks::{
    check_channel_map, check_dead, check_force_saturation, check_force_spikes, check_log,
    check_saturation, check_time_units,
};
use super::file::{
    AccelerometerCalibration, Axes, AxisCalibration, Calibration, ChainAlignmentCalibration,
    KinematicReference, ObserverMatrices, SensorLags, ToolMountCalibration,
};
use super::fusion::{Fusion, fusion};
use super::lags::{Lags, lags, step_records};
use super::lever_arm;
use super::lone_drift;
use super::noise::{RestNoise, hold_statistics, noise_at_rest};
use super::observer_design::{DesignInputs, ObserverDesigns, observer_design};
use super::offsets::{Offsets, offsets};
use super::ripple::{AxisRipple, Ripple, ripple};
use super::robot_models::{RobotModels, robot_models};
use super::segments::{self, Segmentation};
use super::sensitivities::{Sensitivities, StepPoses, sensitivities};
use super::statics::{Statics, statics};
use super::stiffness::{Stiffness, stiffness};
use super::tool_mount::{MountFit, tool_mounts};
use super::{CalibrationError, pose_label};
use crate::frames::Axis;
use crate::log::Log;
use crate::observer::ObserverTuning;

/// Choices of a calibration run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CalibrationSettings {
    /// Servo stiffness per world axis used when the log has no contact phase for that axis,
    /// N/m (the same for every axis).
    pub servo_stiffness_n_per_m: Option<f64>,
    /// Observer tuning the gains are designed with.
    pub tuning: ObserverTuning,
    /// Number of accelerometers the cell is known to carry; a log with another count is refused.
    pub expected_accelerometers: Option<usize>,
}

/// Where an axis's servo stiffness came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StiffnessSource {
    /// Measured in the contact phase.
    Contact,
    /// Given by the user (the log has no contact phase for the axis).
    Given,
    /// None to measure: in the contact phase the servo's deflection under the contact force
    /// decayed to nothing (integral action), so the observer has no static contact coupling
    /// (`K = ∞`).
    NoStaticCompliance,
}

/// How a calibration was obtained: windows and side results for the report.
#[derive(Clone, Debug, PartialEq)]
pub struct Provenance {
    /// How the log's timestamps sit on its grid: sample period, jitter, the dropped samples
    /// (put back by interpolation for the procedure; the windows' rows count them).
    pub timing: crate::log::TimingReport,
    /// The windows used.
    pub segmentation: Segmentation,
    /// Pose of each static hold (same order as `segmentation.statics`).
    pub static_poses: Vec<String>,
    /// Where each axis's servo stiffness came from.
    pub stiffness_source: [StiffnessSource; 3],
    /// The paper's two-pose mass (24), `|ū_z^B − ū_z^A| / g`, kg, when both poses are named.
    pub two_pose_mass_kg: Option<f64>,
    /// Static-hold noise of each accelerometer axis, m/s² (calibrated).
    pub accelerometer_noise_mps2: Vec<[f64; 3]>,
    /// Static-hold noise of the fused specific force per tool axis, m/s².
    pub fused_noise_mps2: [f64; 3],
    /// DC gain `G(1)` of each axis's identified model, and its standard error.
    pub dc_gain: [(f64, f64); 3],
    /// Reduced χ² of the mass/bias fit over the static holds.
    pub statics_chi2: f64,
    /// Covariance of `[m, b_x, b_y, b_z]` (kg, N) of the mass/bias fit.
    pub mass_bias_covariance: [[f64; 4]; 4],
    /// Ripple gains of each world axis with their standard errors, 1/s; `None` for an axis
    /// without a sweep phase (the observer uses zero).
    pub ripple: [Option<AxisRipple>; 3],
    /// Per accelerometer, the covariance of `[K_x, K_y, K_z, θ_x, θ_y, θ_z, V0_x, V0_y, V0_z]`
    /// of its joint solve (sensitivities V/(m/s²), mounting's small rotation about the tool axes
    /// rad, offsets V; see [`super::budget`]).
    pub accelerometer_covariance: Vec<[[f64; 9]; 9]>,
    /// Per world axis, the covariance of the identified robot model's parameters
    /// `[b1, b2, b3, f1, f2, f3]` (the OE fit on the identification step).
    pub robot_model_covariance: [[[f64; 6]; 6]; 3],
}

/// Model disturbance = this factor × the RMS of the OE residual on the validation step. The
/// residual on a clean step under-states the model error the observer meets in operation
/// (other amplitudes, speeds, loads); 10× keeps the position channel from being trusted to the
/// encoder-noise level. An engineering choice, recorded here and in the report.
pub const MODEL_DISTURBANCE_FACTOR: f64 = 10.0;
/// Upper end of the sensor-lag search, s.
pub const MAX_LAG_S: f64 = 5e-3;
/// OE validation fit below which the calibration warns, %.
const FIT_WARNING_PERCENT: f64 = 99.5;
/// Reduced χ² of the static fit above which the calibration warns.
const CHI2_WARNING: f64 = 4.0;
/// A noise ratio from which the report warns.
const NOISE_WARNING_RATIO: f64 = 2.0;

/// Runs the whole procedure on a recorded calibration log. Reads only measured signals.
///
/// ```
/// use forcefuse::calibrate;
/// use forcefuse::calibration::CalibrationSettings;
/// use forcefuse::program::{CalibrationOptions, CalibrationProgram};
/// use forcefuse::scenario::Scenario;
/// use forcefuse::sim::simulate;
/// use nalgebra::Vector3;
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// // The calibration program's log, here recorded on the simulated cell (feature `sim`); from a
/// // real cell's CSV file: `let (log, _) = forcefuse::read_log(path)?;`.
/// let scenario = Scenario::paper_default();
/// let options = CalibrationOptions {
///     tool_tip: Vector3::from(scenario.tool.tip_offset_m),
///     ..CalibrationOptions::default()
/// };
/// let run = simulate(&scenario, |start, h| CalibrationProgram::new(start, h, &options))?;
///
/// let (calibration, _provenance) = calibrate(&run.log, &CalibrationSettings::default())?;
/// assert!((calibration.mass_kg / scenario.tool.mass_kg - 1.0).abs() < 0.002);
/// let text = calibration.to_toml(); // what `Calibration::save` writes
/// assert!(text.contains("mass_kg"));
/// # Ok(())
/// # }
/// ```
pub fn calibrate(
    log: &Log,
    settings: &CalibrationSettings,
) -> Result<(Calibration, Provenance), CalibrationError> {
    check_log(log, settings)?;
    check_time_units(log)?;
    check_force_spikes(log)?;
    check_dead(log)?;
    // Identification needs every sample period: isolated dropped samples are put back,
    // interpolated (the rows kept are the log's; the report counts the ones put back).
    let timing = log.timing()?;
    if timing.dropped_samples > 0 {
        let filled = log.with_drops_filled(&timing.drops);
        let (calibration, mut provenance) = calibrate_uniform(&filled, settings)?;
        provenance.timing = timing;
        return Ok((calibration, provenance));
    }
    let (calibration, mut provenance) = calibrate_uniform(log, settings)?;
    provenance.timing = timing;
    Ok((calibration, provenance))
}

/// [`calibrate`] on a log with every sample period present, after the checks that name the
/// log's own rows.
fn calibrate_uniform(
    log: &Log,
    settings: &CalibrationSettings,
) -> Result<(Calibration, Provenance), CalibrationError> {
    let seg = if log.phase.is_some() {
        segments::from_phases(log)?
    } else {
        segments::detect(log)?
    };
    let h = segments::sample_period(log);
    let holds = hold_statistics(log, &seg.statics);
    let noise = noise_at_rest(&holds, log.accelerometer_count());
    check_saturation(log, &noise.volt_var)?;
    check_force_saturation(log, &noise.force_var)?;
    check_channel_map(log, &seg.steps)?;
    let statics = statics(&holds, &seg)?;
    let poses = StepPoses::of(log, &seg);
    let sensitivities = sensitivities(log, &seg, &poses, &holds, &noise, &statics)?;
    let offsets = offsets(&sensitivities);
    let fusion = fusion(log, &seg, &noise, &sensitivities, &offsets, &statics)?;
    let mut models = robot_models(log, &seg)?;
    let mass = statics.mass.value;
    let records = step_records(log, &seg, &models, &fusion, mass, h)?;
    let mounts = tool_mounts(log, &seg, &records, h)?;
    for (axis, mount) in models.axes.iter_mut().zip(&mounts) {
        if let Some(mount) = mount {
            *axis = mount.model.clone();
        }
    }
    let lags = lags(&records, h, &mounts)?;
    let ripple = ripple(log, &models, &fusion, &lags, mass, h)?;
    let stiffness = stiffness(log, &seg, &models, &statics, settings)?;
    let inputs = DesignInputs {
        h,
        noise: &noise,
        statics: &statics,
        poses: &poses,
        fusion: &fusion,
        models: &models,
        lags: &lags,
        mounts: &mounts,
        ripple: &ripple,
        stiffness: &stiffness,
    };
    let designs = observer_design(&inputs, &settings.tuning)?;
    let steps = Steps {
        h,
        noise,
        statics,
        sensitivities,
        offsets,
        fusion,
        models,
        lags,
        mounts,
        ripple,
        stiffness,
        designs,
    };
    let mut calibration = steps.calibration(log, settings);
    let arms = lever_arm::lever_arms(&calibration, log);
    for (a, arm) in calibration.accelerometer.iter_mut().zip(arms) {
        a.lever_arm_m = arm.map(|arm| arm.position.into());
        a.lever_arm_std_m = arm.map(|arm| arm.std.into());
    }
    let scales = lone_drift::model_disagreement(&calibration, log);
    for (a, scale) in calibration.accelerometer.iter_mut().zip(scales) {
        a.model_disagreement_max = scale;
    }
    let static_poses = seg
        .statics
        .iter()
        .map(|w| pose_label(&segments::mean_orientation(log, w)))
        .collect();
    Ok((calibration, steps.provenance(seg, static_poses)))
}

/// The results of every step of one calibration.
struct Steps {
    /// Sample period, s.
    h: f64,
    noise: RestNoise,
    statics: Statics,
    sensitivities: Sensitivities,
    offsets: Offsets,
    fusion: Fusion,
    models: RobotModels,
    lags: Lags,
    mounts: [Option<MountFit>; 3],
    ripple: Ripple,
    stiffness: Stiffness,
    designs: ObserverDesigns,
}

impl Steps {
    /// The calibration file's content.
    fn calibration(&self, log: &Log, settings: &CalibrationSettings) -> Calibration {
        let h = self.h;
        let robot_time_s = log.t[log.len() - 1] - log.t[0] + h;
        Calibration {
            sample_period_s: h,
            mass_kg: self.statics.mass.value,
            mass_std_kg: self.statics.mass.std_err,
            force_bias_n: self.statics.bias.into(),
            force_bias_std_n: self.statics.bias_std.into(),
            force_noise_std_n: self.noise.force_var.map(f64::sqrt).into(),
            robot_time_s,
            tuning: settings.tuning,
            accelerometer: (0..self.fusion.variances.len())
                .map(|j| AccelerometerCalibration {
                    sensitivity_v_per_mps2: self.sensitivities.value[j].into(),
                    sensitivity_std_v_per_mps2: self.sensitivities.std[j].into(),
                    offset_v: self.offsets.value[j].into(),
                    offset_std_v: self.offsets.std[j].into(),
                    fusion_variance: self.fusion.variances[j].into(),
                    noise_std_v: self.noise.volt_var[j].map(f64::sqrt).into(),
                    mounting_rpy_rad: {
                        let (roll, pitch, yaw) = self.sensitivities.mounting[j].euler_angles();
                        [roll, pitch, yaw]
                    },
                    mounting_std_rad: self.sensitivities.mounting_std_rad[j].into(),
                    model_disagreement_max: None,
                    lever_arm_m: None,
                    lever_arm_std_m: None,
                })
                .collect(),
            axis: Axes::from_fn(|axis| self.axis_calibration(axis.index())),
            kinematic_reference: self.kinematic_reference(),
            sensor_lags: self.sensor_lags(),
            chain_alignment: self.lags.relative_delay.map(|d| ChainAlignmentCalibration {
                accelerometers_after_force_sensor_s: d.delay_s,
                residual_fraction: d.residual_fraction,
            }),
            warnings: self.warnings(),
        }
    }

    /// The lone-drift test's kinematic reference, calibrated against the measured position:
    /// where the accelerometers' lag against it lies inside the search bound and every axis
    /// has its cruise ripple against it.
    fn kinematic_reference(&self) -> Option<KinematicReference> {
        let lag = self.lags.accelerometer_against_position_s?;
        let [x, y, z] = self.ripple.against_position;
        Some(KinematicReference {
            accelerometer_lag_s: lag,
            accelerometer_ripple_per_s: [x?, y?, z?],
        })
    }

    /// The sensor chains' lags against the measured position, where both fits lie inside the
    /// search bound and explain their chain.
    fn sensor_lags(&self) -> Option<SensorLags> {
        Some(SensorLags {
            force_sensor_s: self.lags.force_sensor_against_position_s?,
            accelerometer_s: self.lags.accelerometer_on_rigid_axes_against_position_s?,
        })
    }

    /// What was calibrated for world axis `i`.
    fn axis_calibration(&self, i: usize) -> AxisCalibration {
        let fit = &self.models.axes[i];
        let std = &fit.oe.std_dev;
        let measured = self.stiffness.axes[i].measured;
        let design = &self.designs.axes[i];
        // On a mount the design has no ripple gains (`observer_design`), nor their errors.
        let ripple = self.ripple.axes[i].filter(|_| design.model.tool_mount.is_none());
        AxisCalibration {
            robot: design.model.robot,
            oe_b_std: [std[0], std[1], std[2]],
            oe_f_std: [std[3], std[4], std[5]],
            oe_fit_percent: fit.fit_validation,
            oe_fit_estimation_percent: fit.oe.fit_percent,
            servo_stiffness_n_per_m: measured.map(|k| k.value),
            servo_stiffness_std_n_per_m: measured.map(|k| k.std_err),
            servo_integral_action: self.stiffness.axes[i].source
                == StiffnessSource::NoStaticCompliance,
            sensors: design.model.sensors,
            force_sensor_ripple_std_per_s: ripple.map(|r| r.force_sensor.std_err),
            accelerometer_ripple_std_per_s: ripple.map(|r| r.accelerometer.std_err),
            cross_axis_motion: Some(design.model.cross_axis_motion),
            validation_residual_m: Some(design.model.validation_residual_m),
            tool_mount: self.mounts[i].as_ref().map(|fit| ToolMountCalibration {
                natural_freq_hz: fit.mount.natural_freq_hz,
                damping_ratio: fit.mount.damping_ratio,
                residual_ratio: fit.residual_ratio,
            }),
            noise: design.noise,
            observer: ObserverMatrices::from_design(&design.design),
        }
    }

    /// Calibrated noise at rest of each accelerometer per tool axis, m/s².
    fn accelerometer_noise_mps2(&self) -> Vec<[f64; 3]> {
        self.fusion
            .accel_noise_var
            .iter()
            .map(|v| [v.x.sqrt(), v.y.sqrt(), v.z.sqrt()])
            .collect()
    }

    /// Things a person should know: missing sweeps, poor model fits, given stiffnesses,
    /// disagreeing static holds, noisy accelerometers.
    fn warnings(&self) -> Vec<String> {
        let mut warnings = self.ripple.warnings();
        let axes = Axis::ALL
            .iter()
            .zip(&self.models.axes)
            .zip(&self.stiffness.axes);
        for ((axis, fit), k) in axes {
            if !fit.mirrored_poles.is_empty() {
                warnings.push(format!(
                    "axis {axis}: the identified robot model had a discrete pole on the negative \
                     real axis ({:?}), which no continuous-time system has; mirrored to the \
                     positive axis and the numerator refitted (validation fit {:.3} %)",
                    fit.mirrored_poles, fit.fit_validation
                ));
            }
            if !fit.slowed_poles.is_empty() {
                warnings.push(format!(
                    "axis {axis}: the identified robot model had a real pole slower than its \
                     step record ({:?}; a servo with slow integral action leaves such a mode), \
                     which the record does not determine; moved to the record's time constant \
                     and the numerator refitted (validation fit {:.3} %)",
                    fit.slowed_poles, fit.fit_validation
                ));
            }
            if fit.fit_validation < FIT_WARNING_PERCENT {
                warnings.push(format!(
                    "axis {axis}: OE validation fit {:.3} % is below 99.5 %",
                    fit.fit_validation
                ));
            }
            if k.source == StiffnessSource::Given {
                warnings.push(format!(
                    "axis {axis}: no contact phase; the observer uses the given servo stiffness {:.4e} N/m",
                    k.design_n_per_m
                ));
            }
            if k.source == StiffnessSource::NoStaticCompliance {
                warnings.push(format!(
                    "axis {axis}: the servo's deflection under the contact force decayed over the \
                     hold (integral action): no static stiffness; the observer has no static \
                     contact coupling (K = inf)"
                ));
            }
        }
        if let Some((stepped, moved, fraction)) = self.stiffness.cross_coupling {
            warnings.push(format!(
                "the servo is cross-coupled (the step along {stepped} moved {moved} by {:.1} % of \
                 it), and the stiffnesses come from one press loading every axis: each carries \
                 the others' deflection under their share of the force; give screens across \
                 each axis for the axes' own stiffnesses",
                100.0 * fraction
            ));
        }
        let sensors = &self.designs.axes[0].model.sensors;
        for (name, lag) in [
            ("force sensor's", sensors.force_sensor_lag),
            ("accelerometers'", sensors.accelerometer_lag),
        ] {
            if lag >= 0.99 * MAX_LAG_S {
                warnings.push(format!(
                    "the {name} fitted lag {:.2} ms sits at the search bound: the identified \
                     robot model does not explain the sensors' signals in the steps, and the lag \
                     absorbs the model's error",
                    lag * 1e3
                ));
            }
        }
        let chi2 = self.statics.chi2;
        if chi2 > CHI2_WARNING {
            warnings.push(format!(
                "static holds disagree beyond their noise (reduced χ² {chi2:.1}); mass and \
                 bias uncertainties are widened accordingly"
            ));
        }
        warnings.extend(self.noise_warnings());
        warnings
    }

    /// One warning per accelerometer axis whose noise at rest is at least
    /// [`NOISE_WARNING_RATIO`] times the quietest other accelerometer's.
    fn noise_warnings(&self) -> Vec<String> {
        let noise = self.accelerometer_noise_mps2();
        let n_acc = noise.len();
        let mut warnings = Vec::new();
        if n_acc < 2 {
            return warnings;
        }
        for axis in Axis::ALL {
            let t = axis.index();
            for j in 0..n_acc {
                let best = (0..n_acc)
                    .filter(|&l| l != j)
                    .map(|l| noise[l][t])
                    .fold(f64::INFINITY, f64::min);
                let ratio = noise[j][t] / best;
                if ratio >= NOISE_WARNING_RATIO {
                    warnings.push(format!(
                        "accelerometer {} {} noise {:.1}× the others ({:.4} vs {:.4} m/s² at rest); \
                         fusion weight {:.2}",
                        j + 1,
                        axis,
                        ratio,
                        noise[j][t],
                        best,
                        self.fusion.fusion.weights()[j][t]
                    ));
                }
            }
        }
        warnings
    }

    /// How the calibration was obtained.
    fn provenance(self, segmentation: Segmentation, static_poses: Vec<String>) -> Provenance {
        Provenance {
            timing: crate::log::TimingReport::default(),
            segmentation,
            static_poses,
            stiffness_source: self.stiffness.axes.map(|k| k.source),
            two_pose_mass_kg: self.statics.two_pose_mass_kg,
            accelerometer_noise_mps2: self.accelerometer_noise_mps2(),
            fused_noise_mps2: self.fusion.fused_var.map(f64::sqrt).into(),
            dc_gain: self
                .models
                .axes
                .each_ref()
                .map(|m| (m.dc_gain.value, m.dc_gain.std_err)),
            statics_chi2: self.statics.chi2,
            mass_bias_covariance: std::array::from_fn(|r| {
                std::array::from_fn(|c| self.statics.cov[(r, c)])
            }),
            ripple: self.ripple.axes,
            accelerometer_covariance: self
                .sensitivities
                .covariance
                .iter()
                .map(|c| std::array::from_fn(|r| std::array::from_fn(|k| c[(r, k)])))
                .collect(),
            robot_model_covariance: self.models.axes.each_ref().map(|m| {
                let c = &m.oe.covariance;
                std::array::from_fn(|r| {
                    std::array::from_fn(|k| c.get((r, k)).copied().unwrap_or(f64::NAN))
                })
            }),
        }
    }
}
