//! Property test: the calibration's accuracy bars over random scenarios (mass 2–30 kg, 1–4
//! accelerometers with sensitivities ±30 % and offsets ±0.2 V around nominal, noise ×0.5–3,
//! h ∈ {1, 2, 4} ms, random force bias). Only this test compares with the scenario's truth.

use crate::support::calibration_common as common;
use crate::support::randomised;

use forcefuse::scenario::{Accelerometer, Scenario};
use proptest::prelude::*;

#[derive(Clone, Debug)]
struct Draw {
    seed: u64,
    mass: f64,
    h_ms: u32,
    noise: f64,
    bias: [f64; 3],
    /// Per accelerometer: sensitivity factors, offset deltas (V), its noise factor (×0.5–3).
    accels: Vec<([f64; 3], [f64; 3], f64)>,
}

fn draw() -> impl Strategy<Value = Draw> {
    let accel = (
        prop::array::uniform3(0.7f64..1.3),
        prop::array::uniform3(-0.2f64..0.2),
        0.5f64..3.0,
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
        .map(|(k, v0, own)| Accelerometer {
            sensitivity_v_per_mps2: [0.05 * k[0], 0.05 * k[1], 0.05 * k[2]],
            offset_v: [2.5 + v0[0], 2.5 + v0[1], 2.5 + v0[2]],
            noise_std_v: 0.003 * own,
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
        let hold = (3.0 / s.sample_period_s) as usize;
        let e = common::errors(&s, &cal, hold);
        eprintln!(
            "m {:5.2} kg h {} ms noise ×{:.2} n_a {}: mass {:.4} %, sens {:.4} %, bias {:.4} N, fit {:.3} %, K {:.3} %",
            d.mass, d.h_ms, d.noise, d.accels.len(), 100.0 * e.mass_rel,
            100.0 * e.sensitivity_rel_worst, e.bias_worst_n, e.oe_fit_worst,
            100.0 * e.stiffness_rel_worst.unwrap_or(f64::NAN)
        );
        prop_assert!(e.mass_rel <= 0.002, "mass error {}", e.mass_rel);
        prop_assert!(e.sensitivity_rel_worst <= 0.005, "sensitivity {}", e.sensitivity_rel_worst);
        for row in &e.offset {
            for &(err, se3) in row {
                prop_assert!(err <= 0.01f64.max(se3), "offset {} m/s² (3 se {})", err, se3);
            }
        }
        prop_assert!(e.bias_worst_n <= 0.1, "bias {}", e.bias_worst_n);
        prop_assert!(e.oe_fit_worst >= 99.5, "fit {}", e.oe_fit_worst);
        let k = e.stiffness_rel_worst.expect("stiffness from contact");
        prop_assert!(k <= 0.02, "stiffness {}", k);
        if d.accels.len() >= 2 {
            let (fused, single) = common::fused_vs_single(&cal, &log, &truth);
            for i in 0..3 {
                let best = single.iter().map(|s| s[i]).fold(f64::INFINITY, f64::min);
                prop_assert!(fused[i] <= best, "axis {}: fused {} > best single {}", i, fused[i], best);
            }
        }
    }
}
