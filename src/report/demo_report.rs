//! The demo's Markdown report (`report.md`) and its one-screen summary, rendered from the
//! `metrics.json` data, the calibration file and the scenario it was run on.

use std::path::Path;

use super::{ReportError, format_value, markdown_table};
use crate::calibration::Calibration;
use crate::demo::{
    BesideMetrics, CalibrationErrors, DemoMetrics, EstimatorSummary, ExperimentMetrics, files,
};
use crate::experiment::EstimatorScore;
use crate::frames::Axis;
use crate::metrics::Phase;
use crate::scenario::Scenario;

/// The worst servo-stiffness error as text (`—` without a contact phase).
fn stiffness_text(e: &CalibrationErrors) -> String {
    e.stiffness_relative_worst
        .map_or("— (no contact phase)".to_string(), |v| {
            format!("{:.2} %", v * 100.0)
        })
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    format_value(v, decimals)
}

fn ms(v: Option<f64>) -> String {
    format_value(v.map(|s| s * 1e3), 0)
}

/// The estimators' table of one experiment (axis of interest).
fn experiment_table(e: &ExperimentMetrics) -> Result<String, ReportError> {
    let headers = [
        "estimator",
        "free RMS (N)",
        "transition RMS (N)",
        "contact RMS (N)",
        "HF noise > 25 Hz (N)",
        "onset delay (ms)",
        "cruise bias (N)",
        "steady-contact bias (N)",
    ];
    let rows: Vec<Vec<String>> = e
        .summary
        .iter()
        .map(|s| {
            vec![
                estimator_label(&s.name).to_string(),
                opt(s.free_rms_n, 3),
                opt(s.transition_rms_n, 3),
                opt(s.contact_rms_n, 3),
                opt(s.hf_noise_n, 3),
                ms(s.onset_delay_s),
                opt(Some(s.cruise_bias_n), 3),
                opt(Some(s.steady_contact_bias_n), 3),
            ]
        })
        .collect();
    markdown_table(&headers, &rows)
}

/// Human name of an estimator.
pub fn estimator_label(name: &str) -> &str {
    match name {
        "observer" => "observer (ours)",
        "raw" => "raw u − b",
        "naive" => "naive u − b − m·f̂₁",
        "naive_fused" => "naive-fused (all accelerometers)",
        "lowpass" => "low-pass 20 Hz of naive-fused",
        other => other,
    }
}

/// The calibrated parameters against the scenario's truth.
fn calibration_table(cal: &Calibration, s: &Scenario) -> Result<String, ReportError> {
    let pm = |v: f64, sd: f64, d: usize| format!("{v:.d$} ± {sd:.d$}");
    let mut rows: Vec<Vec<String>> = vec![vec![
        "tool mass m (kg)".into(),
        pm(cal.mass_kg, cal.mass_std_kg, 4),
        format!("{:.4}", s.tool.mass_kg),
    ]];
    for i in 0..3 {
        rows.push(vec![
            format!("force bias b{} (N)", Axis::ALL[i]),
            pm(cal.force_bias_n[i], cal.force_bias_std_n[i], 3),
            format!("{:.3}", s.force_sensor.bias_n[i]),
        ]);
    }
    for (j, (a, t)) in cal.accelerometer.iter().zip(&s.accelerometer).enumerate() {
        for i in 0..3 {
            let n = Axis::ALL[i];
            rows.push(vec![
                format!("accelerometer {} sensitivity {n} (V/(m/s²))", j + 1),
                pm(
                    a.sensitivity_v_per_mps2[i],
                    a.sensitivity_std_v_per_mps2[i],
                    5,
                ),
                format!("{:.5}", t.sensitivity_v_per_mps2[i]),
            ]);
        }
        for i in 0..3 {
            let n = Axis::ALL[i];
            rows.push(vec![
                format!("accelerometer {} offset {n} (V)", j + 1),
                pm(a.offset_v[i], a.offset_std_v[i], 4),
                format!("{:.4}", t.offset_v[i]),
            ]);
        }
    }
    for (i, a) in cal.axis.as_array().iter().enumerate() {
        let n = Axis::ALL[i];
        let wn = std::f64::consts::TAU * s.robot.natural_freq_hz[i];
        let k = s.robot.effective_mass_kg[i] * wn * wn;
        rows.push(vec![
            format!("servo stiffness {n} (N/m)"),
            match (a.servo_stiffness_n_per_m, a.servo_stiffness_std_n_per_m) {
                (Some(v), Some(sd)) => pm(v, sd, 0),
                (Some(v), None) => format!("{v:.0}"),
                _ => "—".into(),
            },
            format!("{k:.0}"),
        ]);
        rows.push(vec![
            format!("OE validation fit {n} (%)"),
            format!("{:.3}", a.oe_fit_percent),
            "—".into(),
        ]);
    }
    markdown_table(&["parameter", "estimate ± std", "scenario truth"], &rows)
}

/// Appends `s` and a newline to `md`.
fn push(md: &mut String, s: &str) {
    md.push_str(s);
    md.push('\n');
}

/// The text of `report.md`: what was done, the calibration of `calibration` against `scenario`,
/// the experiments' tables and figures, and the times, from the `metrics.json` content.
///
/// With `beside` (the metrics of the cell run beside this one, `metrics.beside` naming its
/// directory), a section sets the two cells' observer against naive-fused side by side.
pub fn report_markdown(
    metrics: &DemoMetrics,
    calibration: &Calibration,
    scenario: &Scenario,
    beside: Option<&DemoMetrics>,
) -> Result<String, ReportError> {
    let mut md = String::new();
    push_introduction(&mut md, metrics);
    push_calibration(&mut md, metrics, calibration, scenario)?;
    push_experiments(&mut md, metrics)?;
    if let (Some(other), Some(place)) = (beside, &metrics.beside) {
        push_beside(&mut md, metrics, other, place)?;
    }
    push_times(&mut md, metrics)?;
    Ok(md)
}

/// One estimator's score in an experiment, by name.
fn score<'a>(e: &'a ExperimentMetrics, name: &str) -> Option<&'a EstimatorScore> {
    e.scores.iter().find(|s| s.name == name)
}

/// The observer's RMS against naive-fused's in `phase` of `e`: on the axis of interest
/// (observer N, naive-fused N, ratio) and the largest ratio over the three tool axes.
fn phase_ratio(e: &ExperimentMetrics, phase: Phase) -> Option<(f64, f64, f64, f64)> {
    let obs = score(e, "observer")?.metrics.phase(phase)?;
    let nf = score(e, "naive_fused")?.metrics.phase(phase)?;
    let worst = Axis::ALL
        .iter()
        .map(|&a| obs.rms_n.get(a) / nf.rms_n.get(a))
        .fold(f64::NEG_INFINITY, f64::max);
    let (o, n) = (obs.rms_n.get(e.axis), nf.rms_n.get(e.axis));
    Some((o, n, o / n, worst))
}

/// The observer's high-frequency noise in contact below naive-fused's, dB: on the axis of
/// interest and the least over the three tool axes.
fn hf_below_db(e: &ExperimentMetrics) -> Option<(f64, f64)> {
    let obs = score(e, "observer")?.metrics.hf_noise_n?;
    let nf = score(e, "naive_fused")?.metrics.hf_noise_n?;
    let db = |a: Axis| 20.0 * (nf.get(a) / obs.get(a)).log10();
    let least = Axis::ALL
        .iter()
        .map(|&a| db(a))
        .fold(f64::INFINITY, f64::min);
    Some((db(e.axis), least))
}

/// One cell's two columns of the side-by-side table for `phase` (`None`: the HF row).
fn beside_cells(e: Option<&ExperimentMetrics>, phase: Option<Phase>) -> [String; 2] {
    let dash = || ["—".to_string(), "—".to_string()];
    let Some(e) = e else { return dash() };
    match phase {
        Some(p) => phase_ratio(e, p).map_or_else(dash, |(o, n, r, w)| {
            [format!("{o:.3} / {n:.3}"), format!("{r:.2} · {w:.2}")]
        }),
        None => hf_below_db(e).map_or_else(dash, |(axis, least)| {
            ["—".to_string(), format!("{axis:.1} dB · {least:.1} dB")]
        }),
    }
}

/// The cell run beside this one: its calibration in one line, then every experiment's
/// observer/naive-fused on both cells, side by side.
fn push_beside(
    md: &mut String,
    metrics: &DemoMetrics,
    other: &DemoMetrics,
    place: &BesideMetrics,
) -> Result<(), ReportError> {
    push(
        md,
        "## Beside: the same experiments on a second cell
",
    );
    let e = &other.calibration.errors;
    push(
        md,
        &format!(
            "The same calibration program and experiments, with the same seed, on the \
             second cell, {} (files in [`{}/`]({}/), report [`{}`]({})). Its calibration against its \
             scenario: mass error {:+.3} %, worst servo-stiffness error {}, OE validation fit \
             ≥ {:.2} %.\n\n\
             Observer against naive-fused (`u − b − m·f̂`, all accelerometers): RMS on the \
             experiment's axis of interest, observer / naive-fused (N), then the ratio on that \
             axis · the largest ratio over the three tool axes (the \"never worse\" bar is \
             ≤ 1 on every axis); the HF row gives how far the observer's noise above 25 Hz in \
             contact lies below naive-fused's, on the axis · the least over the axes. This \
             cell: {}.\n",
            other.scenario,
            place.dir,
            place.dir,
            place.report,
            place.report,
            e.mass_relative * 100.0,
            stiffness_text(e),
            e.oe_validation_fit_worst_percent,
            metrics.scenario,
        ),
    );
    let headers = [
        "experiment".to_string(),
        "phase".to_string(),
        "this cell: obs / nf (N)".to_string(),
        "ratio (axis · worst)".to_string(),
        format!("{}: obs / nf (N)", place.dir),
        "ratio (axis · worst)".to_string(),
    ];
    let phases = [
        ("free", Some(Phase::Free)),
        ("transition", Some(Phase::Transition)),
        ("contact", Some(Phase::Contact)),
        ("HF below nf", None),
    ];
    let mut rows = Vec::new();
    for exp in &metrics.experiments {
        let theirs = other
            .experiments
            .iter()
            .find(|o| o.approach == exp.approach);
        for (k, (label, phase)) in phases.iter().enumerate() {
            let [a, b] = beside_cells(Some(exp), *phase);
            let [c, d] = beside_cells(theirs, *phase);
            let name = if k == 0 {
                format!("{} ({})", exp.approach, exp.axis.name())
            } else {
                String::new()
            };
            rows.push(vec![name, label.to_string(), a, b, c, d]);
        }
    }
    push(md, &markdown_table(&headers, &rows)?);
    if !other.calibration.warnings.is_empty() {
        push(md, "\nWarnings of that cell's calibration:\n");
        for w in &other.calibration.warnings {
            push(md, &format!("- {w}"));
        }
    }
    push(md, "");
    Ok(())
}

/// The title, the reproduce command and what was done.
fn push_introduction(md: &mut String, metrics: &DemoMetrics) {
    push(md, "# forcefuse demo report\n");
    push(
        md,
        &format!(
            "Reproduce with `{}` (or `cargo run --release -- {}`).\n",
            metrics.command,
            metrics.command.trim_start_matches("forcefuse ")
        ),
    );
    push(md, "## What was done\n");
    push(
        md,
        &format!(
            "1. The self-calibration motion program (SPEC §5: poses A and B, plus pose C with the \
             tool y axis vertical; one identification step and one constant-velocity sweep per \
             axis; one guarded contact per axis) ran on the simulated cell \
             (scenario: {}, seed {}): {:.1} s of robot time (the paper: about 40 s). Log: \
             [`{}`]({}).\n\
             2. The calibration procedure estimated tool mass, force-sensor bias, accelerometer \
             offsets and sensitivities, fusion weights, the per-axis OE robot model, servo \
             stiffness and the observer gains from that log alone ({:.0} ms of computation). \
             Result: [`{}`]({}), report: [`{}`]({}).\n\
             3. With the calibrated observer in the impedance-control loop, the paper's \
             experiments ran along x, y, z and obliquely (30° from tool z): free motion at \
             300 mm/s, impact on a cardboard screen, motion in contact. Each log holds the \
             measured signals, the online estimate (`fx_hat fy_hat fz_hat`), the desired \
             position (`pdes_*`) and the simulator's truth (`true_*`).\n\
             4. The observer and the baselines (raw, naive, naive-fused, low-pass) were scored \
             on each log with the SPEC §9 metrics, offline from the log and the calibration \
             file (the offline observer reproduces the online estimate). All numbers: \
             [`metrics.json`](metrics.json).\n",
            metrics.scenario,
            metrics.seed,
            metrics.calibration.robot_time_s,
            files::CALIBRATION_LOG,
            files::CALIBRATION_LOG,
            metrics.calibration.computation_s * 1e3,
            files::CALIBRATION,
            files::CALIBRATION,
            files::CALIBRATION_REPORT,
            files::CALIBRATION_REPORT,
        ),
    );
}

/// The calibration against the scenario's truth: the worst errors, the parameter table, the
/// calibration's warnings and the calibration-program figure.
fn push_calibration(
    md: &mut String,
    metrics: &DemoMetrics,
    calibration: &Calibration,
    scenario: &Scenario,
) -> Result<(), ReportError> {
    let e = &metrics.calibration.errors;
    push(md, "## Calibration\n");
    push(
        md,
        &format!(
            "Against the scenario's truth: mass error {:+.3} %, worst sensitivity error \
             {:.3} %, worst offset error {:.4} m/s², worst accelerometer mounting error \
             {:.2} mrad, worst bias error {:.3} N, OE validation fit ≥ {:.2} %, worst \
             servo-stiffness error {}.\n",
            e.mass_relative * 100.0,
            e.sensitivity_relative_worst * 100.0,
            e.offset_worst_mps2,
            e.mounting_worst_rad * 1e3,
            e.force_bias_worst_n,
            e.oe_validation_fit_worst_percent,
            stiffness_text(e),
        ),
    );
    push(md, &calibration_table(calibration, scenario)?);
    let warnings = &calibration.warnings;
    if !warnings.is_empty() {
        push(md, "\nWarnings of the calibration:\n");
        for w in warnings {
            push(md, &format!("- {w}"));
        }
    }
    push(
        md,
        &format!("\n![calibration program]({})\n", files::FIG_CALIBRATION),
    );
    push(
        md,
        "*The calibration program: raw force, raw accelerometer 1 and position relative to the \
         start; shaded spans are the program's phases.*\n",
    );
    Ok(())
}

/// One section per experiment: its estimators' table and its figure.
fn push_experiments(md: &mut String, metrics: &DemoMetrics) -> Result<(), ReportError> {
    push(md, "## Experiments: observer vs baselines\n");
    push(
        md,
        "Errors `F̂ − F_true` on the experiment's tool axis of interest; phases around the \
         true contact onset `t_on` (|F| > 5 N): free `t < t_on − 0.25 s`, transition \
         `|t − t_on| ≤ 0.25 s`, contact `t > t_on + 0.25 s`. Onset delay: first time the \
         estimate's norm exceeds 5 N minus `t_on`; negative means it fired early (raw \
         includes the tool's weight and inertia).\n",
    );
    let figures = [
        (
            Axis::X.name(),
            Some((
                files::FIG3,
                "Fig. 3 (x): sensor force, observer output, tool acceleration and the observer's compensation u − b − F_obs (the part it removed), next to m·f_acc from the accelerometers.",
            )),
        ),
        (
            Axis::Y.name(),
            Some((
                files::FIG4,
                "Fig. 4 (y): observer vs sensor; the desired position, the reference the impedance controller commanded, and the measured position.",
            )),
        ),
        (
            Axis::Z.name(),
            Some((
                files::FIG5,
                "Fig. 5 (z): sensor and observer; Welch PSD of the naive compensation u − b − m·f_acc1 and of the observer output, and of their errors.",
            )),
        ),
        (
            "oblique",
            Some((
                files::FIG_OBLIQUE,
                "The oblique impact, 30° from the tool z axis: force magnitude, observer components, path, and the impact magnified with the baselines.",
            )),
        ),
    ];
    for (exp, (name, fig)) in metrics.experiments.iter().zip(figures) {
        push(
            md,
            &format!(
                "### Along {name} (tool axis {}, t_on = {:.3} s, log [`{}`]({}))\n",
                exp.axis.name(),
                exp.t_on_s,
                exp.log,
                exp.log
            ),
        );
        push(md, &experiment_table(exp)?);
        if let Some((path, caption)) = fig {
            push(md, &format!("\n![{name}]({path})\n\n*{caption}*\n"));
        }
    }
    Ok(())
}

/// Robot and computation times.
fn push_times(md: &mut String, metrics: &DemoMetrics) -> Result<(), ReportError> {
    push(md, "## Time\n");
    let c = &metrics.timing.computation;
    push(
        md,
        &markdown_table(
            &["step", "time (s)"],
            &[
                (
                    "robot time, calibration program",
                    metrics.timing.calibration_robot_time_s,
                    1,
                ),
                (
                    "robot time, four experiments",
                    metrics.timing.experiments_robot_time_s,
                    1,
                ),
                (
                    "computation: simulate calibration",
                    c.simulate_calibration_s,
                    3,
                ),
                ("computation: calibrate", c.calibrate_s, 3),
                (
                    "computation: experiments + scoring (parallel)",
                    c.experiments_s,
                    3,
                ),
                ("computation: figures (parallel)", c.figures_s, 3),
                ("computation: writing logs", c.write_s, 3),
                ("computation: total", c.total_s, 3),
            ]
            .map(|(step, seconds, decimals)| {
                vec![step.to_string(), format!("{seconds:.decimals$}")]
            }),
        )?,
    );
    Ok(())
}

/// Reads one number of an [`EstimatorSummary`].
type SummaryField = fn(&EstimatorSummary) -> Option<f64>;

/// The one-screen summary printed at the end of a demo written into `out_dir`
/// (`fresh_subfolder`: a `run-N` subfolder of the directory asked for).
pub fn summary_text(metrics: &DemoMetrics, out_dir: &Path, fresh_subfolder: bool) -> String {
    let e = &metrics.calibration.errors;
    let mut s = String::new();
    s.push_str("forcefuse demo: simulated self-calibration, then the paper's experiments\n\n");
    s.push_str(&format!(
        "calibration ({:.1} s robot time, paper ≈ 40 s; {:.0} ms to compute), vs the scenario:\n  \
         mass {:+.3} %   sensitivity ≤ {:.3} %   offset ≤ {:.4} m/s²   mounting ≤ {:.2} mrad   \
         bias ≤ {:.3} N\n  OE validation fit ≥ {:.2} %   servo stiffness ≤ {}\n\n",
        metrics.calibration.robot_time_s,
        metrics.calibration.computation_s * 1e3,
        e.mass_relative * 100.0,
        e.sensitivity_relative_worst * 100.0,
        e.offset_worst_mps2,
        e.mounting_worst_rad * 1e3,
        e.force_bias_worst_n,
        e.oe_validation_fit_worst_percent,
        stiffness_text(e),
    ));
    s.push_str("RMS error on the axis of interest (N)\n");
    let names: Vec<&str> = metrics
        .experiments
        .first()
        .map(|e| e.summary.iter().map(|s| s.name.as_str()).collect())
        .unwrap_or_default();
    s.push_str(&format!("  {:<12} {:<11}", "experiment", "phase"));
    for n in &names {
        s.push_str(&format!("{n:>12}"));
    }
    s.push('\n');
    for exp in &metrics.experiments {
        let rows: [(&str, SummaryField); 4] = [
            ("free", |s| s.free_rms_n),
            ("transition", |s| s.transition_rms_n),
            ("contact", |s| s.contact_rms_n),
            ("hf >25 Hz", |s| s.hf_noise_n),
        ];
        for (k, (phase, get)) in rows.iter().enumerate() {
            let label = if k == 0 {
                format!("{} ({})", exp.approach, exp.axis.name())
            } else {
                String::new()
            };
            s.push_str(&format!("  {label:<12} {phase:<11}"));
            for est in &exp.summary {
                s.push_str(&format!("{:>12}", format_value(get(est), 3)));
            }
            s.push('\n');
        }
    }
    let c = &metrics.timing.computation;
    s.push_str(&format!(
        "\ncomputed in {:.2} s; report: {}\n",
        c.total_s,
        out_dir.join(files::REPORT).display()
    ));
    if fresh_subfolder {
        s.push_str(&format!(
            "(the output directory already held a run: this one is in the fresh subfolder {})\n",
            out_dir.display()
        ));
    }
    s
}

/// The largest observer/naive-fused ratio over the experiments and tool axes of `metrics`, per
/// phase (free, transition, contact).
fn worst_ratios(metrics: &DemoMetrics) -> [Option<f64>; 3] {
    [Phase::Free, Phase::Transition, Phase::Contact].map(|p| {
        metrics
            .experiments
            .iter()
            .filter_map(|e| phase_ratio(e, p).map(|r| r.3))
            .reduce(f64::max)
    })
}

/// Two lines for the one-screen summary: the cell run beside (`other`, written into `dir`)
/// against `metrics`' cell, the worst observer/naive-fused ratio per phase on each.
pub fn beside_summary_text(metrics: &DemoMetrics, other: &DemoMetrics, dir: &Path) -> String {
    let three = |r: [Option<f64>; 3]| r.map(|v| format_value(v, 2)).join(" · ");
    format!(
        "beside: {}\n  observer / naive-fused, worst axis and experiment, free · transition · \
         contact: {} (this cell {}); report: {}\n",
        other.scenario,
        three(worst_ratios(other)),
        three(worst_ratios(metrics)),
        dir.join(files::REPORT).display()
    )
}
