//! `forcefuse simulate`: run a motion program on the simulated cell, write the log, print a
//! per-phase summary.

use std::path::PathBuf;

use anyhow::{Context, bail};
use forcefuse::experiment::{ExperimentOptions, run_simulated};
use forcefuse::log::{Log, Truth, write_log};
use forcefuse::program::{
    Approach, CalibrationOptions, CalibrationProgram, FreeContact, FreeContactOptions, Schedule,
};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use nalgebra::Vector3;

/// Which motion program to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgramKind {
    /// The self-calibration program (SPEC §5): 45.1 s of robot time on the default cell.
    Calibration,
    /// The compact calibration program: pose B first, 14.9 s on the default cell
    /// (docs/plans.md).
    CalibrationCompact,
    /// Free motion at 300 mm/s, impact on a screen, motion in contact (position controlled).
    FreeContact,
    /// The paper's experiment: free-contact under impedance control with the observer in the
    /// loop (needs --calibration); the log carries the online estimate `fx_hat fy_hat fz_hat`.
    Experiment,
}

impl ProgramKind {
    /// The calibration schedule of a calibration program (the long one otherwise).
    pub fn schedule(self) -> Schedule {
        if self == ProgramKind::CalibrationCompact {
            Schedule::Compact
        } else {
            Schedule::Long
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// Scenario file (default: the embedded default cell, scenarios/default.toml).
    #[arg(long, value_name = "S.toml")]
    scenario: Option<PathBuf>,
    /// Motion program.
    #[arg(long, value_enum)]
    program: ProgramKind,
    /// Approach of the free-contact or experiment program: x, y, z or oblique (30° from the
    /// tool z axis).
    #[arg(long)]
    axis: Option<Approach>,
    /// Calibration file for --program experiment (from `forcefuse calibrate`); `-` reads it
    /// from standard input.
    #[arg(long, value_name = "calibration.toml")]
    calibration: Option<PathBuf>,
    /// For --program experiment: the stiffest environment (N/m) the impedance loop must stay
    /// damped on; the target damping is raised where needed (default: the paper's controller
    /// as published, damped (ζ ≥ 0.2) up to ≈ 13 kN/m on the default servo).
    #[arg(long, value_name = "N_PER_M")]
    environment_stiffness: Option<f64>,
    /// Calibration without the contact phases (a cell without screens).
    #[arg(long)]
    no_contact: bool,
    /// Noise seed (overrides the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
    /// Output log (CSV); `-` writes it to standard output (the summary then goes to standard
    /// error).
    #[arg(short = 'o', long = "output", value_name = "LOG.csv")]
    output: PathBuf,
}

pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    let inputs: Vec<&std::path::Path> = args
        .scenario
        .iter()
        .chain(&args.calibration)
        .map(PathBuf::as_path)
        .collect();
    super::check_outputs(&inputs, &[&args.output], args.force)?;
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::paper_default(),
    };
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    let tool_tip = Vector3::from(scenario.tool.tip_offset_m);
    if args.calibration.is_some() && args.program != ProgramKind::Experiment {
        bail!("--calibration applies to --program experiment only");
    }
    if args.environment_stiffness.is_some() && args.program != ProgramKind::Experiment {
        bail!("--environment-stiffness applies to --program experiment only");
    }
    let (log, truth, duration_s) = match args.program {
        ProgramKind::Calibration | ProgramKind::CalibrationCompact => {
            if args.axis.is_some() {
                bail!("--axis applies to --program free-contact and experiment only");
            }
            let options = CalibrationOptions {
                contact: !args.no_contact,
                tool_tip,
                schedule: args.program.schedule(),
                ..CalibrationOptions::default()
            };
            let run = simulate(&scenario, |start, h| {
                CalibrationProgram::new(start, h, &options)
            })?;
            (run.log, run.truth, run.summary.duration_s)
        }
        ProgramKind::FreeContact | ProgramKind::Experiment => {
            if args.no_contact {
                bail!("--no-contact applies to --program calibration only");
            }
            let Some(approach) = args.axis else {
                bail!("this program needs --axis x|y|z|oblique");
            };
            if args.program == ProgramKind::FreeContact {
                let options = FreeContactOptions {
                    tool_tip,
                    ..FreeContactOptions::approach(approach)
                };
                let run = simulate(&scenario, |start, h| FreeContact::new(start, h, &options))?;
                (run.log, run.truth, run.summary.duration_s)
            } else {
                let Some(path) = &args.calibration else {
                    bail!("--program experiment needs --calibration calibration.toml");
                };
                let calibration = super::load_calibration_arg(path)?;
                for note in calibration.stiffness_notes() {
                    eprintln!("note: {note}");
                }
                let mut options = ExperimentOptions::paper(approach);
                options.trajectory.tool_tip = tool_tip;
                if let Some(k) = args.environment_stiffness {
                    options.impedance.max_environment_stiffness_n_per_m = k;
                }
                impedance_notes(&calibration, &options, scenario.screen.stiffness_n_per_m)?;
                let run = run_simulated(&scenario, &calibration, &options)?;
                (run.log, run.truth, run.duration_s)
            }
        }
    };
    if super::is_stdio(&args.output) {
        forcefuse::log::write_log_to(std::io::stdout().lock(), &log, Some(&truth))
            .context("writing the log to stdout")?;
        // Standard output carries the log: the summary goes to standard error.
        print_summary(
            &mut std::io::stderr(),
            &log,
            &truth,
            duration_s,
            &args.output,
        );
    } else {
        write_log(&args.output, &log, Some(&truth), args.force)
            .with_context(|| format!("writing {}", args.output.display()))?;
        print_summary(
            &mut std::io::stdout(),
            &log,
            &truth,
            duration_s,
            &args.output,
        );
    }
    Ok(())
}

/// Per-phase statistics for the summary table.
struct PhaseStats {
    name: String,
    start: f64,
    duration: f64,
    mean_sensor: f64,
    mean_contact: f64,
    peak_contact: f64,
    peak_accel: f64,
}

fn vector_column<'a>(truth: &'a Truth, prefix: &str) -> Option<[&'a [f64]; 3]> {
    Some([
        truth.column(&format!("{prefix}x"))?,
        truth.column(&format!("{prefix}y"))?,
        truth.column(&format!("{prefix}z"))?,
    ])
}

fn phase_stats(log: &Log, truth: &Truth, h: f64) -> Vec<PhaseStats> {
    let accel = vector_column(truth, "true_a");
    log.segments()
        .into_iter()
        .map(|seg| {
            let rows = seg.start..seg.end;
            let n = rows.len() as f64;
            let mean_sensor = rows.clone().map(|k| log.force[k].norm()).sum::<f64>() / n;
            let contact = rows.clone().map(|k| truth.contact_force[k].norm());
            let mean_contact = contact.clone().sum::<f64>() / n;
            let peak_contact = contact.fold(0.0, f64::max);
            let peak_accel = accel.map_or(f64::NAN, |a| {
                rows.clone()
                    .map(|k| Vector3::new(a[0][k], a[1][k], a[2][k]).norm())
                    .fold(0.0, f64::max)
            });
            PhaseStats {
                name: seg.name,
                start: log.t[seg.start],
                duration: n * h,
                mean_sensor,
                mean_contact,
                peak_contact,
                peak_accel,
            }
        })
        .collect()
}

fn print_summary(
    out: &mut dyn std::io::Write,
    log: &Log,
    truth: &Truth,
    duration_s: f64,
    output: &std::path::Path,
) {
    let rows = log.len();
    let h = if rows > 0 {
        duration_s / rows as f64
    } else {
        0.0
    };
    let _ = writeln!(
        out,
        "wrote {} ({} rows); program duration {:.3} s of robot time",
        output.display(),
        rows,
        duration_s
    );
    let _ = writeln!(
        out,
        "{:<14} {:>8} {:>8} {:>10} {:>10} {:>10} {:>11}",
        "phase", "start_s", "dur_s", "mean|u|_N", "mean|F|_N", "peak|F|_N", "peak|a|_m/s2"
    );
    for p in phase_stats(log, truth, h) {
        let _ = writeln!(
            out,
            "{:<14} {:>8.3} {:>8.3} {:>10.2} {:>10.2} {:>10.2} {:>11.3}",
            p.name,
            p.start,
            p.duration,
            p.mean_sensor,
            p.mean_contact,
            p.peak_contact,
            p.peak_accel
        );
    }
}

/// Prints what the impedance controller runs: its damping where it was raised, how stiff an
/// environment its contact loop stays damped on, and a warning when the simulated screen is
/// stiffer than that.
fn impedance_notes(
    calibration: &forcefuse::calibration::Calibration,
    options: &ExperimentOptions,
    screen_stiffness: f64,
) -> anyhow::Result<()> {
    use forcefuse::ImpedanceController;
    use forcefuse::observer::AxisObserver;
    let observer = calibration.observer()?;
    let designs = observer.axes().each_ref().map(AxisObserver::design);
    let controller = ImpedanceController::new(designs, &options.impedance)?;
    let settings = &options.impedance;
    let mut limit = f64::INFINITY;
    for (axis, name) in controller.axes().iter().zip(["x", "y", "z"]) {
        if axis.damping_ns_per_m() > settings.damping_ns_per_m {
            eprintln!(
                "note: impedance {name}: target damping raised from {:.0} to {:.0} N·s/m so the \
                 contact loop stays damped (ζ ≥ {}) up to {:.0} N/m",
                settings.damping_ns_per_m,
                axis.damping_ns_per_m(),
                settings.min_contact_damping_ratio,
                settings.max_environment_stiffness_n_per_m
            );
        }
        limit = limit.min(axis.damped_up_to_n_per_m());
    }
    if screen_stiffness > limit {
        eprintln!(
            "warning: the scenario's screen ({screen_stiffness:.0} N/m) is stiffer than the \
             impedance loop stays damped on ({limit:.0} N/m, ζ ≥ {}): expect the tool to bounce; \
             pass --environment-stiffness {screen_stiffness:.0}",
            settings.min_contact_damping_ratio
        );
    }
    Ok(())
}
