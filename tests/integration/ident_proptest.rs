//! Property: on random stable systems with PRBS-like input and 5 % output noise, the OE fit
//! recovers the parameters within a few standard deviations, or reaches a loss no worse than
//! the loss at the true parameters (a better optimum than the truth).
//!
//! Systems whose zeros lie within 0.15 of a pole (near pole-zero cancellation) are excluded,
//! as in tools/reference/make_oe_vectors.py: their OE loss is multimodal and a search started
//! from linear estimates can stop in another basin (measured: 2 of 3000 unrestricted systems,
//! loss 0.3–3 % above the truth's).

use forcefuse::ident::{OeOptions, OeOrders, oe, simulate_tf};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::support::randomised;

/// Monic F from a complex pair (radius r, angle w) and a real pole p.
fn f_from_poles(r: f64, w: f64, p: f64) -> Vec<f64> {
    let (c1, c2) = (-2.0 * r * w.cos(), r * r);
    vec![1.0, c1 - p, c2 - p * c1, -p * c2]
}

/// Smallest distance between a zero of `b1 z² + b2 z + b3` and a pole (r e^{±iw}, p).
fn zero_pole_distance(b: &[f64], r: f64, w: f64, p: f64) -> f64 {
    let disc = b[1] * b[1] - 4.0 * b[0] * b[2];
    let zeros: Vec<(f64, f64)> = if disc >= 0.0 {
        let s = disc.sqrt();
        vec![
            ((-b[1] + s) / (2.0 * b[0]), 0.0),
            ((-b[1] - s) / (2.0 * b[0]), 0.0),
        ]
    } else {
        let im = (-disc).sqrt() / (2.0 * b[0]);
        vec![(-b[1] / (2.0 * b[0]), im), (-b[1] / (2.0 * b[0]), -im)]
    };
    let poles = [
        (r * w.cos(), r * w.sin()),
        (r * w.cos(), -r * w.sin()),
        (p, 0.0),
    ];
    zeros
        .iter()
        .flat_map(|z| poles.iter().map(move |q| (z.0 - q.0).hypot(z.1 - q.1)))
        .fold(f64::INFINITY, f64::min)
}

fn mse(y: &[f64], y_hat: &[f64]) -> f64 {
    y.iter()
        .zip(y_hat)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        / y.len() as f64
}

proptest! {
    #![proptest_config(randomised::proptest_config(64))]

    #[test]
    fn oe_recovers_random_stable_systems(
        r in 0.3f64..0.95,
        w in 0.1f64..2.5,
        p in -0.6f64..0.95,
        b in prop::array::uniform3(0.2f64..2.0),
        signs in prop::array::uniform3(any::<bool>()),
        seed in any::<u64>(),
    ) {
        let b: Vec<f64> = b.iter().zip(signs).map(|(v, s)| if s { *v } else { -*v }).collect();
        prop_assume!(zero_pole_distance(&b, r, w, p) > 0.15);
        let f = f_from_poles(r, w, p);
        let b_full = [0.0, b[0], b[1], b[2]];
        let n = 500;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Random binary signal holding each level 1–3 samples.
        let mut u = Vec::with_capacity(n);
        while u.len() < n {
            let level = if rng.random::<bool>() { 1.0 } else { -1.0 };
            let hold = rng.random_range(1..=3usize);
            u.extend(std::iter::repeat_n(level, hold.min(n - u.len())));
        }
        let mut y0 = vec![0.0; n];
        simulate_tf(&b_full, &f, &u, &mut y0).unwrap();
        let mean = y0.iter().sum::<f64>() / n as f64;
        let std = (y0.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64).sqrt();
        let noise = Normal::new(0.0, 0.05 * std).unwrap();
        let y: Vec<f64> = y0.iter().map(|v| v + noise.sample(&mut rng)).collect();

        let model = oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).unwrap();
        let truth: Vec<f64> = b.iter().chain(&f[1..]).copied().collect();
        let z_max = model
            .parameters()
            .iter()
            .zip(&truth)
            .zip(&model.std_dev)
            .map(|((est, tru), sd)| (est - tru).abs() / sd)
            .fold(0.0, f64::max);
        let loss_true = mse(&y, &y0);
        let within = z_max <= 5.0;
        let better_than_truth = model.loss <= loss_true * (1.0 + 1e-9);
        eprintln!("margin z_max {z_max:.3} loss/truth {:.9}", model.loss / loss_true);
        prop_assert!(
            within || better_than_truth,
            "max |θ̂−θ|/σ = {z_max:.2}, loss {:.6e} vs at truth {loss_true:.6e}, {:?}",
            model.loss, model.stop_reason
        );
    }
}
