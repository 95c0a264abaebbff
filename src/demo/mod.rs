//! The demo a newcomer runs first: simulate the self-calibration program on the simulated cell,
//! calibrate from that log alone, run the paper's four experiments (x, y, z, oblique) with the
//! calibrated observer in the loop, score the observer and every baseline (SPEC §9), and write
//! logs, the calibration file and report, `metrics.json`, the figures and `report.md`.
//!
//! [`run`] computes everything in memory ([`DemoResults`]); [`write_outputs`] writes it into a
//! directory chosen by [`prepare_output_dir`], which never overwrites an earlier run: an existing,
//! non-empty directory gets a fresh `run-N` subfolder instead. The calibration sees only the
//! calibration [`Log`]; the scenario's truth is read only afterwards, to score the calibration
//! ([`CalibrationErrors`]) — the demo owns the simulator, the estimation code does not.
//!
//! - [`calibration`]: the calibration step and its errors against the scenario;
//! - [`experiments`]: one experiment run on the simulator, estimated offline and scored;
//! - [`metrics`]: the content of `metrics.json`;
//! - [`output`]: the output directory and the files written (figures and `report.md` are
//!   rendered by [`crate::report`]).

pub mod calibration;
pub mod experiments;
pub mod metrics;
pub mod output;

pub use calibration::{CalibrationErrors, CalibrationOutcome, calibrate_log};
pub use experiments::{ExperimentResult, experiment_seed};
pub use metrics::{
    BesideMetrics, CalibrationMetrics, ComputeTimes, DemoMetrics, EstimatorSummary,
    ExperimentMetrics, Timing,
};
pub use output::{
    OutputDir, beside_summary_text, files, prepare_output_dir, summary_text, write_outputs,
    write_outputs_beside,
};

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use crate::experiment::ExperimentError;
use crate::log::{Log, LogError, Truth};
use crate::observer::OfflineError;
use crate::program::{self, CalibrationOptions};
use crate::report::ReportError;
use crate::report::paper_figures::PaperFigureError;
use crate::scenario::Scenario;
use crate::sim::{SimulateError, simulate};

pub use crate::experiment::APPROACHES;

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The calibration program could not be simulated.
    #[error("simulating the calibration program: {0}")]
    Simulate(#[from] SimulateError),
    /// The calibration procedure failed on the simulated log.
    #[error("calibrating from the simulated log: {0}")]
    Calibrate(#[from] crate::calibration::CalibrationError),
    /// An experiment failed.
    #[error("experiment {approach}: {source}")]
    Experiment {
        /// Approach name.
        approach: &'static str,
        /// Cause.
        source: ExperimentError,
    },
    /// The offline estimation of an experiment log failed.
    #[error("experiment {approach}, offline estimation: {source}")]
    Offline {
        /// Approach name.
        approach: &'static str,
        /// Cause.
        source: OfflineError,
    },
    /// A figure could not be built.
    #[error("figure {name}: {source}")]
    Figure {
        /// File name.
        name: &'static str,
        /// Cause.
        source: PaperFigureError,
    },
    /// A table could not be rendered.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A log could not be written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The calibration file could not be written.
    #[error(transparent)]
    CalibrationFile(#[from] crate::calibration::CalibrationFileError),
    /// The output directory asked for is a file.
    #[error("{path}: exists and is not a directory")]
    NotADirectory {
        /// The path asked for.
        path: String,
    },
    /// Every `run-N` subfolder name is taken.
    #[error("{path}: holds run-2 … run-9999 already")]
    NoFreeRunFolder {
        /// The directory asked for.
        path: String,
    },
    /// A directory could not be created or read.
    #[error("{path}: {source}")]
    Dir {
        /// Directory.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// `metrics.json` could not be serialised.
    #[error("cannot write {path}: {source}")]
    Json {
        /// File.
        path: String,
        /// Cause.
        source: serde_json::Error,
    },
    /// A worker thread panicked (a bug).
    #[error("the {0} worker thread panicked")]
    Worker(&'static str),
}

/// One progress report: `done` of `total` units finished, the last being `message`.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// Units finished so far.
    pub done: usize,
    /// Units in the whole run (computation and writing).
    pub total: usize,
    /// What just finished.
    pub message: String,
}

/// Units of work the demo reports: simulate, calibrate, 4 experiments, 5 figures, logs, report.
pub const PROGRESS_UNITS: usize = 2 + APPROACHES.len() + 5 + 2;

/// Receives progress reports; called from worker threads too.
pub type ProgressSink<'a> = dyn Fn(&Progress) + Sync + 'a;

struct Tracker<'a> {
    done: AtomicUsize,
    sink: &'a ProgressSink<'a>,
}

impl Tracker<'_> {
    fn tick(&self, message: impl Into<String>) {
        let done = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        (self.sink)(&Progress {
            done,
            total: PROGRESS_UNITS,
            message: message.into(),
        });
    }
}

/// What the demo was asked to run beside its cell (`--beside`, `--alone`); without either, the
/// built-in cell is reported beside the built-in paper cell with the compliant mount
/// ([`Scenario::paper_cell`]) and a `--scenario` file alone.
#[derive(Clone, Debug, PartialEq)]
pub enum BesideFlag {
    /// `--beside S.toml`: this scenario file beside the main cell.
    Scenario(PathBuf),
    /// `--alone`: the main cell only.
    Alone,
}

/// How the demo was asked to run, for the reproduce command.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoRequest {
    /// Scenario file, or `None` for the built-in default cell.
    pub scenario_path: Option<PathBuf>,
    /// The scenario (loaded from `scenario_path` or the default); its `seed` is the one used.
    pub scenario: Scenario,
    /// The output directory asked for (before [`prepare_output_dir`] picks a subfolder).
    pub out_dir: PathBuf,
    /// `--beside` or `--alone` as given (`None`: neither).
    pub beside: Option<BesideFlag>,
    /// What `metrics.json` calls the scenario when it is not `scenario_path` (the cell run beside
    /// the main one: its file, or the built-in paper cell).
    pub scenario_label: Option<String>,
}

impl DemoRequest {
    /// The request for the cell run beside this one: the same command and output directory, the
    /// other scenario as given (`forcefuse demo` gives it this run's seed, so that the command
    /// reproduces both), named by `label`.
    pub fn beside_cell(&self, scenario: Scenario, label: String) -> Self {
        Self {
            scenario,
            scenario_label: Some(label),
            ..self.clone()
        }
    }

    /// What `metrics.json` calls the scenario.
    pub fn scenario_name(&self) -> String {
        match (&self.scenario_label, &self.scenario_path) {
            (Some(label), _) => label.clone(),
            (None, Some(p)) => p.display().to_string(),
            (None, None) => "built-in default".to_string(),
        }
    }

    /// The command that reproduces this run (into the same requested directory).
    pub fn command(&self) -> String {
        let mut cmd = String::from("forcefuse demo");
        if let Some(p) = &self.scenario_path {
            cmd.push_str(&format!(
                " --scenario {}",
                shell_word(&p.display().to_string())
            ));
        }
        match &self.beside {
            Some(BesideFlag::Scenario(p)) => cmd.push_str(&format!(
                " --beside {}",
                shell_word(&p.display().to_string())
            )),
            Some(BesideFlag::Alone) => cmd.push_str(" --alone"),
            None => {}
        }
        cmd.push_str(&format!(" --seed {}", self.scenario.seed));
        cmd.push_str(&format!(
            " --out {}",
            shell_word(&self.out_dir.display().to_string())
        ));
        cmd
    }
}

fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./:=+@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// Everything the demo computed.
#[derive(Clone, Debug)]
pub struct DemoResults {
    /// How it was asked to run.
    pub request: DemoRequest,
    /// The calibration program's log and truth.
    pub calibration_log: Log,
    /// Its ground truth.
    pub calibration_truth: Truth,
    /// Robot time of the calibration program, s.
    pub calibration_robot_time_s: f64,
    /// The calibration and its report.
    pub calibration: CalibrationOutcome,
    /// Its errors against the scenario.
    pub calibration_errors: CalibrationErrors,
    /// The experiments, in [`APPROACHES`] order.
    pub experiments: Vec<ExperimentResult>,
    /// Computation times so far.
    pub times: ComputeTimes,
    started: Instant,
}

/// Runs the calibration program, the calibration and the four experiments.
pub fn run(request: DemoRequest, progress: &ProgressSink<'_>) -> Result<DemoResults, DemoError> {
    let started = Instant::now();
    let tracker = Tracker {
        done: AtomicUsize::new(0),
        sink: progress,
    };
    let scenario = &request.scenario;
    let options = CalibrationOptions {
        tool_tip: nalgebra::Vector3::from(scenario.tool.tip_offset_m),
        ..CalibrationOptions::default()
    };
    let t = Instant::now();
    let cal_run = simulate(scenario, |start, h| {
        program::CalibrationProgram::new(start, h, &options)
    })?;
    let simulate_calibration_s = t.elapsed().as_secs_f64();
    tracker.tick(format!(
        "simulated the calibration program ({:.1} s of robot time)",
        cal_run.summary.duration_s
    ));

    let t = Instant::now();
    let outcome = calibrate_log(&cal_run.log)?;
    let calibrate_s = t.elapsed().as_secs_f64();
    tracker.tick("calibrated from the simulated log");

    let t = Instant::now();
    let calibration = &outcome.calibration;
    let experiments = std::thread::scope(|s| {
        let handles: Vec<_> = APPROACHES
            .iter()
            .enumerate()
            .map(|(k, &approach)| {
                let tracker = &tracker;
                s.spawn(move || {
                    let result = experiments::run(scenario, calibration, approach, k);
                    if result.is_ok() {
                        tracker.tick(format!("experiment {} done", approach.name()));
                    }
                    result
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().map_err(|_| DemoError::Worker("experiment"))?)
            .collect::<Result<Vec<_>, DemoError>>()
    })?;
    let experiments_s = t.elapsed().as_secs_f64();

    Ok(DemoResults {
        calibration_errors: CalibrationErrors::of(calibration, scenario),
        calibration_log: cal_run.log,
        calibration_truth: cal_run.truth,
        calibration_robot_time_s: cal_run.summary.duration_s,
        calibration: outcome,
        experiments,
        times: ComputeTimes {
            simulate_calibration_s,
            calibrate_s,
            experiments_s,
            ..ComputeTimes::default()
        },
        request,
        started,
    })
}
