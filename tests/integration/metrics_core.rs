//! SPEC §9 metrics on synthetic signals with known answers.

use forcefuse::metrics::{
    Axis, Detrend, MetricsConfig, MetricsError, ObserverMetrics, OnsetMeasure, Phase, evaluate,
    masked_error_stats,
};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const H: f64 = 0.004;

fn times(duration_s: f64) -> Vec<f64> {
    let n = (duration_s / H).round() as usize;
    (0..n).map(|k| k as f64 * H).collect()
}

/// Contact force magnitude: zero until `start`, linear ramp over `ramp` s to `peak` N, then held.
fn ramp(t: f64, start: f64, ramp: f64, peak: f64) -> f64 {
    peak * ((t - start) / ramp).clamp(0.0, 1.0)
}

/// A force along `dir` (unit) whose magnitude ramps from 0 at 2.0 s to 40 N at 2.1 s.
fn truth_along(t: &[f64], dir: Vector3<f64>, delay: f64) -> Vec<Vector3<f64>> {
    t.iter()
        .map(|&ti| dir * ramp(ti - delay, 2.0, 0.1, 40.0))
        .collect()
}

fn metrics(t: &[f64], est: &[Vector3<f64>], truth: &[Vector3<f64>]) -> ObserverMetrics {
    evaluate(t, est, truth, Axis::X, &MetricsConfig::default()).expect("valid synthetic input")
}

#[test]
fn delayed_step_gives_the_known_onset_delay() {
    let t = times(6.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    // 5 N on a 40 N / 0.1 s ramp is reached 12.5 ms after its start.
    for delay in [0.0, 0.0137, 0.031, 0.1] {
        let est = truth_along(&t, Vector3::x(), delay);
        let m = metrics(&t, &est, &truth);
        assert!((m.t_on_s - 2.0125).abs() < 1e-9, "t_on = {}", m.t_on_s);
        let d = m.onset_delay_s.expect("estimate crosses");
        assert!((d - delay).abs() < 1e-9, "delay {delay}: measured {d}");
    }
}

#[test]
fn onset_uses_the_norm_by_default_and_the_component_on_request() {
    let t = times(6.0);
    // Oblique impact, 30° from tool z in the x–z plane: x carries sin 30° = 1/2 of |F|.
    let dir = Vector3::new(0.5, 0.0, 3f64.sqrt() / 2.0);
    let truth = truth_along(&t, dir, 0.0);
    let norm = metrics(&t, &truth, &truth);
    assert!((norm.t_on_s - 2.0125).abs() < 1e-9);
    let config = MetricsConfig {
        onset_measure: OnsetMeasure::AxisComponent,
        ..MetricsConfig::default()
    };
    let comp = evaluate(&t, &truth, &truth, Axis::X, &config).unwrap();
    // |F_x| = 5 N when |F| = 10 N: 25 ms after the ramp's start.
    assert!((comp.t_on_s - 2.025).abs() < 1e-9, "t_on = {}", comp.t_on_s);
    assert_eq!(comp.onset_delay_s, Some(0.0));
}

#[test]
fn free_motion_spikes_do_not_count_and_missing_crossings_are_none() {
    let t = times(6.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    // A 30 N inertial spike at 1 s (free motion), then the estimate follows 20 ms late.
    let mut est = truth_along(&t, Vector3::x(), 0.02);
    let spike = t.iter().position(|&ti| ti >= 1.0).unwrap();
    est[spike] = Vector3::new(30.0, 0.0, 0.0);
    let d = metrics(&t, &est, &truth).onset_delay_s.unwrap();
    assert!((d - 0.02).abs() < 1e-9, "delay {d}");

    // An estimate that stays below the threshold never crosses.
    let weak: Vec<_> = truth.iter().map(|f| f * 0.1).collect();
    let m = metrics(&t, &weak, &truth);
    assert_eq!(m.onset_delay_s, None);
    assert_eq!(m.estimate_onset_s, None);

    // An estimate above the threshold all along crosses at the window's first sample.
    let high: Vec<_> = truth
        .iter()
        .map(|f| f + Vector3::new(6.0, 0.0, 0.0))
        .collect();
    let m = metrics(&t, &high, &truth);
    let first_in_window = t.iter().copied().find(|&ti| ti >= m.t_on_s - 0.25).unwrap();
    assert_eq!(m.estimate_onset_s, Some(first_in_window));
    assert!(m.onset_delay_s.unwrap() < -0.24);
}

#[test]
fn phases_split_exactly_as_defined() {
    let t = times(5.0);
    let truth = truth_along(&t, Vector3::y(), 0.0);
    let t_on = 2.0125;
    // Independent classification; offset the error by a different constant per phase.
    let offset = |ti: f64| {
        if ti < t_on - 0.25 {
            1.0
        } else if (ti - t_on).abs() <= 0.25 {
            2.0
        } else {
            3.0
        }
    };
    let est: Vec<_> = t
        .iter()
        .zip(&truth)
        .map(|(&ti, f)| f + Vector3::new(0.0, offset(ti), -offset(ti)))
        .collect();
    let m = evaluate(&t, &est, &truth, Axis::Y, &MetricsConfig::default()).unwrap();
    for (phase, value) in [
        (Phase::Free, 1.0),
        (Phase::Transition, 2.0),
        (Phase::Contact, 3.0),
    ] {
        let stats = m.phase(phase).unwrap();
        let expected: Vec<f64> = t
            .iter()
            .copied()
            .filter(|&ti| Phase::of(ti, t_on, 0.25) == phase)
            .collect();
        let by_offset = t.iter().filter(|&&ti| offset(ti) == value).count();
        assert_eq!(stats.samples, expected.len());
        assert_eq!(stats.samples, by_offset);
        assert_eq!(stats.start_s, expected[0]);
        assert_eq!(stats.end_s, *expected.last().unwrap());
        assert!((stats.mean_n.y - value).abs() < 1e-12);
        assert!((stats.mean_n.z + value).abs() < 1e-12);
        assert!((stats.rms_n.y - value).abs() < 1e-12);
        assert_eq!(stats.mean_n.x, 0.0);
        assert_eq!(m.mean_n(phase), Some(stats.mean_n.y));
    }
    let total =
        m.free.unwrap().samples + m.transition.unwrap().samples + m.contact.unwrap().samples;
    assert_eq!(total, t.len());
}

#[test]
fn white_noise_gives_the_predicted_rms_and_hf_noise() {
    let t = times(24.0);
    let truth = truth_along(&t, Vector3::z(), 0.0);
    let sigma = [0.2, 0.5, 1.0];
    // 250 Hz sampling: 100 of the 125 Hz band lie above 25 Hz.
    let fraction: f64 = (125.0 - 25.0) / 125.0;
    for seed in 1..=5u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dists: Vec<_> = sigma
            .iter()
            .map(|&s| Normal::new(0.0, s).unwrap())
            .collect();
        let est: Vec<_> = truth
            .iter()
            .map(|f| {
                f + Vector3::new(
                    dists[0].sample(&mut rng),
                    dists[1].sample(&mut rng),
                    dists[2].sample(&mut rng),
                )
            })
            .collect();
        let m = evaluate(&t, &est, &truth, Axis::Z, &MetricsConfig::default()).unwrap();
        let contact = m.contact.unwrap();
        let hf = m.hf_noise_n.unwrap();
        for axis in Axis::ALL {
            let s = sigma[axis.index()];
            let rms = contact.rms_n.get(axis);
            assert!(
                (rms / s - 1.0).abs() < 0.03,
                "seed {seed} {axis:?}: rms {rms}"
            );
            let bound = 4.0 * s / (contact.samples as f64).sqrt();
            assert!(contact.mean_n.get(axis).abs() < bound, "seed {seed}: bias");
            let predicted = s * fraction.sqrt();
            let got = hf.get(axis);
            assert!(
                (got / predicted - 1.0).abs() < 0.04,
                "seed {seed} {axis:?}: hf {got}"
            );
            let free = m.free.unwrap().rms_n.get(axis);
            assert!(
                (free / s - 1.0).abs() < 0.08,
                "seed {seed} {axis:?}: free rms {free}"
            );
        }
        assert_eq!(m.hf_noise_axis_n(), Some(hf.z));
    }
}

#[test]
fn hf_noise_sees_only_the_band_above_25_hz() {
    let t = times(14.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    // Bias 1.5 N, a 1 N tone at 5 Hz (below the band) and a 0.3 N tone at 40 Hz (inside).
    let est: Vec<_> = t
        .iter()
        .zip(&truth)
        .map(|(&ti, f)| {
            let tau = std::f64::consts::TAU;
            let e = 1.5 + (tau * 5.0 * ti).sin() + 0.3 * (tau * 40.0 * ti + 0.4).sin();
            f + Vector3::new(e, 0.0, 0.0)
        })
        .collect();
    let m = metrics(&t, &est, &truth);
    let hf = m.hf_noise_n.unwrap();
    let expected = 0.3 / 2f64.sqrt();
    assert!((hf.x / expected - 1.0).abs() < 0.02, "hf {}", hf.x);
    assert!((m.contact.unwrap().mean_n.x - 1.5).abs() < 0.01);
    assert_eq!(hf.y, 0.0);
}

#[test]
fn linear_detrend_removes_drift_leakage() {
    let t = times(10.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    // The error drifts by 2 N per second in contact and has no content above 25 Hz.
    let est: Vec<_> = t
        .iter()
        .zip(&truth)
        .map(|(&ti, f)| f + Vector3::new(2.0 * ti, 0.0, 0.0))
        .collect();
    let mean = metrics(&t, &est, &truth).hf_noise_n.unwrap().x;
    let config = MetricsConfig {
        hf_detrend: Detrend::Linear,
        ..MetricsConfig::default()
    };
    let linear = evaluate(&t, &est, &truth, Axis::X, &config)
        .unwrap()
        .hf_noise_n
        .unwrap()
        .x;
    assert!(linear < 1e-9, "linear-detrended hf {linear}");
    assert!(
        mean > 0.05,
        "mean-detrended hf {mean} shows the saw-tooth leakage"
    );
}

#[test]
fn short_contact_gives_no_hf_noise_and_late_start_no_free_phase() {
    let t = times(2.2);
    let truth = truth_along(&t, Vector3::x(), -1.9); // contact at ≈ 0.11 s
    let m = metrics(&t, &truth, &truth);
    assert!(m.free.is_none());
    assert!(m.contact.is_some());

    let t = times(2.3);
    let truth = truth_along(&t, Vector3::x(), 0.0); // log ends 0.29 s after t_on
    let m = metrics(&t, &truth, &truth);
    assert!(m.contact.unwrap().samples < 16);
    assert!(m.hf_noise_n.is_none());
}

#[test]
fn bad_input_gives_typed_errors() {
    let t = times(4.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    let est = truth.clone();
    let cfg = MetricsConfig::default();

    assert_eq!(
        evaluate(&[], &[], &[], Axis::X, &cfg),
        Err(MetricsError::Empty {
            what: "time series"
        })
    );
    assert!(matches!(
        evaluate(&t, &est[1..], &truth, Axis::X, &cfg),
        Err(MetricsError::LengthMismatch {
            what: "estimate",
            ..
        })
    ));
    assert!(matches!(
        evaluate(&t, &est, &truth[..10], Axis::X, &cfg),
        Err(MetricsError::LengthMismatch { what: "truth", .. })
    ));
    let mut nan = est.clone();
    nan[7].y = f64::NAN;
    assert_eq!(
        evaluate(&t, &nan, &truth, Axis::X, &cfg),
        Err(MetricsError::NonFinite {
            what: "estimate",
            index: 7
        })
    );
    let mut inf = truth.clone();
    inf[3].z = f64::INFINITY;
    assert!(matches!(
        evaluate(&t, &est, &inf, Axis::X, &cfg),
        Err(MetricsError::NonFinite {
            what: "truth",
            index: 3
        })
    ));
    let mut bad_t = t.clone();
    bad_t[5] = f64::NAN;
    assert!(matches!(
        evaluate(&bad_t, &est, &truth, Axis::X, &cfg),
        Err(MetricsError::NonFinite { index: 5, .. })
    ));
    let mut back = t.clone();
    back[9] = back[8];
    assert_eq!(
        evaluate(&back, &est, &truth, Axis::X, &cfg),
        Err(MetricsError::TimeNotIncreasing { index: 9 })
    );
    let light: Vec<_> = truth.iter().map(|f| f * (4.9 / 40.0)).collect();
    assert_eq!(
        evaluate(&t, &light, &light, Axis::X, &cfg),
        Err(MetricsError::NoContact { threshold_n: 5.0 })
    );
    for bad in [
        MetricsConfig {
            contact_threshold_n: 0.0,
            ..cfg
        },
        MetricsConfig {
            hf_cutoff_hz: f64::NAN,
            ..cfg
        },
        MetricsConfig {
            transition_half_width_s: -0.1,
            ..cfg
        },
    ] {
        assert!(matches!(
            evaluate(&t, &est, &truth, Axis::X, &bad),
            Err(MetricsError::InvalidParameter { .. })
        ));
    }
    // An isolated dropped sample in the contact phase is put back on the grid (interpolated):
    // the high-frequency noise stays what the full record gives; a gap of more than two samples
    // breaks the FFT's grid and is refused.
    let noisy: Vec<_> = t
        .iter()
        .zip(&truth)
        .map(|(&ti, f)| {
            let w = 2.0 * std::f64::consts::PI * ti;
            f + Vector3::x() * (0.3 * (60.0 * w).sin() + 0.2 * (97.0 * w).cos())
        })
        .collect();
    let full = evaluate(&t, &noisy, &truth, Axis::X, &cfg).expect("full record");
    let mut gap_t = t.clone();
    gap_t.remove(800);
    let (mut e2, mut tr2) = (noisy.clone(), truth.clone());
    e2.remove(800);
    tr2.remove(800);
    let dropped = evaluate(&gap_t, &e2, &tr2, Axis::X, &cfg).expect("one sample dropped");
    let (hf_full, hf_dropped) = (
        full.hf_noise_n.expect("hf").x,
        dropped.hf_noise_n.expect("hf").x,
    );
    assert!(
        (hf_dropped / hf_full - 1.0).abs() < 0.05,
        "{hf_dropped} vs {hf_full}"
    );
    for _ in 0..3 {
        gap_t.remove(800);
        e2.remove(800);
        tr2.remove(800);
    }
    assert!(matches!(
        evaluate(&gap_t, &e2, &tr2, Axis::X, &cfg),
        Err(MetricsError::NonUniformSampling { index, .. }) if index > 0
    ));
    // Errors print a message that names the problem.
    let msg = MetricsError::NoContact { threshold_n: 5.0 }.to_string();
    assert!(msg.contains("no contact") && msg.contains("5 N"), "{msg}");
}

#[test]
fn metrics_serialise_to_json_and_back() {
    let t = times(4.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    let est = truth_along(&t, Vector3::x(), 0.01);
    let m = metrics(&t, &est, &truth);
    let json = serde_json::to_string_pretty(&m).unwrap();
    for key in [
        "\"t_on_s\"",
        "\"onset_delay_s\"",
        "\"hf_noise_n\"",
        "\"axis\": \"x\"",
    ] {
        assert!(json.contains(key), "missing {key} in {json}");
    }
    // serde_json's default float parser may differ from the writer in the last ulp.
    let back: ObserverMetrics = serde_json::from_str(&json).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(1.0);
    assert_eq!(back.axis, m.axis);
    assert_eq!(back.config, m.config);
    assert!(close(back.t_on_s, m.t_on_s));
    assert!(close(back.onset_delay_s.unwrap(), m.onset_delay_s.unwrap()));
    let (bt, mt) = (back.transition.unwrap(), m.transition.unwrap());
    assert_eq!(bt.samples, mt.samples);
    assert!(close(bt.rms_n.x, mt.rms_n.x) && close(bt.end_s, mt.end_s));
}

#[test]
fn masked_window_reports_the_bias_of_the_flagged_rows() {
    let t = times(4.0);
    let truth = truth_along(&t, Vector3::x(), 0.0);
    // Rows 100..300 carry a 0.7 N bias on z, the rest 5 N on z.
    let mask: Vec<bool> = (0..t.len()).map(|k| (100..300).contains(&k)).collect();
    let est: Vec<_> = truth
        .iter()
        .zip(&mask)
        .map(|(f, &m)| f + Vector3::new(0.0, 0.0, if m { 0.7 } else { 5.0 }))
        .collect();
    let w = masked_error_stats(&t, &est, &truth, &mask).unwrap();
    assert_eq!(w.samples, 200);
    assert_eq!(w.start_s, t[100]);
    assert_eq!(w.end_s, t[299]);
    assert!((w.mean_n.z - 0.7).abs() < 1e-12);
    assert!((w.rms_n.z - 0.7).abs() < 1e-12);

    let none = vec![false; t.len()];
    assert_eq!(
        masked_error_stats(&t, &est, &truth, &none),
        Err(MetricsError::EmptyWindow)
    );
    assert!(matches!(
        masked_error_stats(&t, &est, &truth, &mask[1..]),
        Err(MetricsError::LengthMismatch { what: "mask", .. })
    ));
}
