//! `forcefuse score` end to end: simulate, calibrate, observe, score; the scores are those of
//! `experiment::score` on the same log, and bad inputs are clear errors.

use std::path::{Path, PathBuf};

use crate::support::cli::forcefuse;
use forcefuse::calibration::Calibration;
use forcefuse::experiment::score;
use forcefuse::log::read_log;
use forcefuse::metrics::Phase;
use forcefuse::observer::estimate_offline;
use forcefuse::program::Approach;

fn ok(args: &[&str]) -> String {
    let out = forcefuse(args);
    assert!(
        out.status.success(),
        "forcefuse {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn err(args: &[&str]) -> String {
    let out = forcefuse(args);
    assert!(!out.status.success(), "forcefuse {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A fresh directory of this test.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forcefuse-score-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Calibration, free-contact log along z and its estimates in `d`.
fn pipeline(d: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (cal_log, cal, log, est) = (
        d.join("cal.csv"),
        d.join("cal.toml"),
        d.join("fc.csv"),
        d.join("est.csv"),
    );
    ok(&[
        "simulate",
        "--program",
        "calibration",
        "--seed",
        "1",
        "-o",
        s(&cal_log),
    ]);
    ok(&["calibrate", s(&cal_log), "-o", s(&cal)]);
    ok(&[
        "simulate",
        "--program",
        "free-contact",
        "--axis",
        "z",
        "--seed",
        "2",
        "-o",
        s(&log),
    ]);
    ok(&["observe", "--calibration", s(&cal), s(&log), "-o", s(&est)]);
    (cal, log, est)
}

#[test]
fn score_prints_and_writes_the_scores_of_experiment_score() {
    let d = dir("ok");
    let (cal, log, est) = pipeline(&d);
    let json = d.join("score.json");
    let text = ok(&[
        "score",
        s(&log),
        s(&est),
        "--approach",
        "z",
        "--json",
        s(&json),
    ]);
    for name in ["observer", "raw", "naive", "naive_fused", "lowpass"] {
        assert!(
            text.lines().any(|l| l.starts_with(name)),
            "no row {name}:\n{text}"
        );
    }
    assert!(
        text.contains("free_rms") && text.contains("onset_ms"),
        "{text}"
    );

    // The same numbers as the library's scoring of the same estimates.
    let (log_data, truth) = read_log(&log).unwrap();
    let truth = truth.unwrap();
    let observer = Calibration::load(&cal).unwrap().observer().unwrap();
    let estimates = estimate_offline(&log_data, observer).unwrap();
    let expected = score(
        &log_data,
        &truth,
        Approach::Axis(forcefuse::frames::Axis::Z),
        &estimates,
    )
    .unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["approach"], "z");
    let got = report["estimators"].as_array().unwrap();
    assert_eq!(got.len(), expected.len());
    for (g, e) in got.iter().zip(&expected) {
        assert_eq!(g["name"], e.name.as_str());
        for (phase, key) in [
            (Phase::Free, "free"),
            (Phase::Transition, "transition"),
            (Phase::Contact, "contact"),
        ] {
            let v = g["metrics"][key]["rms_n"]["z"].as_f64().unwrap();
            let want = e.metrics.rms_n(phase).unwrap();
            // the estimates went through a CSV file (shortest round-trip printing)
            assert!(
                (v - want).abs() <= 1e-9 * want.max(1.0),
                "{key}: {v} vs {want}"
            );
        }
        let bias = g["bias"]["steady_contact_mean_n"].as_f64().unwrap();
        assert!((bias - e.bias.steady_contact_mean_n).abs() < 1e-9);
    }
    // The observer beats raw compensation at the impact in this world (the test can fail).
    let transition = |i: usize| expected[i].metrics.rms_n(Phase::Transition).unwrap();
    assert!(transition(0) < transition(1));

    // An existing JSON output is replaced only with --force.
    let again = [
        "score",
        s(&log),
        s(&est),
        "--approach",
        "z",
        "--json",
        s(&json),
    ];
    assert!(err(&again).contains("--force"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn score_refuses_estimates_of_another_log_and_logs_without_truth() {
    let d = dir("bad");
    let (_cal, log, est) = pipeline(&d);
    // estimates of a shorter log: row count named
    let text = std::fs::read_to_string(&est).unwrap();
    let short = d.join("short.csv");
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&short, lines[..lines.len() - 10].join("\n") + "\n").unwrap();
    let e = err(&["score", s(&log), s(&short), "--approach", "z"]);
    assert!(e.contains("rows") && e.contains("this very log"), "{e}");
    // a header that is not observe's
    let bad = d.join("bad.csv");
    std::fs::write(&bad, "t,fx_hat,fy_hat\n0,1,2\n").unwrap();
    let e = err(&["score", s(&log), s(&bad), "--approach", "z"]);
    assert!(e.contains("triple"), "{e}");
    // a log without ground truth
    let (log_data, _) = read_log(&log).unwrap();
    let no_truth = d.join("no_truth.csv");
    forcefuse::log::write_log(&no_truth, &log_data, None, false).unwrap();
    let e = err(&["score", s(&no_truth), s(&est), "--approach", "z"]);
    assert!(e.contains("ground truth"), "{e}");
    // an unknown approach
    let e = err(&["score", s(&log), s(&est), "--approach", "w"]);
    assert!(e.contains("oblique"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}
