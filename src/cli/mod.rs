//! Command-line interface: one file per subcommand.

mod calibrate;
mod demo;
mod import;
mod observe;
mod plan;
mod scenario;
mod score;
mod simulate;
mod study;

use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::{Parser, Subcommand};

/// The absolute path `path` names, resolving symbolic links as far as the path exists (a file
/// to be created resolves through its directory).
fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match (parent.canonicalize(), path.file_name()) {
        (Ok(dir), Some(name)) => dir.join(name),
        _ => path.to_path_buf(),
    }
}

/// Whether a path argument is `-`: standard input for an input log, standard output for an
/// output log.
pub(crate) fn is_stdio(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Read the log a command takes: a file, or standard input for `-`.
pub(crate) fn read_log_arg(
    path: &Path,
) -> anyhow::Result<(forcefuse::log::Log, Option<forcefuse::log::Truth>)> {
    use anyhow::Context;
    if is_stdio(path) {
        forcefuse::log::read_log_from(std::io::stdin().lock()).context("reading the log from stdin")
    } else {
        forcefuse::log::read_log(path).with_context(|| format!("reading {}", path.display()))
    }
}

/// Read a calibration file argument: a file, or standard input for `-` (e.g. from
/// `forcefuse calibrate -o -`), checked as on load.
pub(crate) fn load_calibration_arg(
    path: &Path,
) -> anyhow::Result<forcefuse::calibration::Calibration> {
    use anyhow::Context;
    if !is_stdio(path) {
        return Ok(forcefuse::calibration::Calibration::load(path)?);
    }
    let mut text = String::new();
    std::io::Read::read_to_string(&mut std::io::stdin().lock(), &mut text)
        .context("reading the calibration from stdin")?;
    let cal: forcefuse::calibration::Calibration =
        toml::from_str(&text).context("the calibration from stdin")?;
    cal.validate().context("the calibration from stdin")?;
    Ok(cal)
}

/// Write a log to a file or, for `-`, to standard output.
pub(crate) fn write_log_arg(
    path: &Path,
    log: &forcefuse::log::Log,
    truth: Option<&forcefuse::log::Truth>,
    force: bool,
) -> anyhow::Result<()> {
    use anyhow::Context;
    if is_stdio(path) {
        forcefuse::log::write_log_to(std::io::stdout().lock(), log, truth)
            .context("writing the log to standard output")
    } else {
        forcefuse::log::write_log(path, log, truth, force)
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// Checks that `out` can be written, without changing it: a directory is refused, an existing
/// file must open for writing, and a new file's directory must take a file (a probe file is
/// created there and removed at once).
fn check_writable(out: &Path, dir: &Path) -> anyhow::Result<()> {
    if out.is_dir() {
        bail!(
            "cannot write {}: it is a directory (give a file path)",
            out.display()
        );
    }
    if out.exists() {
        if let Err(e) = std::fs::OpenOptions::new().append(true).open(out) {
            bail!(
                "cannot write {}: {e} (check its permissions or choose another path)",
                out.display()
            );
        }
        return Ok(());
    }
    let probe = dir.join(format!(
        ".forcefuse-probe-{}-{}",
        std::process::id(),
        out.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default()
    ));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => bail!(
            "cannot write {}: directory {} does not take a new file: {e} (check its permissions \
             or choose another directory)",
            out.display(),
            dir.display()
        ),
    }
}

/// Checks, before anything is written, that the command's outputs can be written without
/// losing what the user gave: no output is also an input or another output (not even with
/// `--force`), every output's directory exists, and an existing output is replaced only with
/// `--force`, and every output can be written (see `check_writable`). `-` (standard input or
/// output) takes part in none of these checks.
fn check_outputs(inputs: &[&Path], outputs: &[&Path], force: bool) -> anyhow::Result<()> {
    if outputs.iter().filter(|p| is_stdio(p)).count() > 1 {
        bail!("two outputs are `-` (standard output): at most one may be");
    }
    if inputs.iter().filter(|p| is_stdio(p)).count() > 1 {
        bail!("two inputs are `-` (standard input): at most one may be, give the other as a file");
    }
    let inputs: Vec<&Path> = inputs.iter().copied().filter(|p| !is_stdio(p)).collect();
    let outputs: Vec<&Path> = outputs.iter().copied().filter(|p| !is_stdio(p)).collect();
    for (i, out) in outputs.iter().enumerate() {
        let target = resolved(out);
        if let Some(input) = inputs.iter().find(|p| resolved(p) == target) {
            bail!(
                "output {} is also the input {}: refusing to overwrite an input (choose another \
                 output path)",
                out.display(),
                input.display()
            );
        }
        if let Some(other) = outputs[..i].iter().find(|p| resolved(p) == target) {
            bail!(
                "outputs {} and {} are the same file: give each output its own path",
                other.display(),
                out.display()
            );
        }
        let dir = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if !dir.is_dir() {
            bail!(
                "cannot write {}: directory {} does not exist (create it first)",
                out.display(),
                dir.display()
            );
        }
        if out.exists() && !force {
            bail!(
                "{} already exists (use --force to overwrite)",
                out.display()
            );
        }
        check_writable(out, dir)?;
    }
    Ok(())
}

/// Self-calibrating 3D contact-force observer.
#[derive(Parser, Debug)]
#[command(name = "forcefuse", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The demo (the default): simulated self-calibration, the paper's experiments, figures and
    /// a report in one directory.
    Demo(demo::DemoArgs),
    /// Run a motion program on the simulated cell and write the log (with ground truth).
    Simulate(simulate::SimulateArgs),
    /// Run the self-calibration procedure on a calibration log and write the calibration file.
    Calibrate(calibrate::CalibrateArgs),
    /// Print or check scenario files.
    Scenario(scenario::ScenarioArgs),
    /// Estimate the contact force offline over a log: the observer and every baseline.
    Observe(observe::ObserveArgs),
    /// Write the plan of a motion program for a cell (the reference a controller executes).
    Plan(plan::PlanArgs),
    /// Import a ROS 2 bag (MCAP, sqlite3 or a bag directory) as a log, through a topic map.
    Import(import::ImportArgs),
    /// Score the estimates of `forcefuse observe` against a log's ground truth (SPEC §9).
    Score(score::ScoreArgs),
    /// Monte Carlo error analysis of the calibration: many calibrations and experiments on all
    /// cores over ranges of noise, accelerometers, programs, tool mass and servo bandwidth.
    Study(study::StudyArgs),
}

pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        None => demo::run(&demo::DemoArgs::defaults()),
        Some(Command::Demo(args)) => demo::run(&args),
        Some(Command::Simulate(args)) => simulate::run(&args),
        Some(Command::Scenario(args)) => scenario::run(&args),
        Some(Command::Calibrate(args)) => calibrate::run(&args),
        Some(Command::Observe(args)) => observe::run(&args),
        Some(Command::Plan(args)) => plan::run(&args),
        Some(Command::Import(args)) => import::run(&args),
        Some(Command::Score(args)) => score::run(&args),
        Some(Command::Study(args)) => study::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
