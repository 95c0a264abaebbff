//! `forcefuse score`: SPEC §9 metrics of the estimates `forcefuse observe` wrote, against the
//! ground truth (`true_` columns) of the log they were computed from.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use forcefuse::experiment::{EstimatorScore, axis_of_interest, score_estimate};
use forcefuse::metrics::Phase;
use forcefuse::program::Approach;
use nalgebra::Vector3;
use serde::Serialize;

#[derive(clap::Args, Debug)]
pub struct ScoreArgs {
    /// Experiment log with ground truth (`true_fx true_fy true_fz`, tool frame, N) and a `phase`
    /// column (`cruise`, `contact`): a free-contact or experiment run.
    #[arg(value_name = "LOG.csv")]
    log: PathBuf,
    /// Estimates of that log, as `forcefuse observe` writes them (`t`, then `fx_hat fy_hat
    /// fz_hat` for the observer and `fx_<name> fy_<name> fz_<name>` per baseline); `-` reads
    /// them from standard input (`observe … -o - | score LOG.csv -`).
    #[arg(value_name = "EST.csv")]
    estimates: PathBuf,
    /// Approach of the experiment: x, y, z or oblique (its axis of interest is scored).
    #[arg(long)]
    approach: Approach,
    /// Also write the scores as JSON; `-` writes it to standard output (the table then goes to
    /// standard error).
    #[arg(long, value_name = "OUT.json")]
    json: Option<PathBuf>,
    /// Overwrite the JSON output if it exists.
    #[arg(long)]
    force: bool,
}

/// What `--json` writes.
#[derive(Serialize)]
struct ScoreReport<'a> {
    /// The log scored.
    log: &'a Path,
    /// The estimates file.
    estimates: &'a Path,
    /// The approach as given (`x`, `y`, `z`, `oblique`).
    approach: String,
    /// Contact onset of the true force, s.
    t_on_s: f64,
    /// One score per estimator, in the file's order.
    estimators: &'a [EstimatorScore],
}

/// Tolerance on the estimates' time stamps against the log's, s.
const TIME_TOLERANCE_S: f64 = 1e-9;

/// The named estimates of an `observe` output (tool frame, N) and their time stamps (s).
type EstimateFile = (Vec<f64>, Vec<(String, Vec<Vector3<f64>>)>);

/// Reads an `observe` output: `t`, then triples `fx_<s> fy_<s> fz_<s>` (`_hat`: the observer).
fn read_estimates(path: &Path) -> anyhow::Result<EstimateFile> {
    let input: Box<dyn std::io::Read> = if super::is_stdio(path) {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?)
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(input);
    let mut header: Vec<String> = reader.headers()?.iter().map(str::to_string).collect();
    // The observer's status and trust columns (the last four) are not estimates.
    let observer_columns = ["status", "trust_x", "trust_y", "trust_z"];
    let estimate_columns = if header.len() >= 4 && header[header.len() - 4..] == observer_columns {
        header.len() - 4
    } else {
        header.len()
    };
    header.truncate(estimate_columns);
    if header.first().map(String::as_str) != Some("t") || !(header.len() - 1).is_multiple_of(3) {
        bail!(
            "{}: expected the columns `t` and then triples fx_<name>,fy_<name>,fz_<name> (the \
             output of `forcefuse observe`, optionally ending with status,trust_x,trust_y,trust_z), got {}",
            path.display(),
            header.join(",")
        );
    }
    let mut names = Vec::new();
    for triple in header[1..].chunks(3) {
        let suffix = triple[0].strip_prefix("fx_").unwrap_or("");
        let expected = [
            format!("fx_{suffix}"),
            format!("fy_{suffix}"),
            format!("fz_{suffix}"),
        ];
        if suffix.is_empty() || triple != expected {
            bail!(
                "{}: columns {} are not a triple fx_<name>,fy_<name>,fz_<name>",
                path.display(),
                triple.join(",")
            );
        }
        names.push(if suffix == "hat" { "observer" } else { suffix }.to_string());
    }
    let mut t = Vec::new();
    let mut series: Vec<Vec<Vector3<f64>>> = vec![Vec::new(); names.len()];
    for (row, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("{}: data row {}", path.display(), row + 1))?;
        let value = |col: usize| -> anyhow::Result<f64> {
            let cell = record.get(col).unwrap_or("");
            match cell.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => bail!(
                    "{}: data row {}, column {}: `{cell}` is not a finite number",
                    path.display(),
                    row + 1,
                    header[col]
                ),
            }
        };
        t.push(value(0)?);
        for (i, s) in series.iter_mut().enumerate() {
            let c = 1 + 3 * i;
            s.push(Vector3::new(value(c)?, value(c + 1)?, value(c + 2)?));
        }
    }
    Ok((t, names.into_iter().zip(series).collect()))
}

/// A number with `digits` decimals, or `—`.
fn cell(value: Option<f64>, digits: usize) -> String {
    value.map_or_else(|| "—".to_string(), |v| format!("{v:.digits$}"))
}

/// The scores as a text table (one row per estimator; N on the axis of interest, ms).
fn table(scores: &[EstimatorScore]) -> String {
    let mut out = format!(
        "{:<12} {:>9} {:>11} {:>9} {:>9} {:>10} {:>12} {:>13}\n",
        "estimator",
        "free_rms",
        "trans_rms",
        "cont_rms",
        "hf_noise",
        "onset_ms",
        "cruise_bias",
        "contact_bias"
    );
    for s in scores {
        let m = &s.metrics;
        out += &format!(
            "{:<12} {:>9} {:>11} {:>9} {:>9} {:>10} {:>12} {:>13}\n",
            s.name,
            cell(m.rms_n(Phase::Free), 4),
            cell(m.rms_n(Phase::Transition), 4),
            cell(m.rms_n(Phase::Contact), 4),
            cell(m.hf_noise_axis_n(), 4),
            cell(m.onset_delay_s.map(|d| 1e3 * d), 1),
            cell(Some(s.bias.cruise_mean_n), 4),
            cell(Some(s.bias.steady_contact_mean_n), 4),
        );
    }
    out
}

pub fn run(args: &ScoreArgs) -> anyhow::Result<()> {
    let outputs: Vec<&Path> = args.json.iter().map(PathBuf::as_path).collect();
    super::check_outputs(&[&args.log, &args.estimates], &outputs, args.force)?;
    let (log, truth) = super::read_log_arg(&args.log)?;
    let Some(truth) = truth else {
        bail!(
            "{} has no ground truth (`true_fx true_fy true_fz`): only a simulated log can be scored",
            args.log.display()
        );
    };
    let (t, estimates) = read_estimates(&args.estimates)?;
    if t.len() != log.len() {
        bail!(
            "{} has {} rows, the log {} has {}: score the estimates of this very log",
            args.estimates.display(),
            t.len(),
            args.log.display(),
            log.len()
        );
    }
    if let Some(k) = (0..t.len()).find(|&k| (t[k] - log.t[k]).abs() > TIME_TOLERANCE_S) {
        bail!(
            "{} data row {}: t = {} s, the log's is {} s: score the estimates of this very log",
            args.estimates.display(),
            k + 1,
            t[k],
            log.t[k]
        );
    }
    let scores = estimates
        .iter()
        .map(|(name, est)| score_estimate(&log, &truth, args.approach, name, est))
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| format!("scoring {}", args.estimates.display()))?;
    let Some(first) = scores.first() else {
        bail!("{} holds no estimate", args.estimates.display());
    };
    let approach = approach_name(args.approach);
    let json_to_stdout = args.json.as_deref().is_some_and(super::is_stdio);
    let mut text = format!(
        "approach {approach}: tool axis {}, contact onset t_on = {:.4} s; RMS, HF noise (> {} Hz, \
         contact) and biases in N on that axis, onset delay in ms\n",
        axis_of_interest(args.approach),
        first.metrics.t_on_s,
        first.metrics.config.hf_cutoff_hz
    );
    text += &table(&scores);
    if json_to_stdout {
        eprint!("{text}");
    } else {
        print!("{text}");
    }
    if let Some(path) = &args.json {
        let report = ScoreReport {
            log: &args.log,
            estimates: &args.estimates,
            approach,
            t_on_s: first.metrics.t_on_s,
            estimators: &scores,
        };
        let text = serde_json::to_string_pretty(&report)? + "\n";
        if json_to_stdout {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            out.write_all(text.as_bytes())
                .and_then(|()| out.flush())
                .context("writing the JSON to standard output")?;
        } else {
            std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    Ok(())
}

/// The command-line name of `approach`.
fn approach_name(approach: Approach) -> String {
    match approach {
        Approach::Axis(axis) => axis.to_string(),
        Approach::Oblique { .. } => "oblique".to_string(),
    }
}
