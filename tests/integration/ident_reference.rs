//! OE identification against reference data: the SPEC's servo (exact ZOH polynomials from
//! SciPy) and SciPy's converged least-squares OE fits (tools/reference/make_oe_vectors.py).

use forcefuse::ident::{OeOptions, OeOrders, StopReason, compare, oe, simulate_tf};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;

#[derive(Deserialize)]
struct Servo {
    b: Vec<f64>,
    f: Vec<f64>,
    nk: usize,
}

#[derive(Deserialize)]
struct ScipySystem {
    index: usize,
    loss_scipy: f64,
    loss_true: f64,
    b_scipy: Vec<f64>,
    f_scipy: Vec<f64>,
    u: Vec<f64>,
    y: Vec<f64>,
}

#[derive(Deserialize)]
struct ScipyVectors {
    systems: Vec<ScipySystem>,
}

fn read_vectors<T: for<'de> Deserialize<'de>>(name: &str) -> T {
    let path = format!(
        "{}/tests/reference_vectors/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("reference vectors present");
    serde_json::from_str(&text).expect("reference vectors parse")
}

/// `rest` zero samples, then a step of `amplitude` for `len` samples (h = 4 ms).
fn step(rest: usize, len: usize, amplitude: f64) -> Vec<f64> {
    (0..rest + len)
        .map(|k| if k < rest { 0.0 } else { amplitude })
        .collect()
}

fn servo_response(servo: &Servo, u: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; u.len()];
    simulate_tf(&servo.b, &servo.f, u, &mut y).expect("valid servo model");
    y
}

fn add_noise(y: &mut [f64], std: f64, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, std).expect("valid std");
    for v in y.iter_mut() {
        *v += normal.sample(&mut rng);
    }
}

#[test]
fn servo_noise_free_step_recovers_exact_zoh_polynomials() {
    let servo: Servo = read_vectors("oe_servo.json");
    assert_eq!(servo.nk, 1);
    // 0.1 s of rest then a 2 s step of 5 cm.
    let u = step(25, 500, 0.05);
    let y = servo_response(&servo, &u);
    let model = oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).expect("fit");
    let db = model
        .b
        .iter()
        .zip(&servo.b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let df = model
        .f
        .iter()
        .zip(&servo.f)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "servo noise-free: max|Δb| = {db:.3e}, max|Δf| = {df:.3e}, fit = {:.9} %, {} steps, {:?}",
        model.fit_percent, model.iterations, model.stop_reason
    );
    assert_eq!(model.b.len(), 4);
    assert_eq!(model.b[0], 0.0);
    assert_eq!(model.f[0], 1.0);
    assert!(db <= 1e-6 && df <= 1e-6, "Δb = {db:e}, Δf = {df:e}");
    // b is ~1e-3: also hold it to 1e-6 relative.
    let b_norm = servo.b.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(db <= 1e-6 * b_norm, "relative Δb = {:e}", db / b_norm);
    assert!(model.fit_percent > 99.9999);
}

#[test]
fn servo_noisy_step_validates_on_a_different_step() {
    let servo: Servo = read_vectors("oe_servo.json");
    for seed in 1..=6_u64 {
        let u = step(25, 500, 0.05);
        let mut y = servo_response(&servo, &u);
        add_noise(&mut y, 1e-6, seed);
        let model = oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).expect("fit");
        // Validation: another rest length, amplitude and sign, fresh noise.
        let u_val = step(40, 600, -0.03);
        let mut y_val = servo_response(&servo, &u_val);
        add_noise(&mut y_val, 1e-6, 1000 + seed);
        let fit = compare(&model, &u_val, &y_val).expect("compare");
        let df = model
            .f
            .iter()
            .zip(&servo.f)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "seed {seed}: estimation fit {:.5} %, validation fit {fit:.5} %, max|Δf| {df:.2e}, \
             noise std est {:.3e} m, {} steps, {:?}",
            model.fit_percent,
            model.noise_variance.sqrt(),
            model.iterations,
            model.stop_reason
        );
        assert!(fit >= 99.9, "validation fit {fit}");
        // The noise estimate should see the 1 µm noise, within 20 %.
        let sigma = model.noise_variance.sqrt();
        assert!((sigma / 1e-6 - 1.0).abs() < 0.2, "σ̂ = {sigma:e}");
        assert_ne!(model.stop_reason, StopReason::MaxIterations);
    }
}

#[test]
fn oe_loss_never_worse_than_scipy() {
    let vectors: ScipyVectors = read_vectors("oe_scipy.json");
    assert!(vectors.systems.len() >= 20);
    let mut worst_ratio: f64 = 0.0;
    for s in &vectors.systems {
        let model = oe(&s.u, &s.y, OeOrders::new(3, 3, 1), &OeOptions::default()).expect("fit");
        // Loss must be what it claims: mean squared output error of the returned model.
        let mut y_hat = vec![0.0; s.u.len()];
        simulate_tf(&model.b, &model.f, &s.u, &mut y_hat).expect("simulate");
        let loss =
            s.y.iter()
                .zip(&y_hat)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                / s.y.len() as f64;
        assert!(
            (loss - model.loss).abs() <= 1e-12 * loss,
            "reported loss {} vs {loss}",
            model.loss
        );
        let ratio = model.loss / s.loss_scipy;
        worst_ratio = worst_ratio.max(ratio);
        let dtheta = model
            .b
            .iter()
            .chain(&model.f)
            .zip(s.b_scipy.iter().chain(&s.f_scipy))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "system {:2}: loss/scipy − 1 = {:+.2e}, loss/true = {:.6}, max|Δθ| vs scipy = {dtheta:.2e}, \
             {} steps, {:?}",
            s.index,
            ratio - 1.0,
            model.loss / s.loss_true,
            model.iterations,
            model.stop_reason
        );
        assert!(
            model.loss <= s.loss_scipy * (1.0 + 1e-6),
            "system {}: loss {} > scipy {}",
            s.index,
            model.loss,
            s.loss_scipy
        );
    }
    println!(
        "worst loss ratio ours/scipy − 1 = {:+.3e}",
        worst_ratio - 1.0
    );
}
