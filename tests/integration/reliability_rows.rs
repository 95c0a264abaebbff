//! Issue 13's table, the rows this module covers, each reproduced and now a clear error naming
//! the file, row and column or key (or a correct result where the input is legitimate):
//! clipped force sensor, fx clipped in contact_x only, a 1e6 spike in fz during pose_a, a dead
//! accelerometer channel, fz sign flipped, acc1 x/y swapped, time in milliseconds, a `true_note`
//! text column, a scenario too fine to simulate, `-` for stdin/stdout, an output that will fail.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

use crate::support::calibration_common::calibration_log;
use crate::support::cli::{forcefuse, fresh_dir, s, stderr};
use forcefuse::calibration::{CalibrationError, CalibrationSettings, calibrate};
use forcefuse::log::{Log, Truth, read_log_from, write_log_to};
use forcefuse::scenario::{DEFAULT_SCENARIO_TOML, Scenario, ScenarioError};

/// The default cell's calibration log (with contact phases), made once.
fn clean_log() -> &'static Log {
    &clean_run().0
}

/// The default cell's calibration log with its ground truth, made once.
fn clean_run() -> &'static (Log, Truth) {
    static RUN: OnceLock<(Log, Truth)> = OnceLock::new();
    RUN.get_or_init(|| calibration_log(&Scenario::paper_default(), true))
}

fn calibrate_err(log: &Log) -> CalibrationError {
    match calibrate(log, &CalibrationSettings::default()) {
        Ok((cal, _)) => panic!("calibrated (mass {} kg) instead of an error", cal.mass_kg),
        Err(e) => e,
    }
}

/// Rows (0-based) of phase `name`.
fn rows_of(log: &Log, name: &str) -> std::ops::Range<usize> {
    let p = log.phase.as_ref().expect("phase column");
    let i = log.phase_names.iter().position(|n| n == name).expect(name) as u16;
    let first = p.iter().position(|&q| q == i).unwrap();
    let last = p.iter().rposition(|&q| q == i).unwrap();
    first..last + 1
}

#[test]
fn the_clean_log_calibrates() {
    let (cal, _) = calibrate(clean_log(), &CalibrationSettings::default()).expect("calibrates");
    assert!((cal.mass_kg - 13.0).abs() < 0.05, "{}", cal.mass_kg);
}

#[test]
fn force_sensor_clipped_at_100_n_is_named() {
    let mut log = clean_log().clone();
    for f in &mut log.force {
        *f = f.map(|v| v.clamp(-100.0, 100.0));
    }
    let e = calibrate_err(&log);
    let m = e.to_string();
    assert!(matches!(e, CalibrationError::ForceSaturated { .. }), "{m}");
    // fx (pose A, ≈ 127 N) is the first clipped column.
    assert!(
        m.contains("force column `f") && m.contains("at 100 N") && m.contains("data rows"),
        "{m}"
    );
}

#[test]
fn fx_clipped_during_contact_x_only_is_named() {
    let mut log = clean_log().clone();
    let rows = rows_of(&log, "contact_x");
    let fx: Vec<f64> = rows.clone().map(|k| log.force[k].x).collect();
    let (lo, hi) = fx
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    // Clip the side the contact pushes to, halfway: the contact's plateau is flattened.
    let bias = log.force[rows.start].x;
    let (level, upper) = if hi - bias > bias - lo {
        (bias + 0.5 * (hi - bias), true)
    } else {
        (bias - 0.5 * (bias - lo), false)
    };
    for k in rows.clone() {
        let v = &mut log.force[k].x;
        *v = if upper { v.min(level) } else { v.max(level) };
    }
    let e = calibrate_err(&log);
    let m = e.to_string();
    match &e {
        CalibrationError::ForceSaturated {
            phase,
            column,
            first_row,
            ..
        } => {
            assert_eq!(phase, "contact_x", "{m}");
            assert_eq!(column, "fx", "{m}");
            assert!(rows.contains(&(first_row - 1)), "{m}");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn a_force_spike_names_its_row() {
    let mut log = clean_log().clone();
    let rows = rows_of(&log, "pose_a");
    let k = rows.start + rows.len() / 2;
    log.force[k].z = 1e6;
    let e = calibrate_err(&log);
    let m = e.to_string();
    match e {
        CalibrationError::Spike {
            phase, column, row, ..
        } => {
            assert_eq!(
                (phase.as_str(), column.as_str(), row),
                ("pose_a", "fz", k + 1),
                "{m}"
            );
        }
        other => panic!("{other}"),
    }
    assert!(!m.contains("positive definite"), "{m}");
}

#[test]
fn a_constant_accelerometer_channel_is_dead_not_saturated() {
    let mut log = clean_log().clone();
    let v = log.accelerometers[0][0].y;
    for a in &mut log.accelerometers[0] {
        a.y = v;
    }
    let e = calibrate_err(&log);
    let m = e.to_string();
    match e {
        CalibrationError::DeadChannel {
            accelerometer,
            axis,
            ..
        } => assert_eq!((accelerometer, axis.name()), (1, "y"), "{m}"),
        other => panic!("{other}"),
    }
    assert!(m.contains("dead") && !m.contains("saturated"), "{m}");
}

#[test]
fn fz_sign_flipped_is_diagnosed() {
    let mut log = clean_log().clone();
    for f in &mut log.force {
        f.z = -f.z;
    }
    let m = calibrate_err(&log).to_string();
    assert!(
        m.contains("`fz`") && m.contains("sign is reversed") && !m.contains("dead"),
        "{m}"
    );
}

#[test]
fn acc1_x_y_swapped_is_diagnosed() {
    let mut log = clean_log().clone();
    for a in &mut log.accelerometers[0] {
        a.swap_rows(0, 1);
    }
    let m = calibrate_err(&log).to_string();
    assert!(
        m.contains("accelerometer 1") && m.contains("swapped"),
        "{m}"
    );
    assert!(!m.contains("dead"), "{m}");
}

#[test]
fn time_in_milliseconds_is_one_clear_error() {
    let mut log = clean_log().clone();
    for t in &mut log.t {
        *t *= 1000.0;
    }
    let e = calibrate_err(&log);
    let m = e.to_string();
    assert!(matches!(e, CalibrationError::TimeUnits { .. }), "{m}");
    assert!(
        m.contains("milliseconds") && m.contains("divide `t` by 1000"),
        "{m}"
    );
    assert!(!m.contains("NaN"), "{m}");
}

#[test]
fn a_text_true_column_is_accepted_and_never_read() {
    let (log, truth) = clean_run();
    let mut csv = Vec::new();
    write_log_to(&mut csv, log, Some(truth)).unwrap();
    let text = String::from_utf8(csv).unwrap();
    let mut lines = text.lines();
    let mut edited = format!("{},true_note\n", lines.next().unwrap());
    for (k, line) in lines.enumerate() {
        edited.push_str(line);
        edited.push_str(if k == 7 { ",impact here\n" } else { ",\n" });
    }
    let (read, read_truth) = read_log_from(edited.as_bytes()).expect("a text true_ column loads");
    assert_eq!(&read, log);
    assert_eq!(
        read_truth.as_ref(),
        Some(truth),
        "the note column is dropped, the rest kept"
    );
    assert!(calibrate(&read, &CalibrationSettings::default()).is_ok());
    // A text value in a measured column is still refused, naming row and column.
    let bad = text.replacen("\n0.004,", "\nabc,", 1);
    let m = read_log_from(bad.as_bytes()).unwrap_err().to_string();
    assert!(m.contains("data row 2") && m.contains("`t`"), "{m}");
}

#[test]
fn scenarios_too_fine_to_simulate_are_refused() {
    for (from, to, key) in [
        (
            "sample_period_s = 0.004",
            "sample_period_s = 1e-6",
            "sample_period_s",
        ),
        ("substeps = 16", "substeps = 100000000", "substeps"),
    ] {
        let text = DEFAULT_SCENARIO_TOML.replacen(from, to, 1);
        assert_ne!(text, DEFAULT_SCENARIO_TOML);
        match Scenario::from_toml_str(&text) {
            Err(ScenarioError::Invalid { key: k, reason }) => {
                assert_eq!(k, key, "{reason}");
            }
            other => panic!("{to}: {other:?}"),
        }
    }
    // Through the CLI: --check refuses, simulate refuses before writing anything.
    let path = dir().join("fine.toml");
    std::fs::write(
        &path,
        DEFAULT_SCENARIO_TOML.replacen("substeps = 16", "substeps = 100000000", 1),
    )
    .unwrap();
    let out = forcefuse(&["scenario", "--check", s(&path)]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("substeps"), "{}", stderr(&out));
    let log = dir().join("fine.csv");
    let out = forcefuse(&[
        "simulate",
        "--scenario",
        s(&path),
        "--program",
        "calibration",
        "-o",
        s(&log),
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("substeps"), "{}", stderr(&out));
    assert!(!log.exists());
}

fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| fresh_dir("rows"))
}

#[test]
fn dash_reads_stdin_and_writes_stdout() {
    // simulate -o - writes the log to stdout, the summary to stderr.
    let out = forcefuse(&["simulate", "--program", "calibration", "-o", "-"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (log, truth) = read_log_from(out.stdout.as_slice()).expect("stdout is the log");
    assert!(log.len() > 5000 && truth.is_some());
    assert!(stderr(&out).contains("wrote -"), "{}", stderr(&out));

    // calibrate - reads it from stdin; the calibration equals the one from the file.
    let file = dir().join("stdin-cal.csv");
    std::fs::write(&file, &out.stdout).unwrap();
    let (from_file, from_stdin) = (dir().join("a.toml"), dir().join("b.toml"));
    let o = forcefuse(&["calibrate", s(&file), "-o", s(&from_file)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .args(["calibrate", "-", "-o", s(&from_stdin)])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(&out.stdout).unwrap();
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&from_file).unwrap(),
        std::fs::read_to_string(&from_stdin).unwrap()
    );

    // observe - -o - : log from stdin, estimates to stdout.
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .args(["observe", "--calibration", s(&from_file), "-", "-o", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        child.stdin.take().unwrap().write_all(&out.stdout).unwrap();
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.starts_with("t,fx_hat,fy_hat,fz_hat"),
        "{}",
        &text[..80.min(text.len())]
    );
    assert_eq!(text.lines().count(), log.len() + 1);
}

#[test]
fn an_output_that_will_fail_is_detected_before_any_is_replaced() {
    let log = dir().join("fail-cal.csv");
    let o = forcefuse(&["simulate", "--program", "calibration", "-o", s(&log)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cal = dir().join("fail-cal.toml");
    std::fs::write(&cal, "old calibration").unwrap();
    // The report's path is a directory: refused before the calibration is replaced.
    let report_dir = dir().join("a-directory");
    std::fs::create_dir_all(&report_dir).unwrap();
    let o = forcefuse(&[
        "calibrate",
        s(&log),
        "-o",
        s(&cal),
        "--report",
        s(&report_dir),
        "--force",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("is a directory"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&cal).unwrap(), "old calibration");
    // A missing directory, likewise.
    let o = forcefuse(&[
        "calibrate",
        s(&log),
        "-o",
        s(&cal),
        "--report",
        s(&dir().join("missing/r.md")),
        "--force",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("does not exist"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&cal).unwrap(), "old calibration");
    // No probe file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("forcefuse-probe"))
        .collect();
    assert!(leftovers.is_empty());
}

/// Run the binary with `input` on standard input.
fn forcefuse_stdin(args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcefuse"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        // The command may refuse before reading: a closed pipe is then fine.
        let _ = child.stdin.take().unwrap().write_all(input);
    }
    child.wait_with_output().unwrap()
}

/// The default calibration log as a file, made once.
fn calibration_log_file() -> &'static Path {
    static F: OnceLock<PathBuf> = OnceLock::new();
    F.get_or_init(|| {
        let path = dir().join("dash-cal.csv");
        let mut csv = Vec::new();
        let (log, truth) = clean_run();
        write_log_to(&mut csv, log, Some(truth)).unwrap();
        std::fs::write(&path, csv).unwrap();
        path
    })
}

#[test]
fn calibrate_dash_o_writes_the_calibration_to_stdout() {
    use forcefuse::calibration::Calibration;
    let log = calibration_log_file();
    let file = dir().join("dash-o.toml");
    let o = forcefuse(&["calibrate", s(log), "-o", s(&file)]);
    assert!(o.status.success(), "{}", stderr(&o));

    // -o -: stdout is the calibration file and nothing else; the summary is on stderr.
    let o = forcefuse(&["calibrate", s(log), "-o", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout.clone()).unwrap();
    let cal: Calibration = toml::from_str(&text).expect("stdout parses as a calibration");
    cal.validate().expect("and passes the checks on load");
    assert_eq!(text, std::fs::read_to_string(&file).unwrap());
    let err = stderr(&o);
    assert!(
        err.contains("wrote the calibration to standard output") && err.contains("mass "),
        "{err}"
    );

    // --report - with a calibration file: stdout is the report.
    let file2 = dir().join("dash-o-2.toml");
    let o = forcefuse(&["calibrate", s(log), "-o", s(&file2), "--report", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = String::from_utf8(o.stdout).unwrap();
    assert!(
        report.starts_with('#') && !report.contains("wrote "),
        "{report:.200}"
    );
    assert_eq!(
        std::fs::read_to_string(&file2).unwrap(),
        std::fs::read_to_string(&file).unwrap()
    );

    // Both on stdout: refused before anything is written.
    let o = forcefuse(&["calibrate", s(log), "-o", "-", "--report", "-"]);
    assert!(!o.status.success());
    assert!(o.stdout.is_empty());
    let err = stderr(&o);
    assert!(
        err.contains("`-o -` and `--report -`") && err.contains("standard output"),
        "{err}"
    );

    // The calibration piped on: `observe --calibration -` gives what the file gives.
    let exp = dir().join("dash-free.csv");
    let o = forcefuse(&[
        "simulate",
        "--program",
        "free-contact",
        "--axis",
        "z",
        "-o",
        s(&exp),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (from_file, from_pipe) = (dir().join("dash-est-a.csv"), dir().join("dash-est-b.csv"));
    let o = forcefuse(&[
        "observe",
        "--calibration",
        s(&file),
        s(&exp),
        "-o",
        s(&from_file),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = forcefuse_stdin(
        &[
            "observe",
            "--calibration",
            "-",
            s(&exp),
            "-o",
            s(&from_pipe),
        ],
        text.as_bytes(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&from_file).unwrap(),
        std::fs::read_to_string(&from_pipe).unwrap()
    );
    // A calibration on stdin that does not load names its problem.
    let bad = text.replacen("sample_period_s = ", "sample_period_s = -", 1);
    assert_ne!(bad, text);
    let o = forcefuse_stdin(
        &[
            "observe",
            "--calibration",
            "-",
            s(&exp),
            "-o",
            s(&dir().join("x.csv")),
        ],
        bad.as_bytes(),
    );
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("stdin") && err.contains("sample_period_s"),
        "{err}"
    );
    // Calibration and log both on stdin: refused.
    let o = forcefuse_stdin(
        &[
            "observe",
            "--calibration",
            "-",
            "-",
            "-o",
            s(&dir().join("y.csv")),
        ],
        text.as_bytes(),
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("two inputs are `-`"), "{}", stderr(&o));
}

#[test]
fn dash_works_for_plan_score_and_the_resampled_log() {
    // plan -o -: the plan on stdout, the summary on stderr.
    let o = forcefuse(&[
        "plan",
        "--program",
        "free-contact",
        "--axis",
        "x",
        "-o",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = forcefuse::plan::Plan::read_csv(o.stdout.as_slice()).expect("stdout is a plan");
    assert!(plan.rows.len() > 100);
    assert!(stderr(&o).contains("wrote - ("), "{}", stderr(&o));
    assert!(!Path::new("-").exists(), "no file named `-`");

    // observe -o - | score LOG - --json -: estimates from stdin, JSON on stdout, table on stderr.
    let exp = dir().join("dash-score.csv");
    let o = forcefuse(&[
        "simulate",
        "--program",
        "free-contact",
        "--axis",
        "x",
        "-o",
        s(&exp),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cal = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/data/calibration.toml"
    );
    let est = forcefuse(&["observe", "--calibration", cal, s(&exp), "-o", "-"]);
    assert!(est.status.success(), "{}", stderr(&est));
    let o = forcefuse_stdin(
        &["score", s(&exp), "-", "--approach", "x", "--json", "-"],
        &est.stdout,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stdout is the JSON");
    assert_eq!(json["estimators"][0]["name"], "observer");
    assert!(
        stderr(&o).lines().any(|l| l.starts_with("observer")),
        "{}",
        stderr(&o)
    );
    // The same scores from the files.
    let est_file = dir().join("dash-score-est.csv");
    std::fs::write(&est_file, &est.stdout).unwrap();
    let f = forcefuse(&["score", s(&exp), s(&est_file), "--approach", "x"]);
    assert!(f.status.success(), "{}", stderr(&f));
    assert_eq!(String::from_utf8_lossy(&f.stdout), stderr(&o));

    // observe --resample --resampled-log -: the resampled log on stdout.
    let text = std::fs::read_to_string(&exp).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Every other row dropped: an 8 ms log.
    let coarse: Vec<&str> = std::iter::once(lines[0])
        .chain(lines[1..].iter().step_by(2).copied())
        .collect();
    let coarse_path = dir().join("dash-8ms.csv");
    std::fs::write(&coarse_path, coarse.join("\n") + "\n").unwrap();
    let est2 = dir().join("dash-8ms-est.csv");
    let o = forcefuse(&[
        "observe",
        "--calibration",
        cal,
        s(&coarse_path),
        "-o",
        s(&est2),
        "--resample",
        "--resampled-log",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (resampled, truth) = read_log_from(o.stdout.as_slice()).expect("stdout is the log");
    assert!(truth.is_some());
    assert_eq!(resampled.len(), 2 * (coarse.len() - 2) + 1);
}
