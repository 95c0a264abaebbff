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
//! The desired trajectory is the plan `forcefuse plan --program experiment` exports.
//!
//! [`score`] measures estimates of an experiment log with the SPEC §9 metrics: the observer's
//! (recomputed offline from the log by [`crate::observer::estimate_offline`], which reproduces
//! the online estimate exactly) and every baseline's.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::calibration::{Calibration, CalibrationFileError};
use crate::cell::{Command, Plane, Sample};
use crate::control::{ControlError, ImpedanceController, ImpedanceSettings};
use crate::log::{Log, Truth};
use crate::metrics::{self, MetricsConfig, MetricsError, ObserverMetrics};
use crate::observer::{AxisObserver, ESTIMATE_COLUMNS, EstimatorInput, ForceObserver};
use crate::program::{
    Approach, Axis, FreeContact, FreeContactOptions, MotionProgram, Phase, ProgramError,
};
use crate::scenario::Scenario;
use crate::sim::{SimulateError, simulate_program};

/// Errors of an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The calibration was made at another sample period than the cell runs at.
    #[error(
        "the cell runs every {cell_s:.6} s but the calibration was made at {calibration_s:.6} s: \
         calibrate on this cell (at its sample period)"
    )]
    SamplePeriod {
        /// The cell's sample period, s.
        cell_s: f64,
        /// The calibration's, s.
        calibration_s: f64,
    },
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
    /// The metrics cannot be computed.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// The log has no phase column.
    #[error("the log has no phase column")]
    NoPhaseColumn,
    /// The log lacks a phase the scoring needs.
    #[error("the log has no `{0}` phase")]
    MissingPhase(Phase),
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
    /// default cardboard), a 40 mm slide and back, no retreat; the paper's controller
    /// ([`ImpedanceSettings::paper`]: no contact-loop check, so its damping is not raised).
    pub fn paper(approach: Approach) -> Self {
        Self {
            trajectory: FreeContactOptions {
                stop_depth_m: 0.04,
                retreat: false,
                ..FreeContactOptions::approach(approach)
            },
            impedance: ImpedanceSettings::paper(),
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
        let (observer, controller) = closed_loop(calibration, &options.impedance)?;
        Ok(Self::with_loop(
            start,
            h,
            observer,
            controller,
            &options.trajectory,
        )?)
    }

    /// The experiment with a ready observer and controller: only the desired trajectory is left
    /// to build from the cell's reading `start` (sampled at `h`, s).
    fn with_loop(
        start: &Sample,
        h: f64,
        observer: ForceObserver,
        controller: ImpedanceController,
        trajectory: &FreeContactOptions,
    ) -> Result<Self, ProgramError> {
        Ok(Self {
            desired: FreeContact::new(start, h, trajectory)?,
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

/// The observer of `calibration` and the impedance controller designed on its axis models.
fn closed_loop(
    calibration: &Calibration,
    impedance: &ImpedanceSettings,
) -> Result<(ForceObserver, ImpedanceController), ExperimentError> {
    let observer = calibration.observer()?;
    let designs = observer.axes().each_ref().map(AxisObserver::design);
    let controller = ImpedanceController::new(designs, impedance)?;
    Ok((observer, controller))
}

impl MotionProgram for Experiment {
    fn screens(&self) -> &[Plane] {
        self.desired.screens()
    }

    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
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
        let (f_tool, f_world) = self.observer.update(&input)?;
        let r = self.controller.command(&desired.position_ref, &f_world);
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
    let (cell_s, calibration_s) = (scenario.sample_period_s, calibration.sample_period_s);
    let mismatch = (cell_s / calibration_s - 1.0).abs();
    if mismatch.is_nan() || mismatch > crate::observer::SAMPLE_PERIOD_TOLERANCE {
        return Err(ExperimentError::SamplePeriod {
            cell_s,
            calibration_s,
        });
    }
    let (observer, controller) = closed_loop(calibration, &options.impedance)?;
    let (run, program) = simulate_program(scenario, |start, h| {
        Experiment::with_loop(start, h, observer, controller, &options.trajectory)
    })?;
    // Rows dropped from the log (scenario `timing.drop_probability`) are dropped here too.
    let (estimates, desired) = (
        run.logged(program.estimates()),
        run.logged(program.desired_positions()),
    );
    let mut log = run.log;
    for (i, name) in ESTIMATE_COLUMNS.iter().enumerate() {
        log.extra
            .push((name.to_string(), estimates.iter().map(|f| f[i]).collect()));
    }
    for (i, name) in DESIRED_COLUMNS.iter().enumerate() {
        log.extra
            .push((name.to_string(), desired.iter().map(|p| p[i]).collect()));
    }
    Ok(ExperimentRun {
        log,
        truth: run.truth,
        duration_s: run.summary.duration_s,
    })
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
    let phase = log.phase.as_ref().ok_or(ExperimentError::NoPhaseColumn)?;
    let is = |k: usize, p: Phase| log.phase_names[phase[k] as usize] == p.name();
    let start_of = |p: Phase| {
        (0..log.len())
            .find(|&k| is(k, p))
            .map(|k| log.t[k])
            .ok_or(ExperimentError::MissingPhase(p))
    };
    let cruise_start = start_of(Phase::Cruise)?;
    let contact_start = start_of(Phase::InContact)?;
    let cruise = (0..log.len())
        .map(|k| is(k, Phase::Cruise) && log.t[k] > cruise_start + 0.3 && log.t[k] < t_on - 0.25)
        .collect();
    let steady = (0..log.len())
        .map(|k| is(k, Phase::InContact) && log.t[k] > (contact_start + 0.25).max(t_on + 0.5))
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

/// Scores named estimates of an experiment log along `approach` (e.g. the observer and every
/// baseline, from [`crate::observer::estimate_offline`]), in their order.
pub fn score(
    log: &Log,
    truth: &Truth,
    approach: Approach,
    estimates: &[(&'static str, Vec<Vector3<f64>>)],
) -> Result<Vec<EstimatorScore>, ExperimentError> {
    estimates
        .iter()
        .map(|(name, est)| score_estimate(log, truth, approach, name, est))
        .collect()
}
