//! Impedance control on stiff surfaces: the paper's controller bounces on a workpiece stiffer
//! than cardboard (its contact loop crosses over where the servo lags); with the contact-loop
//! check (`ImpedanceSettings::max_environment_stiffness_n_per_m`) the controller raises its
//! target damping and keeps contact.

use crate::support::calibration_common as common;
use forcefuse::ImpedanceController;
use forcefuse::calibration::Calibration;
use forcefuse::control::ImpedanceSettings;
use forcefuse::experiment::{ExperimentOptions, run_simulated};
use forcefuse::frames::Axis;
use forcefuse::observer::AxisObserver;
use forcefuse::program::Approach;
use forcefuse::scenario::Scenario;

fn calibrated() -> Calibration {
    let (log, _) = common::calibration_log(&Scenario::paper_default(), true);
    common::calibrate_default(&log).0
}

fn controller(cal: &Calibration, settings: &ImpedanceSettings) -> ImpedanceController {
    let observer = cal.observer().expect("observer");
    let designs = observer.axes().each_ref().map(AxisObserver::design);
    ImpedanceController::new(designs, settings).expect("controller")
}

/// Samples out of contact after `t_on + 0.3 s` (to the end of the program, which stays in
/// contact), and the impact time.
fn samples_out_of_contact(
    cal: &Calibration,
    stiffness: f64,
    settings: ImpedanceSettings,
) -> (usize, usize, f64) {
    let mut s = Scenario::paper_default();
    s.screen.stiffness_n_per_m = stiffness;
    let mut options = ExperimentOptions::paper(Approach::Axis(Axis::X));
    options.impedance = settings;
    let run = run_simulated(&s, cal, &options).expect("experiment runs");
    let f = &run.truth.contact_force;
    let on = (0..f.len()).find(|&k| f[k].norm() > 0.0).expect("impact");
    let t_on = run.log.t[on];
    let after: Vec<usize> = (0..f.len())
        .filter(|&k| run.log.t[k] > t_on + 0.3)
        .collect();
    let out = after.iter().filter(|&&k| f[k].norm() == 0.0).count();
    (out, after.len(), t_on)
}

#[test]
fn the_contact_loop_check_predicts_where_the_paper_controller_is_damped() {
    let cal = calibrated();
    let paper = controller(&cal, &ImpedanceSettings::paper());
    for axis in paper.axes() {
        let limit = axis.damped_up_to_n_per_m();
        eprintln!(
            "paper controller: damped (ζ ≥ 0.2) up to {limit:.0} N/m, D = {}",
            axis.damping_ns_per_m()
        );
        // The paper's cardboard (5 kN/m) is inside, a steel-like 50 kN/m outside.
        assert!((5e3..5e4).contains(&limit), "limit {limit}");
        assert_eq!(
            axis.damping_ns_per_m(),
            ImpedanceSettings::paper().damping_ns_per_m
        );
    }
    let robust = controller(&cal, &ImpedanceSettings::for_environments_up_to(1e5));
    for axis in robust.axes() {
        eprintln!(
            "default controller: D raised to {:.0} N·s/m, damped up to {:.0} N/m",
            axis.damping_ns_per_m(),
            axis.damped_up_to_n_per_m()
        );
        assert!(axis.damping_ns_per_m() > ImpedanceSettings::paper().damping_ns_per_m);
        assert!(axis.damped_up_to_n_per_m() >= 1e5 * 0.99);
    }
}

#[test]
fn impedance_control_keeps_contact_on_stiff_surfaces() {
    let cal = calibrated();
    // The paper's controller on a 50 kN/m workpiece: a limit cycle, in and out of contact.
    let (out, n, _) = samples_out_of_contact(&cal, 5e4, ImpedanceSettings::paper());
    eprintln!(
        "paper controller, 50 kN/m: {out} of {n} samples out of contact after the first 0.3 s"
    );
    assert!(
        out > n / 10,
        "the paper's controller was expected to bounce: {out} of {n}"
    );
    for stiffness in [5e3, 5e4, 1e5] {
        let (out, n, t_on) = samples_out_of_contact(
            &cal,
            stiffness,
            ImpedanceSettings::for_environments_up_to(1e5),
        );
        eprintln!(
            "checked controller, {stiffness:.0} N/m: {out} of {n} samples out of contact after t_on + 0.3 s (t_on {t_on:.3} s)"
        );
        assert_eq!(
            out, 0,
            "{stiffness} N/m: {out} of {n} samples out of contact"
        );
    }
}

#[test]
fn contact_check_settings_are_validated() {
    let cal = calibrated();
    let observer = cal.observer().unwrap();
    let designs = observer.axes().each_ref().map(AxisObserver::design);
    for (k, zeta) in [(-1.0, 0.2), (f64::NAN, 0.2), (1e5, 0.0), (1e5, 1.0)] {
        let s = ImpedanceSettings {
            max_environment_stiffness_n_per_m: k,
            min_contact_damping_ratio: zeta,
            ..Default::default()
        };
        assert!(ImpedanceController::new(designs, &s).is_err(), "{k} {zeta}");
    }
    // An environment no damping can cope with is a clear error, not an absurd controller.
    let s = ImpedanceSettings::for_environments_up_to(1e9);
    let err = ImpedanceController::new(designs, &s)
        .unwrap_err()
        .to_string();
    assert!(err.contains("max_environment_stiffness_n_per_m"), "{err}");
}

#[test]
fn simulate_warns_of_a_screen_too_stiff_for_the_controller_and_raises_the_damping_on_request() {
    let dir = std::env::temp_dir().join(format!("forcefuse-stiff-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cal_path = dir.join("cal.toml");
    std::fs::write(&cal_path, calibrated().to_toml()).unwrap();
    let mut s = Scenario::paper_default();
    s.screen.stiffness_n_per_m = 5e4;
    let scenario_path = dir.join("stiff.toml");
    std::fs::write(&scenario_path, toml::to_string(&s).unwrap()).unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "simulate",
            "--scenario",
            scenario_path.to_str().unwrap(),
            "--program",
            "experiment",
            "--axis",
            "x",
            "--calibration",
            cal_path.to_str().unwrap(),
            "--force",
            "-o",
        ];
        let out = dir.join("exp.csv");
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_forcefuse"))
            .args(&args)
            .output()
            .expect("run forcefuse");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let paper = run(&[]);
    assert!(
        paper.contains("stiffer than the impedance loop stays damped on")
            && paper.contains("--environment-stiffness 50000"),
        "{paper}"
    );
    let checked = run(&["--environment-stiffness", "50000"]);
    assert!(
        checked.contains("target damping raised from 600"),
        "{checked}"
    );
    assert!(!checked.contains("stiffer than"), "{checked}");
    let _ = std::fs::remove_dir_all(&dir);
}
