//! `forcefuse demo` and plain `forcefuse` from the command line: progress lines on a
//! non-terminal stderr, the summary on stdout, a second run into a fresh subfolder.

use std::path::PathBuf;
use std::process::Command;

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("forcefuse-demo-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn forcefuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_forcefuse"))
}

/// Runs `forcefuse demo` with `args` then `--out out`, asserts it succeeded, and returns the
/// `metrics.json` it wrote.
fn demo_metrics(args: &[&std::ffi::OsStr], out: &std::path::Path) -> serde_json::Value {
    let run = forcefuse()
        .arg("demo")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    read_json(&out.join("metrics.json"))
}

/// Runs `forcefuse demo <flag> <scenario> --out <out>`, asserts it failed and wrote nothing,
/// and returns its stderr.
fn demo_refuses(flag: &str, scenario: &std::path::Path, out: &std::path::Path) -> String {
    let run = forcefuse()
        .args(["demo", flag])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(!out.exists(), "nothing written for a bad scenario ({flag})");
    String::from_utf8_lossy(&run.stderr).into_owned()
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn plain_forcefuse_runs_the_demo_into_out_twice_without_overwriting() {
    let cwd = temp_dir("plain");
    let first = forcefuse().current_dir(&cwd).output().unwrap();
    let stderr = String::from_utf8_lossy(&first.stderr);
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(first.status.success(), "stderr: {stderr}");
    assert!(cwd.join("out/report.md").exists());
    // The paper cell with the compliant mount runs beside the rigid one, in its own folder.
    assert!(cwd.join("out/paper_cell/report.md").exists());
    assert!(
        stderr.contains("[1/26] simulated the calibration program"),
        "{stderr}"
    );
    assert!(
        stderr.contains("paper_cell: simulated the calibration program"),
        "{stderr}"
    );
    assert!(stderr.contains("[26/26]"), "{stderr}");
    assert!(stdout.contains("out/paper_cell/report.md"), "{stdout}");
    assert!(
        stdout.contains("RMS error on the axis of interest"),
        "{stdout}"
    );
    assert!(stdout.contains("out/report.md"), "{stdout}");
    assert!(stdout.lines().count() <= 30, "one screen: {stdout}");

    let second = forcefuse().current_dir(&cwd).output().unwrap();
    assert!(second.status.success());
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(stderr.contains("fresh subfolder"), "{stderr}");
    assert!(cwd.join("out/run-2/report.md").exists());
    assert!(cwd.join("out/report.md").exists());
}

#[test]
fn demo_subcommand_takes_seed_and_out_and_reports_them() {
    let dir = temp_dir("seed");
    let out = dir.join("result");
    let metrics = demo_metrics(&["--seed".as_ref(), "7".as_ref()], &out);
    assert_eq!(metrics["seed"], 7);
    let command = metrics["command"].as_str().unwrap();
    assert!(
        command.starts_with("forcefuse demo --seed 7 --out "),
        "{command}"
    );
}

#[test]
fn alone_runs_one_cell_and_beside_names_the_second_cells_folder_after_its_file() {
    let dir = temp_dir("beside");
    let out = dir.join("alone");
    let run = forcefuse()
        .args(["demo", "--alone", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("[13/13]"), "{stderr}");
    assert!(!out.join("paper_cell").exists());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!report.contains("## Beside"));

    // A scenario file beside: the default with a stiffer screen.
    let scenario = dir.join("stiff screen.toml");
    let text = forcefuse::scenario::DEFAULT_SCENARIO_TOML.replacen(
        "stiffness_n_per_m = 5000.0",
        "stiffness_n_per_m = 20000.0",
        1,
    );
    std::fs::write(&scenario, text).unwrap();
    let out = dir.join("two");
    let metrics = demo_metrics(
        &[
            "--seed".as_ref(),
            "3".as_ref(),
            "--beside".as_ref(),
            scenario.as_os_str(),
        ],
        &out,
    );
    assert_eq!(metrics["beside"]["dir"], "stiff_screen");
    let command = metrics["command"].as_str().unwrap();
    assert!(command.contains("--beside '"), "{command}");
    let other = read_json(&out.join("stiff_screen/metrics.json"));
    assert_eq!(other["seed"], 3, "the cell beside takes the run's seed");
    assert_eq!(other["command"], metrics["command"]);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Beside"), "side-by-side section");
    assert!(report.contains("stiff_screen: obs / nf (N)"));

    // A bad scenario beside fails before anything is written.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "seed = 1\n").unwrap();
    let stderr = demo_refuses("--beside", &bad, &dir.join("bad_out"));
    assert!(stderr.contains("bad.toml"), "{stderr}");
}

#[test]
fn a_bad_scenario_fails_with_a_message_and_writes_nothing() {
    let dir = temp_dir("bad");
    let scenario = dir.join("s.toml");
    std::fs::write(&scenario, "seed = 1\nnot_a_key = 3\n").unwrap();
    let stderr = demo_refuses("--scenario", &scenario, &dir.join("out"));
    assert!(
        stderr.contains("error:") && stderr.contains("s.toml"),
        "{stderr}"
    );
}

/// `metrics.json` agrees with `forcefuse observe` on the demo's own files: the observe CLI's
/// estimates, scored with the SPEC §9 metrics against the log's `true_` columns, give the same
/// numbers for every estimator and experiment.
#[test]
fn metrics_json_matches_forcefuse_observe_on_the_written_logs() {
    use forcefuse::metrics::{Axis, MetricsConfig, Phase, evaluate};
    use nalgebra::Vector3;

    let dir = temp_dir("observe");
    let out = dir.join("demo");
    let metrics = demo_metrics(&[], &out);
    let experiments = metrics["experiments"].as_array().unwrap();
    assert_eq!(experiments.len(), 4);
    let mut compared = 0;
    for exp in experiments {
        let log_path = out.join(exp["log"].as_str().unwrap());
        let est_path = dir.join(format!("est_{}.csv", exp["approach"].as_str().unwrap()));
        let observe = forcefuse()
            .arg("observe")
            .arg("--calibration")
            .arg(out.join("calibration.toml"))
            .arg(&log_path)
            .arg("-o")
            .arg(&est_path)
            .output()
            .unwrap();
        assert!(
            observe.status.success(),
            "{}",
            String::from_utf8_lossy(&observe.stderr)
        );

        let (log, truth) = forcefuse::log::read_log(&log_path).unwrap();
        let truth = truth.unwrap();
        let mut reader = csv::Reader::from_path(&est_path).unwrap();
        let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
        let rows: Vec<Vec<f64>> = reader
            .records()
            .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), log.len());
        // Columns `fx_<suffix> fy_<suffix> fz_<suffix>`.
        let series = |suffix: &str| -> Vec<Vector3<f64>> {
            let col = |c: char| {
                let name = format!("f{c}_{suffix}");
                header
                    .iter()
                    .position(|h| *h == name)
                    .expect("estimate column")
            };
            let (ix, iy, iz) = (col('x'), col('y'), col('z'));
            rows.iter()
                .map(|r| Vector3::new(r[ix], r[iy], r[iz]))
                .collect()
        };
        let axis = match exp["axis"].as_str().unwrap() {
            "x" => Axis::X,
            "y" => Axis::Y,
            _ => Axis::Z,
        };
        for summary in exp["summary"].as_array().unwrap() {
            let name = summary["name"].as_str().unwrap();
            let est = series(if name == "observer" { "hat" } else { name });
            let m = evaluate(
                &log.t,
                &est,
                &truth.contact_force,
                axis,
                &MetricsConfig::default(),
            )
            .unwrap();
            for (key, value) in [
                ("free_rms_n", m.rms_n(Phase::Free)),
                ("transition_rms_n", m.rms_n(Phase::Transition)),
                ("contact_rms_n", m.rms_n(Phase::Contact)),
                ("hf_noise_n", m.hf_noise_axis_n()),
                ("onset_delay_s", m.onset_delay_s),
            ] {
                let json = summary[key].as_f64();
                match (json, value) {
                    (Some(a), Some(b)) => assert!(
                        (a - b).abs() <= 1e-9 * (1.0 + a.abs()),
                        "{} {name} {key}: metrics.json {a} vs observe {b}",
                        exp["approach"]
                    ),
                    (None, None) => {}
                    other => panic!("{} {name} {key}: {other:?}", exp["approach"]),
                }
                compared += 1;
            }
        }
    }
    assert_eq!(compared, 4 * 5 * 5);
}
