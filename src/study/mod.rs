//! Monte Carlo error analysis of the self-calibration (feature `cli`): `forcefuse study`.
//!
//! A study runs the calibration program on the simulated cell many times, each run with its own
//! noise seed, calibrates each log, compares every calibrated parameter with the scenario's
//! truth (only here and in tests), and runs one experiment with each calibration's observer in
//! the loop. The runs are spread over *cases*, one factor varied at a time around the
//! baseline (the base scenario as given):
//!
//! - sensor noise: the force sensor's, the accelerometers', the position and orientation noise,
//!   all scaled by one factor;
//! - number of accelerometers `n`: `n` parts of the base scenario's first accelerometer's grade
//!   (its noise), each with its own sensitivity and offset, so that only the count changes;
//! - program: the calibration program with or without its contact phases (the programs' robot
//!   times differ; the program has no hold-length setting). Without contact the servo
//!   stiffness is given (the scenario's true value, as from a datasheet);
//! - tool mass, kg;
//! - servo bandwidth: the robot's natural frequency on every axis, Hz.
//!
//! Every case's runs share one experiment noise seed, so the spread of the experiment's force
//! error over a case's runs is the calibrations' spread alone; the budget of
//! [`crate::calibration::budget`] predicts it.
//!
//! [`run_study`] runs on all cores (`rayon`); [`report`] writes the Markdown report, the figures
//! and `results.json`.

pub mod report;

use std::time::Instant;

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::calibration::{BudgetState, Calibration, CalibrationSettings, calibrate, force_budget};
use crate::experiment::{ExperimentOptions, axis_of_interest, run_simulated, score_estimate};
use crate::metrics::Phase as MetricsPhase;
use crate::observer::ESTIMATE_COLUMNS;
use crate::program::{Approach, CalibrationOptions, CalibrationProgram, Schedule};
use crate::scenario::Scenario;
use crate::sim::simulate;

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study settings are invalid.
    #[error("study setting `{key}`: {reason}")]
    Setting {
        /// The TOML key (or command-line option).
        key: &'static str,
        /// What is wrong and what to do.
        reason: String,
    },
    /// The study file cannot be read or parsed.
    #[error("study file {path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A case's scenario is invalid.
    #[error("case {case}: {source}")]
    Scenario {
        /// The case.
        case: String,
        /// Why.
        source: crate::scenario::ScenarioError,
    },
    /// One run failed.
    #[error("case {case}, seed {seed}: {reason}")]
    Run {
        /// The case.
        case: String,
        /// The run's calibration noise seed.
        seed: u64,
        /// What failed.
        reason: String,
    },
}

/// A calibration program a study can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StudyProgram {
    /// The calibration program with its contact phases.
    Calibration,
    /// The calibration program without its contact phases (servo stiffness given).
    CalibrationNoContact,
    /// The compact calibration program (20.9 s on the default cell) with its contact phases.
    CalibrationCompact,
}

impl StudyProgram {
    /// The name used in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            StudyProgram::Calibration => "calibration",
            StudyProgram::CalibrationNoContact => "calibration-no-contact",
            StudyProgram::CalibrationCompact => "calibration-compact",
        }
    }

    /// Parses a name of [`name`](Self::name).
    pub fn parse(s: &str) -> Option<Self> {
        [
            Self::Calibration,
            Self::CalibrationNoContact,
            Self::CalibrationCompact,
        ]
        .into_iter()
        .find(|p| p.name() == s)
    }
}

/// The settings of a study (the TOML file's keys; every key optional).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StudyConfig {
    /// Number of runs in all, spread over the cases.
    pub runs: usize,
    /// The first run's noise seed; run `r` uses `seed + r`.
    pub seed: u64,
    /// Sensor-noise factors (1 is the baseline).
    pub noise_factors: Vec<f64>,
    /// Numbers of accelerometers, 1–4.
    pub accelerometers: Vec<usize>,
    /// Calibration programs.
    pub programs: Vec<StudyProgram>,
    /// Tool masses, kg.
    pub tool_mass_kg: Vec<f64>,
    /// Servo bandwidths (natural frequency of every axis), Hz.
    pub servo_bandwidth_hz: Vec<f64>,
    /// The baseline case gets this many times the runs of any other case.
    pub baseline_weight: usize,
    /// Approach of the experiment run after each calibration (`x`, `y`, `z`, `oblique`), or
    /// `none` for calibrations only.
    pub experiment: String,
}

impl Default for StudyConfig {
    fn default() -> Self {
        Self {
            runs: 1000,
            seed: 1,
            noise_factors: vec![0.5, 1.0, 2.0, 4.0],
            accelerometers: vec![1, 2, 3, 4],
            programs: vec![
                StudyProgram::Calibration,
                StudyProgram::CalibrationNoContact,
            ],
            tool_mass_kg: vec![2.0, 6.5, 13.0, 26.0],
            servo_bandwidth_hz: vec![5.0, 8.0, 10.0],
            baseline_weight: 4,
            experiment: "z".to_string(),
        }
    }
}

/// One factor varied from the baseline.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "factor", content = "value", rename_all = "snake_case")]
pub enum Factor {
    /// The base scenario as given.
    Baseline,
    /// Sensor noise × this factor.
    Noise(f64),
    /// This many accelerometers of one grade.
    Accelerometers(usize),
    /// This program.
    Program(StudyProgram),
    /// This tool mass, kg.
    ToolMass(f64),
    /// This servo natural frequency, Hz.
    ServoBandwidth(f64),
}

impl Factor {
    /// A short label, e.g. `noise ×2`.
    pub fn label(&self) -> String {
        match self {
            Factor::Baseline => "baseline".to_string(),
            Factor::Noise(v) => format!("noise ×{v}"),
            Factor::Accelerometers(n) => format!("{n} accelerometer(s)"),
            Factor::Program(p) => format!("program {}", p.name()),
            Factor::ToolMass(m) => format!("tool mass {m} kg"),
            Factor::ServoBandwidth(f) => format!("servo {f} Hz"),
        }
    }

    /// The scenario of this case from the base scenario, with noise seed `seed`.
    pub fn scenario(&self, base: &Scenario, seed: u64) -> Scenario {
        let mut s = base.clone();
        s.seed = seed;
        match *self {
            Factor::Baseline | Factor::Program(_) => {}
            Factor::Noise(v) => {
                s.force_sensor.noise_std_n *= v;
                s.force_sensor.torque_noise_std_nm *= v;
                s.robot.position_noise_std_m *= v;
                s.robot.orientation_noise_std_rad *= v;
                for a in &mut s.accelerometer {
                    a.noise_std_v *= v;
                }
            }
            Factor::Accelerometers(n) => {
                let template = base.accelerometer[0].clone();
                s.accelerometer = (0..n)
                    .map(|j| {
                        let mut a = template.clone();
                        let spread = [0.0, 0.04, -0.03, 0.07][j % 4];
                        for t in 0..3 {
                            a.sensitivity_v_per_mps2[t] *= 1.0 + spread;
                            a.offset_v[t] += 0.5 * spread;
                        }
                        a
                    })
                    .collect();
            }
            Factor::ToolMass(m) => s.tool.mass_kg = m,
            Factor::ServoBandwidth(f) => s.robot.natural_freq_hz = [f; 3],
        }
        s
    }

    /// The program of this case.
    pub fn program(&self) -> StudyProgram {
        match self {
            Factor::Program(p) => *p,
            _ => StudyProgram::Calibration,
        }
    }
}

/// One case of a study and its number of runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// What is varied.
    pub factor: Factor,
    /// Its label.
    pub label: String,
    /// Number of runs.
    pub runs: usize,
}

impl StudyConfig {
    /// Reads a study file (TOML); absent keys take the defaults.
    pub fn load(path: &std::path::Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        toml::from_str(&text).map_err(|e| StudyError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// The approach of the experiment, `None` for none.
    pub fn approach(&self) -> Result<Option<Approach>, StudyError> {
        if self.experiment == "none" {
            return Ok(None);
        }
        self.experiment
            .parse::<Approach>()
            .map(Some)
            .map_err(|_| StudyError::Setting {
                key: "experiment",
                reason: format!(
                    "`{}` is not an approach: give x, y, z, oblique or none",
                    self.experiment
                ),
            })
    }

    /// Checks every value against its domain, for the base scenario `base`.
    pub fn validate(&self, base: &Scenario) -> Result<(), StudyError> {
        let bad = |key: &'static str, reason: String| Err(StudyError::Setting { key, reason });
        let positive = |key: &'static str, v: &[f64]| {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return bad(key, format!("{x} is not a finite positive number"));
            }
            Ok(())
        };
        positive("noise_factors", &self.noise_factors)?;
        positive("tool_mass_kg", &self.tool_mass_kg)?;
        positive("servo_bandwidth_hz", &self.servo_bandwidth_hz)?;
        if let Some(n) = self.accelerometers.iter().find(|n| !(1..=4).contains(*n)) {
            return bad("accelerometers", format!("{n} is outside 1–4"));
        }
        if self.baseline_weight == 0 {
            return bad("baseline_weight", "must be at least 1".to_string());
        }
        self.approach()?;
        let cases = self.factors_for(base).len();
        if self.runs < cases - 1 + self.baseline_weight {
            return bad(
                "runs",
                format!(
                    "{} runs cannot cover {cases} cases ({} for the baseline): give at least {} \
                     runs or fewer levels",
                    self.runs,
                    self.baseline_weight,
                    cases - 1 + self.baseline_weight
                ),
            );
        }
        Ok(())
    }

    /// The factors of the cases: the baseline first, then every level that differs from it
    /// (a noise factor of 1, the calibration program with contact and the base scenario's own
    /// tool mass and servo bandwidth are the baseline itself).
    fn factors_for(&self, base: &Scenario) -> Vec<Factor> {
        let mut f = vec![Factor::Baseline];
        f.extend(
            self.noise_factors
                .iter()
                .filter(|&&v| v != 1.0)
                .map(|&v| Factor::Noise(v)),
        );
        f.extend(
            self.accelerometers
                .iter()
                .map(|&n| Factor::Accelerometers(n)),
        );
        f.extend(
            self.programs
                .iter()
                .filter(|&&p| p != StudyProgram::Calibration)
                .map(|&p| Factor::Program(p)),
        );
        f.extend(
            self.tool_mass_kg
                .iter()
                .filter(|&&m| m != base.tool.mass_kg)
                .map(|&m| Factor::ToolMass(m)),
        );
        let wn = base.robot.natural_freq_hz;
        f.extend(
            self.servo_bandwidth_hz
                .iter()
                .filter(|&&b| wn != [b; 3])
                .map(|&b| Factor::ServoBandwidth(b)),
        );
        f
    }

    /// The cases for the base scenario `base`, with their numbers of runs.
    pub fn cases(&self, base: &Scenario) -> Vec<Case> {
        let factors = self.factors_for(base);
        let others = factors.len() - 1;
        let unit = (self.runs / (others + self.baseline_weight)).max(1);
        factors
            .into_iter()
            .enumerate()
            .map(|(i, factor)| Case {
                label: factor.label(),
                runs: if i == 0 {
                    self.runs.saturating_sub(unit * others).max(1)
                } else {
                    unit
                },
                factor,
            })
            .collect()
    }
}

/// A calibrated parameter's error against the truth and the standard error the calibration
/// reported for it, in one unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamError {
    /// Calibrated minus true.
    pub error: f64,
    /// Reported standard error.
    pub std_err: f64,
}

/// The observer's error in the experiment after a calibration (tool axis of interest, N).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForceResult {
    /// RMS error in free motion, N.
    pub free_rms_n: f64,
    /// RMS error in contact, N.
    pub contact_rms_n: f64,
    /// Mean error while cruising at constant velocity, N.
    pub cruise_mean_n: f64,
    /// Mean error in steady contact, N.
    pub steady_contact_mean_n: f64,
    /// The calibration's budget at the cruise velocity: predicted standard deviation of the
    /// cruise mean error over calibrations, N.
    pub predicted_cruise_std_n: f64,
    /// Its parts, N² (mass, bias, mass–bias, offsets, sensitivities, mountings, accelerometer
    /// correlations, ripple, stiffness).
    pub predicted_cruise_parts_n2: [f64; BUDGET_PARTS],
    /// The budget at rest: predicted standard deviation of the steady-contact mean error, N.
    pub predicted_contact_std_n: f64,
    /// Its parts, N² (as the cruise's; ripple zero, stiffness at the contact force).
    pub predicted_contact_parts_n2: [f64; BUDGET_PARTS],
}

/// One run: what the calibration got wrong and how the observer did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Index of the case.
    pub case: usize,
    /// Noise seed of the calibration run.
    pub seed: u64,
    /// Robot time of the calibration program, s.
    pub robot_time_s: f64,
    /// Mass, relative (error / true mass).
    pub mass_rel: ParamError,
    /// Force bias per tool axis, N.
    pub bias_n: [ParamError; 3],
    /// Sensitivity per accelerometer and axis, relative.
    pub sensitivity_rel: Vec<[ParamError; 3]>,
    /// Offset per accelerometer and axis, m/s² (volts over the true sensitivity).
    pub offset_mps2: Vec<[ParamError; 3]>,
    /// Servo stiffness per world axis, relative; `None` when given rather than measured.
    pub stiffness_rel: [Option<ParamError>; 3],
    /// The experiment's force errors, when the study runs one.
    pub force: Option<ForceResult>,
    /// Wall time of the run on its core, s.
    pub seconds: f64,
}

/// The true servo stiffness of world axis `i`, N/m.
pub fn true_stiffness(s: &Scenario, i: usize) -> f64 {
    let wn = 2.0 * std::f64::consts::PI * s.robot.natural_freq_hz[i];
    s.robot.effective_mass_kg[i] * wn * wn
}

/// Noise seed of the experiments of a study with seed `seed`: one for every run.
pub fn experiment_seed(seed: u64) -> u64 {
    seed.wrapping_add(1 << 32)
}

/// The calibration of one run: the program of `program` on `scenario` (its seed), calibrated.
pub fn calibrate_run(
    scenario: &Scenario,
    program: StudyProgram,
) -> Result<(Calibration, crate::calibration::Provenance), String> {
    let contact = program != StudyProgram::CalibrationNoContact;
    let schedule = if program == StudyProgram::CalibrationCompact {
        Schedule::Compact
    } else {
        Schedule::Long
    };
    let options = CalibrationOptions {
        contact,
        schedule,
        tool_tip: Vector3::from(scenario.tool.tip_offset_m),
        ..CalibrationOptions::default()
    };
    let run = simulate(scenario, |start, h| {
        CalibrationProgram::new(start, h, &options)
    })
    .map_err(|e| e.to_string())?;
    let settings = CalibrationSettings {
        servo_stiffness_n_per_m: (!contact).then(|| true_stiffness(scenario, 0)),
        ..CalibrationSettings::default()
    };
    calibrate(&run.log, &settings).map_err(|e| e.to_string())
}

/// A calibration's errors: mass, bias, sensitivities, offsets, stiffnesses (as [`RunResult`]).
pub type ParameterErrors = (
    ParamError,
    [ParamError; 3],
    Vec<[ParamError; 3]>,
    Vec<[ParamError; 3]>,
    [Option<ParamError>; 3],
);

/// Number of parts of a force budget in [`ForceResult`].
pub const BUDGET_PARTS: usize = 9;

/// The errors of `cal` against the truth of `scenario`.
pub fn parameter_errors(scenario: &Scenario, cal: &Calibration) -> ParameterErrors {
    let m = scenario.tool.mass_kg;
    let mass = ParamError {
        error: cal.mass_kg / m - 1.0,
        std_err: cal.mass_std_kg / m,
    };
    let bias = std::array::from_fn(|i| ParamError {
        error: cal.force_bias_n[i] - scenario.force_sensor.bias_n[i],
        std_err: cal.force_bias_std_n[i],
    });
    let mut sens = Vec::new();
    let mut offsets = Vec::new();
    for (a, t) in cal.accelerometer.iter().zip(&scenario.accelerometer) {
        sens.push(std::array::from_fn(|i| {
            let k = t.sensitivity_v_per_mps2[i];
            ParamError {
                error: a.sensitivity_v_per_mps2[i] / k - 1.0,
                std_err: a.sensitivity_std_v_per_mps2[i] / k,
            }
        }));
        offsets.push(std::array::from_fn(|i| {
            let k = t.sensitivity_v_per_mps2[i];
            ParamError {
                error: (a.offset_v[i] - t.offset_v[i]) / k,
                std_err: a.offset_std_v[i] / k,
            }
        }));
    }
    let axes = cal.axis.as_array();
    let stiffness = std::array::from_fn(|i| {
        let k = true_stiffness(scenario, i);
        match (
            axes[i].servo_stiffness_n_per_m,
            axes[i].servo_stiffness_std_n_per_m,
        ) {
            (Some(v), Some(se)) => Some(ParamError {
                error: v / k - 1.0,
                std_err: se / k,
            }),
            _ => None,
        }
    });
    (mass, bias, sens, offsets, stiffness)
}

/// The experiment along `approach` on `scenario` (its seed) with the observer of `cal`: the
/// observer's errors on the axis of interest and the calibration's budget for them.
pub fn experiment_errors(
    scenario: &Scenario,
    cal: &Calibration,
    prov: &crate::calibration::Provenance,
    approach: Approach,
) -> Result<ForceResult, String> {
    let mut options = ExperimentOptions::paper(approach);
    options.trajectory.tool_tip = Vector3::from(scenario.tool.tip_offset_m);
    let run = run_simulated(scenario, cal, &options).map_err(|e| e.to_string())?;
    let cols: Vec<&[f64]> = ESTIMATE_COLUMNS
        .iter()
        .map(|c| run.log.extra(c).ok_or_else(|| format!("no column {c}")))
        .collect::<Result<_, _>>()?;
    let estimate: Vec<Vector3<f64>> = (0..run.log.len())
        .map(|k| Vector3::new(cols[0][k], cols[1][k], cols[2][k]))
        .collect();
    let score = score_estimate(&run.log, &run.truth, approach, "observer", &estimate)
        .map_err(|e| e.to_string())?;
    let q = scenario.initial_orientation();
    let k = axis_of_interest(approach).index();
    let cruise_state = BudgetState {
        velocity_w: approach.directions().0 * options.trajectory.speed_mps,
        ..BudgetState::at_rest(q)
    };
    let contact_state = BudgetState {
        contact_force_w: steady_contact_force_w(&run.log, &run.truth)?,
        ..BudgetState::at_rest(q)
    };
    let budget = |state: &BudgetState| {
        force_budget(cal, prov, state)
            .map(|b| b.axes[k])
            .map_err(|e| e.to_string())
    };
    let (cruise, rest) = (budget(&cruise_state)?, budget(&contact_state)?);
    let parts = |b: crate::calibration::BudgetAxis| {
        [
            b.mass_n2,
            b.bias_n2,
            b.mass_bias_n2,
            b.offsets_n2,
            b.sensitivities_n2,
            b.mountings_n2,
            b.accelerometer_correlations_n2,
            b.ripple_n2,
            b.stiffness_n2,
        ]
    };
    let rms = |p| score.metrics.rms_n(p).unwrap_or(f64::NAN);
    Ok(ForceResult {
        free_rms_n: rms(MetricsPhase::Free),
        contact_rms_n: rms(MetricsPhase::Contact),
        cruise_mean_n: score.bias.cruise_mean_n,
        steady_contact_mean_n: score.bias.steady_contact_mean_n,
        predicted_cruise_std_n: cruise.total_std_n(),
        predicted_cruise_parts_n2: parts(cruise),
        predicted_contact_std_n: rest.total_std_n(),
        predicted_contact_parts_n2: parts(rest),
    })
}

/// The true contact force (world, N) averaged over the second half of the experiment's
/// `contact` phase: the steady contact the budget is made for.
fn steady_contact_force_w(
    log: &crate::log::Log,
    truth: &crate::log::Truth,
) -> Result<Vector3<f64>, String> {
    let phase = log
        .phase
        .as_ref()
        .ok_or("the experiment log has no phase column")?;
    let name = crate::phase::Phase::InContact.name();
    let rows: Vec<usize> = (0..log.len())
        .filter(|&k| log.phase_names[phase[k] as usize] == name)
        .collect();
    if rows.is_empty() {
        return Err("the experiment never reached its contact phase".to_string());
    }
    let half = &rows[rows.len() / 2..];
    let sum: Vector3<f64> = half
        .iter()
        .map(|&k| log.orientation[k] * truth.contact_force[k])
        .sum();
    Ok(sum / half.len() as f64)
}

/// One run of case `case_index` (factor `factor`) with calibration noise seed `seed`.
pub fn run_one(
    base: &Scenario,
    case_index: usize,
    factor: &Factor,
    seed: u64,
    experiment: Option<(Approach, u64)>,
) -> Result<RunResult, StudyError> {
    let started = Instant::now();
    let fail = |reason: String| StudyError::Run {
        case: factor.label(),
        seed,
        reason,
    };
    let scenario = factor.scenario(base, seed);
    let (cal, prov) = calibrate_run(&scenario, factor.program()).map_err(fail)?;
    let (mass_rel, bias_n, sensitivity_rel, offset_mps2, stiffness_rel) =
        parameter_errors(&scenario, &cal);
    let force = match experiment {
        Some((approach, exp_seed)) => {
            let mut s = scenario.clone();
            s.seed = exp_seed;
            Some(experiment_errors(&s, &cal, &prov, approach).map_err(fail)?)
        }
        None => None,
    };
    Ok(RunResult {
        case: case_index,
        seed,
        robot_time_s: cal.robot_time_s,
        mass_rel,
        bias_n,
        sensitivity_rel,
        offset_mps2,
        stiffness_rel,
        force,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// A run that failed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFailure {
    /// Index of the case.
    pub case: usize,
    /// Noise seed of the calibration run.
    pub seed: u64,
    /// Why.
    pub reason: String,
}

/// A whole study's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyResults {
    /// The settings.
    pub config: StudyConfig,
    /// The cases, in order.
    pub cases: Vec<Case>,
    /// The experiment's noise seed (every run), when there is an experiment.
    pub experiment_seed: Option<u64>,
    /// Every run that completed, case by case, in seed order.
    pub runs: Vec<RunResult>,
    /// The runs that failed (a calibration refusing its log, e.g. a saturated accelerometer),
    /// with the reason: left out of every statistic, listed in the report.
    pub failures: Vec<RunFailure>,
    /// The base scenario's tool mass, kg.
    pub base_tool_mass_kg: f64,
    /// The base scenario's servo natural frequency (world x), Hz.
    pub base_servo_bandwidth_hz: f64,
    /// Wall time of the whole study, s.
    pub wall_s: f64,
    /// Worker threads used.
    pub threads: usize,
}

/// Runs the study `config` around the base scenario `base` on all cores; `progress` is called
/// once per finished run (from any thread).
pub fn run_study(
    base: &Scenario,
    config: &StudyConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<StudyResults, StudyError> {
    config.validate(base)?;
    let cases = config.cases(base);
    for c in &cases {
        c.factor
            .scenario(base, config.seed)
            .validate()
            .map_err(|source| StudyError::Scenario {
                case: c.label.clone(),
                source,
            })?;
    }
    let experiment = config
        .approach()?
        .map(|a| (a, experiment_seed(config.seed)));
    let jobs: Vec<(usize, u64)> = cases
        .iter()
        .enumerate()
        .flat_map(|(i, c)| std::iter::repeat_n(i, c.runs))
        .enumerate()
        .map(|(r, i)| (i, config.seed.wrapping_add(r as u64)))
        .collect();
    let started = Instant::now();
    let outcomes: Vec<Result<RunResult, RunFailure>> = jobs
        .par_iter()
        .map(|&(i, seed)| {
            let r = run_one(base, i, &cases[i].factor, seed, experiment).map_err(|e| RunFailure {
                case: i,
                seed,
                reason: match e {
                    StudyError::Run { reason, .. } => reason,
                    other => other.to_string(),
                },
            });
            progress();
            r
        })
        .collect();
    let (mut runs, mut failures) = (Vec::new(), Vec::new());
    for o in outcomes {
        match o {
            Ok(r) => runs.push(r),
            Err(f) => failures.push(f),
        }
    }
    Ok(StudyResults {
        config: config.clone(),
        cases,
        experiment_seed: experiment.map(|e| e.1),
        runs,
        failures,
        base_tool_mass_kg: base.tool.mass_kg,
        base_servo_bandwidth_hz: base.robot.natural_freq_hz[0],
        wall_s: started.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
    })
}

/// The standard-error check of one parameter over the runs of one case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeCheck {
    /// The parameter, e.g. `mass`, `bias x`, `sensitivity 1 y`.
    pub parameter: String,
    /// Number of runs.
    pub n: usize,
    /// Mean error (the estimator's bias).
    pub mean_error: f64,
    /// Standard deviation of the errors over the runs: the observed scatter.
    pub scatter: f64,
    /// RMS of the errors (about the truth).
    pub rms_error: f64,
    /// Mean of the reported standard errors.
    pub mean_std_err: f64,
}

impl SeCheck {
    /// From the (error, standard error) pairs of the runs.
    pub fn of(parameter: impl Into<String>, pairs: &[ParamError]) -> Self {
        let n = pairs.len();
        let nf = n as f64;
        let mean = pairs.iter().map(|p| p.error).sum::<f64>() / nf;
        let var = pairs.iter().map(|p| (p.error - mean).powi(2)).sum::<f64>() / (nf - 1.0);
        Self {
            parameter: parameter.into(),
            n,
            mean_error: mean,
            scatter: var.sqrt(),
            rms_error: (pairs.iter().map(|p| p.error * p.error).sum::<f64>() / nf).sqrt(),
            mean_std_err: pairs.iter().map(|p| p.std_err).sum::<f64>() / nf,
        }
    }

    /// Reported standard error over observed scatter (1 when honest).
    pub fn ratio(&self) -> f64 {
        self.mean_std_err / self.scatter
    }
}

/// The standard-error checks of every parameter over `runs` (one case), and of the force budget
/// (predicted against the observed spread of the experiment's cruise and steady-contact mean
/// errors) when the runs have experiments.
pub fn se_checks(runs: &[&RunResult]) -> Vec<SeCheck> {
    let mut out = Vec::new();
    if runs.len() < 2 {
        return out;
    }
    let collect = |f: &dyn Fn(&RunResult) -> Option<ParamError>| -> Vec<ParamError> {
        runs.iter().filter_map(|r| f(r)).collect()
    };
    out.push(SeCheck::of("mass", &collect(&|r| Some(r.mass_rel))));
    let axes = ["x", "y", "z"];
    for (t, a) in axes.iter().enumerate() {
        out.push(SeCheck::of(
            format!("bias {a}"),
            &collect(&|r| Some(r.bias_n[t])),
        ));
    }
    let n_acc = runs[0].sensitivity_rel.len();
    for j in 0..n_acc {
        for (t, a) in axes.iter().enumerate() {
            out.push(SeCheck::of(
                format!("sensitivity {} {a}", j + 1),
                &collect(&|r| r.sensitivity_rel.get(j).map(|s| s[t])),
            ));
        }
    }
    for j in 0..n_acc {
        for (t, a) in axes.iter().enumerate() {
            out.push(SeCheck::of(
                format!("offset {} {a}", j + 1),
                &collect(&|r| r.offset_mps2.get(j).map(|s| s[t])),
            ));
        }
    }
    for (i, a) in axes.iter().enumerate() {
        let k = collect(&|r| r.stiffness_rel[i]);
        if k.len() >= 2 {
            out.push(SeCheck::of(format!("stiffness {a}"), &k));
        }
    }
    let cruise = collect(&|r| {
        r.force.map(|f| ParamError {
            error: f.cruise_mean_n,
            std_err: f.predicted_cruise_std_n,
        })
    });
    if cruise.len() >= 2 {
        out.push(SeCheck::of("force, cruise mean", &cruise));
        let contact = collect(&|r| {
            r.force.map(|f| ParamError {
                error: f.steady_contact_mean_n,
                std_err: f.predicted_contact_std_n,
            })
        });
        out.push(SeCheck::of("force, steady-contact mean", &contact));
    }
    out
}

impl StudyResults {
    /// The runs of case `case`.
    pub fn runs_of(&self, case: usize) -> Vec<&RunResult> {
        self.runs.iter().filter(|r| r.case == case).collect()
    }
}
