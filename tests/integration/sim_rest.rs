//! At rest in any orientation the sensors read gravity through the tool: mean force
//! `m·R_WTᵀ(−g_W) + b`, accelerometer `j` mean `K_g ∘ (R_TAᵀ f) + V_0`, torque `m c × f + b_τ`.

use crate::support::sim_common as common;

use forcefuse::cell::Command;
use forcefuse::frames::gravity_world;
use forcefuse::sim::Simulator;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn rest_means_match_gravity_model_in_random_orientations() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    for case in 0..5 {
        let mut s = forcefuse::scenario::Scenario::paper_default();
        s.seed = 100 + case;
        s.tool.com_offset_m = Some([0.01, -0.02, 0.12]);
        s.force_sensor.torque_bias_nm = [0.3, -0.1, 0.05];
        s.accelerometer[1].mounting_rpy_rad = [0.03, -0.02, 0.05];
        let q = UnitQuaternion::from_euler_angles(
            rng.random_range(-3.1..3.1),
            rng.random_range(-1.5..1.5),
            rng.random_range(-3.1..3.1),
        );
        s.robot.initial_orientation_wxyz = [q.w, q.i, q.j, q.k];
        let mut sim = Simulator::new(&s, &[]).unwrap();
        let command = Command {
            position_ref: s.initial_position(),
            orientation_ref: q,
        };
        let (samples, _) = common::hold(&mut sim, &command, 4000);
        let f = q.inverse_transform_vector(&(-gravity_world()));
        let m = s.tool.mass_kg;

        let forces: Vec<_> = samples.iter().map(|x| x.force).collect();
        let (mean, se) = common::mean_and_se(&forces);
        let expected = f * m + Vector3::from(s.force_sensor.bias_n);
        for i in 0..3 {
            let z = (mean[i] - expected[i]) / se[i];
            assert!(
                z.abs() < 4.5,
                "case {case} force axis {i}: mean {} expected {} ({z:.2} SE)",
                mean[i],
                expected[i]
            );
        }

        let torques: Vec<_> = samples.iter().map(|x| x.torque.unwrap()).collect();
        let (mean, se) = common::mean_and_se(&torques);
        let c = Vector3::from(s.tool.com_offset_m.unwrap());
        let expected = c.cross(&f) * m + Vector3::from(s.force_sensor.torque_bias_nm);
        for i in 0..3 {
            let z = (mean[i] - expected[i]) / se[i];
            assert!(
                z.abs() < 4.5,
                "case {case} torque axis {i}: {} vs {} ({z:.2} SE)",
                mean[i],
                expected[i]
            );
        }

        for (j, a) in s.accelerometer.iter().enumerate() {
            let readings: Vec<_> = samples.iter().map(|x| x.accelerometers[j]).collect();
            let (mean, se) = common::mean_and_se(&readings);
            let f_a = common::rpy(a.mounting_rpy_rad).transpose() * f;
            for i in 0..3 {
                let expected = a.sensitivity_v_per_mps2[i] * f_a[i] + a.offset_v[i];
                let z = (mean[i] - expected) / se[i];
                assert!(
                    z.abs() < 4.5,
                    "case {case} acc{} axis {i}: {} vs {expected} ({z:.2} SE)",
                    j + 1,
                    mean[i]
                );
            }
        }
    }
}

#[test]
fn noise_has_the_configured_standard_deviation() {
    let s = forcefuse::scenario::Scenario::paper_default();
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let command = Command {
        position_ref: s.initial_position(),
        orientation_ref: s.initial_orientation(),
    };
    let (samples, _) = common::hold(&mut sim, &command, 6000);
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let fx: Vec<f64> = samples.iter().map(|x| x.force.x).collect();
    // Quantisation (1/40 N) adds q²/12 of variance.
    let expected = (0.2f64.powi(2) + 0.025f64.powi(2) / 12.0).sqrt();
    assert!(
        (sd(&fx) / expected - 1.0).abs() < 0.05,
        "force sd {}",
        sd(&fx)
    );
    let a2: Vec<f64> = samples.iter().map(|x| x.accelerometers[1].y).collect();
    let expected = s.accelerometer[1].noise_std_v;
    assert!(
        (sd(&a2) / expected - 1.0).abs() < 0.05,
        "acc2 sd {} (configured {expected})",
        sd(&a2)
    );
    let px: Vec<f64> = samples.iter().map(|x| x.position.x).collect();
    assert!(
        (sd(&px) / 1e-6 - 1.0).abs() < 0.05,
        "position sd {}",
        sd(&px)
    );
}
