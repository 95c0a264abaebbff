//! Plans (issue 12, "plans out"): the `plan` subcommand, the cell description, the plan file's
//! reader, the limits, and the guard rule of the executor.

use std::path::PathBuf;

use crate::support::cli::forcefuse;
use forcefuse::cell::Sample;
use forcefuse::plan::{
    CellDescription, PLAN_COLUMNS, Plan, PlanError, PlanExecutor, PlanProgram, PlanRow,
};
use forcefuse::program::{
    Approach, Axis, CalibrationOptions, CalibrationProgram, FreeContact, FreeContactOptions,
    MotionProgram, Phase, ProgramError, Schedule,
};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use nalgebra::{UnitQuaternion, Vector3};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcefuse-plan-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `forcefuse plan ARGS -o DIR/plan.csv`, read back.
fn cli_plan(name: &str, args: &[&str]) -> Plan {
    let out = temp_dir(name).join("plan.csv");
    let _ = std::fs::remove_file(&out);
    let mut all = vec!["plan"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["-o", out.to_str().unwrap()]);
    let run = forcefuse(&all);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "t,pref_x,pref_y,pref_z,qref_w,qref_x,qref_y,qref_z,phase,guard_force_n"
    );
    Plan::load(&out).unwrap()
}

#[test]
fn plan_cli_writes_the_header_and_refuses_to_overwrite() {
    let plan = cli_plan("header", &["--program", "calibration"]);
    assert_eq!(
        PLAN_COLUMNS.join(","),
        "t,pref_x,pref_y,pref_z,qref_w,qref_x,qref_y,qref_z,phase,guard_force_n"
    );
    assert_eq!(plan.sample_period_s, 0.004);
    assert!(plan.rows.iter().any(|r| r.guard_force_n == Some(3.0)));
    assert!(plan.rows.iter().any(|r| r.guard_force_n == Some(30.0)));
    let out = temp_dir("header").join("plan.csv");
    let again = forcefuse(&[
        "plan",
        "--program",
        "calibration",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let forced = forcefuse(&[
        "plan",
        "--program",
        "calibration",
        "--force",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(forced.status.success());
}

/// The reference of a simulated run equals the plan row for row until the first guard fires.
/// The calibration program simulated on `scenario`, planned for its tool tip.
fn simulated_calibration(scenario: &Scenario) -> forcefuse::sim::SimulatedRun {
    let options = CalibrationOptions {
        tool_tip: Vector3::from(scenario.tool.tip_offset_m),
        ..CalibrationOptions::default()
    };
    simulate(scenario, |start, h| {
        CalibrationProgram::new(start, h, &options)
    })
    .unwrap()
}

#[test]
fn default_calibration_plan_is_the_simulated_reference_until_a_guard_fires() {
    let plan = cli_plan("default", &["--program", "calibration"]);
    let scenario = Scenario::paper_default();
    let run = simulated_calibration(&scenario);
    let log = &run.log;
    let first_diff = (0..log.len())
        .find(|&k| log.position_ref[k] != plan.rows[k].position_ref)
        .expect("a guard fires");
    // The first difference is a fire: inside the first guarded block, the reference held.
    let row = &plan.rows[first_diff];
    assert_eq!(row.phase, Phase::Contact(Axis::X));
    assert_eq!(row.guard_force_n, Some(3.0));
    assert_eq!(
        log.position_ref[first_diff],
        log.position_ref[first_diff - 1]
    );
    let phases = log.phase.as_ref().unwrap();
    for (k, row) in plan.rows.iter().enumerate().take(first_diff) {
        assert_eq!(log.t[k], row.t);
        assert_eq!(log.phase_names[phases[k] as usize], row.phase.name());
    }
    // After every phase before the first contact.
    let contact_start = plan
        .rows
        .iter()
        .position(|r| r.phase == Phase::Contact(Axis::X))
        .unwrap();
    assert!(
        first_diff > contact_start,
        "the guard fires at row {first_diff}"
    );
    // The skipped rows make the run shorter than the plan.
    assert!(log.len() < plan.rows.len());
    // Every phase ends on the plan's reference again.
    for seg in log.segments() {
        let last = log.position_ref[seg.end - 1];
        let planned = plan
            .rows
            .iter()
            .rev()
            .find(|r| r.phase.name() == seg.name)
            .unwrap();
        assert!((last - planned.position_ref).norm() < 1e-12, "{}", seg.name);
    }
}

#[test]
fn free_contact_plan_is_exactly_the_simulated_reference() {
    let plan = cli_plan("fc", &["--program", "free-contact", "--axis", "y"]);
    let options = FreeContactOptions::new(Axis::Y);
    let run = simulate(&Scenario::paper_default(), |start, h| {
        FreeContact::new(start, h, &options)
    })
    .unwrap();
    assert_eq!(run.log.len(), plan.rows.len());
    for (k, row) in plan.rows.iter().enumerate() {
        assert_eq!(run.log.position_ref[k], row.position_ref, "row {k}");
        assert!(row.guard_force_n.is_none());
    }
}

#[test]
fn limits_are_refused_with_the_limit_named() {
    let base = CellDescription::default_for(PlanProgram::Calibration).unwrap();
    let slow = CellDescription {
        max_speed_m_per_s: 0.2,
        ..base.clone()
    };
    match Plan::calibration(&slow, &CalibrationOptions::default()) {
        Err(PlanError::LimitExceeded {
            limit,
            phase,
            value,
            ..
        }) => {
            assert_eq!(limit, "max_speed_m_per_s");
            assert!(value > 0.2);
            assert_eq!(phase, Phase::Sweep(Axis::X));
        }
        other => panic!("expected a speed limit error, got {other:?}"),
    }
    let compact = CalibrationOptions {
        schedule: Schedule::Compact,
        ..CalibrationOptions::default()
    };
    match Plan::calibration(&slow, &compact) {
        Err(PlanError::LimitExceeded { limit, phase, .. }) => {
            assert_eq!(limit, "max_speed_m_per_s");
            assert_eq!(phase, Phase::SweepAll);
        }
        other => panic!("expected a speed limit error, got {other:?}"),
    }
    let stiff = CellDescription {
        max_angular_speed_rad_per_s: 1.0,
        ..base.clone()
    };
    let err = Plan::calibration(&stiff, &CalibrationOptions::default()).unwrap_err();
    assert!(
        err.to_string().contains("max_angular_speed_rad_per_s"),
        "{err}"
    );
    let fc =
        CellDescription::default_for(PlanProgram::FreeContact(Approach::Axis(Axis::X))).unwrap();
    let gentle = CellDescription {
        max_acceleration_m_per_s2: 11.0,
        ..fc
    };
    let err = Plan::free_contact(&gentle, &FreeContactOptions::new(Axis::X)).unwrap_err();
    assert!(
        err.to_string().contains("max_acceleration_m_per_s2"),
        "{err}"
    );
    // The CLI says so too.
    let dir = temp_dir("limits");
    let cell = dir.join("cell.toml");
    std::fs::write(&cell, slow.to_commented_toml()).unwrap();
    let out = dir.join("plan.csv");
    let _ = std::fs::remove_file(&out);
    let run = forcefuse(&[
        "plan",
        "--program",
        "calibration",
        "--cell",
        cell.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("max_speed_m_per_s"));
    assert!(!out.exists());
}

#[test]
fn print_default_cell_round_trips() {
    for (args, program) in [
        (vec![], PlanProgram::Calibration),
        (
            vec!["--program", "free-contact", "--axis", "x"],
            PlanProgram::FreeContact(Approach::Axis(Axis::X)),
        ),
        (
            vec!["--program", "experiment", "--axis", "oblique"],
            PlanProgram::Experiment(Approach::OBLIQUE_30),
        ),
    ] {
        let mut all = vec!["plan", "--print-default-cell"];
        all.extend_from_slice(&args);
        let run = forcefuse(&all);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let text = String::from_utf8(run.stdout).unwrap();
        for key in [
            "sample_period_s",
            "start_position_m",
            "start_orientation_wxyz",
            "max_speed_m_per_s",
            "max_acceleration_m_per_s2",
            "max_angular_speed_rad_per_s",
            "accelerometers",
            "[tool]",
            "tip_offset_m",
            "approximate_mass_kg",
            "[[surface]]",
            "point_m",
            "normal",
        ] {
            assert!(text.contains(key), "{key} missing in\n{text}");
        }
        let cell = CellDescription::from_toml_str(&text).unwrap();
        assert_eq!(cell, CellDescription::default_for(program).unwrap());
    }
    let text = CellDescription::default_for(PlanProgram::Calibration)
        .unwrap()
        .to_commented_toml();
    let err = CellDescription::from_toml_str(&format!("{text}\nmax_jerk = 3.0\n")).unwrap_err();
    assert!(err.to_string().contains("max_jerk"), "{err}");
}

#[test]
fn a_cell_without_surfaces_has_no_contact_phases() {
    let cell = CellDescription {
        surface: Vec::new(),
        ..CellDescription::default_for(PlanProgram::Calibration).unwrap()
    };
    let plan = Plan::calibration(&cell, &CalibrationOptions::default()).unwrap();
    assert!(!plan.has_contact_phases());
    assert!(plan.rows.iter().all(|r| r.guard_force_n.is_none()));
    assert!(matches!(
        Plan::free_contact(&cell, &FreeContactOptions::new(Axis::Z)),
        Err(PlanError::NoSurface { .. })
    ));
    // One surface: one contact phase.
    let one = CellDescription {
        surface: vec![
            CellDescription::default_for(PlanProgram::Calibration)
                .unwrap()
                .surface[2]
                .clone(),
        ],
        ..cell
    };
    let plan = Plan::calibration(&one, &CalibrationOptions::default()).unwrap();
    let contacts: Vec<Phase> = plan
        .rows
        .iter()
        .map(|r| r.phase)
        .filter(|p| matches!(p, Phase::Contact(_)))
        .collect();
    assert!(!contacts.is_empty() && contacts.iter().all(|&p| p == Phase::Contact(Axis::Z)));
}

fn row(k: usize, x: f64, phase: Phase, guard: Option<f64>) -> PlanRow {
    PlanRow {
        t: k as f64 * 0.004,
        position_ref: Vector3::new(x, 0.0, 0.0),
        orientation_ref: UnitQuaternion::identity(),
        phase,
        guard_force_n: guard,
    }
}

/// A small guarded phase: 4 hold rows at 0, 10 guarded rows moving +1 mm each, 5 rows back to
/// 0 (1 mm... then 5 mm of planned return), then one row of another phase.
fn guarded_plan() -> Plan {
    let c = Phase::Contact(Axis::X);
    let mut xs: Vec<(f64, Option<f64>)> = vec![(0.0, None); 4];
    xs.extend((1..=10).map(|i| (i as f64 * 1e-3, Some(3.0))));
    xs.extend((0..5).map(|i| (0.01 - (i + 1) as f64 * 2e-3, None)));
    let mut rows: Vec<PlanRow> = xs
        .iter()
        .enumerate()
        .map(|(k, &(x, g))| row(k, x, c, g))
        .collect();
    rows.push(row(rows.len(), 0.0, Phase::Retreat, None));
    Plan {
        sample_period_s: 0.004,
        rows,
    }
}

fn sample(force_x: f64) -> Sample {
    Sample {
        force: Vector3::new(force_x, 0.0, 0.0),
        ..Sample::zeros(1)
    }
}

/// Runs `plan` with the force reading `force(k)` at sample `k`: the references sent.
fn execute(plan: Plan, force: impl Fn(usize) -> f64) -> Result<Vec<Vector3<f64>>, ProgramError> {
    let mut exec = PlanExecutor::new(plan, Vec::new()).unwrap();
    let mut sent = Vec::new();
    while let Some((cmd, _)) = exec.next(&sample(force(sent.len())))? {
        sent.push(cmd.position_ref);
    }
    Ok(sent)
}

#[test]
fn guard_fire_holds_skips_and_blends_the_offset_out() {
    let plan = guarded_plan();
    // Baseline 1 N over the hold; contact after the 3rd guarded row: 1 + 3 N at sample 7.
    let sent = execute(plan.clone(), |k| if k >= 7 { 4.5 } else { 1.0 }).unwrap();
    for (k, s) in sent.iter().enumerate().take(7) {
        assert_eq!(*s, plan.rows[k].position_ref, "row {k} before the fire");
    }
    // Fire at sample 7: the reference held (last sent, 3 mm), the block's rest skipped.
    assert_eq!(sent[7], sent[6]);
    assert_eq!(sent.len(), plan.rows.len() - 7);
    // The held offset is blended out over the return: monotone toward the plan, ends on it.
    let back = &sent[7..12];
    for w in back.windows(2) {
        assert!(w[1].x <= w[0].x + 1e-15);
    }
    assert!((back[4] - plan.rows[18].position_ref).norm() < 1e-15);
    assert_eq!(sent[12], plan.rows[19].position_ref);
    // σ: the planned return is 2 mm per row, all rows equal: the offset falls by a fifth a row.
    let delta = sent[7].x - plan.rows[14].position_ref.x;
    for (i, s) in back.iter().enumerate().skip(1) {
        let expected = plan.rows[14 + i].position_ref.x + delta * (1.0 - (i as f64) / 4.0);
        assert!((s.x - expected).abs() < 1e-12, "{i}: {} vs {expected}", s.x);
    }
}

#[test]
fn a_guard_that_never_fires_is_no_contact() {
    match execute(guarded_plan(), |_| 1.0) {
        Err(ProgramError::NoContact {
            phase, travel_m, ..
        }) => {
            assert_eq!(phase, Phase::Contact(Axis::X));
            assert!((travel_m - 0.009).abs() < 1e-12);
        }
        other => panic!("expected NoContact, got {other:?}"),
    }
    // Unguarded plans run through unchanged.
    let mut plan = guarded_plan();
    plan.rows.iter_mut().for_each(|r| r.guard_force_n = None);
    let sent = execute(plan.clone(), |_| 100.0).unwrap();
    assert_eq!(
        sent,
        plan.rows.iter().map(|r| r.position_ref).collect::<Vec<_>>()
    );
}

fn read(text: &str) -> Result<Plan, PlanError> {
    Plan::read_csv(text.as_bytes())
}

#[test]
fn plan_reader_round_trips_and_rejects_bad_files() {
    let plan = guarded_plan();
    let mut bytes = Vec::new();
    plan.write_csv(&mut bytes).unwrap();
    let text = String::from_utf8(bytes).unwrap();
    assert_eq!(read(&text).unwrap(), plan);
    let header = PLAN_COLUMNS.join(",");
    let body = |rows: &[&str]| format!("{header}\n{}\n", rows.join("\n"));
    let ok = "0,0,0,0,1,0,0,0,pose_b,";
    let ok1 = "0.004,0,0,0,1,0,0,0,pose_b,";
    assert!(read(&body(&[ok, ok1])).is_ok());
    let missing = text.replacen("guard_force_n", "guard", 1);
    assert!(matches!(read(&missing), Err(PlanError::UnknownColumn(c)) if c == "guard"));
    let without =
        "t,pref_x,pref_y,pref_z,qref_w,qref_x,qref_y,qref_z,phase\n0,0,0,0,1,0,0,0,pose_b\n";
    assert!(matches!(
        read(without),
        Err(PlanError::MissingColumn("guard_force_n"))
    ));
    assert!(matches!(
        read(&body(&[ok1, ok])),
        Err(PlanError::NonMonotonicTime { row: 1, .. })
    ));
    let off = "0.005,0,0,0,1,0,0,0,pose_b,";
    let off2 = "0.008,0,0,0,1,0,0,0,pose_b,";
    assert!(matches!(
        read(&body(&[ok, off, off2])),
        Err(PlanError::OffGrid { row: 1, .. })
    ));
    let nan = "0.004,NaN,0,0,1,0,0,0,pose_b,";
    let err = read(&body(&[ok, nan])).unwrap_err();
    assert!(
        matches!(
            err,
            PlanError::BadValue {
                row: 1,
                column: "pref_x",
                ..
            }
        ),
        "{err}"
    );
    let skew = "0.004,0,0,0,1,0.1,0,0,pose_b,";
    assert!(matches!(
        read(&body(&[ok, skew])),
        Err(PlanError::NonUnitQuaternion { row: 1, .. })
    ));
    let phase = "0.004,0,0,0,1,0,0,0,pose_d,";
    assert!(matches!(
        read(&body(&[ok, phase])),
        Err(PlanError::BadValue {
            column: "phase",
            ..
        })
    ));
    let guard = "0.004,0,0,0,1,0,0,0,pose_b,-2";
    assert!(matches!(
        read(&body(&[ok, guard])),
        Err(PlanError::BadValue {
            column: "guard_force_n",
            ..
        })
    ));
    // A guarded phase must end with a move back.
    let mut stuck = guarded_plan();
    stuck.rows.truncate(14);
    assert!(matches!(
        stuck.validate(),
        Err(PlanError::UnblendedGuard { .. })
    ));
}

/// The start pose of the simulator's default cell, at rest.
fn default_start() -> Sample {
    let scenario = Scenario::paper_default();
    Sample {
        t: 0.0,
        position: Vector3::from(scenario.robot.initial_position_m),
        orientation: {
            let [w, x, y, z] = scenario.robot.initial_orientation_wxyz;
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
        },
        ..sample(0.0)
    }
}

#[test]
fn a_reorientation_that_would_sweep_the_tip_through_a_given_screen_is_refused() {
    let start = default_start();
    let tip = Vector3::new(0.0, 0.0, 0.15);
    let options = CalibrationOptions {
        tool_tip: tip,
        schedule: Schedule::Long,
        ..CalibrationOptions::default()
    };
    // The long program. The default screens 25 mm from the tip in pose B, given as the cell's:
    // the tip's arc to pose A or C passes behind the wall on +y.
    let tip_b = start.position + forcefuse::frames::pose_b() * tip;
    let given = CalibrationOptions {
        screens: Some(vec![
            forcefuse::cell::Plane {
                point: tip_b + Vector3::x() * 0.025,
                normal: -Vector3::x(),
            },
            forcefuse::cell::Plane {
                point: tip_b + Vector3::y() * 0.025,
                normal: -Vector3::y(),
            },
            forcefuse::cell::Plane {
                point: tip_b - Vector3::z() * 0.025,
                normal: Vector3::z(),
            },
        ]),
        ..options.clone()
    };
    let err = CalibrationProgram::new(&start, 0.004, &given).unwrap_err();
    let ProgramError::SweptThroughScreen {
        phase,
        point,
        depth_m,
        ..
    } = &err
    else {
        panic!("expected the swept-path error, got {err}");
    };
    assert!(
        matches!(phase, Phase::MoveTo(_)),
        "the reorientations sweep the tip: {err}"
    );
    assert_eq!(*point, "tool tip");
    // The arc of a 0.15 m tip reaches far past a screen 25 mm away.
    assert!(*depth_m > 0.05, "{err}");
    let text = err.to_string();
    assert!(
        text.contains("move_to_") && text.contains("farther"),
        "{text}"
    );

    // The same tool with the default screens: they are planned beyond the tip's reach, and
    // no row of the plan puts the tip or the tool-frame origin behind one outside its own
    // contact phase.
    let program = CalibrationProgram::new(&start, 0.004, &options).expect("planned for the tip");
    assert_clear_of_screens(&program, tip);
    // A zero tip keeps the default screens 25 mm from it and the contact phases as they were:
    // the first move after the baseline hold is the guarded approach (no pre-approach).
    let long = CalibrationOptions {
        schedule: Schedule::Long,
        ..CalibrationOptions::default()
    };
    let bare = CalibrationProgram::new(&start, 0.004, &long).unwrap();
    assert_bare_tip_screens(&bare, start.position, 50);
    // The long tip's walls are approached first by the unguarded move and its settle, then
    // guarded.
    assert!(rows_before_guard(program.plan(), Phase::Contact(Axis::Y)) > 50 + 125);

    // The compact program reorients only after the contacts, from pose B to C (the tip swings
    // away from the walls and up from the floor) and from C to A about the tool z axis (the tip
    // stays put): the same screens given 25 mm from the tip are accepted, and no row puts the
    // tip behind one outside its contact phase.
    let compact_given = CalibrationOptions {
        schedule: Schedule::Compact,
        ..given
    };
    let program = CalibrationProgram::new(&start, 0.004, &compact_given).expect("compact");
    assert_clear_of_screens(&program, tip);
    let compact = CalibrationOptions {
        tool_tip: tip,
        schedule: Schedule::Compact,
        ..CalibrationOptions::default()
    };
    assert_clear_of_screens(
        &CalibrationProgram::new(&start, 0.004, &compact).unwrap(),
        tip,
    );
    // The compact program's default screen is one across the diagonal toward +x, +y and down,
    // 25 mm from the tip; its contact phase starts with the 0.25 s baseline hold, 8 mm before
    // it.
    let bare = CalibrationOptions {
        schedule: Schedule::Compact,
        ..CalibrationOptions::default()
    };
    let bare = CalibrationProgram::new(&start, 0.004, &bare).unwrap();
    assert_bare_tip_screens(&bare, start.position, 63);
}

/// No row of `program`'s plan puts the tool tip (`tip`, tool frame) or the tool-frame origin
/// behind one of its screens outside that screen's contact phase.
fn assert_clear_of_screens(program: &CalibrationProgram, tip: Vector3<f64>) {
    for (screen, phase) in program.screens().iter().zip(contact_phases(program)) {
        for row in &program.plan().rows {
            if row.phase == phase {
                continue;
            }
            let tip_w = row.position_ref + row.orientation_ref * tip;
            for p in [tip_w, row.position_ref] {
                assert!(
                    (p - screen.point).dot(&screen.normal) >= 0.0,
                    "{} at t = {:.3} s behind the screen of {phase}",
                    row.phase,
                    row.t,
                );
            }
        }
    }
}

/// The contact phases of `program`'s plan, in order (one per screen).
fn contact_phases(program: &CalibrationProgram) -> Vec<Phase> {
    let mut out: Vec<Phase> = Vec::new();
    for row in &program.plan().rows {
        if matches!(row.phase, Phase::Contact(_) | Phase::ContactAll) && !out.contains(&row.phase) {
            out.push(row.phase);
        }
    }
    assert_eq!(out.len(), program.screens().len());
    out
}

/// The default screens of a bare tool stand 25 mm from the tip at `tip_b0` (pose B), and each
/// contact phase has `baseline_rows` rows before its guarded approach.
fn assert_bare_tip_screens(bare: &CalibrationProgram, tip_b0: Vector3<f64>, baseline_rows: usize) {
    for (screen, phase) in bare.screens().iter().zip(contact_phases(bare)) {
        let distance = (tip_b0 - screen.point).dot(&screen.normal);
        assert!((distance - 0.025).abs() < 1e-12, "{phase}: {distance}");
        assert_eq!(
            rows_before_guard(bare.plan(), phase),
            baseline_rows,
            "{phase}: more than the baseline hold before the guarded approach",
        );
    }
}

/// Rows of the contact phase `phase` before its first guarded row.
fn rows_before_guard(plan: &Plan, phase: Phase) -> usize {
    plan.rows
        .iter()
        .filter(|r| r.phase == phase)
        .take_while(|r| r.guard_force_n.is_none())
        .count()
}

#[test]
fn a_long_tool_tip_calibrates_without_touching_a_screen_outside_the_contact_phases() {
    let mut scenario = Scenario::paper_default();
    scenario.tool.tip_offset_m = [0.0, 0.0, 0.15];
    let run = simulated_calibration(&scenario);
    let log = &run.log;
    let phases = log.phase.as_ref().unwrap();
    for (k, &phase) in phases.iter().enumerate() {
        let name = &log.phase_names[phase as usize];
        if !name.starts_with("contact_") {
            assert_eq!(
                run.truth.contact_force[k].norm(),
                0.0,
                "contact in {name} at t = {:.3} s",
                log.t[k]
            );
        }
    }
    let (cal, _) = crate::support::calibration_common::calibrate_default(log);
    let mass_error = (cal.mass_kg / scenario.tool.mass_kg - 1.0).abs();
    assert!(mass_error < 0.002, "mass {} kg", cal.mass_kg);
    for (a, axis) in [&cal.axis.x, &cal.axis.y, &cal.axis.z]
        .into_iter()
        .zip(Axis::ALL)
    {
        let k = a
            .servo_stiffness_n_per_m
            .expect("a stiffness from the contact phase");
        assert!(k.is_finite() && k > 0.0, "{}: stiffness {k}", axis.name());
    }
}

#[test]
fn a_screen_must_stand_across_an_axis_or_load_all_three() {
    let start = default_start();
    let with = |normal: Vector3<f64>| CalibrationOptions {
        schedule: Schedule::Compact,
        screens: Some(vec![forcefuse::cell::Plane {
            point: start.position - normal.normalize() * 0.025,
            normal,
        }]),
        ..CalibrationOptions::default()
    };
    // Oblique to x and y only: neither one axis nor all three.
    let err =
        CalibrationProgram::new(&start, 0.004, &with(Vector3::new(-1.0, -1.0, 0.0))).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("neither within 5°") && text.contains("every world axis"),
        "{text}"
    );
    // Across the diagonal: one contact phase loading all three axes.
    let program =
        CalibrationProgram::new(&start, 0.004, &with(Vector3::new(-1.0, -1.0, 1.0))).unwrap();
    assert!(
        program
            .plan()
            .rows
            .iter()
            .any(|r| r.phase == Phase::ContactAll)
    );
    assert!(
        !program
            .plan()
            .rows
            .iter()
            .any(|r| matches!(r.phase, Phase::Contact(_)))
    );
    // Its press stops at the force that loads each axis with the press force (30 N · √3).
    let guards: Vec<f64> = program
        .plan()
        .rows
        .iter()
        .filter_map(|r| r.guard_force_n)
        .collect();
    let press = guards.iter().copied().fold(0.0, f64::max);
    assert!((press - 30.0 * 3f64.sqrt()).abs() < 1e-9, "{press}");
}
