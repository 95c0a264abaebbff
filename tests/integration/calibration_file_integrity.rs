//! A calibration file is checked on load against what its own parameters give (issue 13 item 2):
//! an edited observer matrix, gains that no longer match `a c q r`, a negative innovation
//! covariance, an unstable robot model, a contact model that disagrees with the measured
//! cross-axis motion are refused with the key named; a file written by `calibrate` loads, and so
//! does one written before the cross-axis motion was measured.

use forcefuse::calibration::{Calibration, CalibrationFileError};

const FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/examples/data/calibration.toml"
);

fn stored() -> toml::Table {
    std::fs::read_to_string(FILE)
        .expect("example calibration")
        .parse()
        .expect("TOML")
}

/// Loads `table` through a file, as `forcefuse observe` does.
fn load(table: &toml::Table, name: &str) -> Result<Calibration, CalibrationFileError> {
    let dir = std::env::temp_dir().join(format!("forcefuse-integrity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, toml::to_string(table).expect("serialise")).expect("write");
    let result = Calibration::load(&path);
    std::fs::remove_file(&path).ok();
    result
}

fn observer_of<'a>(t: &'a mut toml::Table, axis: &str) -> &'a mut toml::Table {
    t["axis"][axis]["observer"]
        .as_table_mut()
        .expect("observer table")
}

fn entry<'a>(
    t: &'a mut toml::Table,
    axis: &str,
    key: &str,
    i: usize,
    j: usize,
) -> &'a mut toml::Value {
    &mut observer_of(t, axis)[key][i][j]
}

fn scale(v: &mut toml::Value, factor: f64) {
    *v = toml::Value::Float(v.as_float().expect("float") * factor);
}

fn refused_key(result: Result<Calibration, CalibrationFileError>) -> String {
    match result {
        Err(CalibrationFileError::Invalid { key, reason }) => {
            eprintln!("{key}: {reason}");
            key
        }
        Err(e) => panic!("expected a refused key, got {e}"),
        Ok(_) => panic!("an inconsistent calibration loaded"),
    }
}

#[test]
fn the_stored_calibration_loads() {
    Calibration::load(std::path::Path::new(FILE)).expect("the example calibration loads");
    load(&stored(), "as-is.toml").expect("rewritten unchanged, it loads");
}

#[test]
fn an_edited_state_matrix_is_refused() {
    let mut t = stored();
    scale(entry(&mut t, "x", "a", 0, 1), 10.0);
    assert_eq!(refused_key(load(&t, "a.toml")), "axis.x.a");
}

#[test]
fn gains_that_no_longer_match_the_riccati_solution_are_refused() {
    let mut t = stored();
    // The contact force's gain on the force reading, 1 % off.
    scale(entry(&mut t, "y", "gain", 5, 2), 1.01);
    assert_eq!(refused_key(load(&t, "gain.toml")), "axis.y.gain");
    let mut t = stored();
    scale(entry(&mut t, "z", "transient_gain", 0, 0), 0.5);
    assert_eq!(refused_key(load(&t, "tgain.toml")), "axis.z.transient_gain");
}

#[test]
fn a_negative_innovation_covariance_is_refused() {
    let mut t = stored();
    scale(entry(&mut t, "x", "innovation_covariance", 2, 2), -1.0);
    assert_eq!(
        refused_key(load(&t, "innov.toml")),
        "axis.x.innovation_covariance"
    );
    let mut t = stored();
    scale(entry(&mut t, "x", "r", 1, 1), -1.0);
    assert_eq!(refused_key(load(&t, "r.toml")), "axis.x.r");
}

#[test]
fn an_unstable_robot_model_is_refused() {
    let mut t = stored();
    // F(q) = 1 − 3 q⁻¹ + 3 q⁻² − q⁻³ = (1 − q⁻¹)³ · … : poles on and beyond the unit circle.
    t["axis"]["x"]["oe_f"] = toml::Value::Array(
        [-3.1, 3.2, -1.1]
            .into_iter()
            .map(toml::Value::Float)
            .collect(),
    );
    assert_eq!(refused_key(load(&t, "oe_f.toml")), "axis.x.oe_f");
}

#[test]
fn a_process_noise_that_is_not_positive_semi_definite_is_refused() {
    let mut t = stored();
    scale(entry(&mut t, "z", "q", 5, 5), -1.0);
    assert_eq!(refused_key(load(&t, "q.toml")), "axis.z.q");
}

#[test]
fn a_contact_model_that_disagrees_with_the_measured_cross_axis_motion_is_refused() {
    // The default cell is decoupled: its observers let the force act on the mechanics.
    assert_eq!(
        observer_of(&mut stored(), "x")["model_holds_in_contact"].as_bool(),
        Some(true)
    );
    let mut t = stored();
    observer_of(&mut t, "x").remove("model_holds_in_contact");
    assert_eq!(
        refused_key(load(&t, "flag.toml")),
        "axis.x.observer.model_holds_in_contact"
    );
    let mut t = stored();
    t["axis"]["y"]["cross_axis_motion"] = toml::Value::Float(0.05);
    assert_eq!(
        refused_key(load(&t, "coupled.toml")),
        "axis.y.observer.model_holds_in_contact"
    );
    // A model that missed its validation step by 100 µm is not exact.
    let mut t = stored();
    t["axis"]["z"]["validation_residual_m"] = toml::Value::Float(1e-4);
    assert_eq!(
        refused_key(load(&t, "inexact.toml")),
        "axis.z.observer.model_holds_in_contact"
    );
    // Nor is a servo with integral action (no static stiffness) one the force acts on.
    let mut t = stored();
    observer_of(&mut t, "y")["servo_stiffness_n_per_m"] = toml::Value::Float(f64::INFINITY);
    assert_eq!(
        refused_key(load(&t, "integral.toml")),
        "axis.y.observer.model_holds_in_contact"
    );
}

#[test]
fn a_file_from_before_the_cross_axis_motion_was_measured_loads_with_the_force_as_a_reference_offset()
 {
    let old = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/calibration-before-cross-axis-motion.toml"
    );
    let cal = Calibration::load(std::path::Path::new(old)).expect("the older file loads");
    for axis in forcefuse::frames::Axis::ALL {
        assert_eq!(cal.axis[axis].cross_axis_motion, None);
        assert_eq!(cal.axis[axis].validation_residual_m, None);
        assert!(!cal.axis[axis].observer.model_holds_in_contact);
    }
    cal.observer().expect("its observer builds");
}

#[test]
fn a_lone_drift_scale_that_is_not_a_finite_non_negative_number_is_refused() {
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let mut t = stored();
        let acc = t["accelerometer"].as_array_mut().unwrap()[1]
            .as_table_mut()
            .unwrap();
        acc["model_disagreement_max"].as_array_mut().unwrap()[2] = toml::Value::Float(bad);
        assert_eq!(
            refused_key(load(&t, "lone.toml")),
            "accelerometer 2 model_disagreement_max",
            "{bad}"
        );
    }
    // Absent (a file from before the scale): loads.
    let mut t = stored();
    for acc in t["accelerometer"].as_array_mut().unwrap() {
        acc.as_table_mut().unwrap().remove("model_disagreement_max");
    }
    load(&t, "no_scale.toml").expect("a file without the scale loads");
}

#[test]
fn a_kinematic_reference_outside_the_lag_search_or_not_finite_is_refused() {
    for bad in [-1e-3, 0.5, f64::NAN] {
        let mut t = stored();
        t["kinematic_reference"]["accelerometer_lag_s"] = toml::Value::Float(bad);
        assert_eq!(
            refused_key(load(&t, "kinematic_lag.toml")),
            "kinematic_reference.accelerometer_lag_s",
            "{bad}"
        );
    }
    let mut t = stored();
    t["kinematic_reference"]["accelerometer_ripple_per_s"]
        .as_array_mut()
        .unwrap()[1] = toml::Value::Float(f64::INFINITY);
    assert_eq!(
        refused_key(load(&t, "kinematic_ripple.toml")),
        "kinematic_reference.accelerometer_ripple_per_s"
    );
    // Absent (a file from before it, or a cell whose position is not the tool's): loads.
    let mut t = stored();
    t.remove("kinematic_reference");
    load(&t, "no_kinematic.toml").expect("a file without the kinematic reference loads");
}

#[test]
fn sensor_lags_outside_the_lag_search_or_not_finite_are_refused() {
    for key in ["force_sensor_s", "accelerometer_s"] {
        for bad in [-1e-3, 0.5, f64::NAN] {
            let mut t = stored();
            t["sensor_lags"][key] = toml::Value::Float(bad);
            assert_eq!(
                refused_key(load(&t, "sensor_lags.toml")),
                format!("sensor_lags.{key}"),
                "{bad}"
            );
        }
    }
    // Absent (a file from before them, or a cell whose position is not the tool's): loads, and
    // the observer restores no lag.
    let mut t = stored();
    t.remove("sensor_lags");
    let cal = load(&t, "no_sensor_lags.toml").expect("a file without sensor lags loads");
    let observer = cal.observer().expect("observer");
    assert!(
        observer
            .axes()
            .iter()
            .all(|a| a.restored_force_sensor_lag() == 0.0)
    );
    let observer = load(&stored(), "stored.toml")
        .expect("loads")
        .observer()
        .expect("observer");
    assert!(
        observer
            .axes()
            .iter()
            .all(|a| (a.restored_force_sensor_lag() - 0.000805).abs() < 1e-5)
    );
}

/// The chains' relative delay: outside the search the calibration runs at the file's sample
/// period (±10 ms at 4 ms), or not finite, is refused with its key named; absent (a file from
/// before it, or chains whose fit did not explain them), the file loads and nothing is aligned;
/// the stored one reaches every axis of the observer.
#[test]
fn a_chain_alignment_outside_the_search_or_not_finite_is_refused() {
    let key = "accelerometers_after_force_sensor_s";
    for bad in [-0.011, 0.011, f64::NAN, f64::INFINITY] {
        let mut t = stored();
        t["chain_alignment"][key] = toml::Value::Float(bad);
        assert_eq!(
            refused_key(load(&t, "chain_alignment.toml")),
            format!("chain_alignment.{key}"),
            "{bad}"
        );
    }
    let mut t = stored();
    t["chain_alignment"]["residual_fraction"] = toml::Value::Float(-0.1);
    assert_eq!(
        refused_key(load(&t, "chain_alignment_residual.toml")),
        "chain_alignment.residual_fraction"
    );
    let mut t = stored();
    t.remove("chain_alignment");
    let cal = load(&t, "no_chain_alignment.toml").expect("a file without it loads");
    let observer = cal.observer().expect("observer");
    assert!(observer.axes().iter().all(|a| a.chain_alignment() == 0.0));
    let stored_cal = load(&stored(), "stored.toml").expect("loads");
    let delay = stored_cal
        .chain_alignment
        .expect("the example calibration has it")
        .accelerometers_after_force_sensor_s;
    let observer = stored_cal.observer().expect("observer");
    assert!(
        observer
            .axes()
            .iter()
            .all(|a| (a.chain_alignment() - delay).abs() < 1e-12)
    );
}

/// A compliant tool mount is part of what the stored observer was designed from: the paper
/// cell's file (mount along x) saves and loads; with its `[axis.x.tool_mount]` removed, or a
/// mount added to the default cell's rigid axis, the stored observer no longer matches and the
/// file is refused with the key named; a mount the sampling cannot resolve is refused too.
#[test]
fn a_tool_mount_that_disagrees_with_the_stored_observer_is_refused() {
    let scenario = forcefuse::scenario::Scenario::paper_cell();
    let (log, _) = crate::support::calibration_common::calibration_log(&scenario, true);
    let cal = crate::support::calibration_common::calibrate_default(&log).0;
    assert!(cal.axis.x.tool_mount.is_some());
    let text = toml::to_string(&cal).expect("serialise");
    let paper: toml::Table = text.parse().expect("TOML");
    load(&paper, "paper.toml").expect("the paper cell's calibration loads");
    let mut removed = paper.clone();
    removed["axis"]["x"]
        .as_table_mut()
        .unwrap()
        .remove("tool_mount");
    assert_eq!(
        refused_key(load(&removed, "removed.toml")),
        "axis.x.tool_mount"
    );

    let mut added = stored();
    let mut mount = toml::Table::new();
    mount.insert("natural_freq_hz".into(), toml::Value::Float(6.0));
    mount.insert("damping_ratio".into(), toml::Value::Float(0.3));
    mount.insert("residual_ratio".into(), toml::Value::Float(0.1));
    added["axis"]["x"]
        .as_table_mut()
        .unwrap()
        .insert("tool_mount".into(), toml::Value::Table(mount));
    assert_eq!(refused_key(load(&added, "added.toml")), "axis.x.tool_mount");

    for key in ["natural_freq_hz", "damping_ratio", "residual_ratio"] {
        let mut bad = paper.clone();
        bad["axis"]["x"]["tool_mount"][key] = toml::Value::Float(f64::NAN);
        assert_eq!(
            refused_key(load(&bad, "nan.toml")),
            "axis.x.tool_mount",
            "{key}"
        );
    }
    let mut fast = paper.clone();
    fast["axis"]["x"]["tool_mount"]["natural_freq_hz"] = toml::Value::Float(100.0);
    assert!(load(&fast, "fast.toml").is_err());
}
