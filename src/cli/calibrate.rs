//! `forcefuse calibrate`: the self-calibration procedure on a recorded calibration log.

use std::path::PathBuf;

use anyhow::{Context, bail};
use forcefuse::calibration::{CalibrationSettings, StiffnessSource, calibrate, render_report};
use forcefuse::frames::Axis;

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Calibration log (CSV). `true_` columns, if any, are never read. `-` reads it from
    /// standard input.
    #[arg(value_name = "LOG.csv")]
    log: PathBuf,
    /// Output calibration file (TOML); `-` writes it to standard output (the summary and the
    /// warnings then go to standard error).
    #[arg(short = 'o', long = "output", value_name = "calibration.toml")]
    output: PathBuf,
    /// Also write the Markdown calibration report here; `-` writes it to standard output (not
    /// together with `-o -`).
    #[arg(long, value_name = "report.md")]
    report: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
    /// Servo stiffness (N/m) for axes the log has no contact phase for.
    #[arg(long, value_name = "N_PER_M")]
    servo_stiffness: Option<f64>,
    /// Number of accelerometers the cell carries; a log with another count is refused.
    #[arg(long, value_name = "N")]
    accelerometers: Option<usize>,
}

pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let outputs: Vec<&std::path::Path> = std::iter::once(args.output.as_path())
        .chain(args.report.as_deref())
        .collect();
    if super::is_stdio(&args.output) && args.report.as_deref().is_some_and(super::is_stdio) {
        bail!(
            "`-o -` and `--report -` would both write to standard output: write the calibration \
             or the report to a file"
        );
    }
    super::check_outputs(&[&args.log], &outputs, args.force)?;
    // Whatever goes to standard output is the calibration or the report alone: the summary
    // then goes to standard error.
    let to_stdout = outputs.iter().any(|p| super::is_stdio(p));
    let say = |line: String| {
        if to_stdout {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    };
    // The ground truth a simulated log carries is dropped here, unread.
    let (log, _) = super::read_log_arg(&args.log)?;
    let settings = CalibrationSettings {
        servo_stiffness_n_per_m: args.servo_stiffness,
        expected_accelerometers: args.accelerometers,
        ..CalibrationSettings::default()
    };
    let (cal, prov) = calibrate(&log, &settings)
        .with_context(|| format!("calibrating from {}", args.log.display()))?;
    if let Some(k) = args.servo_stiffness {
        let given: Vec<&str> = Axis::ALL
            .map(Axis::name)
            .into_iter()
            .zip(prov.stiffness_source)
            .filter(|(_, s)| *s == StiffnessSource::Given)
            .map(|(a, _)| a)
            .collect();
        if given.is_empty() {
            eprintln!(
                "note: --servo-stiffness {k} ignored: the log's contact phases give the stiffness"
            );
        } else {
            eprintln!(
                "using --servo-stiffness {k} N/m for axis {} (no contact phase in the log)",
                given.join(", ")
            );
        }
    }
    if super::is_stdio(&args.output) {
        write_stdout(&cal.to_toml()).context("writing the calibration to standard output")?;
        say("wrote the calibration to standard output".to_string());
    } else {
        cal.save(&args.output, args.force)?;
        say(format!("wrote {}", args.output.display()));
    }
    if let Some(path) = &args.report {
        let report = render_report(&cal, &prov);
        if super::is_stdio(path) {
            write_stdout(&report).context("writing the report to standard output")?;
            say("wrote the report to standard output".to_string());
        } else {
            std::fs::write(path, report).with_context(|| format!("writing {}", path.display()))?;
            say(format!("wrote {}", path.display()));
        }
    }
    say(format!(
        "mass {:.4} ± {:.4} kg, robot time {:.1} s (paper: ~40 s), OE validation fit {:.3} / {:.3} / {:.3} %",
        cal.mass_kg,
        cal.mass_std_kg,
        cal.robot_time_s,
        cal.axis.x.oe_fit_percent,
        cal.axis.y.oe_fit_percent,
        cal.axis.z.oe_fit_percent
    ));
    for w in &cal.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// Write `text` to standard output and flush it.
fn write_stdout(text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()
}
