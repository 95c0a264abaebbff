//! `forcefuse study` end to end on a tiny study: the files are written, the JSON parses, and its
//! numbers are those of a direct calibration (and experiment) of the same seed.

use crate::support::cli::forcefuse;
use forcefuse::calibration::{CalibrationSettings, calibrate};
use forcefuse::program::{CalibrationOptions, CalibrationProgram};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use forcefuse::study::report::{OUTPUT_FILES, ResultsFile};
use nalgebra::Vector3;

#[test]
fn a_tiny_study_writes_its_files_and_agrees_with_a_direct_calibration() {
    let dir = std::env::temp_dir().join(format!("forcefuse-study-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("study.toml");
    std::fs::write(
        &config,
        "runs = 8\nseed = 40\nnoise_factors = [2.0]\naccelerometers = [1, 3]\n\
         programs = [\"calibration\", \"calibration-no-contact\"]\ntool_mass_kg = [6.0]\n\
         servo_bandwidth_hz = [10.0]\nbaseline_weight = 2\n",
    )
    .unwrap();
    let out = dir.join("out");
    let args = [
        "study",
        "--config",
        config.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    let run = forcefuse(&args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for f in OUTPUT_FILES {
        let p = out.join(f);
        assert!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{} missing",
            p.display()
        );
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for fig in [
        "histograms.png",
        "accelerometers.png",
        "robot_time.png",
        "noise.png",
    ] {
        assert!(report.contains(&format!("]({fig})")), "report lacks {fig}");
    }
    // A second run refuses to overwrite.
    let again = forcefuse(&args);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));

    let text = std::fs::read_to_string(out.join("results.json")).unwrap();
    let results: ResultsFile = serde_json::from_str(&text).expect("results.json parses");
    let study = &results.study;
    // 1 baseline (weight 2) + noise 2 + accelerometers 1, 3 + no-contact + mass + bandwidth.
    assert_eq!(study.cases.len(), 7);
    assert_eq!(study.runs.len(), 8);
    assert_eq!(results.summaries.len(), 7);
    let first = &study.runs[0];
    assert_eq!(first.case, 0, "the baseline's runs come first");
    assert_eq!(first.seed, 40);

    // The same seed calibrated directly, without the study's code.
    let mut s = Scenario::paper_default();
    s.seed = first.seed;
    let options = CalibrationOptions {
        tool_tip: Vector3::from(s.tool.tip_offset_m),
        ..CalibrationOptions::default()
    };
    let log = simulate(&s, |start, h| CalibrationProgram::new(start, h, &options))
        .unwrap()
        .log;
    let (cal, _) = calibrate(&log, &CalibrationSettings::default()).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
    assert!(close(
        first.mass_rel.error,
        cal.mass_kg / s.tool.mass_kg - 1.0
    ));
    assert!(close(
        first.mass_rel.std_err,
        cal.mass_std_kg / s.tool.mass_kg
    ));
    for i in 0..3 {
        assert!(close(
            first.bias_n[i].error,
            cal.force_bias_n[i] - s.force_sensor.bias_n[i]
        ));
        assert!(close(first.bias_n[i].std_err, cal.force_bias_std_n[i]));
        for (j, a) in cal.accelerometer.iter().enumerate() {
            let k = s.accelerometer[j].sensitivity_v_per_mps2[i];
            assert!(close(
                first.sensitivity_rel[j][i].error,
                a.sensitivity_v_per_mps2[i] / k - 1.0
            ));
            assert!(close(
                first.offset_mps2[j][i].error,
                (a.offset_v[i] - s.accelerometer[j].offset_v[i]) / k
            ));
        }
        let k = cal.axis.as_array()[i].servo_stiffness_n_per_m.unwrap();
        let wn = 2.0 * std::f64::consts::PI * s.robot.natural_freq_hz[i];
        let truth = s.robot.effective_mass_kg[i] * wn * wn;
        assert!(close(
            first.stiffness_rel[i].unwrap().error,
            k / truth - 1.0
        ));
    }
    assert!(close(first.robot_time_s, cal.robot_time_s));
    // Every run of the study has its experiment's errors and a positive budget.
    for r in &study.runs {
        let f = r.force.expect("an experiment per run");
        assert!(f.free_rms_n.is_finite() && f.contact_rms_n.is_finite());
        assert!(f.predicted_cruise_std_n > f.predicted_contact_std_n);
        assert!(f.predicted_contact_std_n > 0.0);
    }
    // The no-contact case measured no stiffness; the 3-accelerometer case has three.
    for (i, c) in study.cases.iter().enumerate() {
        for r in study.runs_of(i) {
            match c.label.as_str() {
                "program calibration-no-contact" => {
                    assert!(r.stiffness_rel.iter().all(Option::is_none))
                }
                "3 accelerometer(s)" => assert_eq!(r.sensitivity_rel.len(), 3),
                _ => {}
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
