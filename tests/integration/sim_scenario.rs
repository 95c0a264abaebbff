//! Scenario files: the SPEC §7 minimal file is valid, the embedded default is the paper's cell
//! with two accelerometers, unknown keys are rejected, and validation names the key.

use forcefuse::scenario::{DEFAULT_SCENARIO_TOML, Scenario, ScenarioError};

const MINIMAL: &str = r#"
seed = 1
sample_period_s = 0.004
substeps = 16
[tool]
mass_kg = 13.0
[force_sensor]
bias_n = [5.0, -3.0, 8.0]
noise_std_n = 0.2
[[accelerometer]]
sensitivity_v_per_mps2 = [0.051, 0.049, 0.050]
offset_v = [2.50, 2.47, 2.53]
noise_std_v = 0.003
[robot]
natural_freq_hz = [8.0, 8.0, 8.0]
damping_ratio = [0.7, 0.7, 0.7]
prefilter_tau_s = [0.008, 0.008, 0.008]
effective_mass_kg = [60.0, 60.0, 60.0]
position_noise_std_m = 1e-6
[screen]
stiffness_n_per_m = 5000.0
damping_ns_per_m = 80.0
"#;

fn invalid_key(text: &str) -> String {
    match Scenario::from_toml_str(text) {
        Err(ScenarioError::Invalid { key, .. }) => key,
        other => panic!("expected a validation error, got {other:?}"),
    }
}

fn parse_error(text: &str) -> String {
    match Scenario::from_toml_str(text) {
        Err(ScenarioError::Parse(msg)) => msg,
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn minimal_spec_file_is_valid_with_defaults() {
    let s = Scenario::from_toml_str(MINIMAL).unwrap();
    assert_eq!(s.accelerometer.len(), 1);
    assert_eq!(s.force_sensor.quantum_n, 0.025);
    assert_eq!(s.force_sensor.cutoff_hz, 200.0);
    assert_eq!(s.accelerometer[0].bandwidth_hz, 500.0);
    assert_eq!(s.accelerometer[0].adc_bits, 16);
    assert!(s.tool.com_offset_m.is_none() && s.tool.x_compliance.is_none());
}

#[test]
fn default_scenario_is_the_paper_cell_with_two_accelerometers() {
    let s = Scenario::paper_default();
    let minimal = Scenario::from_toml_str(MINIMAL).unwrap();
    assert_eq!(s.accelerometer.len(), 2);
    assert_eq!(s.accelerometer[0], minimal.accelerometer[0]);
    let second = &s.accelerometer[1];
    assert!(second.noise_std_v > s.accelerometer[0].noise_std_v);
    assert!(
        second
            .sensitivity_v_per_mps2
            .iter()
            .all(|k| (k - 0.1).abs() < 0.01)
    );
    // Everything else equals the SPEC values.
    let mut a = s.clone();
    a.accelerometer.truncate(1);
    assert_eq!(a, minimal);
    assert_eq!(Scenario::from_toml_str(DEFAULT_SCENARIO_TOML).unwrap(), s);
}

#[test]
fn unknown_keys_are_rejected() {
    let e = parse_error(&format!("{MINIMAL}\nextra_key = 3\n"));
    assert!(e.contains("extra_key"), "{e}");
    let e = parse_error(&MINIMAL.replace("mass_kg = 13.0", "mass_kg = 13.0\nmas_kg = 1.0"));
    assert!(e.contains("mas_kg"), "{e}");
    let e = parse_error(&MINIMAL.replace("noise_std_v = 0.003", "noise_std_v = 0.003\ngain = 1"));
    assert!(e.contains("gain"), "{e}");
}

#[test]
fn missing_keys_are_named() {
    let e = parse_error(&MINIMAL.replace("noise_std_n = 0.2\n", ""));
    assert!(e.contains("noise_std_n"), "{e}");
    // No accelerometer table at all.
    let no_acc = MINIMAL
        .replace("[[accelerometer]]\n", "")
        .replace("sensitivity_v_per_mps2 = [0.051, 0.049, 0.050]\n", "")
        .replace("offset_v = [2.50, 2.47, 2.53]\n", "")
        .replace("noise_std_v = 0.003\n", "");
    let e = parse_error(&no_acc);
    assert!(e.contains("accelerometer"), "{e}");
    assert_eq!(
        invalid_key(&format!("accelerometer = []\n{}", no_acc)),
        "accelerometer"
    );
}

#[test]
fn validation_names_the_key() {
    let cases = [
        ("mass_kg = 13.0", "mass_kg = -13.0", "tool.mass_kg"),
        (
            "sample_period_s = 0.004",
            "sample_period_s = 0.0",
            "sample_period_s",
        ),
        (
            "sample_period_s = 0.004",
            "sample_period_s = -0.004",
            "sample_period_s",
        ),
        ("substeps = 16", "substeps = 0", "substeps"),
        // Too coarse for the 8 ms prefilter: 25 ms substeps.
        (
            "sample_period_s = 0.004\nsubsteps = 16",
            "sample_period_s = 0.05\nsubsteps = 2",
            "substeps",
        ),
        (
            "noise_std_n = 0.2",
            "noise_std_n = nan",
            "force_sensor.noise_std_n",
        ),
        (
            "noise_std_n = 0.2",
            "noise_std_n = -0.2",
            "force_sensor.noise_std_n",
        ),
        (
            "bias_n = [5.0, -3.0, 8.0]",
            "bias_n = [5.0, inf, 8.0]",
            "force_sensor.bias_n[1]",
        ),
        (
            "damping_ratio = [0.7, 0.7, 0.7]",
            "damping_ratio = [0.7, 0.0, 0.7]",
            "robot.damping_ratio[1]",
        ),
        (
            "sensitivity_v_per_mps2 = [0.051, 0.049, 0.050]",
            "sensitivity_v_per_mps2 = [0.051, 0.049, 0.0]",
            "accelerometer[0].sensitivity_v_per_mps2[2]",
        ),
        (
            "offset_v = [2.50, 2.47, 2.53]",
            "offset_v = [2.50, 7.0, 2.53]",
            "accelerometer[0].offset_v[1]",
        ),
        (
            "effective_mass_kg = [60.0, 60.0, 60.0]",
            "effective_mass_kg = [60.0, 60.0, 0.0]",
            "robot.effective_mass_kg[2]",
        ),
        (
            "prefilter_tau_s = [0.008, 0.008, 0.008]",
            "prefilter_tau_s = [0.0, 0.008, 0.008]",
            "robot.prefilter_tau_s[0]",
        ),
        (
            "natural_freq_hz = [8.0, 8.0, 8.0]",
            "natural_freq_hz = [8.0, -8.0, 8.0]",
            "robot.natural_freq_hz[1]",
        ),
        (
            "position_noise_std_m = 1e-6",
            "position_noise_std_m = -1e-6",
            "robot.position_noise_std_m",
        ),
        (
            "stiffness_n_per_m = 5000.0",
            "stiffness_n_per_m = 0.0",
            "screen.stiffness_n_per_m",
        ),
        (
            "damping_ns_per_m = 80.0",
            "damping_ns_per_m = -1.0",
            "screen.damping_ns_per_m",
        ),
        (
            "position_noise_std_m = 1e-6",
            "position_noise_std_m = 1e-6\ninitial_orientation_wxyz = [1.0, 0.1, 0.0, 0.0]",
            "robot.initial_orientation_wxyz",
        ),
        (
            "noise_std_v = 0.003",
            "noise_std_v = 0.003\nrange_v = [5.0, 0.0]",
            "accelerometer[0].range_v",
        ),
        (
            "noise_std_v = 0.003",
            "noise_std_v = 0.003\nbandwidth_hz = 0.0",
            "accelerometer[0].bandwidth_hz",
        ),
    ];
    for (from, to, key) in cases {
        assert!(MINIMAL.contains(from), "{from}");
        let text = MINIMAL.replacen(from, to, 1);
        assert_eq!(invalid_key(&text), key, "{to}");
    }
    // The message carries the key too.
    let e = Scenario::from_toml_str(&MINIMAL.replace("mass_kg = 13.0", "mass_kg = -1.0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("tool.mass_kg") && e.contains("-1"), "{e}");
}

#[test]
fn compliance_needs_a_flange_heavier_than_the_tool() {
    let text = format!(
        "{}\n[tool.x_compliance]\nstiffness_n_per_m = 20000.0\ndamping_ns_per_m = 300.0\n",
        MINIMAL.replace(
            "effective_mass_kg = [60.0, 60.0, 60.0]",
            "effective_mass_kg = [60.0, 10.0, 60.0]"
        )
    );
    // `[tool.x_compliance]` after `[screen]` is still a sub-table of `tool`.
    assert_eq!(invalid_key(&text), "robot.effective_mass_kg[1]");
}
