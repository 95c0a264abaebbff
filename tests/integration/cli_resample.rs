//! `forcefuse observe --resample` (issue 13): a log at another sample period than the
//! calibration's is refused without it; with it the log is resampled onto the calibration's
//! grid and the estimate is about as good as on a log recorded at that period. Measured on the
//! same scenario (the default cell, free-contact along x, the same seed) simulated at 1, 2, 4
//! and 8 ms, estimated with the example calibration (4 ms); the RMS errors are printed
//! (`-- --nocapture`) and quoted in docs/reliability.md.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use crate::support::cli::{forcefuse, fresh_dir, s, stderr};
use forcefuse::experiment::score_estimate;
use forcefuse::frames::Axis;
use forcefuse::log::{Log, Truth, read_log};
use forcefuse::metrics::Phase;
use forcefuse::program::Approach;
use nalgebra::Vector3;

fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| fresh_dir("resample"))
}

fn ok(out: &Output) -> String {
    let err = stderr(out);
    assert!(out.status.success(), "{err}");
    err
}

const CALIBRATION: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/examples/data/calibration.toml"
);

/// The free-contact log (x) of the default cell at sample period `ms` milliseconds.
fn log_at(ms: u32) -> PathBuf {
    // Tests run in parallel: one simulation per period, the others wait for it.
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let log = dir().join(format!("free_{ms}ms.csv"));
    if log.exists() {
        return log;
    }
    let scenario = dir().join(format!("h{ms}ms.toml"));
    let text = String::from_utf8(forcefuse(&["scenario", "--print-default"]).stdout).unwrap();
    let line = format!("sample_period_s = {}", f64::from(ms) * 1e-3);
    let text = text.replacen("sample_period_s = 0.004", &line, 1);
    assert!(text.contains(&line));
    std::fs::write(&scenario, text).unwrap();
    ok(&forcefuse(&[
        "simulate",
        "--scenario",
        s(&scenario),
        "--program",
        "free-contact",
        "--axis",
        "x",
        "-o",
        s(&log),
    ]));
    log
}

/// Reads `observe`'s output: `t` and the observer's estimate per row.
fn read_observer(path: &Path) -> (Vec<f64>, Vec<Vector3<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..4], &["t", "fx_hat", "fy_hat", "fz_hat"]);
    let (mut t, mut f) = (Vec::new(), Vec::new());
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|c| c.parse().unwrap()).collect();
        assert!(v.iter().all(|x| x.is_finite()), "{line}");
        t.push(v[0]);
        f.push(Vector3::new(v[1], v[2], v[3]));
    }
    (t, f)
}

/// The observer's RMS error along x (free, transition, contact; SPEC §9 phases, N) on a log and
/// its estimates, and the transition's without the rows of its first [`COARSEST_PERIOD_S`]
/// after the onset.
fn rms(log: &Log, truth: &Truth, estimate: &[Vector3<f64>]) -> [f64; 4] {
    let score = score_estimate(log, truth, Approach::Axis(Axis::X), "observer", estimate).unwrap();
    let [free, transition, contact] =
        [Phase::Free, Phase::Transition, Phase::Contact].map(|p| score.metrics.rms_n(p).unwrap());
    let (t_on, w) = (
        score.metrics.t_on_s,
        score.metrics.config.transition_half_width_s,
    );
    let (sum, n) = (0..log.len())
        .filter(|&k| {
            let t = log.t[k];
            Phase::of(t, t_on, w) == Phase::Transition
                && !(t_on..t_on + COARSEST_PERIOD_S).contains(&t)
        })
        .fold((0.0, 0usize), |(s, n), k| {
            (
                s + (estimate[k][0] - truth.contact_force[k][0]).powi(2),
                n + 1,
            )
        });
    [free, transition, contact, (sum / n as f64).sqrt()]
}

/// The coarsest source period of these runs, s: an 8 ms log samples the impact once in 8 ms, and
/// the rows of that first period after the onset carry the contact's first newtons, which no
/// estimate from those samples can know (12 and 18 N on the two rows there, 2.05 of the
/// upsampled run's 2.20 N transition RMS). Its transition is compared without them, on both
/// sides.
const COARSEST_PERIOD_S: f64 = 0.008;

/// Observe `ms`'s log with --resample: (the resampled log's rows, sample period, RMS errors).
fn observe_resampled(ms: u32) -> (usize, f64, [f64; 4], String) {
    let log = log_at(ms);
    let (est, resampled) = (
        dir().join(format!("est_{ms}ms.csv")),
        dir().join(format!("resampled_{ms}ms.csv")),
    );
    let err = ok(&forcefuse(&[
        "observe",
        "--calibration",
        CALIBRATION,
        s(&log),
        "-o",
        s(&est),
        "--resample",
        "--resampled-log",
        s(&resampled),
        "--force",
    ]));
    let (t, estimate) = read_observer(&est);
    let (rlog, truth) = read_log(&resampled).unwrap();
    let truth = truth.expect("the resampled log carries the ground truth");
    assert_eq!(t, rlog.t, "the output and the resampled log share the grid");
    let period = rlog.timing().unwrap().sample_period_s.unwrap();
    (rlog.len(), period, rms(&rlog, &truth, &estimate), err)
}

/// The native 4 ms run's RMS errors.
fn native() -> &'static [f64; 4] {
    static R: OnceLock<[f64; 4]> = OnceLock::new();
    R.get_or_init(|| {
        let log = log_at(4);
        let est = dir().join("est_4ms_native.csv");
        ok(&forcefuse(&[
            "observe",
            "--calibration",
            CALIBRATION,
            s(&log),
            "-o",
            s(&est),
        ]));
        let (_, estimate) = read_observer(&est);
        let (log, truth) = read_log(&log).unwrap();
        let r = rms(&log, &truth.unwrap(), &estimate);
        eprintln!("native 4 ms: RMS free / transition / contact / transition after the first 8 ms = {r:.4?} N");
        r
    })
}

/// Factors on the native 4 ms run's RMS error, per phase (free, transition, contact), that a
/// resampled run must stay within. Measured (docs/reliability.md): contact 0.71–1.22×,
/// transition 1.7–3.9×, free 0.67–0.77× from 1 and 2 ms (3.2–3.4× before the observer of a
/// downsampled log had its ripple gains shifted for the source's shorter reference hold,
/// `Calibration::observer_for_log_period`: a cruise bias of 0.39–0.42 N); plain decimation of
/// the 2 ms log gives 6.6× free and 3.5× in contact.
const FACTOR: [f64; 3] = [1.5, 4.0, 1.75];

/// The free-motion factor for a log upsampled from a coarser period. Its interpolated rows are
/// not measurements; the observer coasts through them while its model predicts the force, as
/// through dropped samples (`ForceObserver::interpolated_output`), and the free motion is then
/// as good as a calibration at the coarser period gives (measured 1.24× from 8 ms, 0.121 N, the
/// native 8 ms calibration 0.121 N; 7.4× when the interpolated rows were fed as measurements,
/// docs/reliability.md).
const UPSAMPLED_FREE_FACTOR: f64 = 2.0;

fn check_period(ms: u32) {
    let log = log_at(ms);
    // Refused without --resample, nothing written.
    let est = dir().join(format!("refused_{ms}ms.csv"));
    let out = forcefuse(&[
        "observe",
        "--calibration",
        CALIBRATION,
        s(&log),
        "-o",
        s(&est),
    ]);
    assert!(!out.status.success(), "a {ms} ms log was accepted");
    let err = stderr(&out);
    assert!(err.contains("--resample") && err.contains("0.004"), "{err}");
    assert!(!est.exists());

    let (rows, period, r, err) = observe_resampled(ms);
    let native = native();
    eprintln!(
        "{ms} ms --resample: {rows} rows, RMS free / transition / contact / transition after the first 8 ms = {r:.4?} N"
    );
    assert!(err.contains("the output is on the new grid"), "{err}");
    assert!((period - 0.004).abs() < 1e-9, "{period}");
    let source_rows = read_log(&log).unwrap().0.len();
    let expected = (source_rows - 1) * ms as usize / 4 + 1;
    assert!(
        rows.abs_diff(expected) <= 1,
        "{rows} rows, expected {expected}"
    );
    for (i, phase) in ["free", "transition", "contact"].iter().enumerate() {
        // An upsampled log's transition without the impact's first source period (see
        // `COARSEST_PERIOD_S`).
        let j = if i == 1 && ms > 4 { 3 } else { i };
        let (got, native) = (r[j], native[j]);
        let factor = if i == 0 && ms > 4 {
            UPSAMPLED_FREE_FACTOR
        } else {
            FACTOR[i]
        };
        assert!(
            got <= factor * native,
            "{ms} ms, {phase}: RMS {got} N against {native} N at 4 ms"
        );
    }
}

#[test]
fn cli_resample_a_2_ms_log() {
    check_period(2);
}

#[test]
fn cli_resample_a_1_ms_log() {
    check_period(1);
}

#[test]
fn cli_resample_an_8_ms_log() {
    check_period(8);
}

#[test]
fn cli_resample_a_log_at_the_calibration_period_is_left_alone() {
    let (rows, _, r, err) = observe_resampled(4);
    assert!(err.contains("not resampled"), "{err}");
    assert_eq!(rows, read_log(&log_at(4)).unwrap().0.len());
    assert_eq!(&r, native());
}

#[test]
fn cli_resample_bad_input_is_a_clear_error() {
    let text = std::fs::read_to_string(log_at(2)).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Two rows 2 ms apart: less than one 4 ms period.
    let short = dir().join("short.csv");
    std::fs::write(
        &short,
        format!("{}\n{}\n{}\n", lines[0], lines[1], lines[2]),
    )
    .unwrap();
    // Row 11 repeats row 10's time.
    let mut back: Vec<String> = lines[..40].iter().map(|l| l.to_string()).collect();
    let t10 = back[10].split(',').next().unwrap().to_string();
    let rest = back[11].split_once(',').unwrap().1.to_string();
    back[11] = format!("{t10},{rest}");
    let backwards = dir().join("backwards.csv");
    std::fs::write(&backwards, back.join("\n") + "\n").unwrap();
    for (log, expected) in [
        (&short, "too short to resample"),
        (&backwards, "data row 11: time"),
    ] {
        let est = dir().join("bad_est.csv");
        let out = forcefuse(&[
            "observe",
            "--calibration",
            CALIBRATION,
            s(log),
            "-o",
            s(&est),
            "--resample",
        ]);
        assert!(!out.status.success());
        let err = stderr(&out);
        assert!(err.contains(expected) && err.contains(s(log)), "{err}");
        assert!(!est.exists());
    }
    // --resampled-log needs --resample.
    let out = forcefuse(&[
        "observe",
        "--calibration",
        CALIBRATION,
        s(&log_at(2)),
        "-o",
        s(&dir().join("x.csv")),
        "--resampled-log",
        s(&dir().join("y.csv")),
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--resample"), "{}", stderr(&out));
}
