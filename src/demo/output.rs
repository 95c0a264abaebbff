//! The demo's output directory and the files it writes: logs, the calibration file and report,
//! the figures (rendered in parallel), `report.md` and `metrics.json`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::time::Instant;

use super::metrics::{BesideMetrics, DemoMetrics};
use super::{DemoError, DemoResults, ExperimentResult, ProgressSink, Tracker};
use crate::log::write_log;
use crate::report::paper_figures::{self, ExperimentView, PaperFigureError};
use crate::report::{Figure, demo_report};

/// Figure size, px.
const FIGURE_SIZE: (u32, u32) = (1400, 1000);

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
    let err = |path: &Path| {
        let path = path.display().to_string();
        move |source| DemoError::Dir { path, source }
    };
    if requested.exists() && !requested.is_dir() {
        return Err(DemoError::NotADirectory {
            path: requested.display().to_string(),
        });
    }
    if !requested.exists() {
        std::fs::create_dir_all(requested).map_err(err(requested))?;
        return Ok(OutputDir {
            path: requested.to_path_buf(),
            fresh_subfolder: false,
        });
    }
    let mut entries = std::fs::read_dir(requested).map_err(err(requested))?;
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
            Err(e) => return Err(err(&candidate)(e)),
        }
    }
    Err(DemoError::NoFreeRunFolder {
        path: requested.display().to_string(),
    })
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
}

fn write_text(dir: &Path, name: &str, text: &str) -> Result<(), DemoError> {
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(|source| DemoError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn create_dir(path: &Path) -> Result<(), DemoError> {
    std::fs::create_dir_all(path).map_err(|source| DemoError::Dir {
        path: path.display().to_string(),
        source,
    })
}

/// Builds and saves the five figures into `dir/figures`, in parallel.
fn write_figures(
    results: &DemoResults,
    dir: &Path,
    tracker: &Tracker<'_>,
) -> Result<(), DemoError> {
    create_dir(&dir.join("figures"))?;
    type Build<'a> = Box<dyn Fn() -> Result<Figure, PaperFigureError> + Send + Sync + 'a>;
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
    write_cell(results, out, progress, None)
}

/// Writes the cell run beside the main one into the new subfolder `dir_name` of `out.path`
/// (every file of [`write_outputs`], its report on its own), then the main cell's outputs into
/// `out.path`, its report with both cells side by side and its `metrics.json` naming the
/// subfolder. Returns the main cell's metrics and the beside cell's. The subfolder must not
/// exist: nothing is overwritten.
pub fn write_outputs_beside(
    results: &mut DemoResults,
    beside: &mut DemoResults,
    dir_name: &str,
    out: &OutputDir,
    progress: &ProgressSink<'_>,
    beside_progress: &ProgressSink<'_>,
) -> Result<(DemoMetrics, DemoMetrics), DemoError> {
    let sub = out.path.join(dir_name);
    std::fs::create_dir(&sub).map_err(|source| DemoError::Dir {
        path: sub.display().to_string(),
        source,
    })?;
    let sub_out = OutputDir {
        path: sub,
        fresh_subfolder: false,
    };
    let other = write_cell(beside, &sub_out, beside_progress, None)?;
    let place = BesideMetrics {
        dir: dir_name.to_string(),
        scenario: other.scenario.clone(),
        metrics: format!("{dir_name}/{}", files::METRICS),
        report: format!("{dir_name}/{}", files::REPORT),
    };
    let main = write_cell(results, out, progress, Some((&other, place)))?;
    Ok((main, other))
}

/// [`write_outputs`], with the cell beside it (its metrics and where they are) for the report.
fn write_cell(
    results: &mut DemoResults,
    out: &OutputDir,
    progress: &ProgressSink<'_>,
    beside: Option<(&DemoMetrics, BesideMetrics)>,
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
    let mut metrics = results.metrics();
    let beside_metrics = beside.map(|(other, place)| {
        metrics.beside = Some(place);
        other
    });
    let report = demo_report::report_markdown(
        &metrics,
        &results.calibration.calibration,
        &results.request.scenario,
        beside_metrics,
    )?;
    write_text(dir, files::REPORT, &report)?;
    let json = serde_json::to_string_pretty(&metrics).map_err(|source| DemoError::Json {
        path: dir.join(files::METRICS).display().to_string(),
        source,
    })?;
    write_text(dir, files::METRICS, &json)?;
    tracker.tick("report.md and metrics.json written");
    Ok(metrics)
}

/// The one-screen summary printed at the end (the report and the output directory named).
pub fn summary_text(metrics: &DemoMetrics, out: &OutputDir) -> String {
    demo_report::summary_text(metrics, &out.path, out.fresh_subfolder)
}

/// The summary's lines for the cell run beside the main one (written into `dir`).
pub fn beside_summary_text(metrics: &DemoMetrics, other: &DemoMetrics, dir: &Path) -> String {
    demo_report::beside_summary_text(metrics, other, dir)
}
