//! One of the demo's experiments: run on the simulator with the calibrated observer in the loop,
//! every estimator run offline over its log, and the SPEC §9 scores of those estimates.

use super::DemoError;
use crate::calibration::Calibration;
use crate::experiment::{EstimatorScore, ExperimentOptions, ExperimentRun, run_simulated, score};
use crate::observer::{NamedEstimates, estimate_offline};
use crate::program::Approach;
use crate::scenario::Scenario;

/// One experiment's run and scores.
#[derive(Clone, Debug)]
pub struct ExperimentResult {
    /// Its approach.
    pub approach: Approach,
    /// Noise seed of its simulation.
    pub seed: u64,
    /// Log (with `*_hat`, `pdes_*`) and truth.
    pub run: ExperimentRun,
    /// Offline estimates of every estimator (observer first).
    pub estimates: NamedEstimates,
    /// SPEC §9 scores, observer first.
    pub scores: Vec<EstimatorScore>,
}

/// Noise seed of experiment `index` (0-based): the scenario's seed plus `index + 1`, so the
/// calibration and each experiment draw independent noise.
pub fn experiment_seed(scenario_seed: u64, index: usize) -> u64 {
    scenario_seed.wrapping_add(index as u64 + 1)
}

/// Experiment `index` along `approach` on the simulator of `scenario` (its own noise seed),
/// with the observer of `calibration` in the loop, estimated offline and scored.
pub(super) fn run(
    scenario: &Scenario,
    calibration: &Calibration,
    approach: Approach,
    index: usize,
) -> Result<ExperimentResult, DemoError> {
    let wrap = |source| DemoError::Experiment {
        approach: approach.name(),
        source,
    };
    let mut scenario = scenario.clone();
    scenario.seed = experiment_seed(scenario.seed, index);
    let mut options = ExperimentOptions::paper(approach);
    options.trajectory.tool_tip = nalgebra::Vector3::from(scenario.tool.tip_offset_m);
    let run = run_simulated(&scenario, calibration, &options).map_err(wrap)?;
    let observer = calibration.observer().map_err(|e| wrap(e.into()))?;
    let estimates = estimate_offline(&run.log, observer).map_err(|source| DemoError::Offline {
        approach: approach.name(),
        source,
    })?;
    let scores = score(&run.log, &run.truth, approach, &estimates).map_err(wrap)?;
    Ok(ExperimentResult {
        approach,
        seed: scenario.seed,
        run,
        estimates,
        scores,
    })
}
