//! A study's outputs: `report.md`, its figures (PNG, embedded font) and `results.json`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{BUDGET_PARTS, Factor, ParamError, RunResult, SeCheck, StudyResults, se_checks};
use crate::report::{
    Figure, LegendPosition, Panel, ReportError, Series, format_value, markdown_table,
};

/// Size of every figure, px.
const FIGURE_SIZE: (u32, u32) = (1500, 900);
/// Bins of the histograms.
const BINS: usize = 20;

/// Why the outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum StudyReportError {
    /// A figure or table failed.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The results could not be serialised.
    #[error("cannot serialise the results: {0}")]
    Json(#[from] serde_json::Error),
}

/// The summary of one case: RMS errors over its runs (pooled over axes and accelerometers).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseSummary {
    /// The case's label.
    pub label: String,
    /// Its factor.
    pub factor: Factor,
    /// Runs.
    pub runs: usize,
    /// Robot time of the calibration program, s.
    pub robot_time_s: f64,
    /// RMS relative mass error.
    pub mass_rms_rel: f64,
    /// RMS bias error, N.
    pub bias_rms_n: f64,
    /// RMS relative sensitivity error.
    pub sensitivity_rms_rel: f64,
    /// RMS offset error, m/s².
    pub offset_rms_mps2: f64,
    /// RMS relative stiffness error (`None`: the stiffness was given).
    pub stiffness_rms_rel: Option<f64>,
    /// Mean over the runs of the observer's RMS error in free motion, N.
    pub free_rms_n: Option<f64>,
    /// Mean over the runs of the observer's RMS error in contact, N.
    pub contact_rms_n: Option<f64>,
    /// Standard deviation over the runs of the mean error while cruising, N.
    pub cruise_mean_sd_n: Option<f64>,
    /// Standard deviation over the runs of the mean error in steady contact, N.
    pub contact_mean_sd_n: Option<f64>,
    /// RMS over the runs of the budget's predicted standard deviation of the cruise mean, N.
    pub predicted_cruise_sd_n: Option<f64>,
    /// The same for the steady-contact mean, N.
    pub predicted_contact_sd_n: Option<f64>,
    /// Mean wall time of one run on one core, s.
    pub run_seconds: f64,
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (s / n as f64).sqrt()
}

fn sd(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

fn errors<'a>(rows: impl Iterator<Item = &'a [ParamError; 3]>) -> impl Iterator<Item = f64> {
    rows.flat_map(|r| r.iter().map(|p| p.error))
}

/// The summary of the runs `runs` of one case.
pub fn summarise(label: &str, factor: Factor, runs: &[&RunResult]) -> CaseSummary {
    let n = runs.len();
    let mean = |f: &dyn Fn(&RunResult) -> f64| runs.iter().map(|r| f(r)).sum::<f64>() / n as f64;
    let stiffness: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.stiffness_rel.iter().flatten().map(|p| p.error))
        .collect();
    let force: Vec<_> = runs.iter().filter_map(|r| r.force).collect();
    let has_force = force.len() == n && n >= 1;
    let spread = has_force && n >= 2;
    let force_stat = |f: &dyn Fn(&super::ForceResult) -> f64| {
        has_force.then(|| force.iter().map(f).sum::<f64>() / n as f64)
    };
    CaseSummary {
        label: label.to_string(),
        factor,
        runs: n,
        robot_time_s: mean(&|r| r.robot_time_s),
        mass_rms_rel: rms(runs.iter().map(|r| r.mass_rel.error)),
        bias_rms_n: rms(errors(runs.iter().map(|r| &r.bias_n))),
        sensitivity_rms_rel: rms(errors(runs.iter().flat_map(|r| r.sensitivity_rel.iter()))),
        offset_rms_mps2: rms(errors(runs.iter().flat_map(|r| r.offset_mps2.iter()))),
        stiffness_rms_rel: (!stiffness.is_empty()).then(|| rms(stiffness.into_iter())),
        free_rms_n: force_stat(&|f| f.free_rms_n),
        contact_rms_n: force_stat(&|f| f.contact_rms_n),
        cruise_mean_sd_n: spread
            .then(|| sd(&force.iter().map(|f| f.cruise_mean_n).collect::<Vec<_>>())),
        contact_mean_sd_n: spread.then(|| {
            sd(&force
                .iter()
                .map(|f| f.steady_contact_mean_n)
                .collect::<Vec<_>>())
        }),
        predicted_cruise_sd_n: has_force
            .then(|| rms(force.iter().map(|f| f.predicted_cruise_std_n))),
        predicted_contact_sd_n: has_force
            .then(|| rms(force.iter().map(|f| f.predicted_contact_std_n))),
        run_seconds: mean(&|r| r.seconds),
    }
}

/// What `results.json` holds: the settings, the cases, their summaries, the baseline's
/// standard-error checks and every run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ResultsFile {
    /// The study.
    pub study: StudyResults,
    /// One summary per case, in case order.
    pub summaries: Vec<CaseSummary>,
    /// The standard-error checks over the baseline's runs.
    pub baseline_se_checks: Vec<SeCheck>,
}

impl ResultsFile {
    /// The results file of `study`.
    pub fn new(study: StudyResults) -> Self {
        let summaries = study
            .cases
            .iter()
            .enumerate()
            .map(|(i, c)| summarise(&c.label, c.factor, &study.runs_of(i)))
            .collect();
        let baseline_se_checks = se_checks(&study.runs_of(0));
        Self {
            study,
            summaries,
            baseline_se_checks,
        }
    }
}

/// The files written, in order.
pub const OUTPUT_FILES: [&str; 7] = [
    "report.md",
    "results.json",
    "histograms.png",
    "accelerometers.png",
    "robot_time.png",
    "noise.png",
    "mass_and_bandwidth.png",
];

/// Writes every output of `results` into `dir` (which must exist); `command` is the command
/// line that produced it (for the report). Returns the paths written.
pub fn write_outputs(
    dir: &Path,
    results: &ResultsFile,
    command: &str,
) -> Result<Vec<PathBuf>, StudyReportError> {
    let mut written = Vec::new();
    let figures = figures(results);
    for (name, fig) in &figures {
        let path = dir.join(name);
        fig.save_png(&path, FIGURE_SIZE.0, FIGURE_SIZE.1)?;
        written.push(path);
    }
    let json = serde_json::to_string_pretty(results)?;
    let path = dir.join("results.json");
    std::fs::write(&path, json).map_err(|source| StudyReportError::Io {
        path: path.display().to_string(),
        source,
    })?;
    written.push(path);
    let names: Vec<&str> = figures.iter().map(|(n, _)| *n).collect();
    let md = markdown(results, command, &names)?;
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|source| StudyReportError::Io {
        path: path.display().to_string(),
        source,
    })?;
    written.push(path);
    Ok(written)
}

/// A histogram of `values` as a staircase line, normalised to a density.
fn histogram(label: &str, values: &[f64], range: (f64, f64)) -> Series {
    let (lo, hi) = range;
    let width = (hi - lo) / BINS as f64;
    let mut counts = [0usize; BINS];
    for &v in values {
        if v.is_finite() && width > 0.0 {
            let b = (((v - lo) / width).floor() as isize).clamp(0, BINS as isize - 1) as usize;
            counts[b] += 1;
        }
    }
    let n = values.len().max(1) as f64;
    let (mut x, mut y) = (vec![lo], vec![0.0]);
    for (b, &c) in counts.iter().enumerate() {
        let d = c as f64 / n / width;
        x.push(lo + b as f64 * width);
        y.push(d);
        x.push(lo + (b + 1) as f64 * width);
        y.push(d);
    }
    x.push(hi);
    y.push(0.0);
    Series::new(label, &x, &y)
}

/// A symmetric range around 0 covering every finite value of every set.
fn symmetric_range(sets: &[&[f64]]) -> (f64, f64) {
    let m = sets
        .iter()
        .flat_map(|s| s.iter())
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let m = if m > 0.0 { m * 1.05 } else { 1.0 };
    (-m, m)
}

/// A panel of histograms of several sets.
fn histogram_panel(title: &str, x_label: &str, sets: &[(&str, Vec<f64>)]) -> Panel {
    let slices: Vec<&[f64]> = sets.iter().map(|(_, v)| v.as_slice()).collect();
    let range = symmetric_range(&slices);
    let mut p = Panel::new(title, x_label, "density").legend(LegendPosition::UpperRight);
    for (label, v) in sets {
        p = p.line(histogram(label, v, range));
    }
    p
}

/// The value of `factor` on its axis; `None` for another kind of factor. The baseline is at the
/// base values (noise 1, the program with contact, the base mass and bandwidth).
fn x_of(kind: &str, factor: &Factor, base: (f64, f64)) -> Option<f64> {
    match (kind, factor) {
        ("noise", Factor::Noise(v)) => Some(*v),
        ("noise", Factor::Baseline) => Some(1.0),
        ("accelerometers", Factor::Accelerometers(n)) => Some(*n as f64),
        ("mass", Factor::ToolMass(m)) => Some(*m),
        ("mass", Factor::Baseline) => Some(base.0),
        ("bandwidth", Factor::ServoBandwidth(f)) => Some(*f),
        ("bandwidth", Factor::Baseline) => Some(base.1),
        _ => None,
    }
}

/// The summaries along one factor, sorted by its value.
fn along<'a>(results: &'a ResultsFile, kind: &str) -> Vec<(f64, &'a CaseSummary)> {
    let base_mass = results.study.base_tool_mass_kg;
    let base_bw = results.study.base_servo_bandwidth_hz;
    let mut v: Vec<(f64, &CaseSummary)> = if kind == "program" {
        results
            .summaries
            .iter()
            .filter(|s| matches!(s.factor, Factor::Baseline | Factor::Program(_)))
            .map(|s| (s.robot_time_s, s))
            .collect()
    } else {
        results
            .summaries
            .iter()
            .filter_map(|s| x_of(kind, &s.factor, (base_mass, base_bw)).map(|x| (x, s)))
            .collect()
    };
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

/// A line of `f` along the summaries `pts`; `None` when it has no drawable point.
fn series(
    label: &str,
    pts: &[(f64, &CaseSummary)],
    f: &dyn Fn(&CaseSummary) -> Option<f64>,
) -> Option<Series> {
    let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let y: Vec<f64> = pts.iter().map(|p| f(p.1).unwrap_or(f64::NAN)).collect();
    y.iter()
        .any(|v| v.is_finite() && *v > 0.0)
        .then(|| Series::new(label, &x, &y))
}

/// `panel` with the lines of `lines` that have points.
fn with_lines(mut panel: Panel, lines: Vec<Option<Series>>) -> Panel {
    for l in lines.into_iter().flatten() {
        panel = panel.line(l);
    }
    panel
}

/// The parameter-error panels along one factor: relative errors (%) and absolute ones.
fn parameter_panels(pts: &[(f64, &CaseSummary)], title: &str, x_label: &str) -> (Panel, Panel) {
    let rel = with_lines(
        Panel::new(
            format!("{title}: relative errors (RMS)"),
            x_label,
            "RMS error (%)",
        )
        .log_y(),
        vec![
            series("mass", pts, &|s| Some(100.0 * s.mass_rms_rel)),
            series("sensitivities", pts, &|s| {
                Some(100.0 * s.sensitivity_rms_rel)
            }),
            series("stiffness", pts, &|s| {
                s.stiffness_rms_rel.map(|k| 100.0 * k)
            }),
        ],
    );
    let abs = with_lines(
        Panel::new(
            format!("{title}: bias, offsets, force (RMS)"),
            x_label,
            "RMS error",
        )
        .log_y(),
        vec![
            series("bias (N)", pts, &|s| Some(s.bias_rms_n)),
            series("offsets (m/s²)", pts, &|s| Some(s.offset_rms_mps2)),
            series("observer, free motion (N)", pts, &|s| s.free_rms_n),
            series("observer, contact (N)", pts, &|s| s.contact_rms_n),
        ],
    );
    (rel, abs)
}

/// The study's figures, by file name.
fn figures(results: &ResultsFile) -> Vec<(&'static str, Figure)> {
    let mut out = Vec::new();
    let base = results.study.runs_of(0);
    let pick = |f: &dyn Fn(&RunResult) -> Vec<f64>| -> Vec<f64> {
        base.iter().flat_map(|r| f(r)).collect()
    };
    let axes = ["x", "y", "z"];
    let mut hist = Figure::new(
        format!(
            "Baseline: errors over {} calibrations (calibrated − true)",
            base.len()
        ),
        2,
        3,
    );
    hist = hist.panel(
        0,
        0,
        histogram_panel(
            "mass",
            "error (%)",
            &[("mass", pick(&|r| vec![100.0 * r.mass_rel.error]))],
        ),
    );
    let bias: Vec<(&str, Vec<f64>)> = (0..3)
        .map(|t| (axes[t], pick(&|r| vec![r.bias_n[t].error])))
        .collect();
    hist = hist.panel(0, 1, histogram_panel("force bias", "error (N)", &bias));
    let sens: Vec<(&str, Vec<f64>)> = (0..3)
        .map(|t| {
            (
                axes[t],
                pick(&|r| {
                    r.sensitivity_rel
                        .iter()
                        .map(|s| 100.0 * s[t].error)
                        .collect()
                }),
            )
        })
        .collect();
    hist = hist.panel(
        0,
        2,
        histogram_panel("sensitivities (every accelerometer)", "error (%)", &sens),
    );
    let off: Vec<(&str, Vec<f64>)> = (0..3)
        .map(|t| {
            (
                axes[t],
                pick(&|r| r.offset_mps2.iter().map(|s| s[t].error).collect()),
            )
        })
        .collect();
    hist = hist.panel(
        1,
        0,
        histogram_panel("offsets (every accelerometer)", "error (m/s²)", &off),
    );
    let stiff: Vec<(&str, Vec<f64>)> = (0..3)
        .map(|t| {
            (
                axes[t],
                pick(&|r| {
                    r.stiffness_rel[t]
                        .map(|k| 100.0 * k.error)
                        .into_iter()
                        .collect()
                }),
            )
        })
        .filter(|(_, v)| !v.is_empty())
        .collect();
    if !stiff.is_empty() {
        hist = hist.panel(
            1,
            1,
            histogram_panel("servo stiffness", "error (%)", &stiff),
        );
    }
    let cruise = pick(&|r| r.force.map(|f| f.cruise_mean_n).into_iter().collect());
    if !cruise.is_empty() {
        let contact = pick(&|r| {
            r.force
                .map(|f| f.steady_contact_mean_n)
                .into_iter()
                .collect()
        });
        hist = hist.panel(
            1,
            2,
            histogram_panel(
                "observer mean error (experiment)",
                "error (N)",
                &[("cruise", cruise), ("steady contact", contact)],
            ),
        );
    }
    out.push(("histograms.png", hist));

    let acc = along(results, "accelerometers");
    if !acc.is_empty() {
        let (rel, abs) = parameter_panels(&acc, "accelerometers", "number of accelerometers");
        out.push((
            "accelerometers.png",
            Figure::new("Error versus number of accelerometers (one grade)", 1, 2)
                .panel(0, 0, rel)
                .panel(0, 1, abs),
        ));
    }
    let prog = along(results, "program");
    if prog.len() >= 2 {
        let (rel, abs) = parameter_panels(&prog, "programs", "robot time of the calibration (s)");
        out.push((
            "robot_time.png",
            Figure::new("Error versus robot time (the calibration programs)", 1, 2)
                .panel(0, 0, rel)
                .panel(0, 1, abs),
        ));
    }
    let noise = along(results, "noise");
    if !noise.is_empty() {
        let (rel, abs) = parameter_panels(&noise, "noise", "sensor-noise factor");
        let force = with_lines(
            Panel::new("observer's force error", "sensor-noise factor", "error (N)").log_y(),
            vec![
                series("RMS, free motion", &noise, &|s| s.free_rms_n),
                series("RMS, contact", &noise, &|s| s.contact_rms_n),
                series("SD of the cruise mean (calibration)", &noise, &|s| {
                    s.cruise_mean_sd_n
                }),
                series("its budget", &noise, &|s| s.predicted_cruise_sd_n).map(Series::dashed),
                series("SD of the steady-contact mean", &noise, &|s| {
                    s.contact_mean_sd_n
                }),
                series("its budget", &noise, &|s| s.predicted_contact_sd_n).map(Series::dashed),
            ],
        );
        // Without an experiment the force panel has nothing: show the absolute errors instead.
        let left = if s_has_force(results) { force } else { abs };
        out.push((
            "noise.png",
            Figure::new("Error versus sensor noise", 1, 2)
                .panel(0, 0, left)
                .panel(0, 1, rel),
        ));
    }
    let mass = along(results, "mass");
    let bw = along(results, "bandwidth");
    if mass.len() >= 2 && bw.len() >= 2 {
        let (m_rel, m_abs) = parameter_panels(&mass, "tool mass", "tool mass (kg)");
        let (b_rel, b_abs) =
            parameter_panels(&bw, "servo bandwidth", "servo natural frequency (Hz)");
        out.push((
            "mass_and_bandwidth.png",
            Figure::new("Error versus tool mass and servo bandwidth", 2, 2)
                .panel(0, 0, m_rel)
                .panel(0, 1, m_abs)
                .panel(1, 0, b_rel)
                .panel(1, 1, b_abs),
        ));
    }
    out
}

/// Whether the study ran experiments.
fn s_has_force(results: &ResultsFile) -> bool {
    results.study.experiment_seed.is_some()
}

fn pct(v: f64) -> String {
    format_value(Some(100.0 * v), 4)
}

fn opt(v: Option<f64>, d: usize) -> String {
    format_value(v, d)
}

/// The Markdown report.
fn markdown(results: &ResultsFile, command: &str, figures: &[&str]) -> Result<String, ReportError> {
    let s = &results.study;
    let mut md = String::new();
    let n = s.runs.len();
    let cpu: f64 = s.runs.iter().map(|r| r.seconds).sum();
    md.push_str("# Monte Carlo error analysis of the calibration\n\n");
    md.push_str(&format!("Command: `{command}`\n\n"));
    md.push_str(&format!(
        "{n} runs (calibration program simulated, calibrated, {}) in **{:.1} s** wall on {} threads ({:.1} ms of one core per run on average). Calibration noise seeds {}–{}; {}.\n\n",
        if s.experiment_seed.is_some() { format!("one `{}` experiment with its observer in the loop", s.config.experiment) } else { "no experiment".to_string() },
        s.wall_s,
        s.threads,
        1e3 * cpu / n as f64,
        s.config.seed,
        s.config.seed.wrapping_add(n as u64 - 1),
        match s.experiment_seed {
            Some(e) => format!("every experiment with noise seed {e}, so their spread is the calibrations'"),
            None => "no experiment".to_string(),
        }
    ));
    md.push_str("## Cases\n\nOne factor varied at a time around the baseline (the base scenario). RMS over the runs of calibrated − true, pooled over axes and accelerometers; the observer's errors are on the experiment's axis of interest.\n\n");
    let headers = [
        "case",
        "runs",
        "robot time, s",
        "mass, %",
        "bias, N",
        "sensitivity, %",
        "offset, m/s²",
        "stiffness, %",
        "free RMS, N",
        "contact RMS, N",
        "SD cruise mean, N",
        "its budget, N",
        "SD contact mean, N",
        "its budget, N",
    ];
    let rows: Vec<Vec<String>> = results
        .summaries
        .iter()
        .map(|c| {
            vec![
                c.label.clone(),
                c.runs.to_string(),
                format_value(Some(c.robot_time_s), 1),
                pct(c.mass_rms_rel),
                format_value(Some(c.bias_rms_n), 4),
                pct(c.sensitivity_rms_rel),
                format_value(Some(c.offset_rms_mps2), 5),
                opt(c.stiffness_rms_rel.map(|k| 100.0 * k), 3),
                opt(c.free_rms_n, 3),
                opt(c.contact_rms_n, 3),
                opt(c.cruise_mean_sd_n, 4),
                opt(c.predicted_cruise_sd_n, 4),
                opt(c.contact_mean_sd_n, 4),
                opt(c.predicted_contact_sd_n, 4),
            ]
        })
        .collect();
    md.push_str(&markdown_table(&headers, &rows)?);
    md.push_str("\n\n## Are the reported standard errors honest? (baseline)\n\n");
    md.push_str("Over the baseline's runs (same scenario, different noise seeds): the scatter of each parameter's error (standard deviation over the runs) against the mean standard error the calibration reported. Honest: ratio within 1 ± 0.2. The force rows compare the budget's predicted standard deviation with the spread of the experiment's cruise and steady-contact mean errors. Units: mass, sensitivities and stiffness relative; bias and force N; offsets m/s².\n\n");
    let headers = [
        "parameter",
        "runs",
        "mean error",
        "scatter (SD)",
        "RMS error",
        "mean reported SE",
        "SE / scatter",
    ];
    let rows: Vec<Vec<String>> = results
        .baseline_se_checks
        .iter()
        .map(|c| {
            vec![
                c.parameter.clone(),
                c.n.to_string(),
                format!("{:.3e}", c.mean_error),
                format!("{:.3e}", c.scatter),
                format!("{:.3e}", c.rms_error),
                format!("{:.3e}", c.mean_std_err),
                format_value(Some(c.ratio()), 3),
            ]
        })
        .collect();
    md.push_str(&markdown_table(&headers, &rows)?);
    budget_section(&mut md, results)?;
    if !s.failures.is_empty() {
        md.push_str(&format!(
            "\n\n## Failed runs\n\n{} run(s) failed and are left out of every statistic:\n\n",
            s.failures.len()
        ));
        for f in &s.failures {
            md.push_str(&format!(
                "- {}, seed {}: {}\n",
                s.cases[f.case].label, f.seed, f.reason
            ));
        }
    }
    md.push_str("\n\n## Figures\n\n");
    for f in figures {
        md.push_str(&format!("![{f}]({f})\n\n"));
    }
    Ok(md)
}

/// Where the baseline's predicted force error comes from, in cruise and in steady contact.
fn budget_section(md: &mut String, results: &ResultsFile) -> Result<(), ReportError> {
    let base = results.study.runs_of(0);
    let force: Vec<_> = base.iter().filter_map(|r| r.force).collect();
    if force.is_empty() {
        return Ok(());
    }
    let n = force.len() as f64;
    let mean_parts = |f: &dyn Fn(&super::ForceResult) -> [f64; BUDGET_PARTS]| -> Vec<f64> {
        (0..BUDGET_PARTS)
            .map(|p| force.iter().map(|x| f(x)[p]).sum::<f64>() / n)
            .collect()
    };
    let cruise = mean_parts(&|f| f.predicted_cruise_parts_n2);
    let contact = mean_parts(&|f| f.predicted_contact_parts_n2);
    let (tc, tk): (f64, f64) = (cruise.iter().sum(), contact.iter().sum());
    md.push_str("\n\n## Where the observer's error from the calibration comes from (baseline)\n\n");
    md.push_str("The calibration's force-error budget (`forcefuse::calibration::budget`: first-order propagation of the standard errors, with the mass–bias covariance, through the observer's DC gains), mean over the baseline's runs, on the experiment's axis of interest: at the cruise velocity and at rest (steady contact). Observed: the spread over the runs of the experiment's mean error in cruise and in steady contact (every experiment has the same noise seed, so this spread is the calibrations').\n\n");
    let names = [
        "mass",
        "force bias",
        "mass–bias covariance",
        "accelerometer offsets",
        "accelerometer sensitivities",
        "accelerometer mountings",
        "accelerometer correlations",
        "ripple gains",
        "servo stiffness",
    ];
    let share = |v: f64, t: f64| format_value(Some(100.0 * v / t), 1);
    let mut rows: Vec<Vec<String>> = (0..BUDGET_PARTS)
        .map(|p| {
            vec![
                names[p].to_string(),
                format!("{:.3e}", cruise[p]),
                share(cruise[p], tc),
                format!("{:.3e}", contact[p]),
                share(contact[p], tk),
            ]
        })
        .collect();
    rows.push(vec![
        "total (variance)".to_string(),
        format!("{tc:.3e}"),
        "100".to_string(),
        format!("{tk:.3e}"),
        "100".to_string(),
    ]);
    let sd_of =
        |f: &dyn Fn(&super::ForceResult) -> f64| sd(&force.iter().map(f).collect::<Vec<_>>());
    rows.push(vec![
        "predicted SD, N".to_string(),
        format!("{:.4}", tc.max(0.0).sqrt()),
        String::new(),
        format!("{:.4}", tk.max(0.0).sqrt()),
        String::new(),
    ]);
    rows.push(vec![
        "observed SD over the runs, N".to_string(),
        format!("{:.4}", sd_of(&|f| f.cruise_mean_n)),
        String::new(),
        format!("{:.4}", sd_of(&|f| f.steady_contact_mean_n)),
        String::new(),
    ]);
    md.push_str(&markdown_table(
        &[
            "part",
            "cruise, N²",
            "share, %",
            "steady contact, N²",
            "share, %",
        ],
        &rows,
    )?);
    md.push('\n');
    Ok(())
}
