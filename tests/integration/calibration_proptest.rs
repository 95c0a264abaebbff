//! Property test: the calibration's accuracy bars over random scenarios (mass 2–30 kg, 1–4
//! accelerometers with sensitivities ±30 %, offsets ±0.2 V around nominal and mountings up to
//! 0.05 rad about each axis, noise ×0.5–3, h ∈ {1, 2, 4} ms, random force bias). Only this test compares with the scenario's truth.
//!
//! A bar that noise can make unreachable (mass, offsets, stiffness, the fused accelerometer's gain
//! over the best single one) is `max(bar, FAMILY_Z × standard error)`, the standard error the
//! calibration reports (or, for the fusion, that of the samples); `standard_errors_are_honest`
//! checks those standard errors against the actual errors.

use crate::support::calibration_common as common;
use crate::support::randomised;

use common::FAMILY_Z;
use forcefuse::scenario::{Accelerometer, Scenario};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::TestRunner;

/// One drawn accelerometer: sensitivity factors, offset deltas (V), its noise factor (×0.5–3),
/// its mounting (roll, pitch, yaw, rad).
type AccelDraw = ([f64; 3], [f64; 3], f64, [f64; 3]);

#[derive(Clone, Debug)]
struct Draw {
    seed: u64,
    mass: f64,
    h_ms: u32,
    noise: f64,
    bias: [f64; 3],
    /// Per accelerometer.
    accels: Vec<AccelDraw>,
}

fn draw() -> impl Strategy<Value = Draw> {
    let accel = (
        prop::array::uniform3(0.7f64..1.3),
        prop::array::uniform3(-0.2f64..0.2),
        0.5f64..3.0,
        prop::array::uniform3(-0.05f64..0.05),
    );
    (
        any::<u64>(),
        2.0f64..30.0,
        prop::sample::select(vec![1u32, 2, 4]),
        0.5f64..3.0,
        prop::array::uniform3(-20.0f64..20.0),
        prop::collection::vec(accel, 1..=4),
    )
        .prop_map(|(seed, mass, h_ms, noise, bias, accels)| Draw {
            seed,
            mass,
            h_ms,
            noise,
            bias,
            accels,
        })
}

fn scenario(d: &Draw) -> Scenario {
    let mut s = Scenario::paper_default();
    s.seed = d.seed;
    s.sample_period_s = f64::from(d.h_ms) * 1e-3;
    s.tool.mass_kg = d.mass;
    s.force_sensor.bias_n = d.bias;
    s.force_sensor.noise_std_n *= d.noise;
    s.robot.position_noise_std_m *= d.noise;
    let template = s.accelerometer[0].clone();
    s.accelerometer = d
        .accels
        .iter()
        .map(|(k, v0, own, rpy)| Accelerometer {
            sensitivity_v_per_mps2: [0.05 * k[0], 0.05 * k[1], 0.05 * k[2]],
            offset_v: [2.5 + v0[0], 2.5 + v0[1], 2.5 + v0[2]],
            noise_std_v: 0.003 * own,
            mounting_rpy_rad: *rpy,
            ..template.clone()
        })
        .collect();
    s.validate().expect("drawn scenario is valid");
    s
}

proptest! {
    #![proptest_config(randomised::proptest_config(50))]

    #[test]
    fn calibration_meets_the_bars_on_random_scenarios(d in draw()) {
        let s = scenario(&d);
        let (log, truth) = common::calibration_log(&s, true);
        let (cal, _) = common::calibrate_default(&log);
        let e = common::errors(&s, &cal);
        eprintln!(
            "m {:5.2} kg h {} ms noise ×{:.2} n_a {}: mass {:.4} %, sens {:.4} %, bias {:.4} N, fit {:.3} %, K {:.3} %, mounting {:.3} mrad (se {:.3})",
            d.mass, d.h_ms, d.noise, d.accels.len(), 100.0 * e.mass_rel,
            100.0 * e.sensitivity_rel_worst, e.bias_worst_n, e.oe_fit_worst,
            100.0 * e.stiffness_rel_worst.unwrap_or(f64::NAN),
            1e3 * e.mounting.iter().map(|m| m.0).fold(0.0, f64::max),
            1e3 * e.mounting.iter().map(|m| m.1).fold(0.0, f64::max)
        );
        for (j, &(angle, se)) in e.mounting.iter().enumerate() {
            prop_assert!(
                angle <= 0.002f64.max(FAMILY_Z * se),
                "accelerometer {} mounting off by {} rad (se {})", j + 1, angle, se
            );
        }
        prop_assert!(
            e.mass_rel <= 0.002f64.max(FAMILY_Z * e.mass_rel_se),
            "mass error {} (se {})", e.mass_rel, e.mass_rel_se
        );
        prop_assert!(e.sensitivity_rel_worst <= 0.005, "sensitivity {}", e.sensitivity_rel_worst);
        for row in &e.offset {
            for &(err, se) in row {
                prop_assert!(
                    err.abs() <= 0.01f64.max(FAMILY_Z * se),
                    "offset {} m/s² (se {})", err, se
                );
            }
        }
        prop_assert!(e.bias_worst_n <= 0.1, "bias {}", e.bias_worst_n);
        prop_assert!(e.oe_fit_worst >= 99.5, "fit {}", e.oe_fit_worst);
        for k in &e.stiffness {
            let (err, se) = k.expect("stiffness from contact");
            prop_assert!(err.abs() <= 0.02f64.max(FAMILY_Z * se), "stiffness {} (se {})", err, se);
        }
        if d.accels.len() >= 2 {
            for (i, a) in common::fusion_vs_best_single(&s, &cal, &log, &truth).iter().enumerate() {
                eprintln!(
                    "axis {i}: fused/best {:.4} (se {:.4}), noise fused/best {:.4}",
                    a.fused_var / a.best_var, a.diff_se / a.best_var,
                    a.fused_noise_var / a.best_noise_var
                );
                prop_assert!(
                    a.fused_var <= a.best_var + FAMILY_Z * a.diff_se,
                    "axis {}: fused {} > best single {} (se of the difference {})",
                    i, a.fused_var, a.best_var, a.diff_se
                );
            }
        }
    }
}

/// The standard errors the calibration reports for the offsets, the servo stiffness and the
/// accelerometers' mountings are honest: over 30 random scenarios (≈ 200 offsets, 90
/// stiffnesses, ≈ 200 mounting angles, 30 masses) the RMS of the errors in
/// units of their standard error is near 1. Its sampling spread is ≈ 1/√(2N) (0.05 and 0.075),
/// so the band [0.7, 1.4] is over 4 such spreads wide on either side: a standard error too
/// small by 30 % or too large by 40 % fails.
#[test]
fn standard_errors_are_honest() {
    let mut runner = TestRunner::new(randomised::proptest_config(30));
    let (mut z_offset, mut z_stiffness, mut z_mass) = (Vec::new(), Vec::new(), Vec::new());
    let mut z_mounting = Vec::new();
    for _ in 0..30 {
        let d = draw().new_tree(&mut runner).expect("a draw").current();
        let s = scenario(&d);
        let (log, _) = common::calibration_log(&s, true);
        let (cal, _) = common::calibrate_default(&log);
        let e = common::errors(&s, &cal);
        z_mass.push(e.mass_rel / e.mass_rel_se);
        z_offset.extend(e.offset.iter().flatten().map(|&(err, se)| err / se));
        z_stiffness.extend(e.stiffness.iter().flatten().map(|&(err, se)| err / se));
        z_mounting.extend(e.mounting_z.iter().flatten());
    }
    let rms = |z: &[f64]| (z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64).sqrt();
    let (ro, rk, rm) = (rms(&z_offset), rms(&z_stiffness), rms(&z_mass));
    let ra = rms(&z_mounting);
    eprintln!(
        "RMS normalised error: offsets {ro:.3} (n {}), stiffness {rk:.3} (n {}), mass {rm:.3} (n {}), mounting {ra:.3} (n {})",
        z_offset.len(),
        z_stiffness.len(),
        z_mass.len(),
        z_mounting.len()
    );
    assert!(
        (0.7..=1.4).contains(&ra),
        "mounting standard errors: RMS z {ra}"
    );
    assert!(
        (0.7..=1.4).contains(&ro),
        "offset standard errors: RMS z {ro}"
    );
    assert!(
        (0.7..=1.4).contains(&rk),
        "stiffness standard errors: RMS z {rk}"
    );
}
