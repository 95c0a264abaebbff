//! Step: observer design (SPEC §5 step 6). Per world axis the noise levels the observer is
//! designed for, the axis model (identified dynamics, mass, stiffness, lags, ripple) and the
//! discrete observer ([`design_axis`]).

use super::CalibrationError;
use super::estimate::MODEL_DISTURBANCE_FACTOR;
use super::fusion::{ACCEL_NOISE_FLOOR_MPS2, Fusion};
use super::lags::Lags;
use super::noise::RestNoise;
use super::ripple::Ripple;
use super::robot_models::RobotModels;
use super::sensitivities::StepPoses;
use super::statics::Statics;
use super::stiffness::Stiffness;
use super::tool_mount::MountFit;
use crate::frames::Axis;
use crate::observer::design::AxisObserverDesign;
use crate::observer::{
    AxisModel, AxisNoise, ObserverTuning, RobotModel, SensorChannels, design_axis,
};

/// Noise floors that keep `R` positive definite for noise-free channels.
const POSITION_NOISE_FLOOR_M: f64 = 1e-9;
const FORCE_NOISE_FLOOR_N: f64 = 1e-6;

/// The noise levels of one world axis and the observer designed for them.
#[derive(Clone, Debug)]
pub(super) struct AxisDesign {
    /// The model the design started from.
    pub model: AxisModel,
    /// Noise levels.
    pub noise: AxisNoise,
    /// The discrete observer.
    pub design: AxisObserverDesign,
}

/// The observers of the three world axes.
#[derive(Clone, Debug)]
pub(super) struct ObserverDesigns {
    /// World x, y, z.
    pub axes: [AxisDesign; 3],
}

/// The results of the earlier steps the design uses.
pub(super) struct DesignInputs<'a> {
    /// Sample period, s.
    pub h: f64,
    pub noise: &'a RestNoise,
    pub statics: &'a Statics,
    pub poses: &'a StepPoses,
    pub fusion: &'a Fusion,
    pub models: &'a RobotModels,
    pub lags: &'a Lags,
    /// Per world axis, the compliant tool mount calibration found.
    pub mounts: &'a [Option<MountFit>; 3],
    pub ripple: &'a Ripple,
    pub stiffness: &'a Stiffness,
}

/// Designs the observer of every axis with `tuning`.
pub(super) fn observer_design(
    inputs: &DesignInputs,
    tuning: &ObserverTuning,
) -> Result<ObserverDesigns, CalibrationError> {
    Ok(ObserverDesigns {
        axes: [
            design(inputs, 0, tuning)?,
            design(inputs, 1, tuning)?,
            design(inputs, 2, tuning)?,
        ],
    })
}

fn design(
    inputs: &DesignInputs,
    i: usize,
    tuning: &ObserverTuning,
) -> Result<AxisDesign, CalibrationError> {
    let fit = &inputs.models.axes[i];
    // Tool axis that carries world axis i in this record's pose.
    let t = inputs.poses.tool_axis(i);
    let noise = AxisNoise {
        position_std_m: inputs.noise.position_var[i]
            .sqrt()
            .max(POSITION_NOISE_FLOOR_M),
        acceleration_std_mps2: inputs.fusion.fused_var[t]
            .sqrt()
            .max(ACCEL_NOISE_FLOOR_MPS2),
        force_std_n: inputs.noise.force_var[t].sqrt().max(FORCE_NOISE_FLOOR_N),
        model_disturbance_std_m: (MODEL_DISTURBANCE_FACTOR * fit.residual_rms)
            .max(POSITION_NOISE_FLOOR_M),
    };
    let (oe_b, oe_f) = fit.polynomials();
    let tool_mount = inputs.mounts[i].as_ref().map(|fit| fit.mount);
    // On a mount the chains see the tool body behind it, not a lag: no ripple gains either.
    let (force_sensor_ripple, accelerometer_ripple) = match tool_mount {
        None => inputs.ripple.gains(i),
        Some(_) => (0.0, 0.0),
    };
    let model = AxisModel {
        sample_period: inputs.h,
        robot: RobotModel { oe_b, oe_f },
        servo_stiffness: inputs.stiffness.axes[i].design_n_per_m,
        tool_mass: inputs.statics.mass.value,
        sensors: SensorChannels {
            force_sensor_lag: inputs.lags.force_sensor_s,
            accelerometer_lag: inputs.lags.accelerometer_s,
            force_sensor_ripple,
            accelerometer_ripple,
        },
        cross_axis_motion: inputs.models.cross_motion.of_axis(Axis::ALL[i]),
        validation_residual_m: fit.residual_rms,
        tool_mount,
    };
    let design =
        design_axis(&model, &noise, tuning).map_err(|source| CalibrationError::Design {
            axis: Axis::ALL[i],
            source,
        })?;
    Ok(AxisDesign {
        model,
        noise,
        design,
    })
}
