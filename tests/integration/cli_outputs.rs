//! The CLI never destroys what it was given: an output that is also an input, two outputs on
//! one path, or an output whose directory is missing are refused before anything is written,
//! even with `--force`.

use crate::support::cli::{forcefuse, fresh_dir, s};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| fresh_dir("cli-outputs"))
}

/// A calibration log and its calibration file, made once.
fn calibration_log_and_file() -> &'static (PathBuf, PathBuf) {
    static FILES: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    FILES.get_or_init(|| {
        let log = dir().join("cal.csv");
        let cal = dir().join("calibration.toml");
        let out = forcefuse(&["simulate", "--program", "calibration", "-o", s(&log)]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = forcefuse(&["calibrate", s(&log), "-o", s(&cal)]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (log, cal)
    })
}

fn refused(out: &Output, needle: &str) {
    assert!(!out.status.success(), "expected a refusal");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "stderr: {err}");
}

#[test]
fn calibrate_refuses_report_and_calibration_on_one_path() {
    let (log, _) = calibration_log_and_file();
    let target = dir().join("same.toml");
    let out = forcefuse(&[
        "calibrate",
        s(log),
        "-o",
        s(&target),
        "--report",
        s(&target),
    ]);
    refused(&out, "are the same file");
    assert!(!target.exists(), "nothing is written");
}

#[test]
fn calibrate_with_a_missing_report_directory_leaves_the_old_calibration() {
    let (log, cal) = calibration_log_and_file();
    let kept = dir().join("kept.toml");
    std::fs::copy(cal, &kept).unwrap();
    let before = std::fs::read(&kept).unwrap();
    let report = dir().join("no_such_dir").join("r.md");
    let out = forcefuse(&[
        "calibrate",
        s(log),
        "-o",
        s(&kept),
        "--report",
        s(&report),
        "--force",
    ]);
    refused(&out, "does not exist");
    assert_eq!(
        std::fs::read(&kept).unwrap(),
        before,
        "the calibration is untouched"
    );
}

#[test]
fn calibrate_and_observe_refuse_to_overwrite_their_input_even_with_force() {
    let (log, cal) = calibration_log_and_file();
    let before = std::fs::read(log).unwrap();
    let out = forcefuse(&["calibrate", s(log), "-o", s(log), "--force"]);
    refused(&out, "is also the input");
    let out = forcefuse(&[
        "observe",
        "--calibration",
        s(cal),
        s(log),
        "-o",
        s(log),
        "--force",
    ]);
    refused(&out, "is also the input");
    assert_eq!(std::fs::read(log).unwrap(), before, "the log is untouched");
    // Through another spelling of the same path.
    let other = dir().join(".").join("cal.csv");
    let out = forcefuse(&[
        "observe",
        "--calibration",
        s(cal),
        s(log),
        "-o",
        s(&other),
        "--force",
    ]);
    refused(&out, "is also the input");
    assert_eq!(std::fs::read(log).unwrap(), before);
}

#[test]
fn simulate_refuses_to_write_onto_its_calibration() {
    let (_, cal) = calibration_log_and_file();
    let before = std::fs::read(cal).unwrap();
    let out = forcefuse(&[
        "simulate",
        "--program",
        "experiment",
        "--axis",
        "x",
        "--calibration",
        s(cal),
        "-o",
        s(cal),
        "--force",
    ]);
    refused(&out, "is also the input");
    assert_eq!(
        std::fs::read(cal).unwrap(),
        before,
        "the calibration is untouched"
    );
}
