//! `forcefuse demo` (also plain `forcefuse`): simulated self-calibration, the paper's four
//! experiments, figures, `metrics.json` and `report.md` in one directory.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::Context;
use forcefuse::demo::{self, BesideFlag, DemoRequest, PROGRESS_UNITS, Progress};
use forcefuse::scenario::Scenario;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

#[derive(clap::Args, Debug, Default)]
pub struct DemoArgs {
    /// Scenario file (default: the embedded default cell, scenarios/default.toml).
    #[arg(long, value_name = "S.toml")]
    scenario: Option<PathBuf>,
    /// Output directory; if it already holds files, a fresh `run-N` subfolder is used.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Noise seed (overrides the scenario's `seed`; the cell run beside takes the same).
    #[arg(long)]
    seed: Option<u64>,
    /// A second scenario run beside the first, the same program, experiments and seed, written
    /// into a subfolder and reported side by side (default without --scenario: the embedded
    /// paper cell with the compliant tool mount, scenarios/paper_cell.toml).
    #[arg(long, value_name = "S.toml")]
    beside: Option<PathBuf>,
    /// Run the one cell only (no cell beside it).
    #[arg(long, conflicts_with = "beside")]
    alone: bool,
}

impl DemoArgs {
    /// The defaults of plain `forcefuse`: the built-in scenario into `./out`.
    pub fn defaults() -> Self {
        Self {
            out: PathBuf::from("out"),
            ..Self::default()
        }
    }
}

/// Progress on stderr: a bar on a terminal, plain lines otherwise.
enum Reporter {
    Bar(ProgressBar),
    Lines(Mutex<()>),
}

impl Reporter {
    fn new(units: usize) -> Self {
        if std::io::stderr().is_terminal() {
            let bar =
                ProgressBar::with_draw_target(Some(units as u64), ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
                .map(|s| s.progress_chars("=> "))
                .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_prefix("demo");
            Reporter::Bar(bar)
        } else {
            Reporter::Lines(Mutex::new(()))
        }
    }

    fn report(&self, p: &Progress) {
        match self {
            Reporter::Bar(bar) => {
                bar.set_position(p.done as u64);
                bar.set_message(p.message.clone());
            }
            Reporter::Lines(lock) => {
                // Keep lines whole when worker threads report together.
                let _guard = lock.lock();
                eprintln!("[{}/{}] {}", p.done, p.total, p.message);
            }
        }
    }

    fn say(&self, line: &str) {
        match self {
            Reporter::Bar(bar) => bar.println(line),
            Reporter::Lines(_) => eprintln!("{line}"),
        }
    }

    fn finish(&self) {
        if let Reporter::Bar(bar) = self {
            bar.finish_and_clear();
        }
    }
}

/// The cell run beside the main one: its scenario, what the reports call it, its subfolder.
struct BesideCell {
    scenario: Scenario,
    label: String,
    dir_name: String,
}

/// A subfolder name from a scenario file's stem: letters, digits, `-` and `_` kept, anything
/// else `_`; never one of the demo's own folders.
fn folder_name(path: &std::path::Path) -> String {
    let stem: String = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    match stem.as_str() {
        "" | "logs" | "figures" => format!("beside_{stem}"),
        _ => stem,
    }
}

fn beside_cell(args: &DemoArgs, seed: u64) -> anyhow::Result<Option<BesideCell>> {
    let cell = match (&args.beside, args.alone, &args.scenario) {
        (Some(path), _, _) => BesideCell {
            scenario: Scenario::load(path)
                .with_context(|| format!("loading the scenario {}", path.display()))?,
            label: path.display().to_string(),
            dir_name: folder_name(path),
        },
        (None, false, None) => BesideCell {
            scenario: Scenario::paper_cell(),
            label: "the built-in paper cell (compliant tool mount, scenarios/paper_cell.toml)"
                .into(),
            dir_name: "paper_cell".into(),
        },
        _ => return Ok(None),
    };
    Ok(Some(BesideCell {
        scenario: Scenario {
            seed,
            ..cell.scenario
        },
        ..cell
    }))
}

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)
            .with_context(|| format!("loading the scenario {}", path.display()))?,
        None => Scenario::paper_default(),
    };
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    let beside = beside_cell(args, scenario.seed)?;
    let out = demo::prepare_output_dir(&args.out)?;
    let cells = if beside.is_some() { 2 } else { 1 };
    let reporter = Reporter::new(cells * PROGRESS_UNITS);
    if out.fresh_subfolder {
        reporter.say(&format!(
            "{} already holds files: writing this run into the fresh subfolder {}",
            args.out.display(),
            out.path.display()
        ));
    } else {
        reporter.say(&format!("writing into {}", out.path.display()));
    }
    let request = DemoRequest {
        scenario_path: args.scenario.clone(),
        scenario,
        out_dir: args.out.clone(),
        beside: match (&args.beside, args.alone) {
            (Some(p), _) => Some(BesideFlag::Scenario(p.clone())),
            (None, true) => Some(BesideFlag::Alone),
            (None, false) => None,
        },
        scenario_label: None,
    };
    // One count over both cells: each report is one unit done, in the order they arrive (the
    // cell beside writes its files before the main cell, whose report names them).
    let total = cells * PROGRESS_UNITS;
    let done = AtomicUsize::new(0);
    let sink = |p: &Progress| {
        reporter.report(&Progress {
            done: done.fetch_add(1, Ordering::SeqCst) + 1,
            total,
            message: p.message.clone(),
        })
    };
    let Some(cell) = beside else {
        let outcome = demo::run(request, &sink)
            .and_then(|mut results| demo::write_outputs(&mut results, &out, &sink));
        reporter.finish();
        let metrics = outcome?;
        print!("{}", demo::summary_text(&metrics, &out));
        return Ok(());
    };
    let beside_sink = |p: &Progress| {
        reporter.report(&Progress {
            done: done.fetch_add(1, Ordering::SeqCst) + 1,
            total,
            message: format!("{}: {}", cell.dir_name, p.message),
        })
    };
    let beside_request = request.beside_cell(cell.scenario, cell.label);
    let outcome = demo::run(request, &sink).and_then(|mut results| {
        let mut other = demo::run(beside_request, &beside_sink)?;
        demo::write_outputs_beside(
            &mut results,
            &mut other,
            &cell.dir_name,
            &out,
            &sink,
            &beside_sink,
        )
    });
    reporter.finish();
    let (metrics, other) = outcome?;
    print!("{}", demo::summary_text(&metrics, &out));
    print!(
        "{}",
        demo::beside_summary_text(&metrics, &other, &out.path.join(&cell.dir_name))
    );
    Ok(())
}
