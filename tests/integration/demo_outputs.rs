//! The demo's outputs: `metrics.json` agrees with the SPEC §9 metrics recomputed from the written
//! logs and calibration file; the figures are real images; the report links what exists; an
//! existing output directory is never overwritten.

use std::path::PathBuf;
use std::sync::OnceLock;

use forcefuse::calibration::Calibration;
use forcefuse::demo::{
    self, APPROACHES, DemoMetrics, DemoRequest, OutputDir, Progress, files, prepare_output_dir,
};
use forcefuse::experiment::{axis_of_interest, score};
use forcefuse::log::read_log;
use forcefuse::observer::{ESTIMATE_COLUMNS, estimate_offline};
use forcefuse::scenario::Scenario;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcefuse-demo-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// One demo run on the default scenario, shared by the tests of this file, with the paper cell
/// run beside it as plain `forcefuse` does.
fn demo_run() -> &'static (OutputDir, DemoMetrics, Vec<Progress>) {
    &demo_runs().0
}

/// The paper cell's metrics from [`demo_run`] and its progress reports.
fn beside_run() -> &'static (DemoMetrics, Vec<Progress>) {
    &demo_runs().1
}

type Runs = (
    (OutputDir, DemoMetrics, Vec<Progress>),
    (DemoMetrics, Vec<Progress>),
);

fn demo_runs() -> &'static Runs {
    static RUN: OnceLock<Runs> = OnceLock::new();
    RUN.get_or_init(|| {
        let requested = temp_dir("run");
        let out = prepare_output_dir(&requested).expect("output dir");
        let request = DemoRequest {
            scenario_path: None,
            scenario: Scenario::paper_default(),
            out_dir: requested,
            beside: None,
            scenario_label: None,
        };
        let beside_request = request.beside_cell(Scenario::paper_cell(), "paper cell".into());
        let seen = std::sync::Mutex::new(Vec::new());
        let sink = |p: &Progress| seen.lock().unwrap().push(p.clone());
        let seen_beside = std::sync::Mutex::new(Vec::new());
        let sink_beside = |p: &Progress| seen_beside.lock().unwrap().push(p.clone());
        let mut results = demo::run(request, &sink).expect("demo runs");
        let mut beside = demo::run(beside_request, &sink_beside).expect("paper cell runs");
        let (metrics, other) = demo::write_outputs_beside(
            &mut results,
            &mut beside,
            "paper_cell",
            &out,
            &sink,
            &sink_beside,
        )
        .expect("outputs written");
        (
            (out, metrics, seen.into_inner().unwrap()),
            (other, seen_beside.into_inner().unwrap()),
        )
    })
}

fn close(a: f64, b: f64, what: &str) {
    let tol = 1e-9 * (1.0 + a.abs().max(b.abs()));
    assert!(
        (a - b).abs() <= tol,
        "{what}: metrics.json {a} vs recomputed {b}"
    );
}

fn close_opt(a: Option<f64>, b: Option<f64>, what: &str) {
    match (a, b) {
        (Some(a), Some(b)) => close(a, b, what),
        (None, None) => {}
        _ => panic!("{what}: metrics.json {a:?} vs recomputed {b:?}"),
    }
}

#[test]
fn metrics_json_matches_scoring_the_written_logs_and_calibration() {
    let (out, metrics, _) = demo_run();
    let text = std::fs::read_to_string(out.path.join(files::METRICS)).unwrap();
    let from_disk: DemoMetrics = serde_json::from_str(&text).expect("metrics.json parses");
    assert_eq!(from_disk.experiments.len(), APPROACHES.len());
    assert_eq!(&from_disk.command, &metrics.command);
    let cal = Calibration::load(&out.path.join(files::CALIBRATION)).expect("calibration loads");
    for (exp, approach) in from_disk.experiments.iter().zip(APPROACHES) {
        assert_eq!(exp.approach, approach.name());
        let (log, truth) = read_log(&out.path.join(&exp.log)).expect("log reads");
        let truth = truth.expect("experiment logs carry true_ columns");
        let estimates = estimate_offline(&log, cal.observer().unwrap()).unwrap();
        let rescored = score(&log, &truth, approach, &estimates).expect("scores");
        let names: Vec<&str> = rescored.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            ["observer", "raw", "naive", "naive_fused", "lowpass"],
            "every baseline is scored"
        );
        assert_eq!(exp.scores.len(), rescored.len());
        for (json, again) in exp.scores.iter().zip(&rescored) {
            let what = |m: &str| format!("{} {} {m}", exp.approach, json.name);
            assert_eq!(json.name, again.name);
            close(json.metrics.t_on_s, again.metrics.t_on_s, &what("t_on"));
            for (a, b, phase) in [
                (&json.metrics.free, &again.metrics.free, "free"),
                (
                    &json.metrics.transition,
                    &again.metrics.transition,
                    "transition",
                ),
                (&json.metrics.contact, &again.metrics.contact, "contact"),
            ] {
                let (a, b) = (a.expect("phase present"), b.expect("phase present"));
                assert_eq!(a.samples, b.samples, "{}", what(phase));
                for axis in forcefuse::metrics::Axis::ALL {
                    close(a.rms_n.get(axis), b.rms_n.get(axis), &what(phase));
                    close(a.mean_n.get(axis), b.mean_n.get(axis), &what(phase));
                }
            }
            close_opt(
                json.metrics.hf_noise_axis_n(),
                again.metrics.hf_noise_axis_n(),
                &what("hf noise"),
            );
            close_opt(
                json.metrics.onset_delay_s,
                again.metrics.onset_delay_s,
                &what("onset delay"),
            );
            close(
                json.bias.cruise_mean_n,
                again.bias.cruise_mean_n,
                &what("cruise"),
            );
            close(
                json.bias.steady_contact_mean_n,
                again.bias.steady_contact_mean_n,
                &what("steady"),
            );
        }
    }
}

/// SPEC §9 by hand, from the CSV columns alone: `t_on` = first `|F_true| > 5 N` (interpolated); RMS of
/// `fx_hat… − true_f…` on the axis of interest per phase (±0.25 s around `t_on`).
#[test]
fn observer_rms_matches_spec_definition_on_the_online_estimate_columns() {
    let (out, metrics, _) = demo_run();
    let cal = Calibration::load(&out.path.join(files::CALIBRATION)).unwrap();
    for (exp, approach) in metrics.experiments.iter().zip(APPROACHES) {
        let (log, truth) = read_log(&out.path.join(&exp.log)).unwrap();
        let truth = truth.unwrap();
        let i = axis_of_interest(approach).index();
        let online = log
            .extra(ESTIMATE_COLUMNS[i])
            .expect("online estimate column");
        // The online estimate is what `forcefuse observe` (offline) recomputes.
        let offline = estimate_offline(&log, cal.observer().unwrap()).unwrap();
        assert_eq!(offline[0].0, "observer");
        let worst = online
            .iter()
            .zip(&offline[0].1)
            .map(|(a, b)| (a - b[i]).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-9,
            "{}: online vs offline differ by {worst}",
            exp.approach
        );

        let k_on = truth
            .contact_force
            .iter()
            .position(|f| f.norm() > 5.0)
            .expect("contact happens");
        // Interpolated between the last sample at or below 5 N and the first above (the
        // metrics module's documented convention).
        let (m0, m1) = (
            truth.contact_force[k_on - 1].norm(),
            truth.contact_force[k_on].norm(),
        );
        let t_on = log.t[k_on - 1] + (5.0 - m0) / (m1 - m0) * (log.t[k_on] - log.t[k_on - 1]);
        close(exp.t_on_s, t_on, "t_on");
        let mut sums = [(0.0, 0usize); 3];
        for ((&f_hat, f_true), &t) in online.iter().zip(&truth.contact_force).zip(&log.t) {
            let e = f_hat - f_true[i];
            let dt = t - t_on;
            let phase = if dt < -0.25 {
                0
            } else if dt > 0.25 {
                2
            } else {
                1
            };
            sums[phase].0 += e * e;
            sums[phase].1 += 1;
        }
        let rms = sums.map(|(s, n)| (s / n as f64).sqrt());
        let observer = &exp.summary[0];
        assert_eq!(observer.name, "observer");
        close(observer.free_rms_n.unwrap(), rms[0], "free RMS");
        close(observer.transition_rms_n.unwrap(), rms[1], "transition RMS");
        close(observer.contact_rms_n.unwrap(), rms[2], "contact RMS");
    }
}

#[test]
fn observer_beats_the_naive_fused_baseline_in_free_motion_and_contact() {
    let (_, metrics, _) = demo_run();
    for exp in &metrics.experiments {
        let get = |name: &str| exp.summary.iter().find(|s| s.name == name).unwrap();
        let (obs, naive) = (get("observer"), get("naive_fused"));
        for (phase, a, b) in [
            ("free", obs.free_rms_n, naive.free_rms_n),
            ("contact", obs.contact_rms_n, naive.contact_rms_n),
        ] {
            let (a, b) = (a.unwrap(), b.unwrap());
            assert!(
                a < b,
                "{} {phase}: observer {a:.3} N vs naive-fused {b:.3} N",
                exp.approach
            );
        }
    }
}

#[test]
fn calibration_errors_are_recomputed_from_the_file_and_small() {
    let (out, metrics, _) = demo_run();
    let cal = Calibration::load(&out.path.join(files::CALIBRATION)).unwrap();
    let scenario = Scenario::paper_default();
    let e = &metrics.calibration.errors;
    close(
        e.mass_relative,
        (cal.mass_kg - scenario.tool.mass_kg) / scenario.tool.mass_kg,
        "mass error",
    );
    // The calibration's own acceptance bars (issue 4), seen from the demo.
    assert!(e.mass_relative.abs() <= 0.002, "mass {}", e.mass_relative);
    assert!(
        e.sensitivity_relative_worst <= 0.005,
        "{}",
        e.sensitivity_relative_worst
    );
    assert!(e.force_bias_worst_n <= 0.1, "{}", e.force_bias_worst_n);
    assert!(e.oe_validation_fit_worst_percent >= 99.5);
    assert!(e.stiffness_relative_worst.expect("contact phase ran") <= 0.02);
    assert!(metrics.calibration.robot_time_s > 10.0 && metrics.calibration.robot_time_s < 120.0);
    assert!(metrics.timing.computation.total_s > 0.0);
}

#[test]
fn figures_are_decodable_non_blank_pngs_and_the_report_links_every_output() {
    let (out, metrics, progress) = demo_run();
    for name in [
        files::FIG3,
        files::FIG4,
        files::FIG5,
        files::FIG_OBLIQUE,
        files::FIG_CALIBRATION,
    ] {
        let img = image::open(out.path.join(name)).expect(name).to_rgb8();
        assert_eq!(img.dimensions(), (1400, 1000), "{name}");
        let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        let share = inked as f64 / (1400.0 * 1000.0);
        assert!(
            share > 0.05,
            "{name}: only {:.1} % of pixels drawn",
            share * 100.0
        );
    }
    let report = std::fs::read_to_string(out.path.join(files::REPORT)).unwrap();
    assert!(
        report.contains(&metrics.command),
        "the report states the command"
    );
    // Every relative link of the report exists.
    let mut links = 0;
    for part in report.split("](").skip(1) {
        let target = &part[..part.find(')').unwrap()];
        assert!(
            out.path.join(target).exists(),
            "report links missing {target}"
        );
        links += 1;
    }
    assert!(links >= 5 + APPROACHES.len() + 4, "only {links} links");
    assert!(
        report.contains("| observer (ours)"),
        "metrics table present"
    );
    assert!(report.contains(" ± "), "uncertainties present");
    // Progress was reported for every unit, ending at the total.
    let last = progress.iter().map(|p| p.done).max().unwrap();
    assert_eq!(last, demo::PROGRESS_UNITS);
    assert_eq!(progress.len(), demo::PROGRESS_UNITS);
}

#[test]
fn an_existing_output_directory_gets_a_fresh_subfolder() {
    let dir = temp_dir("policy");
    let first = prepare_output_dir(&dir).unwrap();
    assert_eq!(first.path, dir);
    assert!(!first.fresh_subfolder);
    // Empty: used as is.
    assert_eq!(prepare_output_dir(&dir).unwrap().path, dir);
    std::fs::write(dir.join("report.md"), "earlier run").unwrap();
    let second = prepare_output_dir(&dir).unwrap();
    assert!(second.fresh_subfolder);
    assert_eq!(second.path, dir.join("run-2"));
    let third = prepare_output_dir(&dir).unwrap();
    assert_eq!(third.path, dir.join("run-3"));
    assert_eq!(
        std::fs::read_to_string(dir.join("report.md")).unwrap(),
        "earlier run",
        "never overwritten"
    );
    let file = dir.join("report.md");
    let err = prepare_output_dir(&file).unwrap_err();
    assert!(err.to_string().contains("not a directory"), "{err}");
}

#[test]
fn experiment_seeds_differ_from_the_calibrations() {
    let (_, metrics, _) = demo_run();
    let mut seeds: Vec<u64> = metrics.experiments.iter().map(|e| e.seed).collect();
    seeds.push(metrics.seed);
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), APPROACHES.len() + 1);
}

/// The paper cell run beside the rigid one (issue 11 item 3): its own complete output folder,
/// named in the main `metrics.json`; the main report's side-by-side table gives the ratios its
/// `metrics.json` gives; and on that cell, in the closed loop, the observer is never worse than
/// naive-fused on any axis of any phase of the four experiments (the bar).
#[test]
fn the_paper_cell_runs_beside_the_rigid_cell_and_is_reported_side_by_side() {
    let (out, metrics, _) = demo_run();
    let (other, progress) = beside_run();
    let place = metrics
        .beside
        .as_ref()
        .expect("metrics.json names the cell beside");
    assert_eq!(place.dir, "paper_cell");
    assert_eq!(other.scenario, "paper cell");
    assert_eq!(other.seed, metrics.seed, "the same seed on both cells");
    let sub = out.path.join(&place.dir);
    let text = std::fs::read_to_string(out.path.join(&place.metrics)).unwrap();
    let from_disk: DemoMetrics = serde_json::from_str(&text).unwrap();
    assert_eq!(
        (
            &from_disk.scenario,
            from_disk.seed,
            from_disk.experiments.len()
        ),
        (&other.scenario, other.seed, APPROACHES.len())
    );
    for (a, b) in from_disk.experiments.iter().zip(&other.experiments) {
        for (x, y) in a.summary.iter().zip(&b.summary) {
            close_opt(x.free_rms_n, y.free_rms_n, "paper cell free");
            close_opt(x.contact_rms_n, y.contact_rms_n, "paper cell contact");
        }
    }
    for name in [
        files::CALIBRATION,
        files::CALIBRATION_REPORT,
        files::REPORT,
        files::FIG3,
    ] {
        assert!(sub.join(name).exists(), "{name} in {}", sub.display());
    }
    for approach in APPROACHES {
        assert!(sub.join(files::experiment_log(approach.name())).exists());
    }
    assert_eq!(progress.len(), demo::PROGRESS_UNITS);
    // The compliant mount is a different cell: its calibration and experiments differ.
    assert_ne!(other.experiments[0].scores, metrics.experiments[0].scores);

    let report = std::fs::read_to_string(out.path.join(files::REPORT)).unwrap();
    let section = &report[report.find("## Beside").expect("the side-by-side section")..];
    let mut rows = 0;
    for (exp, theirs) in metrics.experiments.iter().zip(&other.experiments) {
        assert_eq!(exp.approach, theirs.approach);
        for (phase, label) in [
            (forcefuse::metrics::Phase::Free, "free"),
            (forcefuse::metrics::Phase::Transition, "transition"),
            (forcefuse::metrics::Phase::Contact, "contact"),
        ] {
            let ratios = |e: &forcefuse::demo::ExperimentMetrics| {
                let get = |n: &str| {
                    e.scores
                        .iter()
                        .find(|s| s.name == n)
                        .unwrap()
                        .metrics
                        .phase(phase)
                        .unwrap()
                };
                let (o, n) = (get("observer").rms_n, get("naive_fused").rms_n);
                let axis = o.get(e.axis) / n.get(e.axis);
                let worst = [o.x / n.x, o.y / n.y, o.z / n.z]
                    .into_iter()
                    .fold(f64::NEG_INFINITY, f64::max);
                (axis, worst)
            };
            let (a, w) = ratios(exp);
            let (b, v) = ratios(theirs);
            let cells = format!("{a:.2} · {w:.2}");
            let theirs_cells = format!("{b:.2} · {v:.2}");
            let line = section
                .lines()
                .find(|l| {
                    l.contains(&format!("| {label} "))
                        && l.contains(&cells)
                        && l.contains(&theirs_cells)
                })
                .unwrap_or_else(|| {
                    panic!(
                        "{} {label}: no row with {cells} and {theirs_cells}",
                        exp.approach
                    )
                });
            assert!(!line.is_empty());
            rows += 1;
            assert!(
                v <= 1.0,
                "paper cell, {} {label}: observer {v:.3} × naive-fused on its worst axis",
                exp.approach
            );
        }
    }
    assert_eq!(rows, 3 * APPROACHES.len());
}
