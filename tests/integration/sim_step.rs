//! Noise-free free-space step response of each axis equals the exact zero-order-hold
//! discretisation of `ωn² / ((s² + 2ζωn s + ωn²)(τ s + 1))` at `h`.

use crate::support::sim_common as common;

use forcefuse::cell::Command;
use forcefuse::sim::Simulator;
use nalgebra::{Matrix4, Vector3};

/// `exp(M)` by scaling and squaring of a Taylor series (M small after scaling).
fn expm(m: &Matrix4<f64>) -> Matrix4<f64> {
    let norm = m.abs().row_sum().max();
    let squarings = (norm.max(1e-300).log2().ceil() + 4.0).max(0.0) as i32;
    let a = m / 2f64.powi(squarings);
    let mut term = Matrix4::identity();
    let mut sum = Matrix4::identity();
    for k in 1..=20 {
        term = term * a / k as f64;
        sum += term;
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

/// Exact ZOH step response (positions at t_1..t_n) of the servo with prefilter for a unit step.
fn zoh_step_response(wn: f64, zeta: f64, tau: f64, h: f64, n: usize) -> Vec<f64> {
    // States [p, v, r_f], input r; augmented with the held input as a fourth state.
    #[rustfmt::skip]
    let m = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        -wn * wn, -2.0 * zeta * wn, wn * wn, 0.0,
        0.0, 0.0, -1.0 / tau, 1.0 / tau,
        0.0, 0.0, 0.0, 0.0,
    ) * h;
    let phi = expm(&m);
    let mut x = nalgebra::Vector4::new(0.0, 0.0, 0.0, 1.0);
    (0..n)
        .map(|_| {
            x = phi * x;
            x[0]
        })
        .collect()
}

#[test]
fn free_step_matches_exact_zoh_discretisation() {
    let mut s = common::noise_free();
    // Distinct dynamics per axis so that an axis mix-up fails.
    s.robot.natural_freq_hz = [8.0, 6.0, 10.0];
    s.robot.damping_ratio = [0.7, 0.5, 0.9];
    s.robot.prefilter_tau_s = [0.008, 0.012, 0.005];
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let p0 = s.initial_position();
    let step = Vector3::new(0.01, -0.02, 0.005);
    let command = Command {
        position_ref: p0 + step,
        orientation_ref: s.initial_orientation(),
    };
    let n = 500;
    let (samples, truth) = common::hold(&mut sim, &command, n);
    let mut worst = 0.0f64;
    for i in 0..3 {
        let wn = 2.0 * std::f64::consts::PI * s.robot.natural_freq_hz[i];
        let expected = zoh_step_response(
            wn,
            s.robot.damping_ratio[i],
            s.robot.prefilter_tau_s[i],
            s.sample_period_s,
            n,
        );
        for k in 0..n {
            let y = (samples[k].position[i] - p0[i]) / step[i];
            assert_eq!(samples[k].position[i], truth[k].position_world[i]);
            worst = worst.max((y - expected[k]).abs());
        }
        // The response really moved: it ends near the step.
        assert!((expected[n - 1] - 1.0).abs() < 1e-3);
    }
    assert!(worst < 1e-6, "worst relative deviation {worst:e}");
    eprintln!("worst relative deviation from the exact ZOH response: {worst:e}");
}

#[test]
fn noise_free_sensors_obey_newton() {
    // With noise and quantisation off and very wide filters, u − b − m f = F at every sample.
    let mut s = common::noise_free();
    s.force_sensor.cutoff_hz = 1e5;
    s.substeps = 64;
    for a in &mut s.accelerometer {
        a.bandwidth_hz = 1e5;
    }
    let p0 = s.initial_position();
    let floor = forcefuse::cell::Plane {
        point: p0 - Vector3::new(0.0, 0.0, 0.004),
        normal: Vector3::z(),
    };
    let mut sim = Simulator::new(&s, &[floor]).unwrap();
    let command = Command {
        position_ref: p0 - Vector3::new(0.0, 0.0, 0.01),
        orientation_ref: s.initial_orientation(),
    };
    let (samples, truth) = common::hold(&mut sim, &command, 300);
    let m = s.tool.mass_kg;
    let b = Vector3::from(s.force_sensor.bias_n);
    let mut peak = 0.0f64;
    for (x, t) in samples.iter().zip(&truth).skip(20) {
        let residual = x.force - b - t.specific_force_tool * m - t.contact_force_tool;
        assert!(residual.norm() < 0.05, "residual {residual} at t = {}", x.t);
        peak = peak.max(t.contact_force_tool.norm());
        let a = &s.accelerometer[0];
        let f_hat = (x.accelerometers[0] - Vector3::from(a.offset_v))
            .component_div(&Vector3::from(a.sensitivity_v_per_mps2));
        assert!((f_hat - t.specific_force_tool).norm() < 0.01);
    }
    assert!(peak > 20.0, "the tool did press the floor: peak {peak} N");
}
