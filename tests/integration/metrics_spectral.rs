//! Welch PSD, band RMS and the Butterworth low-pass against known answers and SciPy.

use forcefuse::lti::{Butterworth2, LtiError};
use forcefuse::metrics::{Detrend, MetricsError, band_rms_above, psd_welch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::TAU;

fn white(seed: u64, n: usize, sigma: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dist = Normal::new(0.0, sigma).unwrap();
    (0..n).map(|_| dist.sample(&mut rng)).collect()
}

#[test]
fn welch_of_white_noise_is_flat_at_two_sigma_squared_h() {
    let (h, sigma) = (0.004, 0.7);
    let level = 2.0 * sigma * sigma * h;
    for seed in 1..=5 {
        let x = white(seed, 1 << 16, sigma);
        let (f, p) = psd_welch(&x, h, 256).unwrap();
        assert_eq!(f.len(), 129);
        assert!((f[1] - 1.0 / (256.0 * h)).abs() < 1e-12);
        assert!((f[128] - 125.0).abs() < 1e-9);
        let inner = &p[1..128];
        let mean = inner.iter().sum::<f64>() / inner.len() as f64;
        assert!(
            (mean / level - 1.0).abs() < 0.03,
            "seed {seed}: mean {mean}"
        );
        // Bin 1 is left out of the per-bin check: removing each segment's mean also removes
        // the Hann-windowed constant, which leaks into bin 1 and biases it low.
        let worst = p[2..128]
            .iter()
            .map(|v| (v / level - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.2, "seed {seed}: worst bin off by {worst}");
        // Σ psd·df is the variance.
        let df = f[1];
        let power: f64 = p.iter().sum::<f64>() * df;
        assert!(
            (power / (sigma * sigma) - 1.0).abs() < 0.03,
            "power {power}"
        );
    }
}

#[test]
fn welch_recovers_a_sinusoids_power() {
    let h = 0.004;
    for (freq, amp) in [(31.25, 2.0), (33.3, 0.5), (7.9, 1.2)] {
        let x: Vec<f64> = (0..20_000)
            .map(|k| amp * (TAU * freq * k as f64 * h + 0.7).sin())
            .collect();
        let (f, p) = psd_welch(&x, h, 512).unwrap();
        let df = f[1];
        let peak = (freq / df).round() as usize;
        let power: f64 = p[peak - 4..=peak + 4].iter().sum::<f64>() * df;
        let expected = amp * amp / 2.0;
        assert!(
            (power / expected - 1.0).abs() < 0.01,
            "{freq} Hz: {power} vs {expected}"
        );
        let max_bin = p
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        assert!(max_bin.abs_diff(peak) <= 1);
    }
}

#[test]
fn welch_matches_scipy() {
    // scipy 1.17.1: scipy.signal.welch(x, fs=250, nperseg=256) (Hann, 50 % overlap, detrend
    // 'constant', scaling 'density') with
    // x[k] = sin(2π·13.7·kh) + 0.5 cos(2π·41·kh + 0.3) + 0.2·((7919k) mod 101)/101, h = 0.004.
    let h = 0.004;
    let x: Vec<f64> = (0..1000u64)
        .map(|k| {
            let t = k as f64 * h;
            (TAU * 13.7 * t).sin()
                + 0.5 * (TAU * 41.0 * t + 0.3).cos()
                + 0.2 * ((k * 7919) % 101) as f64 / 101.0
        })
        .collect();
    let (f, p) = psd_welch(&x, h, 256).unwrap();
    let reference = [
        (0, 0.0, 2.833468824676167e-07),
        (1, 0.9765625, 1.8856876633651346e-07),
        (14, 13.671875, 0.34116654122006124),
        (42, 41.015625, 0.08539613704880968),
        (100, 97.65625, 3.513800556127023e-07),
        (128, 125.0, 5.783764142576197e-07),
    ];
    for (k, freq, psd) in reference {
        assert!((f[k] - freq).abs() < 1e-12);
        assert!(
            (p[k] / psd - 1.0).abs() < 1e-8,
            "bin {k}: {} vs {psd}",
            p[k]
        );
    }
}

#[test]
fn welch_rejects_bad_input() {
    let x = vec![1.0; 100];
    assert!(matches!(
        psd_welch(&x, 0.004, 3),
        Err(MetricsError::InvalidParameter { .. })
    ));
    assert_eq!(
        psd_welch(&x, 0.004, 128),
        Err(MetricsError::TooShort {
            what: "PSD record",
            got: 100,
            need: 128
        })
    );
    assert!(matches!(
        psd_welch(&x, 0.0, 16),
        Err(MetricsError::InvalidParameter { .. })
    ));
    assert!(matches!(
        psd_welch(&[], 0.004, 16),
        Err(MetricsError::Empty { .. })
    ));
    let mut nan = x.clone();
    nan[42] = f64::NAN;
    assert!(matches!(
        psd_welch(&nan, 0.004, 16),
        Err(MetricsError::NonFinite { index: 42, .. })
    ));
}

#[test]
fn band_rms_of_white_noise_follows_the_band_fraction() {
    for (h, cutoff) in [(0.004, 25.0), (0.001, 25.0), (0.004, 100.0)] {
        let nyquist = 0.5 / h;
        let fraction: f64 = (nyquist - cutoff) / nyquist;
        for seed in 10..15 {
            let x = white(seed, 8000, 0.3);
            let got = band_rms_above(&x, h, cutoff, Detrend::Mean).unwrap();
            let predicted = 0.3 * fraction.sqrt();
            assert!(
                (got / predicted - 1.0).abs() < 0.04,
                "h {h}, cutoff {cutoff}, seed {seed}: {got} vs {predicted}"
            );
        }
    }
    // Nothing lies above the Nyquist frequency.
    let x = white(3, 1000, 1.0);
    assert_eq!(
        band_rms_above(&x, 0.004, 125.0, Detrend::Mean).unwrap(),
        0.0
    );
    // With cutoff 0, the band RMS is the standard deviation (Parseval, odd and even lengths).
    for n in [999, 1000] {
        let x = white(4, n, 1.0);
        let mean = x.iter().sum::<f64>() / n as f64;
        let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let got = band_rms_above(&x, 0.004, 0.0, Detrend::Mean).unwrap();
        assert!((got - std).abs() < 1e-12 * std.max(1.0), "n {n}");
    }
}

/// SciPy 1.17.1 `scipy.signal.butter(2, fc, fs=fs)` coefficients `(fc, fs, b, a)`.
const SCIPY_BUTTER: [(f64, f64, [f64; 3], [f64; 3]); 3] = [
    (
        20.0,
        250.0,
        [
            0.04613180209331293,
            0.09226360418662587,
            0.04613180209331293,
        ],
        [1.0, -1.3072850288493236, 0.4918122372225753],
    ),
    (
        5.0,
        1000.0,
        [
            0.00024135904904198078,
            0.00048271809808396156,
            0.00024135904904198078,
        ],
        [1.0, -1.9555782403150352, 0.9565436765112031],
    ),
    (
        100.0,
        250.0,
        [0.6389455251590223, 1.2778910503180445, 0.6389455251590223],
        [1.0, 1.1429805025399007, 0.41280159809618844],
    ),
];

#[test]
fn butterworth_matches_scipy_coefficients() {
    for (fc, fs, b, a) in SCIPY_BUTTER {
        let filter = Butterworth2::new(fc, 1.0 / fs).unwrap();
        for (got, want) in filter.numerator().iter().zip(b) {
            assert!(
                (got - want).abs() < 1e-12 * want.abs().max(1.0),
                "b: {got} vs {want}"
            );
        }
        for (got, want) in filter.denominator().iter().zip(a) {
            assert!((got - want).abs() < 1e-12, "a: {got} vs {want}");
        }
    }
}

#[test]
fn butterworth_has_unit_dc_gain_and_minus_3_db_at_cutoff() {
    let h = 0.004;
    for fc in [5.0, 20.0, 60.0] {
        let mut filter = Butterworth2::new(fc, h).unwrap();
        assert!((filter.magnitude_at(0.0) - 1.0).abs() < 1e-12);
        assert!((filter.magnitude_at(fc) - 0.5f64.sqrt()).abs() < 1e-12);
        // Step response settles at exactly 1.
        let y = (0..2000).map(|_| filter.step(1.0)).last().unwrap();
        assert!((y - 1.0).abs() < 1e-9, "fc {fc}: step {y}");

        // A sinusoid at the cutoff comes out with amplitude 1/√2 (fit over whole periods).
        filter.reset();
        let n_periods = 40.0;
        let settle = 1000;
        let samples = (n_periods / (fc * h)).round() as usize;
        let (mut s, mut c) = (0.0, 0.0);
        for k in 0..settle + samples {
            let phase = TAU * fc * k as f64 * h;
            let y = filter.step(phase.sin());
            if k >= settle {
                s += y * phase.sin();
                c += y * phase.cos();
            }
        }
        let amp = 2.0 * s.hypot(c) / samples as f64;
        assert!(
            (amp - 0.5f64.sqrt()).abs() < 5e-3,
            "fc {fc}: amplitude {amp}"
        );
        // Stop band: 2nd order rolls off at ≈ 40 dB/decade; check one point, far below −3 dB.
        assert!(filter.magnitude_at(2.0 * fc) < 0.25);
    }
    // Prewarping: unprewarped design would miss −3 dB at a cutoff near Nyquist; ours does not.
    let near = Butterworth2::new(100.0, h).unwrap();
    assert!((near.magnitude_at(100.0) - 0.5f64.sqrt()).abs() < 1e-12);
    assert!((near.magnitude_at(0.5 / h)).abs() < 1e-12);
}

#[test]
fn butterworth_reset_to_starts_in_steady_state() {
    let mut filter = Butterworth2::new(20.0, 0.004).unwrap();
    filter.reset_to(-3.25);
    for _ in 0..50 {
        assert!((filter.step(-3.25) + 3.25).abs() < 1e-12);
    }
}

#[test]
fn butterworth_rejects_bad_design_parameters() {
    for (fc, h) in [
        (0.0, 0.004),
        (-1.0, 0.004),
        (125.0, 0.004),
        (f64::NAN, 0.004),
        (20.0, 0.0),
        (20.0, f64::INFINITY),
    ] {
        assert!(
            matches!(
                Butterworth2::new(fc, h),
                Err(LtiError::InvalidParameter { .. })
            ),
            "fc {fc}, h {h}"
        );
    }
}
