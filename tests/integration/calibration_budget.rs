//! The force-error budget's pieces: the observer's DC gains against running the observer, and
//! the budget's parts against a direct propagation of one parameter error. (Its prediction
//! against the Monte Carlo spread is in `calibration_montecarlo`.)

use forcefuse::calibration::budget::dc_gains;
use forcefuse::calibration::{BudgetState, Calibration, force_budget};
use forcefuse::observer::AxisObserver;
use forcefuse::phase::Pose;
use nalgebra::Vector3;

use crate::support::calibration_common as common;

fn example() -> Calibration {
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/data/calibration.toml"
    ));
    Calibration::load(path).expect("the example calibration loads")
}

#[test]
fn dc_gains_are_the_observers_steady_response_to_constant_measurement_errors() {
    let observer = example().observer().unwrap();
    for axis in observer.axes() {
        let (ga, gu) = dc_gains(axis.design());
        // Run the filter: at rest, then a constant unit error on one measurement.
        let settle = |acc: f64, force: f64| {
            let mut a = AxisObserver::new(axis.design().clone());
            a.step(0.0, 0.0, 0.0, 0.0);
            let mut f = 0.0;
            for _ in 0..200_000 {
                f = a.step(0.0, 0.0, acc, force);
            }
            // The observer may switch to its transient gains on the jump; both settle to the
            // steady gains' response once the innovation is quiet.
            f
        };
        let (fa, fu) = (settle(1e-3, 0.0) / 1e-3, settle(0.0, 1e-3) / 1e-3);
        assert!(
            (fa - ga).abs() <= 1e-6 * (1.0 + ga.abs()),
            "acceleration: run {fa}, DC gain {ga}"
        );
        assert!(
            (fu - gu).abs() <= 1e-6 * (1.0 + gu.abs()),
            "force: run {fu}, DC gain {gu}"
        );
    }
}

#[test]
fn the_budget_parts_add_up_and_the_mass_part_is_the_mass_error_times_gravity() {
    let s = forcefuse::scenario::Scenario::paper_default();
    let (log, _) = common::calibration_log(&s, true);
    let (cal, prov) = common::calibrate_default(&log);
    let budget = force_budget(&cal, &prov, &BudgetState::at_rest(Pose::B.orientation())).unwrap();
    let gains = budget.dc_gains;
    for (t, b) in budget.axes.iter().enumerate() {
        assert_eq!(b.ripple_n2, 0.0, "no ripple at rest");
        assert_eq!(b.stiffness_n2, 0.0, "no stiffness part out of contact");
        let parts = [
            b.mass_n2,
            b.bias_n2,
            b.offsets_n2,
            b.sensitivities_n2,
            b.mountings_n2,
        ];
        assert!(parts.iter().all(|p| *p >= 0.0), "axis {t}: {b:?}");
        assert!(b.total_var_n2() > 0.0);
        let sum: f64 = parts.iter().sum::<f64>() + b.mass_bias_n2 + b.accelerometer_correlations_n2;
        assert!((sum - b.total_var_n2()).abs() <= 1e-15 * sum.abs().max(1.0));
    }
    // In pose B tool z is world −z: a mass error δm shifts the gravity-compensated force of
    // world z by g δm; through the force DC gain that is the tool-z mass part.
    let g = forcefuse::frames::STANDARD_GRAVITY;
    let expected = (gains[2].1 * g * cal.mass_std_kg).powi(2);
    let got = budget.axes[2].mass_n2;
    assert!((got / expected - 1.0).abs() < 1e-9, "{got} vs {expected}");
    // Horizontal tool axes in pose B see no gravity: the mass does not enter them.
    assert!(budget.axes[0].mass_n2 < 1e-12 * expected);
    // A mounting error rotates the specific force, δθ × f: with f along tool z (pose B at
    // rest) it moves tool x and y, never z.
    let rotated = budget.axes[0].mountings_n2.min(budget.axes[1].mountings_n2);
    assert!(rotated > 0.0, "{:?}", budget.axes);
    assert!(
        budget.axes[2].mountings_n2 <= 1e-12 * rotated,
        "{:?}",
        budget.axes
    );
    // Cruising along world z at 0.3 m/s adds the z ripple gains' part to tool z only.
    let state = BudgetState {
        velocity_w: Vector3::new(0.0, 0.0, 0.3),
        ..BudgetState::at_rest(Pose::B.orientation())
    };
    let moving = force_budget(&cal, &prov, &state).unwrap();
    let r = prov.ripple[2].expect("a z sweep");
    let (ga, gu) = gains[2];
    let ripple = (0.3 * gu * cal.mass_kg * r.force_sensor.std_err).powi(2)
        + (0.3 * ga * r.accelerometer.std_err).powi(2);
    assert!((moving.axes[2].ripple_n2 / ripple - 1.0).abs() < 1e-9);
    assert_eq!(moving.axes[0].ripple_n2, 0.0);
    assert_eq!(moving.axes[2].mass_n2, budget.axes[2].mass_n2);
}
