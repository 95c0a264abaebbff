//! The calibration on the default scenario (the paper's cell): accuracy against the scenario's
//! truth, the sensor lags, the fusion, the saved file.

#[path = "calibration_common.rs"]
mod common;

use forcefuse::calibration::render_report;
use forcefuse::scenario::Scenario;

#[test]
fn default_scenario_meets_the_accuracy_bars() {
    let scenario = Scenario::paper_default();
    let (log, truth) = common::calibration_log(&scenario, true);
    let (cal, prov) = common::calibrate_default(&log);
    let hold = (3.0 / scenario.sample_period_s) as usize;
    let e = common::errors(&scenario, &cal, hold);
    eprintln!("{e:#?}");
    eprintln!("{}", render_report(&cal, &prov));
    assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
    assert!(e.sensitivity_rel_worst <= 0.005, "sens {}", e.sensitivity_rel_worst);
    for row in &e.offset {
        for &(err, se3) in row {
            assert!(err <= 0.01f64.max(se3), "offset {err} m/s² (3 se {se3})");
        }
    }
    assert!(e.bias_worst_n <= 0.1, "bias {}", e.bias_worst_n);
    assert!(e.oe_fit_worst >= 99.5, "fit {}", e.oe_fit_worst);
    let k = e.stiffness_rel_worst.expect("contact phases give a stiffness");
    assert!(k <= 0.02, "stiffness {k}");

    let (fused, single) = common::fused_vs_single(&cal, &log, &truth);
    eprintln!("fused {fused:?} single {single:?}");
    for i in 0..3 {
        let best = single.iter().map(|s| s[i]).fold(f64::INFINITY, f64::min);
        assert!(fused[i] <= best, "axis {i}: fused {} > best single {best}", fused[i]);
    }
    for ax in cal.axis.as_array() {
        let tau_u = 1.0 / (2.0 * std::f64::consts::PI * 200.0);
        let tau_a = 1.0 / (2.0 * std::f64::consts::PI * 500.0);
        eprintln!(
            "lags {:.4} ms ({:.2} %), {:.4} ms ({:.2} %)",
            ax.force_sensor_lag_s * 1e3,
            100.0 * (ax.force_sensor_lag_s / tau_u - 1.0),
            ax.accelerometer_lag_s * 1e3,
            100.0 * (ax.accelerometer_lag_s / tau_a - 1.0)
        );
        assert!((ax.force_sensor_lag_s / tau_u - 1.0).abs() < 0.05);
        assert!((ax.accelerometer_lag_s / tau_a - 1.0).abs() < 0.05);
    }
}
