//! `forcefuse demo` (also plain `forcefuse`): simulated self-calibration, the paper's four
//! experiments, figures, `metrics.json` and `report.md` in one directory.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::Context;
use forcefuse::demo::{self, DemoRequest, PROGRESS_UNITS, Progress};
use forcefuse::scenario::Scenario;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

#[derive(clap::Args, Debug, Default)]
pub struct DemoArgs {
    /// Scenario file (default: the embedded paper cell).
    #[arg(long, value_name = "S.toml")]
    scenario: Option<PathBuf>,
    /// Output directory; if it already holds files, a fresh `run-N` subfolder is used.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Noise seed (overrides the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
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
    fn new() -> Self {
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(
                Some(PROGRESS_UNITS as u64),
                ProgressDrawTarget::stderr(),
            );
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

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)
            .with_context(|| format!("loading the scenario {}", path.display()))?,
        None => Scenario::paper_default(),
    };
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    let out = demo::prepare_output_dir(&args.out)?;
    let reporter = Reporter::new();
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
    };
    let sink = |p: &Progress| reporter.report(p);
    let outcome = demo::run(request, &sink)
        .and_then(|mut results| demo::write_outputs(&mut results, &out, &sink));
    reporter.finish();
    let metrics = outcome?;
    print!("{}", demo::summary_text(&metrics, &out));
    Ok(())
}
