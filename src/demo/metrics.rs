//! The content of `metrics.json`: the calibration, every experiment's scores (the full SPEC §9
//! metrics and a flattened summary on the axis of interest) and the robot and computation times.

use serde::{Deserialize, Serialize};

use super::calibration::CalibrationErrors;
use super::{DemoResults, files};
use crate::experiment::{EstimatorScore, axis_of_interest};
use crate::metrics::{Axis, Phase};

/// Wall-clock times of the demo's steps, s.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ComputeTimes {
    /// Simulating the calibration program.
    pub simulate_calibration_s: f64,
    /// The calibration procedure.
    pub calibrate_s: f64,
    /// The four experiments and their scores (in parallel).
    pub experiments_s: f64,
    /// Rendering the figures.
    pub figures_s: f64,
    /// Writing logs, calibration, metrics and report.
    pub write_s: f64,
    /// Everything, from start to the last file written before `metrics.json`.
    pub total_s: f64,
}

/// One estimator's SPEC §9 numbers on the axis of interest, flattened for readers of the JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimatorSummary {
    /// Estimator name.
    pub name: String,
    /// RMS error in free motion, N.
    pub free_rms_n: Option<f64>,
    /// RMS error in the transition window, N.
    pub transition_rms_n: Option<f64>,
    /// RMS error in contact, N.
    pub contact_rms_n: Option<f64>,
    /// RMS error above 25 Hz in contact, N.
    pub hf_noise_n: Option<f64>,
    /// Onset delay, s.
    pub onset_delay_s: Option<f64>,
    /// Mean error while cruising, N.
    pub cruise_bias_n: f64,
    /// Mean error in steady contact, N.
    pub steady_contact_bias_n: f64,
}

impl EstimatorSummary {
    fn of(s: &EstimatorScore) -> Self {
        let m = &s.metrics;
        Self {
            name: s.name.clone(),
            free_rms_n: m.rms_n(Phase::Free),
            transition_rms_n: m.rms_n(Phase::Transition),
            contact_rms_n: m.rms_n(Phase::Contact),
            hf_noise_n: m.hf_noise_axis_n(),
            onset_delay_s: m.onset_delay_s,
            cruise_bias_n: s.bias.cruise_mean_n,
            steady_contact_bias_n: s.bias.steady_contact_mean_n,
        }
    }
}

/// One experiment in `metrics.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentMetrics {
    /// Approach name.
    pub approach: String,
    /// Tool axis of interest.
    pub axis: Axis,
    /// The log (relative to the output directory).
    pub log: String,
    /// Noise seed of its simulation.
    pub seed: u64,
    /// Robot time, s.
    pub robot_time_s: f64,
    /// Contact onset of the true force, s.
    pub t_on_s: f64,
    /// Per estimator (observer first), the numbers on the axis of interest.
    pub summary: Vec<EstimatorSummary>,
    /// Per estimator, the full SPEC §9 metrics (every axis, every phase).
    pub scores: Vec<EstimatorScore>,
}

/// The calibration in `metrics.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationMetrics {
    /// The calibration file.
    pub file: String,
    /// Its report.
    pub report: String,
    /// The calibration log.
    pub log: String,
    /// Robot time of the calibration program, s (the paper: about 40 s).
    pub robot_time_s: f64,
    /// Computation time of the calibration procedure, s.
    pub computation_s: f64,
    /// Estimated tool mass ± standard uncertainty, kg.
    pub mass_kg: f64,
    /// Its standard uncertainty, kg.
    pub mass_std_kg: f64,
    /// Errors against the scenario's truth.
    pub errors: CalibrationErrors,
    /// The calibration's warnings (as in the calibration file).
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// Robot and computation times in `metrics.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Robot time of the calibration program, s.
    pub calibration_robot_time_s: f64,
    /// Robot time of the four experiments together, s.
    pub experiments_robot_time_s: f64,
    /// Wall-clock computation times, s.
    pub computation: ComputeTimes,
}

/// The content of `metrics.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemoMetrics {
    /// Crate version that wrote it.
    pub forcefuse_version: String,
    /// The command that reproduces it.
    pub command: String,
    /// Scenario file, or `"built-in default"`.
    pub scenario: String,
    /// Noise seed of the calibration program.
    pub seed: u64,
    /// The calibration.
    pub calibration: CalibrationMetrics,
    /// The experiments, in the order x, y, z, oblique.
    pub experiments: Vec<ExperimentMetrics>,
    /// Robot and computation time.
    pub timing: Timing,
    /// The cell run beside this one (its own directory with the same files), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beside: Option<BesideMetrics>,
}

/// The cell run beside the main one, in the main `metrics.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BesideMetrics {
    /// Its directory, relative to the main output directory.
    pub dir: String,
    /// Its scenario.
    pub scenario: String,
    /// Its `metrics.json` (relative to the main output directory).
    pub metrics: String,
    /// Its `report.md` (relative to the main output directory).
    pub report: String,
}

impl DemoResults {
    /// The `metrics.json` content.
    pub fn metrics(&self) -> DemoMetrics {
        DemoMetrics {
            forcefuse_version: env!("CARGO_PKG_VERSION").to_string(),
            command: self.request.command(),
            scenario: self.request.scenario_name(),
            seed: self.request.scenario.seed,
            calibration: CalibrationMetrics {
                file: files::CALIBRATION.into(),
                report: files::CALIBRATION_REPORT.into(),
                log: files::CALIBRATION_LOG.into(),
                robot_time_s: self.calibration_robot_time_s,
                computation_s: self.times.calibrate_s,
                mass_kg: self.calibration.calibration.mass_kg,
                mass_std_kg: self.calibration.calibration.mass_std_kg,
                errors: self.calibration_errors.clone(),
                warnings: self.calibration.calibration.warnings.clone(),
            },
            experiments: self
                .experiments
                .iter()
                .map(|e| ExperimentMetrics {
                    approach: e.approach.name().to_string(),
                    axis: axis_of_interest(e.approach),
                    log: files::experiment_log(e.approach.name()),
                    seed: e.seed,
                    robot_time_s: e.run.duration_s,
                    t_on_s: e.scores.first().map_or(f64::NAN, |s| s.metrics.t_on_s),
                    summary: e.scores.iter().map(EstimatorSummary::of).collect(),
                    scores: e.scores.clone(),
                })
                .collect(),
            timing: Timing {
                calibration_robot_time_s: self.calibration_robot_time_s,
                experiments_robot_time_s: self.experiments.iter().map(|e| e.run.duration_s).sum(),
                computation: self.times.clone(),
            },
            beside: None,
        }
    }
}
