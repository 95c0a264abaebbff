//! Degenerate calibration logs fail with a typed error naming the cause and the phase.

use crate::support::calibration_common as common;

use std::sync::OnceLock;

use forcefuse::calibration::{CalibrationError, CalibrationSettings, calibrate};
use forcefuse::frames::Axis;
use forcefuse::log::Log;
use forcefuse::scenario::Scenario;

fn base() -> &'static Log {
    static LOG: OnceLock<Log> = OnceLock::new();
    LOG.get_or_init(|| common::calibration_log(&Scenario::paper_default(), true).0)
}

fn rows_of(log: &Log, phase: &str) -> std::ops::Range<usize> {
    let s = log
        .segments()
        .into_iter()
        .find(|s| s.name == phase)
        .expect("phase present");
    s.start..s.end
}

fn run(log: &Log) -> CalibrationError {
    calibrate(log, &CalibrationSettings::default()).expect_err("must fail")
}

#[test]
fn robot_that_never_moved() {
    let mut log = base().clone();
    let r = rows_of(&log, "step_y");
    let hold = log.position_ref[r.start];
    for k in r {
        log.position_ref[k] = hold;
    }
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::NoMotion { phase, .. } if phase == "step_y"),
        "{e}"
    );
    assert!(e.to_string().contains("never moved"), "{e}");
}

#[test]
fn robot_blocked_does_not_follow_the_step() {
    let mut log = base().clone();
    let r = rows_of(&log, "step_z");
    let p0 = log.position[r.start];
    for k in r {
        log.position[k] = p0;
    }
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::NoMotion { phase, .. } if phase == "step_z"),
        "{e}"
    );
}

#[test]
fn pose_missing() {
    let mut log = base().clone();
    // Relabel pose A's hold as its settling phase: the log no longer has pose A.
    let settle = log
        .phase_names
        .iter()
        .position(|n| n == "settle_a")
        .expect("settle_a") as u16;
    let r = rows_of(&log, "pose_a");
    let phase = log.phase.as_mut().expect("phase column");
    for k in r {
        phase[k] = settle;
    }
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::MissingPhase { phase } if phase == "pose_a"),
        "{e}"
    );
}

#[test]
fn pose_without_gravity_change() {
    let mut log = base().clone();
    // Poses A's and C's holds replaced by pose B's readings: every hold has one gravity
    // direction.
    let b = rows_of(&log, "pose_b");
    for pose in ["pose_a", "pose_c"] {
        for (ka, kb) in rows_of(&log, pose).zip(b.clone().cycle()) {
            log.orientation[ka] = log.orientation[kb];
            log.force[ka] = log.force[kb];
            for acc in &mut log.accelerometers {
                acc[ka] = acc[kb];
            }
        }
    }
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::Degenerate { phase, reason } if phase.contains("pose_a") && reason.contains("gravity")),
        "{e}"
    );
}

#[test]
fn dead_accelerometer_channel() {
    let mut log = base().clone();
    for v in &mut log.accelerometers[1] {
        v.y = 2.5;
    }
    let e = run(&log);
    // Constant over the whole log: called dead before any phase is fitted.
    assert!(
        matches!(&e, CalibrationError::DeadChannel { accelerometer: 2, axis: Axis::Y, phase, .. } if phase == "(every phase)"),
        "{e}"
    );
    assert!(e.to_string().contains("2.5 V on every one of"), "{e}");
}

#[test]
fn accelerometer_channel_dead_during_one_step() {
    let mut log = base().clone();
    for k in rows_of(&log, "step_y") {
        log.accelerometers[1][k].y = 2.5;
    }
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::DeadChannel { accelerometer: 2, axis: Axis::Y, phase, .. } if phase == "step_y"),
        "{e}"
    );
}

#[test]
fn saturated_accelerometer_channel() {
    let mut log = base().clone();
    let rail = 2.9;
    for v in &mut log.accelerometers[0] {
        v.x = v.x.min(rail);
    }
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::Saturated { accelerometer: 1, axis: Axis::X, value, .. } if *value == rail),
        "{e}"
    );
    assert!(e.to_string().contains("phase"), "{e}");
}

#[test]
fn nan_inside_a_window() {
    let mut log = base().clone();
    let r = rows_of(&log, "pose_b");
    let k = r.start + r.len() / 2;
    log.force[k].z = f64::NAN;
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::NonFinite { phase, column, row, .. } if phase == "pose_b" && column == "fz" && *row == k + 1),
        "{e}"
    );
    let mut log = base().clone();
    let k = rows_of(&log, "step_x").start + 5;
    log.accelerometers[1][k].x = f64::INFINITY;
    let e = run(&log);
    assert!(
        matches!(&e, CalibrationError::NonFinite { phase, column, .. } if phase == "step_x" && column == "acc2_x"),
        "{e}"
    );
}

#[test]
fn accelerometer_count_that_does_not_match() {
    let settings = CalibrationSettings {
        expected_accelerometers: Some(3),
        ..CalibrationSettings::default()
    };
    let e = calibrate(base(), &settings).expect_err("must fail");
    assert!(
        matches!(
            e,
            CalibrationError::AccelerometerCount {
                expected: 3,
                found: 2
            }
        ),
        "{e}"
    );
    // An accelerometer column shorter than the log.
    let mut log = base().clone();
    log.accelerometers[1].pop();
    let e = run(&log);
    assert!(matches!(e, CalibrationError::Log(_)), "{e}");
}

#[test]
fn no_contact_phase_and_no_stiffness() {
    let log = common::calibration_log(&Scenario::paper_default(), false).0;
    let e = run(&log);
    assert!(
        matches!(e, CalibrationError::StiffnessMissing { axis: Axis::X }),
        "{e}"
    );
    let settings = CalibrationSettings {
        servo_stiffness_n_per_m: Some(1.5e5),
        ..CalibrationSettings::default()
    };
    let (cal, _) = calibrate(&log, &settings).expect("given stiffness");
    assert!(cal.axis.x.servo_stiffness_n_per_m.is_none());
    assert_eq!(cal.axis.x.observer.servo_stiffness_n_per_m, 1.5e5);
}
