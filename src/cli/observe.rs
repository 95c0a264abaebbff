//! `forcefuse observe`: run the observer and every baseline offline over a log.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use forcefuse::frames::Axis;
use forcefuse::log::resample::resample;
use forcefuse::observer::{
    ESTIMATE_COLUMNS, OfflineError, check_sample_period, estimate_offline_resampled,
    run_observer_resampled,
};

#[derive(clap::Args, Debug)]
pub struct ObserveArgs {
    /// Calibration file (from `forcefuse calibrate`); `-` reads it from standard input (then the
    /// log must be a file).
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
    /// Overwrite the outputs if they exist.
    #[arg(long)]
    force: bool,
    /// Resample a log recorded at another sample period onto the calibration's before
    /// estimating (without it such a log is refused). Downsampling: each measured signal is
    /// averaged over one calibration period around the new instant (anti-alias); upsampling:
    /// linear interpolation; references are averaged over their hold (zero-order hold), `phase`
    /// is held (last value at or before), the orientation is a normalised quaternion
    /// interpolation. The output is on the new grid
    /// (`t₀ + i·h`, h the calibration's period); docs/reliability.md has the details.
    #[arg(long)]
    resample: bool,
    /// With --resample: also write the resampled log (ground truth included, on the same grid
    /// as the output), e.g. for `forcefuse score`. `-` writes it to standard output.
    #[arg(long, value_name = "LOG.csv", requires = "resample")]
    resampled_log: Option<PathBuf>,
}

pub fn run(args: &ObserveArgs) -> anyhow::Result<()> {
    let outputs: Vec<&Path> = std::iter::once(args.output.as_path())
        .chain(args.resampled_log.as_deref())
        .collect();
    super::check_outputs(&[&args.calibration, &args.log], &outputs, args.force)?;
    let calibration = super::load_calibration_arg(&args.calibration)?;
    for note in calibration.stiffness_notes() {
        eprintln!("note: {note}");
    }
    let (log, truth) = super::read_log_arg(&args.log)?;
    let h = calibration.sample_period_s;
    let mut resampled_from = None;
    // Rows whose signals the resampler interpolated (upsampling): the observer coasts through them.
    let mut interpolated = Vec::new();
    // The log and truth to write for --resampled-log (after the estimates: nothing is left
    // behind when estimation fails).
    let (log, truth) = match check_sample_period(&log, h) {
        Ok(()) if args.resample => {
            eprintln!(
                "note: --resample: {} is already at the calibration's sample period {h} s; \
                 not resampled",
                args.log.display()
            );
            (log, truth)
        }
        Ok(()) => (log, truth),
        Err(OfflineError::SamplePeriod { log_s, .. }) if args.resample => {
            let out = resample(&log, truth.as_ref(), h)
                .with_context(|| format!("resampling {}", args.log.display()))?;
            eprintln!(
                "resampled {} from {log_s:.6} s ({} rows) onto the calibration's {h} s grid \
                 ({} rows, t = t0 + i·{h} s; measured signals: {}; references averaged over \
                 their hold, phase held): the output is on the new grid",
                args.log.display(),
                log.len(),
                out.log.len(),
                out.method.describe()
            );
            resampled_from = Some(log_s);
            interpolated = out.interpolated;
            (out.log, out.truth)
        }
        Err(e @ OfflineError::SamplePeriod { .. }) => {
            return Err(anyhow::Error::new(e).context(format!(
                "{}: pass --resample to resample it onto the calibration's sample period",
                args.log.display()
            )));
        }
        Err(e) => {
            return Err(anyhow::Error::new(e).context(format!("reading {}", args.log.display())));
        }
    };
    let observer = || match resampled_from {
        Some(log_s) => calibration.observer_for_log_period(log_s),
        None => calibration.observer(),
    };
    let estimates = estimate_offline_resampled(&log, observer()?, &interpolated)?;
    let outputs = run_observer_resampled(&log, &mut observer()?, &interpolated)?;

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
    // When standard output carries a CSV (the estimates or the resampled log), the summary goes
    // to standard error.
    let stdout_taken = to_stdout || args.resampled_log.as_deref().is_some_and(super::is_stdio);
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
    if let Some(path) = &args.resampled_log {
        super::write_log_arg(path, &log, truth.as_ref(), args.force)?;
        eprintln!("wrote the resampled log {}", path.display());
    }

    // A log made by `simulate --program experiment` carries the online estimate: say whether the
    // offline run reproduces it (not after resampling: it was computed on the original grid).
    if resampled_from.is_some() && ESTIMATE_COLUMNS.iter().all(|c| log.extra(c).is_some()) {
        eprintln!(
            "note: the log's online estimate (fx_hat fy_hat fz_hat) is not compared: the log was \
             resampled"
        );
    } else if let Some(online) = ESTIMATE_COLUMNS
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
    let grid = match resampled_from {
        Some(from) => format!(", on the calibration's {h} s grid, resampled from {from:.6} s"),
        None => String::new(),
    };
    let summary = format!(
        "wrote {} ({} rows{grid}; observer and {} baselines)",
        args.output.display(),
        log.len(),
        estimates.len() - 1
    );
    if stdout_taken {
        eprintln!("{summary}");
    } else {
        println!("{summary}");
    }
    Ok(())
}
