//! `forcefuse observe`: run the observer and every baseline offline over a log.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use forcefuse::calibration::Calibration;
use forcefuse::frames::Axis;
use forcefuse::observer::{ESTIMATE_COLUMNS, estimate_offline, run_observer};

#[derive(clap::Args, Debug)]
pub struct ObserveArgs {
    /// Calibration file (from `forcefuse calibrate`).
    #[arg(long, value_name = "calibration.toml")]
    calibration: PathBuf,
    /// Log to estimate the contact force of (CSV, SPEC §8; `true_` columns are ignored); `-`
    /// reads it from standard input.
    #[arg(value_name = "LOG.csv")]
    log: PathBuf,
    /// Output CSV: `t`, `fx_hat fy_hat fz_hat` (observer, tool frame, N), then each baseline's
    /// `fx_<name> fy_<name> fz_<name>`, then the observer's `status` (integer bit flags) and its
    /// trust per world axis `trust_x trust_y trust_z` (docs/observer.md §8). `-` writes it to
    /// standard output.
    #[arg(short = 'o', long = "output", value_name = "EST.csv")]
    output: PathBuf,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
}

pub fn run(args: &ObserveArgs) -> anyhow::Result<()> {
    super::check_outputs(&[&args.calibration, &args.log], &[&args.output], args.force)?;
    let calibration = Calibration::load(&args.calibration)?;
    for note in calibration.stiffness_notes() {
        eprintln!("note: {note}");
    }
    let (log, _truth) = super::read_log_arg(&args.log)?;
    let estimates = estimate_offline(&log, calibration.observer()?)?;
    let outputs = run_observer(&log, &mut calibration.observer()?)?;

    let mut header = vec!["t".to_string()];
    for (name, _) in &estimates {
        for axis in Axis::ALL {
            header.push(if *name == "observer" {
                format!("f{axis}_hat")
            } else {
                format!("f{axis}_{name}")
            });
        }
    }
    let to_stdout = super::is_stdio(&args.output);
    let sink: Box<dyn Write> = if to_stdout {
        Box::new(std::io::stdout().lock())
    } else {
        Box::new(
            std::fs::File::create(&args.output)
                .with_context(|| format!("creating {}", args.output.display()))?,
        )
    };
    let mut out = std::io::BufWriter::new(sink);
    header.push("status".to_string());
    header.extend(Axis::ALL.iter().map(|axis| format!("trust_{axis}")));
    writeln!(out, "{}", header.join(","))?;
    for k in 0..log.len() {
        write!(out, "{}", log.t[k])?;
        for (_, series) in &estimates {
            let f = series[k];
            write!(out, ",{},{},{}", f.x, f.y, f.z)?;
        }
        let o = &outputs[k];
        write!(
            out,
            ",{},{},{},{}",
            o.status.bits(),
            o.trust.x,
            o.trust.y,
            o.trust.z
        )?;
        writeln!(out)?;
    }
    out.flush()?;
    drop(out);

    // A log made by `simulate --program experiment` carries the online estimate: say whether the
    // offline run reproduces it.
    if let Some(online) = ESTIMATE_COLUMNS
        .iter()
        .map(|c| log.extra(c))
        .collect::<Option<Vec<_>>>()
    {
        let observer = &estimates[0].1;
        let worst = (0..log.len())
            .flat_map(|k| (0..3).map(move |i| (k, i)))
            .map(|(k, i)| (online[i][k] - observer[k][i]).abs())
            .fold(0.0, f64::max);
        // The offline run repeats the online arithmetic exactly (tested bit for bit); only a
        // CSV round trip's last digit may differ.
        if worst <= 1e-9 {
            eprintln!("online estimate in the log reproduced: max |difference| = {worst:e} N");
        } else {
            eprintln!(
                "warning: the log's online estimate (fx_hat fy_hat fz_hat) is NOT reproduced by \
                 this calibration: max |difference| = {worst:e} N (another calibration, or an \
                 edited log)"
            );
        }
    }
    let summary = format!(
        "wrote {} ({} rows; observer and {} baselines)",
        args.output.display(),
        log.len(),
        estimates.len() - 1
    );
    if to_stdout {
        eprintln!("{summary}");
    } else {
        println!("{summary}");
    }
    Ok(())
}
