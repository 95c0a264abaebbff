//! The paper's experiments (SPEC §6): free motion at 300 mm/s toward a screen, the contact
//! transition, and motion in contact, under impedance control with the observer in the loop.
//!
//! An [`Experiment`] is a [`MotionProgram`]: the desired trajectory comes from the
//! position-controlled [`FreeContact`] program (pressing 40 mm past the surface, with no
//! retreat); each sample, the observer estimates the contact force from the reading, the
//! impedance controller turns the desired position and the estimate into the position reference
//! sent to the robot, and the observer is propagated with that reference. The online estimate is
//! kept for the log (`fx_hat fy_hat fz_hat`, tool frame) with the desired position
//! (`pdes_x pdes_y pdes_z`, world).
//!
//! [`score`] measures an experiment log with the SPEC §9 metrics, for the observer (recomputed
//! offline from the log, which reproduces the online estimate exactly) and every baseline.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::calibration::{Calibration, CalibrationFileError};
use crate::cell::{Command, Sample};
use crate::control::{ControlError, ImpedanceController, ImpedanceSettings};
use crate::log::{Log, Truth};
use crate::metrics::{self, MetricsConfig, MetricsError, ObserverMetrics};
use crate::observer::{
    Baseline, BaselineKind, ContactForceEstimator, EstimatorError, EstimatorInput, ForceObserver,
};
use crate::program::{
    Approach, Axis, FreeContact, FreeContactOptions, MotionProgram, Plane, ProgramError,
};
use crate::scenario::Scenario;
use crate::sim::{SimulateError, simulate_program};

/// Errors of an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The calibration is unusable.
    #[error(transparent)]
    Calibration(#[from] CalibrationFileError),
    /// The impedance controller cannot be built.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The motion program failed.
    #[error(transparent)]
    Program(#[from] ProgramError),
    /// The simulation failed.
    #[error(transparent)]
    Simulate(#[from] SimulateError),
    /// An estimator rejected a sample.
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    /// The metrics cannot be computed.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// A baseline cannot be built.
    #[error(transparent)]
    Baseline(#[from] crate::lti::LtiError),
    /// The log is not an experiment log of this calibration.
    #[error("{0}")]
    Log(String),
}

/// The paper's experiments: along world x, y, z and the oblique impact at 30° from tool z.
pub const APPROACHES: [Approach; 4] = [
    Approach::Axis(Axis::X),
    Approach::Axis(Axis::Y),
    Approach::Axis(Axis::Z),
    Approach::OBLIQUE_30,
];

/// What to run.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentOptions {
    /// The desired trajectory (approach, speeds, depth, slide).
    pub trajectory: FreeContactOptions,
    /// Target impedance and LQR weights.
    pub impedance: ImpedanceSettings,
}

impl ExperimentOptions {
    /// The paper's experiment along `approach`: 300 mm/s, ≥ 1 s of free cruise, the desired
    /// position pressing 40 mm past the surface (≈ 30 N with the default impedance on the
    /// default cardboard), a 40 mm slide and back, no retreat.
    pub fn paper(approach: Approach) -> Self {
        Self {
            trajectory: FreeContactOptions {
                stop_depth_m: 0.04,
                retreat: false,
                ..FreeContactOptions::approach(approach)
            },
            impedance: ImpedanceSettings::default(),
        }
    }
}

/// An experiment program: impedance control with the observer in the loop.
#[derive(Clone, Debug)]
pub struct Experiment {
    desired: FreeContact,
    observer: ForceObserver,
    controller: ImpedanceController,
    estimates: Vec<Vector3<f64>>,
    desired_positions: Vec<Vector3<f64>>,
}

impl Experiment {
    /// The experiment for a cell whose current reading is `start` (sampled at `h`, s), with the
    /// observer of `calibration`.
    pub fn new(
        start: &Sample,
        h: f64,
        calibration: &Calibration,
        options: &ExperimentOptions,
    ) -> Result<Self, ExperimentError> {
        let observer = calibration.observer()?;
        let [x, y, z] = observer.axes();
        let controller =
            ImpedanceController::new([x.design(), y.design(), z.design()], &options.impedance)?;
        Ok(Self {
            desired: FreeContact::new(start, h, &options.trajectory)?,
            observer,
            controller,
            estimates: Vec::new(),
            desired_positions: Vec::new(),
        })
    }

    /// The online estimate per row so far (tool frame, N).
    pub fn estimates(&self) -> &[Vector3<f64>] {
        &self.estimates
    }

    /// The desired position per row so far (world, m).
    pub fn desired_positions(&self) -> &[Vector3<f64>] {
        &self.desired_positions
    }
}

impl MotionProgram for Experiment {
    fn phase_names(&self) -> &[&'static str] {
        self.desired.phase_names()
    }

    fn screens(&self) -> &[Plane] {
        self.desired.screens()
    }

    fn next(&mut self, last: &Sample) -> Result<Option<(Command, usize)>, ProgramError> {
        let Some((desired, phase)) = self.desired.next(last)? else {
            return Ok(None);
        };
        let input = EstimatorInput {
            t: last.t,
            position_ref: &desired.position_ref,
            position: &last.position,
            orientation: &last.orientation,
            force: &last.force,
            accelerometers: &last.accelerometers,
        };
        let (f_tool, f_world) = self
            .observer
            .update(&input)
            .map_err(|e| ProgramError::Estimator(e.to_string()))?;
        let states = self.observer.axes().each_ref().map(|a| {
            let s = a.state();
            Vector3::new(s[0], s[1], s[2])
        });
        let r = self
            .controller
            .command(states, &desired.position_ref, &f_world);
        self.observer.propagate(&r);
        self.estimates.push(f_tool);
        self.desired_positions.push(desired.position_ref);
        Ok(Some((
            Command {
                position_ref: r,
                orientation_ref: desired.orientation_ref,
            },
            phase,
        )))
    }
}

/// Names of the online-estimate columns.
pub const ESTIMATE_COLUMNS: [&str; 3] = ["fx_hat", "fy_hat", "fz_hat"];
/// Names of the desired-position columns.
pub const DESIRED_COLUMNS: [&str; 3] = ["pdes_x", "pdes_y", "pdes_z"];

/// An experiment run on the simulator.
#[derive(Clone, Debug)]
pub struct ExperimentRun {
    /// The log, with the online estimate and the desired position as extra columns.
    pub log: Log,
    /// Its ground truth.
    pub truth: Truth,
    /// Robot time, s.
    pub duration_s: f64,
}

/// Runs the experiment on a simulator of `scenario` with the observer of `calibration`.
pub fn run_simulated(
    scenario: &Scenario,
    calibration: &Calibration,
    options: &ExperimentOptions,
) -> Result<ExperimentRun, ExperimentError> {
    let mut setup_error = None;
    let result = simulate_program(scenario, |start, h| {
        Experiment::new(start, h, calibration, options).map_err(|e| {
            let msg = e.to_string();
            setup_error = Some(e);
            ProgramError::Estimator(msg)
        })
    });
    let (run, program) = match (result, setup_error) {
        (_, Some(e)) => return Err(e),
        (r, None) => r?,
    };
    let mut log = run.log;
    for (i, name) in ESTIMATE_COLUMNS.iter().enumerate() {
        log.extra.push((
            name.to_string(),
            program.estimates().iter().map(|f| f[i]).collect(),
        ));
    }
    for (i, name) in DESIRED_COLUMNS.iter().enumerate() {
        log.extra.push((
            name.to_string(),
            program.desired_positions().iter().map(|p| p[i]).collect(),
        ));
    }
    Ok(ExperimentRun {
        log,
        truth: run.truth,
        duration_s: run.summary.duration_s,
    })
}

/// Named estimate series: `(estimator name, estimate per row, tool frame, N)`.
pub type NamedEstimates = Vec<(&'static str, Vec<Vector3<f64>>)>;

/// Every estimator of SPEC §9 run offline over a log: the observer first, then the baselines,
/// each as `(name, estimate per row, tool frame, N)`.
pub fn estimate_offline(
    log: &Log,
    calibration: &Calibration,
) -> Result<NamedEstimates, ExperimentError> {
    if log.accelerometer_count() != calibration.accelerometer.len() {
        return Err(ExperimentError::Log(format!(
            "the log has {} accelerometers, the calibration {}",
            log.accelerometer_count(),
            calibration.accelerometer.len()
        )));
    }
    let h = calibration.sample_period_s;
    let sensors = calibration.sensor_model()?;
    let mut estimators: Vec<Box<dyn ContactForceEstimator>> =
        vec![Box::new(calibration.observer()?)];
    for kind in BaselineKind::ALL {
        estimators.push(Box::new(
            Baseline::new(kind, sensors.clone(), h)?,
        ));
    }
    let mut out: NamedEstimates = Vec::with_capacity(estimators.len());
    for est in &mut estimators {
        out.push((est.name(), run_estimator(log, est.as_mut())?));
    }
    Ok(out)
}

/// Runs one estimator over every row of a log (from its current state): the estimate per row,
/// tool frame, N.
pub fn run_estimator(
    log: &Log,
    estimator: &mut dyn ContactForceEstimator,
) -> Result<Vec<Vector3<f64>>, ExperimentError> {
    let mut out = Vec::with_capacity(log.len());
    let mut volts = vec![Vector3::zeros(); log.accelerometer_count()];
    for k in 0..log.len() {
        out.push(estimator.estimate(&log_row(log, k, &mut volts))?);
    }
    Ok(out)
}

/// Row `k` of a log as an estimator sees it; `volts` (one entry per accelerometer) is filled with
/// the row's accelerometer outputs.
pub fn log_row<'a>(log: &'a Log, k: usize, volts: &'a mut [Vector3<f64>]) -> EstimatorInput<'a> {
    for (v, acc) in volts.iter_mut().zip(&log.accelerometers) {
        *v = acc[k];
    }
    EstimatorInput {
        t: log.t[k],
        position_ref: &log.position_ref[k],
        position: &log.position[k],
        orientation: &log.orientation[k],
        force: &log.force[k],
        accelerometers: volts,
    }
}

/// The tool-frame axis whose force an experiment along `approach` mostly loads.
/// In pose B the tool axes are the world axes up to sign; the oblique approach loads tool z most.
pub fn axis_of_interest(approach: Approach) -> Axis {
    match approach {
        Approach::Axis(axis) => axis,
        Approach::Oblique { .. } => Axis::Z,
    }
}

/// Bias checks of SPEC §9 / issue: mean error over constant-velocity free motion and over steady
/// contact (N, tool frame, axis of interest).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BiasStats {
    /// Mean error while cruising at constant velocity before contact, N.
    pub cruise_mean_n: f64,
    /// Mean error while holding still in contact, N.
    pub steady_contact_mean_n: f64,
}

/// The score of one estimator on one experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimatorScore {
    /// Estimator name (`observer`, `raw`, `naive`, `naive_fused`, `lowpass`).
    pub name: String,
    /// SPEC §9 metrics.
    pub metrics: ObserverMetrics,
    /// Bias over constant-velocity free motion and steady contact.
    pub bias: BiasStats,
}

/// Rows of constant-velocity free motion (phase `cruise`, after the robot has settled to the
/// cruise speed, before the transition window) and of steady contact (phase `contact`, after
/// the transition window and 0.25 s of settling).
fn bias_masks(log: &Log, t_on: f64) -> Result<(Vec<bool>, Vec<bool>), ExperimentError> {
    let phase = log
        .phase
        .as_ref()
        .ok_or_else(|| ExperimentError::Log("the log has no phase column".into()))?;
    let name_of = |k: usize| log.phase_names[phase[k] as usize].as_str();
    let start_of = |name: &str| {
        (0..log.len())
            .find(|&k| name_of(k) == name)
            .map(|k| log.t[k])
    };
    let cruise_start = start_of("cruise")
        .ok_or_else(|| ExperimentError::Log("the log has no `cruise` phase".into()))?;
    let contact_start = start_of("contact")
        .ok_or_else(|| ExperimentError::Log("the log has no `contact` phase".into()))?;
    let cruise = (0..log.len())
        .map(|k| name_of(k) == "cruise" && log.t[k] > cruise_start + 0.3 && log.t[k] < t_on - 0.25)
        .collect();
    let steady = (0..log.len())
        .map(|k| name_of(k) == "contact" && log.t[k] > (contact_start + 0.25).max(t_on + 0.5))
        .collect();
    Ok((cruise, steady))
}

/// Scores one estimate (tool frame, N, one per row) of an experiment log along `approach`.
pub fn score_estimate(
    log: &Log,
    truth: &Truth,
    approach: Approach,
    name: &str,
    estimate: &[Vector3<f64>],
) -> Result<EstimatorScore, ExperimentError> {
    let axis = axis_of_interest(approach);
    let m = metrics::evaluate(
        &log.t,
        estimate,
        &truth.contact_force,
        axis,
        &MetricsConfig::default(),
    )?;
    let (cruise, steady) = bias_masks(log, m.t_on_s)?;
    let mean = |mask: &[bool]| -> Result<f64, ExperimentError> {
        let s = metrics::masked_error_stats(&log.t, estimate, &truth.contact_force, mask)?;
        Ok(s.mean_n.get(axis))
    };
    Ok(EstimatorScore {
        name: name.to_string(),
        bias: BiasStats {
            cruise_mean_n: mean(&cruise)?,
            steady_contact_mean_n: mean(&steady)?,
        },
        metrics: m,
    })
}

/// Scores the observer and every baseline on an experiment log along `approach`.
pub fn score(
    log: &Log,
    truth: &Truth,
    calibration: &Calibration,
    approach: Approach,
) -> Result<Vec<EstimatorScore>, ExperimentError> {
    let estimates = estimate_offline(log, calibration)?;
    let mut out = Vec::with_capacity(estimates.len());
    for (name, est) in estimates {
        out.push(score_estimate(log, truth, approach, name, &est)?);
    }
    Ok(out)
}
