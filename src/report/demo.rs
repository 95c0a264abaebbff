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

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::paper_figures::{self, ExperimentView, PaperFigureError};
use super::{ReportError, format_value, markdown_table};
use crate::calibration::Calibration;
use crate::experiment::{
    EstimatorScore, ExperimentError, ExperimentOptions, axis_of_interest, run_simulated, score,
};
use crate::observer::{NamedEstimates, OfflineError, estimate_offline};
use crate::log::{Log, LogError, Truth, write_log};
use crate::metrics::{Axis, Phase};
use crate::program::{self, Approach, CalibrationOptions};
use crate::scenario::Scenario;
use crate::sim::{SimulateError, simulate};

pub use crate::experiment::APPROACHES;

/// Figure size, px.
const FIGURE_SIZE: (u32, u32) = (1400, 1000);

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
    /// The output directory is unusable.
    #[error("{path}: {message}")]
    OutputDir {
        /// Directory.
        path: String,
        /// Cause.
        message: String,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A worker thread panicked (a bug).
    #[error("the {0} worker thread panicked")]
    Worker(&'static str),
}

/// What the calibration step hands back: the calibration and its Markdown report.
#[derive(Clone, Debug)]
pub struct CalibrationOutcome {
    /// The calibration file's content.
    pub calibration: Calibration,
    /// The human-readable calibration report (Markdown).
    pub report_markdown: String,
}

/// The calibration procedure (SPEC §5) on a calibration log, never its truth: the calibration and
/// its report.
pub fn calibrate_log(log: &Log) -> Result<CalibrationOutcome, DemoError> {
    let (calibration, provenance) =
        crate::calibration::calibrate(log, &crate::calibration::CalibrationSettings::default())?;
    let report_markdown = crate::calibration::render_report(&calibration, &provenance);
    Ok(CalibrationOutcome {
        calibration,
        report_markdown,
    })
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

/// How the demo was asked to run, for the reproduce command.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoRequest {
    /// Scenario file, or `None` for the built-in default cell.
    pub scenario_path: Option<PathBuf>,
    /// The scenario (loaded from `scenario_path` or the default); its `seed` is the one used.
    pub scenario: Scenario,
    /// The output directory asked for (before [`prepare_output_dir`] picks a subfolder).
    pub out_dir: PathBuf,
}

impl DemoRequest {
    /// The command that reproduces this run (into the same requested directory).
    pub fn command(&self) -> String {
        let mut cmd = String::from("forcefuse demo");
        if let Some(p) = &self.scenario_path {
            cmd.push_str(&format!(
                " --scenario {}",
                shell_word(&p.display().to_string())
            ));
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

/// Errors of the calibration against the scenario's truth (the demo owns the simulator).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationErrors {
    /// `(m̂ − m)/m`.
    pub mass_relative: f64,
    /// Worst `|K̂ − K|/K` over accelerometers and axes.
    pub sensitivity_relative_worst: f64,
    /// Worst `|V̂₀ − V₀|/K` over accelerometers and axes, m/s².
    pub offset_worst_mps2: f64,
    /// Worst `|b̂ − b|` over the tool axes, N.
    pub force_bias_worst_n: f64,
    /// OE validation fit per world axis (calibration's own figure, on the step back), %.
    pub oe_validation_fit_percent: [f64; 3],
    /// Worst of the three, %.
    pub oe_validation_fit_worst_percent: f64,
    /// `(K̂ − M ωn²)/(M ωn²)` per world axis; `None` without a contact phase.
    pub stiffness_relative: Option<[f64; 3]>,
    /// Worst `|·|` of `stiffness_relative`.
    pub stiffness_relative_worst: Option<f64>,
}

impl CalibrationErrors {
    /// The worst servo-stiffness error as text (`—` without a contact phase).
    fn stiffness_text(&self) -> String {
        self.stiffness_relative_worst
            .map_or("— (no contact phase)".to_string(), |v| {
                format!("{:.2} %", v * 100.0)
            })
    }

    /// Compares `calibration` with the truth of `scenario`.
    pub fn of(calibration: &Calibration, scenario: &Scenario) -> Self {
        let mass_relative = (calibration.mass_kg - scenario.tool.mass_kg) / scenario.tool.mass_kg;
        let mut sensitivity_relative_worst: f64 = 0.0;
        let mut offset_worst_mps2: f64 = 0.0;
        for (est, truth) in calibration
            .accelerometer
            .iter()
            .zip(&scenario.accelerometer)
        {
            for i in 0..3 {
                let k = truth.sensitivity_v_per_mps2[i];
                sensitivity_relative_worst =
                    sensitivity_relative_worst.max(((est.sensitivity_v_per_mps2[i] - k) / k).abs());
                offset_worst_mps2 =
                    offset_worst_mps2.max(((est.offset_v[i] - truth.offset_v[i]) / k).abs());
            }
        }
        let force_bias_worst_n = (0..3)
            .map(|i| (calibration.force_bias_n[i] - scenario.force_sensor.bias_n[i]).abs())
            .fold(0.0, f64::max);
        let axes = calibration.axis.as_array();
        let oe_validation_fit_percent = axes.map(|a| a.oe_fit_percent);
        let stiffness_relative = axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let wn = std::f64::consts::TAU * scenario.robot.natural_freq_hz[i];
                let k = scenario.robot.effective_mass_kg[i] * wn * wn;
                a.servo_stiffness_n_per_m.map(|est| (est - k) / k)
            })
            .collect::<Option<Vec<f64>>>()
            .map(|v| [v[0], v[1], v[2]]);
        Self {
            mass_relative,
            sensitivity_relative_worst,
            offset_worst_mps2,
            force_bias_worst_n,
            oe_validation_fit_percent,
            oe_validation_fit_worst_percent: oe_validation_fit_percent
                .into_iter()
                .fold(f64::INFINITY, f64::min),
            stiffness_relative_worst: stiffness_relative
                .map(|v| v.into_iter().map(f64::abs).fold(0.0, f64::max)),
            stiffness_relative,
        }
    }
}

/// One experiment's run and scores.
#[derive(Clone, Debug)]
pub struct ExperimentResult {
    /// Its approach.
    pub approach: Approach,
    /// Noise seed of its simulation.
    pub seed: u64,
    /// Log (with `*_hat`, `pdes_*`) and truth.
    pub run: crate::experiment::ExperimentRun,
    /// Offline estimates of every estimator (observer first).
    pub estimates: NamedEstimates,
    /// SPEC §9 scores, observer first.
    pub scores: Vec<EstimatorScore>,
}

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

/// Noise seed of experiment `index` (0-based): the scenario's seed plus `index + 1`, so the
/// calibration and each experiment draw independent noise.
pub fn experiment_seed(scenario_seed: u64, index: usize) -> u64 {
    scenario_seed.wrapping_add(index as u64 + 1)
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
        program::Calibration::new(start, h, &options)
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
                    let result = run_experiment(scenario, calibration, approach, k);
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

fn run_experiment(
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

/// Where [`write_outputs`] writes, and whether that is a fresh subfolder of the one asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutputDir {
    /// The directory the files go into (created, empty).
    pub path: PathBuf,
    /// `true` when the requested directory already held files and a `run-N` subfolder was made.
    pub fresh_subfolder: bool,
}

/// Picks the output directory: `requested` itself when it does not exist or is empty; otherwise a
/// new `requested/run-N` (the smallest free `N ≥ 2`), so an earlier run is never overwritten.
/// Errors when `requested` is a file or a directory cannot be created.
pub fn prepare_output_dir(requested: &Path) -> Result<OutputDir, DemoError> {
    let err = |path: &Path, message: String| DemoError::OutputDir {
        path: path.display().to_string(),
        message,
    };
    if requested.exists() && !requested.is_dir() {
        return Err(err(requested, "exists and is not a directory".into()));
    }
    if !requested.exists() {
        std::fs::create_dir_all(requested).map_err(|e| err(requested, e.to_string()))?;
        return Ok(OutputDir {
            path: requested.to_path_buf(),
            fresh_subfolder: false,
        });
    }
    let mut entries = std::fs::read_dir(requested).map_err(|e| err(requested, e.to_string()))?;
    if entries.next().is_none() {
        return Ok(OutputDir {
            path: requested.to_path_buf(),
            fresh_subfolder: false,
        });
    }
    for n in 2..10_000u32 {
        let candidate = requested.join(format!("run-{n}"));
        // `create_dir` fails if it exists: no race with a concurrent run.
        match std::fs::create_dir(&candidate) {
            Ok(()) => {
                return Ok(OutputDir {
                    path: candidate,
                    fresh_subfolder: true,
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(err(&candidate, e.to_string())),
        }
    }
    Err(err(requested, "holds run-2 … run-9999 already".into()))
}

/// Relative paths of the files the demo writes.
pub mod files {
    /// The calibration file.
    pub const CALIBRATION: &str = "calibration.toml";
    /// The calibration report.
    pub const CALIBRATION_REPORT: &str = "calibration_report.md";
    /// The metrics.
    pub const METRICS: &str = "metrics.json";
    /// The report.
    pub const REPORT: &str = "report.md";
    /// The calibration log.
    pub const CALIBRATION_LOG: &str = "logs/calibration.csv";
    /// Fig. 3.
    pub const FIG3: &str = "figures/fig3_x.png";
    /// Fig. 4.
    pub const FIG4: &str = "figures/fig4_y.png";
    /// Fig. 5.
    pub const FIG5: &str = "figures/fig5_z.png";
    /// The calibration program figure.
    pub const FIG_CALIBRATION: &str = "figures/calibration_program.png";
    /// The oblique impact figure.
    pub const FIG_OBLIQUE: &str = "figures/oblique.png";

    /// The log of the experiment along `approach` (`x`, `y`, `z`, `oblique`).
    pub fn experiment_log(approach: &str) -> String {
        format!("logs/experiment_{approach}.csv")
    }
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
}

impl DemoResults {
    fn view<'a>(&'a self, e: &'a ExperimentResult) -> ExperimentView<'a> {
        ExperimentView {
            approach: e.approach,
            log: &e.run.log,
            truth: &e.run.truth,
            estimates: &e.estimates,
            calibration: &self.calibration.calibration,
            t_on_s: e.scores.first().map_or(0.0, |s| s.metrics.t_on_s),
        }
    }

    fn experiment(&self, name: &str) -> Option<&ExperimentResult> {
        self.experiments.iter().find(|e| e.approach.name() == name)
    }

    /// The `metrics.json` content.
    pub fn metrics(&self) -> DemoMetrics {
        DemoMetrics {
            forcefuse_version: env!("CARGO_PKG_VERSION").to_string(),
            command: self.request.command(),
            scenario: self
                .request
                .scenario_path
                .as_ref()
                .map_or("built-in default".to_string(), |p| p.display().to_string()),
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
        }
    }
}

fn write_text(dir: &Path, name: &str, text: &str) -> Result<(), DemoError> {
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(|source| DemoError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn create_dir(path: &Path) -> Result<(), DemoError> {
    std::fs::create_dir_all(path).map_err(|e| DemoError::OutputDir {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Builds and saves the five figures into `dir/figures`, in parallel.
fn write_figures(
    results: &DemoResults,
    dir: &Path,
    tracker: &Tracker<'_>,
) -> Result<(), DemoError> {
    create_dir(&dir.join("figures"))?;
    type Build<'a> = Box<dyn Fn() -> Result<super::Figure, PaperFigureError> + Send + Sync + 'a>;
    let missing = |name| PaperFigureError::MissingEstimate(name);
    let exp = |name: &'static str| -> Result<ExperimentView<'_>, PaperFigureError> {
        results
            .experiment(name)
            .map(|e| results.view(e))
            .ok_or(missing(name))
    };
    let jobs: Vec<(&'static str, Build<'_>)> = vec![
        (
            files::FIG3,
            Box::new(move || paper_figures::fig3(&exp("x")?)),
        ),
        (
            files::FIG4,
            Box::new(move || paper_figures::fig4(&exp("y")?)),
        ),
        (
            files::FIG5,
            Box::new(move || paper_figures::fig5(&exp("z")?)),
        ),
        (
            files::FIG_OBLIQUE,
            Box::new(move || paper_figures::oblique(&exp("oblique")?)),
        ),
        (
            files::FIG_CALIBRATION,
            Box::new(|| paper_figures::calibration_program(&results.calibration_log)),
        ),
    ];
    std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .iter()
            .map(|(name, build)| {
                s.spawn(move || {
                    let figure = build().map_err(|source| DemoError::Figure { name, source })?;
                    figure
                        .save_png(dir.join(name), FIGURE_SIZE.0, FIGURE_SIZE.1)
                        .map_err(|e| DemoError::Figure {
                            name,
                            source: e.into(),
                        })?;
                    tracker.tick(format!("figure {name}"));
                    Ok(())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().map_err(|_| DemoError::Worker("figure"))?)
            .collect::<Result<Vec<()>, DemoError>>()
    })?;
    Ok(())
}

/// Writes every output into `out.path` (see the module docs) and returns the metrics written.
pub fn write_outputs(
    results: &mut DemoResults,
    out: &OutputDir,
    progress: &ProgressSink<'_>,
) -> Result<DemoMetrics, DemoError> {
    let tracker = Tracker {
        done: AtomicUsize::new(2 + results.experiments.len()),
        sink: progress,
    };
    let dir = out.path.as_path();
    let t = Instant::now();
    write_figures(results, dir, &tracker)?;
    results.times.figures_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    create_dir(&dir.join("logs"))?;
    let cal = &results.calibration.calibration;
    cal.save(&dir.join(files::CALIBRATION), false)?;
    write_text(
        dir,
        files::CALIBRATION_REPORT,
        &results.calibration.report_markdown,
    )?;
    std::thread::scope(|s| {
        let mut handles = vec![s.spawn(|| {
            write_log(
                &dir.join(files::CALIBRATION_LOG),
                &results.calibration_log,
                Some(&results.calibration_truth),
                false,
            )
        })];
        for e in &results.experiments {
            handles.push(s.spawn(move || {
                write_log(
                    &dir.join(files::experiment_log(e.approach.name())),
                    &e.run.log,
                    Some(&e.run.truth),
                    false,
                )
            }));
        }
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| DemoError::Worker("log writer"))?
                    .map_err(DemoError::from)
            })
            .collect::<Result<Vec<()>, DemoError>>()
    })?;
    tracker.tick("logs and calibration written");

    results.times.write_s = t.elapsed().as_secs_f64();
    results.times.total_s = results.started.elapsed().as_secs_f64();
    let metrics = results.metrics();
    write_text(dir, files::REPORT, &report_markdown(results, &metrics)?)?;
    let json = serde_json::to_string_pretty(&metrics).map_err(|e| DemoError::Io {
        path: dir.join(files::METRICS).display().to_string(),
        source: std::io::Error::other(e),
    })?;
    write_text(dir, files::METRICS, &json)?;
    tracker.tick("report.md and metrics.json written");
    Ok(metrics)
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    format_value(v, decimals)
}

fn ms(v: Option<f64>) -> String {
    format_value(v.map(|s| s * 1e3), 0)
}

/// The estimators' table of one experiment (axis of interest).
fn experiment_table(e: &ExperimentMetrics) -> Result<String, ReportError> {
    let headers = [
        "estimator",
        "free RMS (N)",
        "transition RMS (N)",
        "contact RMS (N)",
        "HF noise > 25 Hz (N)",
        "onset delay (ms)",
        "cruise bias (N)",
        "steady-contact bias (N)",
    ];
    let rows: Vec<Vec<String>> = e
        .summary
        .iter()
        .map(|s| {
            vec![
                estimator_label(&s.name).to_string(),
                opt(s.free_rms_n, 3),
                opt(s.transition_rms_n, 3),
                opt(s.contact_rms_n, 3),
                opt(s.hf_noise_n, 3),
                ms(s.onset_delay_s),
                opt(Some(s.cruise_bias_n), 3),
                opt(Some(s.steady_contact_bias_n), 3),
            ]
        })
        .collect();
    markdown_table(&headers, &rows)
}

/// Human name of an estimator.
pub fn estimator_label(name: &str) -> &str {
    match name {
        "observer" => "observer (ours)",
        "raw" => "raw u − b",
        "naive" => "naive u − b − m·f̂₁",
        "naive_fused" => "naive-fused (all accelerometers)",
        "lowpass" => "low-pass 20 Hz of naive-fused",
        other => other,
    }
}

fn calibration_table(results: &DemoResults) -> Result<String, ReportError> {
    let cal = &results.calibration.calibration;
    let s = &results.request.scenario;
    let pm = |v: f64, sd: f64, d: usize| format!("{v:.d$} ± {sd:.d$}");
    let mut rows: Vec<Vec<String>> = vec![vec![
        "tool mass m (kg)".into(),
        pm(cal.mass_kg, cal.mass_std_kg, 4),
        format!("{:.4}", s.tool.mass_kg),
    ]];
    for i in 0..3 {
        rows.push(vec![
            format!("force bias b{} (N)", ["x", "y", "z"][i]),
            pm(cal.force_bias_n[i], cal.force_bias_std_n[i], 3),
            format!("{:.3}", s.force_sensor.bias_n[i]),
        ]);
    }
    for (j, (a, t)) in cal.accelerometer.iter().zip(&s.accelerometer).enumerate() {
        for i in 0..3 {
            let n = ["x", "y", "z"][i];
            rows.push(vec![
                format!("accelerometer {} sensitivity {n} (V/(m/s²))", j + 1),
                pm(
                    a.sensitivity_v_per_mps2[i],
                    a.sensitivity_std_v_per_mps2[i],
                    5,
                ),
                format!("{:.5}", t.sensitivity_v_per_mps2[i]),
            ]);
        }
        for i in 0..3 {
            let n = ["x", "y", "z"][i];
            rows.push(vec![
                format!("accelerometer {} offset {n} (V)", j + 1),
                pm(a.offset_v[i], a.offset_std_v[i], 4),
                format!("{:.4}", t.offset_v[i]),
            ]);
        }
    }
    for (i, a) in cal.axis.as_array().iter().enumerate() {
        let n = ["x", "y", "z"][i];
        let wn = std::f64::consts::TAU * s.robot.natural_freq_hz[i];
        let k = s.robot.effective_mass_kg[i] * wn * wn;
        rows.push(vec![
            format!("servo stiffness {n} (N/m)"),
            match (a.servo_stiffness_n_per_m, a.servo_stiffness_std_n_per_m) {
                (Some(v), Some(sd)) => pm(v, sd, 0),
                (Some(v), None) => format!("{v:.0}"),
                _ => "—".into(),
            },
            format!("{k:.0}"),
        ]);
        rows.push(vec![
            format!("OE validation fit {n} (%)"),
            format!("{:.3}", a.oe_fit_percent),
            "—".into(),
        ]);
    }
    markdown_table(&["parameter", "estimate ± std", "scenario truth"], &rows)
}

/// The report's text.
fn report_markdown(results: &DemoResults, metrics: &DemoMetrics) -> Result<String, DemoError> {
    let e = &metrics.calibration.errors;
    let mut md = String::new();
    let push = |md: &mut String, s: &str| {
        md.push_str(s);
        md.push('\n');
    };
    push(&mut md, "# forcefuse demo report\n");
    push(
        &mut md,
        &format!(
            "Reproduce with `{}` (or `cargo run --release -- {}`).\n",
            metrics.command,
            metrics.command.trim_start_matches("forcefuse ")
        ),
    );
    push(&mut md, "## What was done\n");
    push(
        &mut md,
        &format!(
            "1. The self-calibration motion program (SPEC §5: poses A and B, plus pose C with the \
             tool y axis vertical; one identification step and one constant-velocity sweep per \
             axis; one guarded contact per axis) ran on the simulated cell \
             (scenario: {}, seed {}): {:.1} s of robot time (the paper: about 40 s). Log: \
             [`{}`]({}).\n\
             2. The calibration procedure estimated tool mass, force-sensor bias, accelerometer \
             offsets and sensitivities, fusion weights, the per-axis OE robot model, servo \
             stiffness and the observer gains from that log alone ({:.0} ms of computation). \
             Result: [`{}`]({}), report: [`{}`]({}).\n\
             3. With the calibrated observer in the impedance-control loop, the paper's \
             experiments ran along x, y, z and obliquely (30° from tool z): free motion at \
             300 mm/s, impact on a cardboard screen, motion in contact. Each log holds the \
             measured signals, the online estimate (`fx_hat fy_hat fz_hat`), the desired \
             position (`pdes_*`) and the simulator's truth (`true_*`).\n\
             4. The observer and the baselines (raw, naive, naive-fused, low-pass) were scored \
             on each log with the SPEC §9 metrics, offline from the log and the calibration \
             file (the offline observer reproduces the online estimate). All numbers: \
             [`metrics.json`](metrics.json).\n",
            metrics.scenario,
            metrics.seed,
            metrics.calibration.robot_time_s,
            files::CALIBRATION_LOG,
            files::CALIBRATION_LOG,
            metrics.calibration.computation_s * 1e3,
            files::CALIBRATION,
            files::CALIBRATION,
            files::CALIBRATION_REPORT,
            files::CALIBRATION_REPORT,
        ),
    );
    push(&mut md, "## Calibration\n");
    push(
        &mut md,
        &format!(
            "Against the scenario's truth: mass error {:+.3} %, worst sensitivity error \
             {:.3} %, worst offset error {:.4} m/s², worst bias error {:.3} N, OE validation \
             fit ≥ {:.2} %, worst servo-stiffness error {}.\n",
            e.mass_relative * 100.0,
            e.sensitivity_relative_worst * 100.0,
            e.offset_worst_mps2,
            e.force_bias_worst_n,
            e.oe_validation_fit_worst_percent,
            e.stiffness_text(),
        ),
    );
    push(&mut md, &calibration_table(results)?);
    let warnings = &results.calibration.calibration.warnings;
    if !warnings.is_empty() {
        push(&mut md, "\nWarnings of the calibration:\n");
        for w in warnings {
            push(&mut md, &format!("- {w}"));
        }
    }
    push(
        &mut md,
        &format!("\n![calibration program]({})\n", files::FIG_CALIBRATION),
    );
    push(
        &mut md,
        "*The calibration program: raw force, raw accelerometer 1 and position relative to the \
         start; shaded spans are the program's phases.*\n",
    );
    push(&mut md, "## Experiments: observer vs baselines\n");
    push(
        &mut md,
        "Errors `F̂ − F_true` on the experiment's tool axis of interest; phases around the \
         true contact onset `t_on` (|F| > 5 N): free `t < t_on − 0.25 s`, transition \
         `|t − t_on| ≤ 0.25 s`, contact `t > t_on + 0.25 s`. Onset delay: first time the \
         estimate's norm exceeds 5 N minus `t_on`; negative means it fired early (raw \
         includes the tool's weight and inertia).\n",
    );
    let figures = [
        (
            "x",
            Some((
                files::FIG3,
                "Fig. 3 (x): sensor force, observer output, tool acceleration and the observer's compensation u − b − F_obs (the part it removed), next to m·f_acc from the accelerometers.",
            )),
        ),
        (
            "y",
            Some((
                files::FIG4,
                "Fig. 4 (y): observer vs sensor; the desired position, the reference the impedance controller commanded, and the measured position.",
            )),
        ),
        (
            "z",
            Some((
                files::FIG5,
                "Fig. 5 (z): sensor and observer; Welch PSD of the naive compensation u − b − m·f_acc1 and of the observer output, and of their errors.",
            )),
        ),
        (
            "oblique",
            Some((
                files::FIG_OBLIQUE,
                "The oblique impact, 30° from the tool z axis: force magnitude, observer components, path, and the impact magnified with the baselines.",
            )),
        ),
    ];
    for (exp, (name, fig)) in metrics.experiments.iter().zip(figures) {
        push(
            &mut md,
            &format!(
                "### Along {name} (tool axis {}, t_on = {:.3} s, log [`{}`]({}))\n",
                exp.axis.name(),
                exp.t_on_s,
                exp.log,
                exp.log
            ),
        );
        push(&mut md, &experiment_table(exp)?);
        if let Some((path, caption)) = fig {
            push(&mut md, &format!("\n![{name}]({path})\n\n*{caption}*\n"));
        }
    }
    push(&mut md, "## Time\n");
    let c = &metrics.timing.computation;
    push(
        &mut md,
        &markdown_table(
            &["step", "time (s)"],
            &[
                (
                    "robot time, calibration program",
                    metrics.timing.calibration_robot_time_s,
                    1,
                ),
                (
                    "robot time, four experiments",
                    metrics.timing.experiments_robot_time_s,
                    1,
                ),
                (
                    "computation: simulate calibration",
                    c.simulate_calibration_s,
                    3,
                ),
                ("computation: calibrate", c.calibrate_s, 3),
                (
                    "computation: experiments + scoring (parallel)",
                    c.experiments_s,
                    3,
                ),
                ("computation: figures (parallel)", c.figures_s, 3),
                ("computation: writing logs", c.write_s, 3),
                ("computation: total", c.total_s, 3),
            ]
            .map(|(step, seconds, decimals)| {
                vec![step.to_string(), format!("{seconds:.decimals$}")]
            }),
        )?,
    );
    Ok(md)
}

/// Reads one number of an [`EstimatorSummary`].
type SummaryField = fn(&EstimatorSummary) -> Option<f64>;

/// The one-screen summary printed at the end.
pub fn summary_text(metrics: &DemoMetrics, out: &OutputDir) -> String {
    let e = &metrics.calibration.errors;
    let mut s = String::new();
    s.push_str("forcefuse demo: simulated self-calibration, then the paper's experiments\n\n");
    s.push_str(&format!(
        "calibration ({:.1} s robot time, paper ≈ 40 s; {:.0} ms to compute), vs the scenario:\n  \
         mass {:+.3} %   sensitivity ≤ {:.3} %   offset ≤ {:.4} m/s²   bias ≤ {:.3} N\n  \
         OE validation fit ≥ {:.2} %   servo stiffness ≤ {}\n\n",
        metrics.calibration.robot_time_s,
        metrics.calibration.computation_s * 1e3,
        e.mass_relative * 100.0,
        e.sensitivity_relative_worst * 100.0,
        e.offset_worst_mps2,
        e.force_bias_worst_n,
        e.oe_validation_fit_worst_percent,
        e.stiffness_text(),
    ));
    s.push_str("RMS error on the axis of interest (N)\n");
    let names: Vec<&str> = metrics
        .experiments
        .first()
        .map(|e| e.summary.iter().map(|s| s.name.as_str()).collect())
        .unwrap_or_default();
    s.push_str(&format!("  {:<12} {:<11}", "experiment", "phase"));
    for n in &names {
        s.push_str(&format!("{n:>12}"));
    }
    s.push('\n');
    for exp in &metrics.experiments {
        let rows: [(&str, SummaryField); 4] = [
            ("free", |s| s.free_rms_n),
            ("transition", |s| s.transition_rms_n),
            ("contact", |s| s.contact_rms_n),
            ("hf >25 Hz", |s| s.hf_noise_n),
        ];
        for (k, (phase, get)) in rows.iter().enumerate() {
            let label = if k == 0 {
                format!("{} ({})", exp.approach, exp.axis.name())
            } else {
                String::new()
            };
            s.push_str(&format!("  {label:<12} {phase:<11}"));
            for est in &exp.summary {
                s.push_str(&format!("{:>12}", format_value(get(est), 3)));
            }
            s.push('\n');
        }
    }
    let c = &metrics.timing.computation;
    s.push_str(&format!(
        "\ncomputed in {:.2} s; report: {}\n",
        c.total_s,
        out.path.join(files::REPORT).display()
    ));
    if out.fresh_subfolder {
        s.push_str(&format!(
            "(the output directory already held a run: this one is in the fresh subfolder {})\n",
            out.path.display()
        ));
    }
    s
}
