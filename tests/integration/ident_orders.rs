//! OE and ARX at orders other than the robot's (3,3,1): FIR, direct feedthrough, long delays,
//! higher orders. Noise-free data from a known stable system must give back its polynomials.

use forcefuse::ident::{OeOptions, OeOrders, arx, oe, simulate_tf};

/// Monic polynomial with the given real roots, in powers of q^-1.
fn poly(roots: &[f64]) -> Vec<f64> {
    let mut p = vec![1.0];
    for &r in roots {
        p.push(0.0);
        for i in (1..p.len()).rev() {
            p[i] -= r * p[i - 1];
        }
    }
    p
}

/// Pseudo-random ±1 sequence (31-bit LFSR from `seed`), deterministic.
fn binary_input(n: usize, seed: u32) -> Vec<f64> {
    let mut state: u32 = seed & 0x7fff_ffff;
    (0..n)
        .map(|_| {
            let bit = ((state >> 30) ^ (state >> 27)) & 1;
            state = ((state << 1) | bit) & 0x7fff_ffff;
            if bit == 1 { 1.0 } else { -1.0 }
        })
        .collect()
}

/// White ±0.1 sequence from a xorshift64 generator (independent of the LFSR input).
fn xorshift_noise(n: usize, seed: u64) -> Vec<f64> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if x >> 63 == 1 { 0.1 } else { -0.1 }
        })
        .collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn noise_free_systems_are_recovered_at_several_orders() {
    let u = binary_input(400, 0x5eed_1234);
    let cases: [(&[f64], &[f64], usize); 5] = [
        (&[0.8, -0.3], &[0.7], 0),    // direct feedthrough, OE(2,1,0)
        (&[0.5, 0.25, -0.1], &[], 2), // FIR, OE(3,0,2)
        (&[1.0], &[0.9, 0.5], 4),     // long delay, OE(1,2,4)
        (&[0.3, -0.2, 0.1, 0.05], &[0.8, 0.6, -0.4, 0.2], 1), // OE(4,4,1)
        (&[0.2, 0.1], &[0.95, 0.9, 0.5, -0.3, 0.1], 1), // OE(2,5,1): generic recursion
    ];
    for (taps, f_roots, nk) in cases {
        let f = poly(f_roots);
        let mut b = vec![0.0; nk];
        b.extend_from_slice(taps);
        let mut y = vec![0.0; u.len()];
        simulate_tf(&b, &f, &u, &mut y).expect("valid system");
        let orders = OeOrders::new(taps.len(), f_roots.len(), nk);
        let model = oe(&u, &y, orders, &OeOptions::default()).expect("fit");
        let (db, df) = (max_abs_diff(&model.b, &b), max_abs_diff(&model.f, &f));
        println!(
            "{orders:?}: max|Δb| {db:.2e}, max|Δf| {df:.2e}, {} steps",
            model.iterations
        );
        assert!(db < 1e-8 && df < 1e-8, "{orders:?}: Δb {db:e}, Δf {df:e}");
        assert_eq!(model.orders(), orders);
        // Noise-free data are explained by ARX with A = F too.
        let arx_model = arx(&u, &y, f_roots.len(), taps.len(), nk).expect("arx");
        assert!(max_abs_diff(&arx_model.a, &f) < 1e-8 && max_abs_diff(&arx_model.b, &b) < 1e-8);
    }
}

#[test]
fn arx_covariance_matches_the_residual_scale() {
    // Equation-error data: A y = B u + e with known white e, so ARX is the right model.
    let u = binary_input(4000, 0x5eed_1234);
    let a = poly(&[0.7]);
    let b = [0.0, 1.0];
    let mut clean = vec![0.0; u.len()];
    simulate_tf(&b, &a, &u, &mut clean).expect("valid system");
    // e filtered by 1/A added to the output gives an ARX structure.
    // White ±0.1 disturbance from an independently seeded generator (variance 0.01).
    let e: Vec<f64> = xorshift_noise(4000, 0x9e37_79b9);
    let mut colored = vec![0.0; u.len()];
    simulate_tf(&[1.0], &a, &e, &mut colored).expect("valid filter");
    let y: Vec<f64> = clean.iter().zip(&colored).map(|(c, n)| c + n).collect();
    let model = arx(&u, &y, 1, 1, 1).expect("arx");
    println!(
        "arx: a1 {:.5} ± {:.5}, b1 {:.5} ± {:.5}, σ̂² {:.5}",
        model.a[1], model.std_dev[0], model.b[1], model.std_dev[1], model.noise_variance
    );
    assert!((model.noise_variance / 0.01 - 1.0).abs() < 0.05);
    assert!((model.a[1] + 0.7).abs() < 4.0 * model.std_dev[0]);
    assert!((model.b[1] - 1.0).abs() < 4.0 * model.std_dev[1]);
}
