//! The motion programs on the simulated cell: phases, timing, accelerations, guarded contact,
//! the free-contact experiment, and byte-identical logs from one seed.

use forcefuse::cell::{RobotCell, Sample};
use forcefuse::log::write_log_to;
use forcefuse::program::{
    self, Axis, CALIBRATION_PHASES, CalibrationOptions, CalibrationProgram, FreeContact,
    FreeContactOptions, Phase, ProgramError, Schedule,
};
use forcefuse::scenario::Scenario;
use forcefuse::sim::{SimulateError, SimulatedRun, Simulator, simulate};

fn calibration(scenario: &Scenario, contact: bool) -> SimulatedRun {
    calibration_with(scenario, contact, Schedule::Compact)
}

fn calibration_with(scenario: &Scenario, contact: bool, schedule: Schedule) -> SimulatedRun {
    let options = CalibrationOptions {
        contact,
        schedule,
        ..CalibrationOptions::default()
    };
    simulate(scenario, |start, h| {
        CalibrationProgram::new(start, h, &options)
    })
    .unwrap()
}

fn column<'a>(run: &'a SimulatedRun, name: &str) -> &'a [f64] {
    run.truth.column(name).unwrap()
}

fn peak_accel(run: &SimulatedRun) -> f64 {
    let (ax, ay, az) = (
        column(run, "true_ax"),
        column(run, "true_ay"),
        column(run, "true_az"),
    );
    (0..ax.len())
        .map(|k| (ax[k] * ax[k] + ay[k] * ay[k] + az[k] * az[k]).sqrt())
        .fold(0.0, f64::max)
}

/// The phases a calibration run wrote, in order.
fn phase_names(run: &SimulatedRun) -> Vec<String> {
    run.log.segments().into_iter().map(|g| g.name).collect()
}

#[test]
fn calibration_program_phases_timing_and_contact() {
    let s = Scenario::paper_default();
    let run = calibration(&s, true);
    assert_eq!(
        phase_names(&run),
        Phase::CALIBRATION_COMPACT.map(Phase::name).to_vec()
    );
    // The compact program: 14.9 s of robot time on the default cell (one contact with the
    // oblique default screen).
    let duration = run.summary.duration_s;
    assert!((14.0..15.0).contains(&duration), "duration {duration} s");
    check_calibration_run(&s, &run, forcefuse::frames::pose_a_beside_c());
    // The long program: near the paper's ~40 s (poses A, C, B, a step and a sweep per axis,
    // contacts from 25 mm).
    let long = calibration_with(&s, true, Schedule::Long);
    assert_eq!(
        phase_names(&long),
        CALIBRATION_PHASES.map(Phase::name).to_vec()
    );
    let duration = long.summary.duration_s;
    assert!((38.0..48.0).contains(&duration), "duration {duration} s");
    check_calibration_run(&s, &long, forcefuse::frames::pose_a());
}

/// What both calibration programs must do: accelerate the tool to 5–15 m/s² without
/// saturating an accelerometer, touch a screen only in a contact phase (a gentle press, and off
/// the screen at the phase's end), and hold still in each pose (`pose_a` the program's pose A).
fn check_calibration_run(s: &Scenario, run: &SimulatedRun, pose_a: nalgebra::UnitQuaternion<f64>) {
    let peak = peak_accel(run);
    assert!(peak > 5.0 && peak < 15.0, "peak acceleration {peak}");
    // No accelerometer saturates.
    for (j, a) in s.accelerometer.iter().enumerate() {
        for v in &run.log.accelerometers[j] {
            for i in 0..3 {
                assert!(
                    v[i] > a.range_v[0] && v[i] < a.range_v[1],
                    "acc{} saturated",
                    j + 1
                );
            }
        }
    }
    for seg in run.log.segments() {
        let peak = (seg.start..seg.end)
            .map(|k| run.truth.contact_force[k])
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .unwrap_or_default();
        let peak_f = peak.norm();
        if seg.name.starts_with("contact_") {
            // A gentle press to ~30 N along each axis it loads, judged from the force reading
            // (the oblique screen: ~30 N on each of the three).
            let loaded: Vec<f64> = peak.iter().map(|f| f.abs()).filter(|&f| f > 5.0).collect();
            assert!(!loaded.is_empty(), "{}: no force", seg.name);
            for f in loaded {
                assert!((25.0..40.0).contains(&f), "{}: peak {peak} N", seg.name);
            }
            // It ends back off the screen.
            assert_eq!(
                run.truth.contact_force[seg.end - 1].norm(),
                0.0,
                "{}",
                seg.name
            );
        } else {
            assert_eq!(peak_f, 0.0, "{} touches a screen", seg.name);
        }
    }
    // Pose holds are still: the reference does not move and the orientation has settled.
    for seg in run.log.segments() {
        if let Some(target) = match seg.name.as_str() {
            "pose_a" => Some(pose_a),
            "pose_b" => Some(forcefuse::frames::pose_b()),
            "pose_c" => Some(forcefuse::frames::pose_c()),
            _ => None,
        } {
            for k in seg.start..seg.end {
                assert!(run.log.orientation[k].angle_to(&target) < 1e-3);
                assert_eq!(run.log.position_ref[k], run.log.position_ref[seg.start]);
            }
        }
    }
}

#[test]
fn calibration_without_contact_has_no_contact_phases() {
    let run = calibration(&Scenario::paper_default(), false);
    let expected: Vec<&str> = Phase::CALIBRATION_COMPACT
        .iter()
        .filter(|p| !matches!(p, Phase::Contact(_) | Phase::ContactAll))
        .map(|p| p.name())
        .collect();
    assert_eq!(run.log.phase_names, expected);
    assert!(run.truth.contact_force.iter().all(|f| f.norm() == 0.0));
    // 12.2 s of robot time on the default cell.
    assert!(run.summary.duration_s > 11.5 && run.summary.duration_s < 13.0);
    let long = calibration_with(&Scenario::paper_default(), false, Schedule::Long);
    assert_eq!(
        long.log.phase_names,
        CALIBRATION_PHASES[..CALIBRATION_PHASES.len() - 3]
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
    );
    assert!(long.summary.duration_s > 25.0 && long.summary.duration_s < 35.0);
}

#[test]
fn guarded_move_without_screen_is_an_error() {
    let s = Scenario::paper_default();
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let mut start = Sample::zeros(sim.accelerometer_count());
    sim.read(&mut start).unwrap();
    let mut prog =
        CalibrationProgram::new(&start, s.sample_period_s, &CalibrationOptions::default()).unwrap();
    let result = program::run(
        &mut sim,
        &mut prog,
        |_, _, _, _| Ok::<(), SimulateError>(()),
    );
    match result {
        Err(SimulateError::Program(ProgramError::NoContact { phase, .. })) => {
            assert_eq!(phase, Phase::Contact(Axis::X))
        }
        other => panic!("expected NoContact, got {other:?}"),
    }
}

#[test]
fn free_contact_strikes_at_cruise_speed_and_stays_in_contact() {
    let s = Scenario::paper_default();
    let h = s.sample_period_s;
    for axis in Axis::ALL {
        let options = FreeContactOptions::new(axis);
        let run = simulate(&s, |start, h| FreeContact::new(start, h, &options)).unwrap();
        let f: Vec<f64> = run.truth.contact_force.iter().map(|v| v.norm()).collect();
        let p = column(&run, &format!("true_p{}", axis.name()));
        let first = f.iter().position(|&x| x > 0.0).expect("contact");
        let speed = (p[first] - p[first - 1]).abs() / h;
        assert!(
            speed > 0.27 && speed < 0.33,
            "{axis:?}: impact at {speed} m/s"
        );
        // At least 1 s of cruise at 300 mm/s (±3 %) before the impact.
        let cruise = (1..first)
            .rev()
            .take_while(|&k| ((p[k] - p[k - 1]).abs() / h - 0.3).abs() < 0.009)
            .count() as f64
            * h;
        assert!(cruise >= 1.0, "{axis:?}: cruise {cruise} s");
        let in_contact = f.iter().filter(|&&x| x > 5.0).count() as f64 * h;
        assert!(in_contact >= 2.0, "{axis:?}: {in_contact} s in contact");
        let peak = f.iter().cloned().fold(0.0, f64::max);
        assert!(
            (60.0..120.0).contains(&peak),
            "{axis:?}: impact peak {peak} N"
        );
        let hold = run
            .log
            .segments()
            .into_iter()
            .find(|g| g.name == "contact_hold")
            .unwrap();
        let steady = f[hold.end - 1];
        assert!(
            (20.0..40.0).contains(&steady),
            "{axis:?}: steady {steady} N"
        );
        assert!(peak_accel(&run) < 15.0);
    }
}

fn csv_bytes(seed: u64) -> Vec<u8> {
    let mut s = Scenario::paper_default();
    s.seed = seed;
    let options = FreeContactOptions::new(Axis::Y);
    let run = simulate(&s, |start, h| FreeContact::new(start, h, &options)).unwrap();
    let mut out = Vec::new();
    write_log_to(&mut out, &run.log, Some(&run.truth)).unwrap();
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let a = csv_bytes(7);
    let b = csv_bytes(7);
    let c = csv_bytes(8);
    assert!(a.len() > 100_000);
    assert_eq!(a, b);
    assert_ne!(a, c);
}
