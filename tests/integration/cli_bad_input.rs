//! Inputs that used to give a silently wrong result (issue 13's table) now get a clear error or
//! an honest message: a log at another sample period than the calibration, a simulated
//! experiment with a calibration of another period, an edited online estimate.

use crate::support::cli::{forcefuse, fresh_dir, s};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| fresh_dir("bad-input"))
}

fn ok(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    err
}

/// A 2 ms scenario (the default cell at h = 2 ms).
fn scenario_2ms() -> PathBuf {
    let path = dir().join("h2ms.toml");
    let text = forcefuse(&["scenario", "--print-default"]).stdout;
    let text = String::from_utf8(text).unwrap().replacen(
        "sample_period_s = 0.004",
        "sample_period_s = 0.002",
        1,
    );
    assert!(text.contains("sample_period_s = 0.002"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The default (4 ms) calibration and an experiment log at 4 ms made with it.
fn calibration_and_experiment() -> &'static (PathBuf, PathBuf) {
    static FILES: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    FILES.get_or_init(|| {
        let (log, cal, exp) = (
            dir().join("cal.csv"),
            dir().join("calibration.toml"),
            dir().join("exp.csv"),
        );
        ok(&forcefuse(&[
            "simulate",
            "--program",
            "calibration",
            "-o",
            s(&log),
        ]));
        ok(&forcefuse(&["calibrate", s(&log), "-o", s(&cal)]));
        ok(&forcefuse(&[
            "simulate",
            "--program",
            "experiment",
            "--axis",
            "x",
            "--calibration",
            s(&cal),
            "-o",
            s(&exp),
        ]));
        (cal, exp)
    })
}

#[test]
fn observe_refuses_a_log_at_another_sample_period() {
    let (cal, _) = calibration_and_experiment();
    let log = dir().join("free_2ms.csv");
    ok(&forcefuse(&[
        "simulate",
        "--scenario",
        s(&scenario_2ms()),
        "--program",
        "free-contact",
        "--axis",
        "x",
        "-o",
        s(&log),
    ]));
    let out_path = dir().join("est_2ms.csv");
    let out = forcefuse(&[
        "observe",
        "--calibration",
        s(cal),
        s(&log),
        "-o",
        s(&out_path),
    ]);
    assert!(
        !out.status.success(),
        "a 2 ms log with a 4 ms calibration was accepted"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("0.004") && err.contains("sample"), "{err}");
    assert!(!out_path.exists(), "no output is left behind");
}

#[test]
fn the_experiment_refuses_a_calibration_of_another_sample_period() {
    let (cal, _) = calibration_and_experiment();
    let out_path = dir().join("exp_2ms.csv");
    let out = forcefuse(&[
        "simulate",
        "--scenario",
        s(&scenario_2ms()),
        "--program",
        "experiment",
        "--axis",
        "x",
        "--calibration",
        s(cal),
        "-o",
        s(&out_path),
    ]);
    assert!(
        !out.status.success(),
        "ran with a calibration of another period"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("calibration was made at 0.004"), "{err}");
}

#[test]
fn observe_says_when_the_online_estimate_is_not_reproduced() {
    let (cal, exp) = calibration_and_experiment();
    let est = dir().join("est.csv");
    let err = ok(&forcefuse(&[
        "observe",
        "--calibration",
        s(cal),
        s(exp),
        "-o",
        s(&est),
    ]));
    assert!(
        err.contains("online estimate in the log reproduced"),
        "{err}"
    );
    // fx_hat edited by 4.9 N on one row.
    let text = std::fs::read_to_string(exp).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let col = lines[0]
        .split(',')
        .position(|c| c == "fx_hat")
        .expect("fx_hat");
    let mut cells: Vec<String> = lines[500].split(',').map(str::to_string).collect();
    let v: f64 = cells[col].parse().unwrap();
    cells[col] = format!("{}", v + 4.9);
    lines[500] = cells.join(",");
    let edited = dir().join("exp_edited.csv");
    std::fs::write(&edited, lines.join("\n") + "\n").unwrap();
    let est2 = dir().join("est2.csv");
    let err = ok(&forcefuse(&[
        "observe",
        "--calibration",
        s(cal),
        s(&edited),
        "-o",
        s(&est2),
    ]));
    assert!(err.contains("NOT reproduced"), "{err}");
}
