//! `forcefuse study`: Monte Carlo error analysis of the calibration over a scenario and ranges
//! given on the command line or in a TOML file; writes `report.md`, figures and
//! `results.json`.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::{Context, bail};
use forcefuse::scenario::Scenario;
use forcefuse::study::report::{OUTPUT_FILES, ResultsFile, write_outputs};
use forcefuse::study::{StudyConfig, StudyProgram, run_study};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

#[derive(clap::Args, Debug)]
pub struct StudyArgs {
    /// Study file (TOML, keys as the options below with `_` for `-`; command-line options
    /// override it).
    #[arg(long, value_name = "study.toml")]
    config: Option<PathBuf>,
    /// Base scenario (default: the embedded default cell, scenarios/default.toml).
    #[arg(long, value_name = "S.toml")]
    scenario: Option<PathBuf>,
    /// Number of runs in all (default 1000).
    #[arg(long)]
    runs: Option<usize>,
    /// First noise seed (default 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Sensor-noise factors, e.g. 0.5,1,2,4.
    #[arg(long, value_delimiter = ',', value_name = "F,...")]
    noise_factors: Option<Vec<f64>>,
    /// Numbers of accelerometers (1–4), e.g. 1,2,3,4.
    #[arg(long, value_delimiter = ',', value_name = "N,...")]
    accelerometers: Option<Vec<usize>>,
    /// Calibration programs: calibration, calibration-no-contact, calibration-compact.
    #[arg(long, value_delimiter = ',', value_name = "P,...")]
    programs: Option<Vec<String>>,
    /// Tool masses, kg.
    #[arg(long, value_delimiter = ',', value_name = "KG,...")]
    tool_mass_kg: Option<Vec<f64>>,
    /// Servo bandwidths (natural frequency of every axis), Hz.
    #[arg(long, value_delimiter = ',', value_name = "HZ,...")]
    servo_bandwidth_hz: Option<Vec<f64>>,
    /// Experiment after each calibration: x, y, z, oblique or none.
    #[arg(long)]
    experiment: Option<String>,
    /// Output directory (created if missing).
    #[arg(short = 'o', long = "out", value_name = "DIR", default_value = "study")]
    out: PathBuf,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
}

impl StudyArgs {
    /// The study's settings: the file's (or the defaults), then the options.
    fn config(&self) -> anyhow::Result<StudyConfig> {
        let mut c = match &self.config {
            Some(path) => StudyConfig::load(path)?,
            None => StudyConfig::default(),
        };
        if let Some(v) = self.runs {
            c.runs = v;
        }
        if let Some(v) = self.seed {
            c.seed = v;
        }
        if let Some(v) = &self.noise_factors {
            c.noise_factors = v.clone();
        }
        if let Some(v) = &self.accelerometers {
            c.accelerometers = v.clone();
        }
        if let Some(v) = &self.programs {
            c.programs = v
                .iter()
                .map(|p| {
                    StudyProgram::parse(p).with_context(|| {
                        format!(
                            "--programs: unknown program `{p}` (give calibration, \
                             calibration-no-contact or calibration-compact)"
                        )
                    })
                })
                .collect::<anyhow::Result<_>>()?;
        }
        if let Some(v) = &self.tool_mass_kg {
            c.tool_mass_kg = v.clone();
        }
        if let Some(v) = &self.servo_bandwidth_hz {
            c.servo_bandwidth_hz = v.clone();
        }
        if let Some(v) = &self.experiment {
            c.experiment = v.clone();
        }
        Ok(c)
    }
}

pub fn run(args: &StudyArgs) -> anyhow::Result<()> {
    let config = args.config()?;
    let base = match &args.scenario {
        Some(path) => Scenario::load(path)
            .with_context(|| format!("loading the scenario {}", path.display()))?,
        None => Scenario::paper_default(),
    };
    config.validate(&base)?;
    if args.out.exists() && !args.out.is_dir() {
        bail!("{} exists and is not a directory", args.out.display());
    }
    if !args.force
        && let Some(f) = OUTPUT_FILES.iter().find(|f| args.out.join(f).exists())
    {
        bail!(
            "{} already exists (use --force to overwrite, or another -o DIR)",
            args.out.join(f).display()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let total: usize = config.cases(&base).iter().map(|c| c.runs).sum();
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total as u64), target);
    let style =
        ProgressStyle::with_template("study [{bar:30}] {pos}/{len} runs, {elapsed} ({eta} left)")
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    let tick = || bar.inc(1);
    let results = run_study(&base, &config, &tick);
    bar.finish_and_clear();
    let results = results?;
    let wall = results.wall_s;
    let n = results.runs.len() + results.failures.len();
    if !results.failures.is_empty() {
        eprintln!(
            "note: {} of {n} runs failed (listed in report.md), e.g. {}",
            results.failures.len(),
            results.failures[0].reason
        );
    }
    let command: Vec<String> = std::env::args().collect();
    let file = ResultsFile::new(results);
    let written = write_outputs(&args.out, &file, &command.join(" "))?;
    println!(
        "{n} runs in {wall:.1} s on {} threads ({:.1} runs/s)",
        file.study.threads,
        n as f64 / wall
    );
    for c in &file.baseline_se_checks {
        if (c.ratio() - 1.0).abs() > 0.2 {
            eprintln!(
                "note: {}: reported SE / observed scatter = {:.2} over {} runs",
                c.parameter,
                c.ratio(),
                c.n
            );
        }
    }
    for p in written {
        println!("wrote {}", p.display());
    }
    Ok(())
}
