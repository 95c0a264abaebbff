//! The calibration on the default scenario (the paper's cell): accuracy against the scenario's
//! truth, the sensor lags, the fusion, the saved file.

use crate::support::calibration_common as common;

use forcefuse::calibration::render_report;
use forcefuse::scenario::Scenario;

/// The mass, sensitivity and offset bars (offsets: 0.01 m/s² or 3 standard errors).
fn assert_sensor_bars(e: &common::Errors) {
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    assert!(
        e.sensitivity_rel_worst <= 0.005,
        "sens {}",
        e.sensitivity_rel_worst
    );
    for row in &e.offset {
        for &(err, se) in row {
            assert!(
                err.abs() <= 0.01f64.max(3.0 * se),
                "offset {err} m/s² (se {se})"
            );
        }
    }
}

#[test]
fn default_scenario_meets_the_accuracy_bars() {
    let scenario = Scenario::paper_default();
    let (log, truth) = common::calibration_log(&scenario, true);
    let (cal, prov) = common::calibrate_default(&log);
    let e = common::errors(&scenario, &cal);
    eprintln!("{e:#?}");
    eprintln!("{}", render_report(&cal, &prov));
    assert_sensor_bars(&e);
    assert!(e.bias_worst_n <= 0.1, "bias {}", e.bias_worst_n);
    assert!(e.oe_fit_worst >= 99.5, "fit {}", e.oe_fit_worst);
    let k = e
        .stiffness_rel_worst
        .expect("contact phases give a stiffness");
    assert!(k <= 0.02, "stiffness {k}");

    for (i, a) in common::fusion_vs_best_single(&scenario, &cal, &log, &truth)
        .iter()
        .enumerate()
    {
        eprintln!("axis {i}: {a:?}");
        assert!(
            a.fused_var <= a.best_var,
            "axis {i}: fused {} > best single {}",
            a.fused_var,
            a.best_var
        );
    }
    for ax in cal.axis.as_array() {
        let tau_u = 1.0 / (2.0 * std::f64::consts::PI * 200.0);
        let tau_a = 1.0 / (2.0 * std::f64::consts::PI * 500.0);
        eprintln!(
            "lags {:.4} ms ({:.2} %), {:.4} ms ({:.2} %)",
            ax.sensors.force_sensor_lag * 1e3,
            100.0 * (ax.sensors.force_sensor_lag / tau_u - 1.0),
            ax.sensors.accelerometer_lag * 1e3,
            100.0 * (ax.sensors.accelerometer_lag / tau_a - 1.0)
        );
        assert!((ax.sensors.force_sensor_lag / tau_u - 1.0).abs() < 0.05);
        // The accelerometers' lag (0.32 ms, 8 % of a sample period) is only weakly identifiable
        // from 4 ms samples: over seeds 1–8 its estimate scatters by 0.3–11 %. Its effect on
        // the observer, a velocity-proportional bias, is calibrated out by the ripple gains
        // (tests/integration/observer_experiments.rs checks the cruise bias).
        assert!((ax.sensors.accelerometer_lag / tau_a - 1.0).abs() < 0.15);
    }
}

#[test]
fn saved_file_gain_is_the_riccati_solution_of_its_matrices() {
    use forcefuse::calibration::Calibration;
    use nalgebra::DMatrix;
    let scenario = Scenario::paper_default();
    let (log, _) = common::calibration_log(&scenario, true);
    let (cal, _) = common::calibrate_default(&log);
    let dir = std::env::temp_dir().join(format!("forcefuse-cal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("calibration.toml");
    let _ = std::fs::remove_file(&path);
    cal.save(&path, false).unwrap();
    assert!(
        cal.save(&path, false).is_err(),
        "never overwrites without force"
    );
    let loaded = Calibration::load(&path).unwrap();
    assert_eq!(loaded.accelerometer.len(), 2);
    let m = |v: &Vec<Vec<f64>>| DMatrix::from_fn(v.len(), v[0].len(), |i, j| v[i][j]);
    for ax in loaded.axis.as_array() {
        let o = &ax.observer;
        let k =
            forcefuse::riccati::kalman_discrete(&m(&o.a), &m(&o.c), &m(&o.q), &m(&o.r)).unwrap();
        let stored = m(&o.gain);
        let diff = (&k.filter_gain - &stored).norm() / stored.norm();
        assert!(diff < 1e-8, "gain differs by {diff:e}");
    }
    loaded.observer().expect("the stored observer builds");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_file_reads_back_to_the_same_calibration_and_text() {
    let scenario = Scenario::paper_default();
    let (log, _) = common::calibration_log(&scenario, true);
    let (cal, _) = common::calibrate_default(&log);
    let text = cal.to_toml();
    let loaded: forcefuse::calibration::Calibration = toml::from_str(&text).unwrap();
    assert_eq!(loaded, cal);
    assert_eq!(loaded.to_toml(), text);
    // The robot model and the sensor channels keep their places among the axis keys.
    let table = &text[text.find("[axis.x]").unwrap()..text.find("[axis.x.noise]").unwrap()];
    let keys: Vec<&str> = table
        .lines()
        .filter_map(|l| l.split_once(" = ").map(|(k, _)| k))
        .collect();
    assert_eq!(
        keys,
        [
            "oe_b",
            "oe_f",
            "oe_b_std",
            "oe_f_std",
            "oe_fit_percent",
            "oe_fit_estimation_percent",
            "servo_stiffness_n_per_m",
            "servo_stiffness_std_n_per_m",
            "force_sensor_lag_s",
            "accelerometer_lag_s",
            "force_sensor_ripple_per_s",
            "accelerometer_ripple_per_s",
            "force_sensor_ripple_std_per_s",
            "accelerometer_ripple_std_per_s",
            "cross_axis_motion",
            "validation_residual_m",
        ]
    );
}

#[test]
fn detected_windows_match_the_phase_column() {
    let scenario = Scenario::paper_default();
    let (mut log, _) = common::calibration_log(&scenario, true);
    let (with_phases, _) = common::calibrate_default(&log);
    log.phase = None;
    log.phase_names.clear();
    let (detected, prov) = common::calibrate_default(&log);
    assert_eq!(
        prov.segmentation.source,
        forcefuse::calibration::SegmentSource::Detected
    );
    assert_eq!(prov.segmentation.contacts.len(), 3);
    let e = common::errors(&scenario, &detected);
    eprintln!("detected: {e:#?}");
    assert!(e.mass_rel <= 0.002 && e.sensitivity_rel_worst <= 0.005 && e.bias_worst_n <= 0.1);
    assert!(e.oe_fit_worst >= 99.5);
    assert!(e.stiffness_rel_worst.expect("contacts detected") <= 0.02);
    assert!((detected.mass_kg - with_phases.mass_kg).abs() < 3.0 * with_phases.mass_std_kg);
}

#[test]
fn live_calibration_drives_the_cell_through_the_same_code() {
    use forcefuse::calibration::{CalibrationSettings, calibrate, run_program_and_calibrate};
    use forcefuse::cell::{RobotCell, Sample};
    use forcefuse::program::{CalibrationOptions, CalibrationProgram as Program, MotionProgram};
    use forcefuse::sim::Simulator;
    let scenario = Scenario::paper_default();
    let mut probe = Simulator::new(&scenario, &[]).unwrap();
    let mut start = Sample::zeros(probe.accelerometer_count());
    probe.read(&mut start).unwrap();
    // From the commanded start pose, as `simulate` builds its programs.
    start.position = scenario.initial_position();
    let mut program = Program::new(
        &start,
        probe.sample_period(),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let mut cell = Simulator::new(&scenario, program.screens()).unwrap();
    let settings = CalibrationSettings::default();
    let run = run_program_and_calibrate(&mut cell, &mut program, &settings).unwrap();
    let (from_log, _) = calibrate(&run.log, &settings).unwrap();
    assert_eq!(run.calibration, from_log);
    let (recorded, _) = common::calibration_log(&scenario, true);
    assert_eq!(
        run.log, recorded,
        "the live record equals the simulated log"
    );
    // The robot time is the program's: one sample period per row.
    let h = scenario.sample_period_s;
    assert!((run.calibration.robot_time_s - run.log.len() as f64 * h).abs() < 1e-9);
}

/// The key world `scenarios/keys/<key>.toml` and its calibration program's log.
fn key_world_calibration_log(key: &str) -> (Scenario, forcefuse::log::Log) {
    let scenario = crate::support::sim_common::key_world(key);
    let (log, _) = common::calibration_log(&scenario, true);
    (scenario, log)
}

/// Accelerometers mounted off the tool's axes (`scenarios/keys/accelerometer_mounting_rpy_rad.toml`,
/// 20–40 mrad): the calibration fits each one's rotation and keeps the bars. Assuming the
/// identity mounting (before the fit), the same log gave sensitivities 2.7 % and offsets
/// 0.26 m/s² off; with it 0.14 % and 0.0075 m/s², the mountings 0.6 and 1.2 mrad.
#[test]
fn misaligned_accelerometers_are_calibrated_with_their_mounting() {
    let (scenario, log) = key_world_calibration_log("accelerometer_mounting_rpy_rad");
    let (cal, _) = common::calibrate_default(&log);
    let e = common::errors(&scenario, &cal);
    eprintln!("{e:#?}");
    for (j, &(angle, se)) in e.mounting.iter().enumerate() {
        let truth = scenario.accelerometer[j].mounting_rpy_rad;
        eprintln!(
            "accelerometer {}: mounting {:?} rad (truth {truth:?}), off by {:.3} mrad (se {:.3})",
            j + 1,
            cal.accelerometer[j].mounting_rpy_rad,
            angle * 1e3,
            se * 1e3
        );
        assert!(angle <= 0.002, "accelerometer {}: {angle} rad", j + 1);
    }
    assert_sensor_bars(&e);
    // The file keeps the mounting: the observer's accelerometers read it back.
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("misaligned.toml");
    std::fs::write(&file, cal.to_toml()).unwrap();
    let back = forcefuse::calibration::Calibration::load(&file).unwrap();
    let sensors = back.sensor_model().unwrap();
    for (a, c) in sensors
        .fusion
        .accelerometers()
        .iter()
        .zip(&cal.accelerometer)
    {
        assert!(a.mounting().angle_to(&c.mounting()) < 1e-12);
        assert!(a.mounting().angle() > 0.01);
    }
}

/// Accelerometers off the centre of mass (`scenarios/keys/accelerometer_position_m.toml`: at
/// (±0.05, 0, 0.15) m, the centre of mass at the tool-frame origin): the calibration measures
/// each one's lever arm from the reorientations and keeps the bars. Over 40 noise draws
/// (`forcefuse simulate --program calibration --seed N`, then `calibrate`; docs/observer.md §10)
/// the errors were at most 7.7 mm (the good accelerometer) and 12.1 mm (the noisy one, 4× its
/// noise) in norm, the scatter 0.9–1.3 × the reported standard errors, with a bias of −2.2 and
/// −1.7 mm along z (1.4 % of the lever arm). On the centred cell the lever arms come out within
/// their standard errors' reach of zero.
#[test]
fn accelerometers_off_the_centre_of_mass_are_calibrated_with_their_lever_arms() {
    let (scenario, log) = key_world_calibration_log("accelerometer_position_m");
    let (cal, _) = common::calibrate_default(&log);
    let e = common::errors(&scenario, &cal);
    assert_sensor_bars(&e);
    for (j, (a, bar)) in cal.accelerometer.iter().zip([0.010, 0.015]).enumerate() {
        let truth = nalgebra::Vector3::from(scenario.accelerometer[j].position_m);
        let r = nalgebra::Vector3::from(a.lever_arm_m.expect("determined by the reorientations"));
        let se = a.lever_arm_std_m.expect("with its standard errors");
        eprintln!(
            "accelerometer {}: lever arm {r:.4?} m (truth {truth:.3?}), se {se:.4?} m",
            j + 1
        );
        assert!(
            (r - truth).norm() <= bar,
            "accelerometer {}: {:.4} m off",
            j + 1,
            (r - truth).norm()
        );
        assert!(
            se.iter().all(|&s| s > 1e-4 && s < 0.005),
            "accelerometer {}: se {se:?}",
            j + 1
        );
    }
    // The centred cell: no lever arm beyond 4 standard errors plus the bias seen above.
    let (centred, _) =
        common::calibrate_default(&common::calibration_log(&Scenario::paper_default(), true).0);
    for (j, a) in centred.accelerometer.iter().enumerate() {
        let (r, se) = (a.lever_arm_m.unwrap(), a.lever_arm_std_m.unwrap());
        for i in 0..3 {
            assert!(
                r[i].abs() <= 4.0 * se[i] + 0.0025,
                "centred accelerometer {}: {r:?} ± {se:?}",
                j + 1
            );
        }
    }
    // The file keeps it: the observer's accelerometers read it back; a bad value is refused.
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("lever_arms.toml");
    std::fs::write(&file, cal.to_toml()).unwrap();
    let back = forcefuse::calibration::Calibration::load(&file).unwrap();
    let sensors = back.sensor_model().unwrap();
    for (acc, c) in sensors
        .fusion
        .accelerometers()
        .iter()
        .zip(&cal.accelerometer)
    {
        assert_eq!(
            acc.lever_arm(),
            nalgebra::Vector3::from(c.lever_arm_m.unwrap())
        );
    }
    let mut bad = cal.clone();
    bad.accelerometer[1].lever_arm_m = Some([0.0, f64::NAN, 0.1]);
    let message = bad.sensor_model().unwrap_err().to_string();
    assert!(message.contains("accelerometer 2 lever_arm_m"), "{message}");
}

/// A servo with integral action (`scenarios/keys/robot_integral_gain_per_s.toml`) has no static
/// deflection under the contact force: the calibration says so per axis and designs the
/// observer without a static contact coupling (K = ∞), where it used to stop with "no positive
/// stiffness"; the file loads back (its gains recomputed) and the default cell's servo is not
/// mistaken for one.
#[test]
fn a_servo_with_integral_action_is_calibrated_without_a_static_coupling() {
    let (scenario, log) = key_world_calibration_log("robot_integral_gain_per_s");
    let (cal, prov) = common::calibrate_default(&log);
    for (axis, a) in cal.axis.as_array().iter().enumerate() {
        assert!(a.servo_integral_action, "axis {axis}");
        assert_eq!(a.servo_stiffness_n_per_m, None, "axis {axis}");
        assert_eq!(
            a.observer.servo_stiffness_n_per_m,
            f64::INFINITY,
            "axis {axis}"
        );
        assert_eq!(
            prov.stiffness_source[axis],
            forcefuse::calibration::StiffnessSource::NoStaticCompliance
        );
    }
    assert!(
        cal.warnings.iter().any(|w| w.contains("integral action")),
        "{:?}",
        cal.warnings
    );
    assert_sensor_bars(&common::errors(&scenario, &cal));
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("integral.toml");
    std::fs::write(&file, cal.to_toml()).unwrap();
    let back = forcefuse::calibration::Calibration::load(&file).unwrap();
    back.observer()
        .expect("an observer without a static contact coupling");

    let (log, _) = common::calibration_log(&Scenario::paper_default(), true);
    let (cal, _) = common::calibrate_default(&log);
    assert!(cal.axis.as_array().iter().all(|a| !a.servo_integral_action));
}

/// A slow integrator (1.4 /s on the integral key world): over the 1.2 s contact hold its
/// deflection decays only to about a quarter of the start's, which the first bar (below 0.25)
/// missed; the decay rate over the hold's second half (above 0.2 /s, where a PD servo shows
/// none) finds it on every axis, and the file loads back with its observer. On the never-worse
/// worlds three such servos stopped the calibration ("no positive stiffness", `docs/worlds.md`).
#[test]
fn a_slow_integrator_is_detected_by_the_deflection_decay_rate() {
    let mut scenario = crate::support::sim_common::key_world("robot_integral_gain_per_s");
    scenario.robot.integral_gain_per_s = 1.4;
    let (log, _) = common::calibration_log(&scenario, true);
    let (cal, _) = common::calibrate_default(&log);
    for (axis, a) in cal.axis.as_array().iter().enumerate() {
        assert!(a.servo_integral_action, "axis {axis}");
        assert_eq!(
            a.observer.servo_stiffness_n_per_m,
            f64::INFINITY,
            "axis {axis}"
        );
    }
    assert_sensor_bars(&common::errors(&scenario, &cal));
    cal.observer()
        .expect("an observer without a static contact coupling");
}

/// The compact program (`Schedule::Compact`) on the default scenario: one contact with the
/// oblique default screen gives the three stiffnesses, within 15 s of robot time, and the
/// accuracy bars of the long program hold (offsets at 3 standard errors, 5 here: one fixed
/// noise draw of 18 offsets, docs/plans.md); on a cross-coupled servo that one press is refused
/// with the remedy named.
/// The calibration program of `schedule` (default options otherwise) run on `scenario`.
fn run_schedule(
    scenario: &Scenario,
    schedule: forcefuse::program::Schedule,
) -> forcefuse::sim::SimulatedRun {
    use forcefuse::program::{CalibrationOptions, CalibrationProgram};
    let options = CalibrationOptions {
        schedule,
        ..CalibrationOptions::default()
    };
    forcefuse::sim::simulate(scenario, |start, h| {
        CalibrationProgram::new(start, h, &options)
    })
    .unwrap()
}

#[test]
fn the_compact_program_meets_the_bars_with_one_oblique_contact() {
    use forcefuse::calibration::{CalibrationError, CalibrationSettings, calibrate};
    use forcefuse::program::Schedule;

    let compact = |scenario: &Scenario| run_schedule(scenario, Schedule::Compact);
    let scenario = Scenario::paper_default();
    let run = compact(&scenario);
    assert!(
        run.summary.duration_s <= 15.0,
        "{} s",
        run.summary.duration_s
    );
    let names = run.log.phase_names.clone();
    assert!(names.iter().any(|n| n == "contact_xyz"), "{names:?}");
    assert!(!names.iter().any(|n| n == "contact_x"), "{names:?}");
    let (cal, _) = common::calibrate_default(&run.log);
    let e = common::errors(&scenario, &cal);
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    assert!(
        e.sensitivity_rel_worst <= 0.005,
        "sens {}",
        e.sensitivity_rel_worst
    );
    assert!(e.bias_worst_n <= 0.1, "bias {}", e.bias_worst_n);
    assert!(e.oe_fit_worst >= 99.5, "fit {}", e.oe_fit_worst);
    for row in &e.offset {
        for &(err, se) in row {
            assert!(
                err.abs() <= 0.01f64.max(5.0 * se),
                "offset {err} m/s² (se {se})"
            );
        }
    }
    for (i, k) in e.stiffness.iter().enumerate() {
        let (err, se) = k.expect("every axis's stiffness from the one contact");
        assert!(
            err.abs() <= 0.02f64.max(5.0 * se),
            "axis {i}: stiffness {err} (se {se})"
        );
    }
    assert!(
        cal.warnings.iter().all(|w| !w.contains("cross-coupled")),
        "{:?}",
        cal.warnings
    );
    // Without the phase column the contact is detected, and its move along the diagonal gives
    // the three axes their records.
    let mut bare = run.log.clone();
    bare.phase = None;
    bare.phase_names.clear();
    let (cal, _) = common::calibrate_default(&bare);
    let e = common::errors(&scenario, &cal);
    for (i, k) in e.stiffness.iter().enumerate() {
        let (err, se) = k.expect("every axis's stiffness from the detected contact");
        assert!(
            err.abs() <= 0.02f64.max(5.0 * se),
            "axis {i}: stiffness {err} (se {se})"
        );
    }

    let coupled = Scenario::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/keys/robot_cross_coupling.toml"
    )))
    .unwrap();
    let run = compact(&coupled);
    let err = calibrate(&run.log, &CalibrationSettings::default()).unwrap_err();
    assert!(
        matches!(&err, CalibrationError::Degenerate { phase, reason }
            if phase == "contact_xyz" && reason.contains("screens across each axis")),
        "{err}"
    );
}

#[test]
fn the_compact_program_gathers_more_information_per_second_than_the_long_one() {
    // The D-optimality criterion (src/calibration/information.rs) per second of robot time:
    // the compact program is shorter by better excitation, not by harsher motion, so every
    // block of parameters must come out more informed per second (measured on this cell: 1.3×
    // for mass and bias, 1.4× for the accelerometers, 2.3× for the robot models, 4.6× for the
    // stiffnesses, 1.8× in all).
    use forcefuse::calibration::information::ProgramInformation;
    use forcefuse::program::Schedule;

    let scenario = Scenario::paper_default();
    let information = |schedule| {
        let run = run_schedule(&scenario, schedule);
        let (cal, prov) = common::calibrate_default(&run.log);
        let report = forcefuse::calibration::render_report(&cal, &prov);
        assert!(report.contains("## Information per second of robot time (D-optimality)"));
        ProgramInformation::of(&cal, &prov)
    };
    let long = information(Schedule::Long);
    let compact = information(Schedule::Compact);
    assert_eq!(long.blocks.len(), compact.blocks.len());
    for (l, c) in long.blocks.iter().zip(&compact.blocks) {
        let (l_s, c_s) = (
            l.per_second(long.robot_time_s).expect("determined"),
            c.per_second(compact.robot_time_s).expect("determined"),
        );
        assert!(
            c_s > l_s,
            "{}: compact {c_s:.4e} against long {l_s:.4e}",
            l.name
        );
    }
    assert!(compact.per_second().unwrap() > 1.5 * long.per_second().unwrap());
}
