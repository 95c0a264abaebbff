//! The grown log format (SPEC §8, docs/log-format.md): the commanded orientation `qref_*`,
//! optional torques, per-sensor timestamps, the timing report (dropped samples and jitter), and
//! segmentation from the commanded orientation when the measured one wanders like a real arm's.

use crate::support::calibration_common as common;

use std::sync::OnceLock;

use forcefuse::calibration::{CalibrationError, CalibrationSettings, calibrate};
use forcefuse::log::{DroppedSamples, Log, LogError, Truth, read_log_from, write_log_to};
use forcefuse::scenario::Scenario;
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const H: f64 = 0.004;

/// The default scenario's calibration log with contact phases, and its truth (built once).
fn calibration_log() -> &'static (Log, Truth) {
    static LOG: OnceLock<(Log, Truth)> = OnceLock::new();
    LOG.get_or_init(|| common::calibration_log(&Scenario::paper_default(), true))
}

fn to_csv(log: &Log, truth: Option<&Truth>) -> String {
    let mut out = Vec::new();
    write_log_to(&mut out, log, truth).unwrap();
    String::from_utf8(out).unwrap()
}

fn read(text: &str) -> Result<(Log, Option<Truth>), LogError> {
    read_log_from(text.as_bytes())
}

fn err(text: &str) -> String {
    read(text).expect_err("must be rejected").to_string()
}

/// Replace the value of `column` in data row `row` (1-based).
fn set_cell(text: &str, row: usize, column: &str, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let col = lines[0].split(',').position(|c| c == column).unwrap();
    let mut cells: Vec<&str> = lines[row].split(',').collect();
    cells[col] = value;
    lines[row] = cells.join(",");
    lines.join("\n") + "\n"
}

/// A log of `rows` rows with two accelerometers and every optional column: commanded
/// orientation (distinct from the measured one), torques, the force sensor's stamps and the
/// second accelerometer's stamps (the first has none).
fn full_log(rows: usize) -> Log {
    let mut log = Log {
        orientation_ref: Some(Vec::new()),
        torque: Some(Vec::new()),
        accelerometers: vec![Vec::new(), Vec::new()],
        force_time: Some(Vec::new()),
        accelerometer_time: vec![None, Some(Vec::new())],
        phase: Some(Vec::new()),
        phase_names: vec!["pose_a".into()],
        ..Log::default()
    };
    for k in 0..rows {
        let x = k as f64;
        let t = x * H;
        log.t.push(t);
        log.position_ref
            .push(Vector3::new(0.8, 0.0, 0.6 + 1e-5 * x));
        log.position.push(Vector3::new(0.8, 1e-7 * x, 0.6));
        let q_ref = UnitQuaternion::from_euler_angles(0.01 * x, -0.2, 0.3);
        log.orientation_ref.as_mut().unwrap().push(q_ref);
        log.orientation
            .push(UnitQuaternion::from_euler_angles(7e-6 * x.sin(), 0.0, 0.0) * q_ref);
        log.force.push(Vector3::new(5.0, -3.0 + x / 7.0, -119.375));
        log.torque
            .as_mut()
            .unwrap()
            .push(Vector3::new(0.01, -0.25, x / 3.0));
        log.accelerometers[0].push(Vector3::new(2.5, 2.47, 1.5 + 1e-5 * x));
        log.accelerometers[1].push(Vector3::new(2.0, 2.5, 3.0));
        log.force_time.as_mut().unwrap().push(t - 0.0011);
        log.accelerometer_time[1].as_mut().unwrap().push(t - 0.0003);
        log.phase.as_mut().unwrap().push(0);
    }
    log
}

const OLD_LOG: &str = "\
t,pref_x,pref_y,pref_z,p_x,p_y,p_z,qw,qx,qy,qz,fx,fy,fz,acc1_x,acc1_y,acc1_z,phase
0.000,0.8,0,0.6,0.8,0,0.6,0,1,0,0,5.0,-3.0,-119.5,2.5,2.5,2.01,pose_b
0.004,0.8,0,0.6,0.8,0,0.6,0,1,0,0,5.1,-3.0,-119.4,2.5,2.5,2.01,pose_b
";

#[test]
fn reads_logs_with_and_without_commanded_orientation() {
    // Without qref_*: the measured orientation stands in.
    let (old, _) = read(OLD_LOG).unwrap();
    assert!(old.orientation_ref.is_none());
    assert_eq!(old.commanded_orientation(), old.orientation.as_slice());
    // An old log writes back as it was read: no qref_* appears.
    assert!(!to_csv(&old, None).contains("qref_"));

    // With qref_* (in any column order): read as given, apart from the measured orientation.
    let with_ref = OLD_LOG
        .replacen("qz,", "qz,qref_x,qref_w,qref_y,qref_z,", 1)
        .replace("0,1,0,0,5.0", "0,1,0,0,0.6,0.8,0,0,5.0")
        .replace("0,1,0,0,5.1", "0,1,0,0,0.6,0.8,0,0,5.1");
    let (log, _) = read(&with_ref).unwrap();
    let q = log.orientation_ref.as_ref().expect("qref read");
    assert_eq!(q.len(), 2);
    assert_eq!([q[0].w, q[0].i, q[0].j, q[0].k], [0.8, 0.6, 0.0, 0.0]);
    assert_eq!(log.commanded_orientation(), q.as_slice());
    assert_eq!([log.orientation[0].w, log.orientation[0].i], [0.0, 1.0]);

    // A partial group is an error naming the missing column.
    let partial = with_ref.replacen("qref_z", "qref_zz", 1);
    let e = err(&partial);
    assert!(e.contains("missing column `qref_z`"), "{e}");
}

#[test]
fn round_trip_with_every_optional_column() {
    let log = full_log(12);
    let text = to_csv(&log, None);
    let header = text.lines().next().unwrap();
    assert!(
        header.starts_with(
            "t,pref_x,pref_y,pref_z,p_x,p_y,p_z,qw,qx,qy,qz,qref_w,qref_x,qref_y,qref_z,fx,fy,fz,\
             tx,ty,tz,acc1_x"
        ),
        "{header}"
    );
    assert!(header.contains("t_force,t_acc2,phase"), "{header}");
    assert!(!header.contains("t_acc1"), "{header}");
    let (back, truth) = read(&text).unwrap();
    assert!(truth.is_none());
    assert_eq!(back, log);
    assert_eq!(back.accelerometer_time(1), log.accelerometer_time(1));
    assert_eq!(back.accelerometer_time(0), None);

    // Each optional group off on its own still round-trips, and is absent after reading.
    let mut bare = log.clone();
    bare.torque = None;
    let (b, _) = read(&to_csv(&bare, None)).unwrap();
    assert_eq!(b, bare);
    assert!(b.torque.is_none() && b.orientation_ref.is_some());
    bare.orientation_ref = None;
    bare.force_time = None;
    bare.accelerometer_time.clear();
    let text = to_csv(&bare, None);
    assert!(!text.contains("qref_") && !text.contains("t_force") && !text.contains("tx,"));
    let (b, _) = read(&text).unwrap();
    assert_eq!(b, bare);
}

#[test]
fn commanded_orientation_must_be_unit() {
    let text = to_csv(&full_log(6), None);
    let qw: f64 = {
        let (log, _) = read(&text).unwrap();
        log.orientation_ref.unwrap()[2].w
    };
    let e = err(&set_cell(&text, 3, "qref_w", &format!("{:?}", qw + 1e-3)));
    assert!(
        e.contains("data row 3") && e.contains("commanded orientation"),
        "{e}"
    );
    // Within the tolerance (1e-6) is accepted.
    read(&set_cell(&text, 3, "qref_w", &format!("{:?}", qw + 1e-7))).unwrap();
    let e = err(&set_cell(&text, 4, "qref_y", "inf"));
    assert!(e.contains("data row 4") && e.contains("`qref_y`"), "{e}");
    // The writer refuses it too.
    let mut bad = full_log(6);
    let q = bad.orientation_ref.as_ref().unwrap()[1].into_inner() * 1.01;
    bad.orientation_ref.as_mut().unwrap()[1] = UnitQuaternion::new_unchecked(q);
    let mut out = Vec::new();
    let e = write_log_to(&mut out, &bad, None).unwrap_err();
    assert!(
        matches!(e, LogError::BadReferenceQuaternion { row: 2, .. }),
        "{e}"
    );
}

#[test]
fn per_sensor_timestamps_are_validated() {
    let text = to_csv(&full_log(8), None);
    let e = err(&set_cell(&text, 5, "t_force", "nan"));
    assert!(e.contains("data row 5") && e.contains("`t_force`"), "{e}");
    // Going back is an error naming row and column; a repeated stamp is accepted.
    let e = err(&set_cell(&text, 6, "t_acc2", "0.001"));
    assert!(
        e.contains("data row 6") && e.contains("`t_acc2`") && e.contains("before the previous"),
        "{e}"
    );
    let (log, _) = read(&text).unwrap();
    let previous = log.accelerometer_time(1).unwrap()[4];
    let (same, _) = read(&set_cell(&text, 6, "t_acc2", &format!("{previous:?}"))).unwrap();
    assert_eq!(same.accelerometer_time(1).unwrap()[5], previous);
    // Stamps of an accelerometer the log does not have, or misspelled, are header errors.
    let lines: Vec<&str> = text.lines().collect();
    let renamed = |to: &str| {
        let header = lines[0].replace("t_acc2", to);
        std::iter::once(header.as_str())
            .chain(lines[1..].iter().copied())
            .collect::<Vec<_>>()
            .join("\n")
    };
    let e = err(&renamed("t_acc3"));
    assert!(
        e.contains("`t_acc3`") && e.contains("accelerometer 3"),
        "{e}"
    );
    let e = err(&renamed("t_acc02"));
    assert!(e.contains("`t_acc02`"), "{e}");
    // The timestamps are kept apart from the extra columns.
    assert!(log.extra.is_empty());
}

/// Timestamps of `rows` samples at period `H` with Gaussian jitter of `jitter` s (fixed seed),
/// the samples at indices `dropped` left out.
fn jittered_times(rows: usize, jitter: f64, dropped: &[usize]) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let noise = Normal::new(0.0, jitter).unwrap();
    (0..rows)
        .filter(|i| !dropped.contains(i))
        .map(|i| 0.5 + i as f64 * H + noise.sample(&mut rng))
        .collect()
}

/// A log of the given timestamps (one accelerometer, constant signals).
fn log_with_times(t: Vec<f64>) -> Log {
    let n = t.len();
    Log {
        t,
        position_ref: vec![Vector3::new(0.8, 0.0, 0.6); n],
        position: vec![Vector3::new(0.8, 0.0, 0.6); n],
        orientation: vec![UnitQuaternion::identity(); n],
        force: vec![Vector3::new(0.0, 0.0, -120.0); n],
        accelerometers: vec![vec![Vector3::repeat(2.5); n]],
        ..Log::default()
    }
}

#[test]
fn timing_report_counts_drops_and_jitter() {
    let jitter = 1e-4;
    // One sample missing at index 100, two at 300–301, one at 700: 4 dropped, 3 places (rows
    // count the samples present, from 1).
    let t = jittered_times(1000, jitter, &[100, 300, 301, 700]);
    let log = log_with_times(t);
    // The reader accepts it (through CSV, as a user's log would come).
    let (back, _) = read(&to_csv(&log, None)).unwrap();
    let timing = back.timing().unwrap();
    eprintln!("{timing:?}");
    assert_eq!(timing.dropped_samples, 4);
    assert_eq!(
        timing.drops,
        vec![
            DroppedSamples {
                row: 101,
                missing: 1
            },
            DroppedSamples {
                row: 300,
                missing: 2
            },
            DroppedSamples {
                row: 698,
                missing: 1
            },
        ]
    );
    let h = timing.sample_period_s.unwrap();
    assert!((h / H - 1.0).abs() < 1e-3, "period {h}");
    assert!(
        (timing.jitter_std_s / jitter - 1.0).abs() < 0.1,
        "jitter {}",
        timing.jitter_std_s
    );

    // A clean log: no drops, jitter at rounding level.
    let clean = log_with_times((0..50).map(|i| i as f64 * H).collect());
    let timing = clean.timing().unwrap();
    assert_eq!(timing.dropped_samples, 0);
    assert!(timing.drops.is_empty());
    assert!(timing.jitter_std_s < 1e-12, "{}", timing.jitter_std_s);

    // Three samples missing in a row is a gap; time going back an error; both name the row.
    let gapped = log_with_times(jittered_times(200, jitter, &[50, 51, 52]));
    let e = read(&to_csv_unchecked(&gapped)).unwrap_err();
    assert!(
        matches!(e, LogError::Gap { row: 51, .. }) && e.to_string().contains("gap"),
        "{e}"
    );
    let mut back_in_time = log_with_times(jittered_times(200, jitter, &[]));
    back_in_time.t[120] = back_in_time.t[119] - 1e-5;
    let e = back_in_time.timing().unwrap_err();
    assert!(
        matches!(e, LogError::NonMonotonicTime { row: 121, .. }),
        "{e}"
    );
}

/// CSV of a log the writer would refuse (it validates): the header and rows by hand.
fn to_csv_unchecked(log: &Log) -> String {
    let mut ok = log.clone();
    let t = std::mem::take(&mut ok.t);
    ok.t = (0..t.len()).map(|i| i as f64 * H).collect();
    let text = to_csv(&ok, None);
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for (k, line) in lines.iter_mut().skip(1).enumerate() {
        let rest = line.split_once(',').unwrap().1.to_string();
        *line = format!("{:?},{rest}", t[k]);
    }
    lines.join("\n") + "\n"
}

/// The calibration log with a random walk of about `step` rad per sample (fixed seed) on the
/// *measured* orientation only; the commanded orientation stays exact.
fn wandering(log: &Log, step: f64) -> Log {
    let mut out = log.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, step / 3f64.sqrt()).unwrap();
    let mut walk = UnitQuaternion::identity();
    for q in out.orientation.iter_mut() {
        let d = Vector3::from_fn(|_, _| noise.sample(&mut rng));
        walk = UnitQuaternion::from_scaled_axis(d) * walk;
        walk.renormalize();
        *q = walk * *q;
    }
    out
}

#[test]
fn segmentation_uses_the_commanded_orientation() {
    let scenario = Scenario::paper_default();
    let (log, _) = calibration_log();
    assert!(log.orientation_ref.is_some(), "the simulator logs qref_*");
    let noisy = wandering(log, 7e-6);
    // The walk alone: its rms step per sample, and how far it wanders over the log.
    let walk: Vec<UnitQuaternion<f64>> = noisy
        .orientation
        .iter()
        .zip(&log.orientation)
        .map(|(n, q)| n * q.inverse())
        .collect();
    let per_sample = (walk
        .windows(2)
        .map(|w| w[1].angle_to(&w[0]).powi(2))
        .sum::<f64>()
        / (walk.len() - 1) as f64)
        .sqrt();
    let farthest = walk.iter().map(|w| w.angle()).fold(0.0, f64::max);
    eprintln!(
        "walk: rms {per_sample:.2e} rad per sample, farthest {farthest:.2e} rad over {} rows",
        walk.len()
    );
    assert!((per_sample / 7e-6 - 1.0).abs() < 0.05, "{per_sample}");

    // With qref_*: the calibration succeeds, the mass within its usual bar (0.2 %).
    let (cal, _) = calibrate(&noisy, &CalibrationSettings::default()).expect("calibrates");
    let e = common::errors(&scenario, &cal);
    eprintln!(
        "mass error {:.3e}, stiffness {:?}",
        e.mass_rel, e.stiffness_rel_worst
    );
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    assert!(e.stiffness_rel_worst.expect("contact phases") <= 0.02);

    // Without qref_*, the wandering measured orientation stands in and no hold is found: the
    // clear error of the real arm.
    let mut old = noisy.clone();
    old.orientation_ref = None;
    let e = calibrate(&old, &CalibrationSettings::default()).expect_err("must fail");
    eprintln!("{e}");
    assert!(
        matches!(&e, CalibrationError::Degenerate { phase, reason }
            if phase == "contact_x" && reason.contains("too short")),
        "{e}"
    );
}

#[test]
fn detected_segmentation_uses_the_commanded_orientation() {
    let scenario = Scenario::paper_default();
    let (log, _) = calibration_log();
    let mut noisy = wandering(log, 7e-6);
    noisy.phase = None;
    noisy.phase_names.clear();
    let (cal, _) = calibrate(&noisy, &CalibrationSettings::default()).expect("calibrates");
    let e = common::errors(&scenario, &cal);
    eprintln!("detected: mass error {:.3e}", e.mass_rel);
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    noisy.orientation_ref = None;
    let e = calibrate(&noisy, &CalibrationSettings::default()).expect_err("must fail");
    eprintln!("{e}");
    assert!(
        matches!(&e, CalibrationError::Degenerate { reason, .. } if reason.contains("shorter")),
        "{e}"
    );
}

#[test]
fn simulator_logs_the_commanded_orientation() {
    use forcefuse::cell::RobotCell;
    use forcefuse::program::{CalibrationOptions, CalibrationProgram, MotionProgram, run};
    use forcefuse::sim::Simulator;
    let scenario = Scenario::paper_default();
    let (log, _) = calibration_log();
    let q_ref = log.orientation_ref.as_ref().expect("qref_* logged");

    // The same program driven by hand: what it commands, row by row.
    let options = CalibrationOptions {
        contact: true,
        tool_tip: Vector3::from(scenario.tool.tip_offset_m),
        ..CalibrationOptions::default()
    };
    let mut probe = Simulator::new(&scenario, &[]).unwrap();
    let mut start = forcefuse::cell::Sample::zeros(probe.accelerometer_count());
    probe.read(&mut start).unwrap();
    let mut program = CalibrationProgram::new(&start, probe.sample_period(), &options).unwrap();
    let mut sim = Simulator::new(&scenario, program.screens()).unwrap();
    let mut commanded = Vec::new();
    run(&mut sim, &mut program, |_, _, command, _| {
        commanded.push(command.orientation_ref);
        Ok::<(), forcefuse::sim::SimulateError>(())
    })
    .unwrap();
    assert_eq!(q_ref, &commanded);

    // While the tool reorients the measured orientation lags the command: they are different
    // signals (and equal once settled).
    let lag = log
        .orientation
        .iter()
        .zip(q_ref)
        .map(|(q, r)| q.angle_to(r))
        .fold(0.0, f64::max);
    eprintln!("largest measured − commanded orientation {lag:.3e} rad");
    assert!(lag > 1e-3, "{lag}");
    // Settled at the end of the last hold: the orientation servo's residual 1.3 s after the
    // last reorientation is 2.5e-6 rad on the default cell.
    let last = log.len() - 1;
    assert!(log.orientation[last].angle_to(&q_ref[last]) < 1e-5);

    // And they survive the CSV.
    let text = to_csv(log, None);
    assert!(
        text.lines()
            .next()
            .unwrap()
            .contains("qref_w,qref_x,qref_y,qref_z")
    );
    let (back, _) = read(&text).unwrap();
    assert_eq!(back.orientation_ref.as_ref(), Some(q_ref));
}

fn keep_rows<T: Copy>(keep: &[usize], v: &mut Vec<T>) {
    let old = std::mem::take(v);
    *v = keep.iter().map(|&i| old[i]).collect();
}

/// `log` with the rows `dropped` left out (as a cell that lost those samples would log it).
fn without_rows(log: &Log, dropped: &[usize]) -> Log {
    let keep: Vec<usize> = (0..log.len()).filter(|i| !dropped.contains(i)).collect();
    select_rows(log, &keep)
}

/// The rows `keep` of `log`, in that order (a row may repeat).
fn select_rows(log: &Log, keep: &[usize]) -> Log {
    let mut d = log.clone();
    keep_rows(keep, &mut d.t);
    keep_rows(keep, &mut d.position_ref);
    keep_rows(keep, &mut d.position);
    keep_rows(keep, &mut d.orientation);
    keep_rows(keep, &mut d.force);
    if let Some(q) = d.orientation_ref.as_mut() {
        keep_rows(keep, q);
    }
    if let Some(p) = d.phase.as_mut() {
        keep_rows(keep, p);
    }
    for a in d.accelerometers.iter_mut() {
        keep_rows(keep, a);
    }
    d
}

#[test]
fn calibration_reads_a_log_with_isolated_drops_in_its_holds() {
    let scenario = Scenario::paper_default();
    let (log, _) = calibration_log();
    let middle = |phase: &str| {
        let s = log
            .segments()
            .into_iter()
            .find(|s| s.name == phase)
            .unwrap();
        (s.start + s.end) / 2
    };
    let dropped = [middle("pose_a"), middle("pose_b"), middle("contact_x")];
    let d = without_rows(log, &dropped);
    // Through CSV: the reader accepts the log and reports the drops.
    let (d, _) = read(&to_csv(&d, None)).unwrap();
    let timing = d.timing().unwrap();
    assert_eq!(timing.dropped_samples, 3);
    let first = *dropped.iter().min().expect("drops");
    assert_eq!(timing.drops[0].row, first + 1);
    let (cal, _) = calibrate(&d, &CalibrationSettings::default()).expect("calibrates");
    let e = common::errors(&scenario, &cal);
    eprintln!("drops in holds: mass error {:.3e}", e.mass_rel);
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    assert!(e.stiffness_rel_worst.expect("contact phases") <= 0.02);
}

#[test]
fn documented_example_reads() {
    let doc = include_str!("../../docs/log-format.md");
    let csv = doc
        .split("```csv\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("docs/log-format.md has a csv example");
    let (log, truth) = read(csv).unwrap();
    assert_eq!(log.len(), 2);
    assert!(truth.is_none());
    assert!(log.orientation_ref.is_some());
    assert!(log.orientation[1].angle_to(&log.commanded_orientation()[1]) > 1e-6);
}

#[test]
fn calibration_puts_back_samples_dropped_inside_its_identification_steps() {
    let scenario = Scenario::paper_default();
    let (log, _) = calibration_log();
    let at = |phase: &str, fraction: f64| {
        let s = log
            .segments()
            .into_iter()
            .find(|s| s.name == phase)
            .unwrap();
        s.start + ((s.end - s.start) as f64 * fraction) as usize
    };
    // Inside each step (just after the reference steps, where the servo responds), a sweep,
    // and two in a row in the z step.
    let z = at("step_z", 0.1);
    let dropped = [
        at("step_x", 0.1),
        at("step_y", 0.1),
        z,
        z + 1,
        at("step_x", 0.6),
        at("sweep_y", 0.5),
    ];
    let d = without_rows(log, &dropped);
    let (d, _) = read(&to_csv(&d, None)).unwrap();
    let (cal, prov) = calibrate(&d, &CalibrationSettings::default()).expect("calibrates");
    assert_eq!(prov.timing.dropped_samples, dropped.len());
    let e = common::errors(&scenario, &cal);
    let fits = [&cal.axis.x, &cal.axis.y, &cal.axis.z].map(|a| a.oe_fit_percent);
    eprintln!(
        "drops in steps: mass error {:.3e}, OE validation fits {fits:?} %",
        e.mass_rel
    );
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    assert!(e.stiffness_rel_worst.expect("contact phases") <= 0.02);
    for fit in fits {
        assert!(fit >= 99.5, "OE validation fit {fit} %");
    }
    let report = forcefuse::calibration::render_report(&cal, &prov);
    assert!(report.contains("6 dropped sample(s)"), "{report}");
}

#[test]
fn a_dropped_sample_keeps_a_reference_step_sharp_and_a_ramp_straight() {
    // Rows at 0..=5 × 4 ms with row 3 missing; the reference holds, then steps at row 3
    // (x) or ramps throughout (y); the measured position moves linearly.
    let h = 0.004;
    let rows = [0usize, 1, 2, 4, 5];
    let log = Log {
        t: rows.iter().map(|&k| k as f64 * h).collect(),
        position_ref: rows
            .iter()
            .map(|&k| Vector3::new(if k >= 3 { 0.01 } else { 0.0 }, 0.3 * k as f64 * h, 0.0))
            .collect(),
        position: rows
            .iter()
            .map(|&k| Vector3::new(k as f64, 0.0, 0.0))
            .collect(),
        orientation: vec![UnitQuaternion::identity(); rows.len()],
        force: vec![Vector3::zeros(); rows.len()],
        accelerometers: vec![vec![Vector3::zeros(); rows.len()]],
        ..Log::default()
    };
    let timing = log.timing().unwrap();
    assert_eq!(timing.drops, vec![DroppedSamples { row: 4, missing: 1 }]);
    let filled = log.with_drops_filled(&timing.drops);
    assert_eq!(filled.len(), 6);
    assert!((filled.t[3] - 3.0 * h).abs() < 1e-15);
    // The step is not smeared over the missing row: held before it (one sample of timing
    // uncertainty, not a half step).
    assert_eq!(filled.position_ref[3].x, 0.0);
    assert!((filled.position_ref[3].y - 0.3 * 3.0 * h).abs() < 1e-15);
    assert!((filled.position[3].x - 3.0).abs() < 1e-12);
    // The rows that were logged are unchanged.
    for (i, &k) in rows.iter().enumerate() {
        let j = if k >= 3 { i + 1 } else { i };
        assert_eq!(filled.position_ref[j], log.position_ref[i]);
        assert_eq!(filled.t[j], log.t[i]);
    }
}

/// `log` with copies of its rows `copies` inserted before row `at`, the timestamps re-spaced on
/// the sample grid.
fn with_rows_inserted(log: &Log, at: usize, copies: &[usize]) -> Log {
    let keep: Vec<usize> = (0..at)
        .chain(copies.iter().copied())
        .chain(at..log.len())
        .collect();
    let mut d = select_rows(log, &keep);
    let h = log.t[1] - log.t[0];
    for (k, t) in d.t.iter_mut().enumerate() {
        *t = log.t[0] + k as f64 * h;
    }
    d
}

#[test]
fn a_long_rest_after_the_retreat_is_not_taken_for_the_hold_in_contact() {
    // A program of another tool that rests 2 s after each retreat, inside the contact phase:
    // the rest is the phase's longest constant run, but in free space. (The long program
    // retreats to where its baseline was: copies of the baseline's rows, with their noise,
    // make the rest.)
    let scenario = Scenario::paper_default();
    let (log, _) = calibration_log();
    let mut d = log.clone();
    for phase in ["contact_x", "contact_y", "contact_z"] {
        let s = d.segments().into_iter().find(|s| s.name == phase).unwrap();
        let baseline: Vec<usize> = (s.start..s.start + 50).collect();
        let copies: Vec<usize> = (0..10).flat_map(|_| baseline.iter().copied()).collect();
        d = with_rows_inserted(&d, s.end, &copies);
    }
    let (cal, _) = calibrate(&d, &CalibrationSettings::default()).expect("calibrates");
    let e = common::errors(&scenario, &cal);
    assert!(
        e.stiffness_rel_worst.expect("contact phases") <= 0.02,
        "{:?}",
        e.stiffness
    );
}
