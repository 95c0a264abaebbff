//! The 24 h run (issue 13 item 5): 21.6 M observer steps at 250 Hz on a simulated cell with a
//! fault injected every three minutes, no NaN or inf, no growing error, no allocation.
//!
//! The signals are generated in the test, cheaply (the full simulator integrates 16 RK4
//! substeps per sample and would take minutes): the tool of the shipped example calibration
//! (`examples/data/calibration.toml`) at rest in pose B, pressed every 20 s by a contact force
//! that ramps up over 1 s, holds 3 s and ramps down, along a direction that turns from press to
//! press. The sensors read what the calibration says they do — force `m f + F + b` with the
//! calibrated noise, accelerometers `V₀ + K f` with theirs — and the servo gives way by
//! `F_W / K` (the calibrated servo stiffness), as the observer's model expects. Every 180 s one
//! fault of the simulator's kinds (`[[fault]]`, `src/sim.rs`) hits a channel: a one-sample
//! 1e9 N force spike, a force channel clipped at ±100 N for 10 s, an accelerometer axis dead
//! (its offset) for 20 s, stuck for 20 s, drifting by 0.05 V/s for 20 s, saturated at
//! `offset ± 0.01 V` for 20 s, or two samples missing (a time-stamp gap). Inside the windows of
//! the accelerometer faults the error must stay within 1.5× the healthy error (the faulty axis is
//! excluded online, the other accelerometer carries on).
//!
//! Release mode only (`cargo test --release`); in a debug build it is ignored.

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use forcefuse::calibration::Calibration;
use forcefuse::observer::EstimatorInput;
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// 24 h at 250 Hz.
const STEPS: u64 = 21_600_000;
/// One fault every this many samples (180 s).
const FAULT_EVERY: u64 = 45_000;
/// Contact cycle, samples (20 s).
const PRESS_EVERY: u64 = 5_000;

/// The contact force of sample `k` (world, N): a trapezoid of 30 N along a turning direction.
fn contact(k: u64, h: f64) -> Vector3<f64> {
    let cycle = k / PRESS_EVERY;
    let s = (k % PRESS_EVERY) as f64 * h; // s into the cycle
    let level = if s < 2.0 {
        0.0
    } else if s < 3.0 {
        s - 2.0
    } else if s < 6.0 {
        1.0
    } else if s < 7.0 {
        7.0 - s
    } else {
        0.0
    };
    let angle = cycle as f64 * 0.7;
    let dir = Vector3::new(angle.cos() * 0.6, angle.sin() * 0.6, 0.8);
    dir * (30.0 * level)
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release mode only: 21.6 M steps")]
fn a_day_at_250_hz_with_faults() {
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/data/calibration.toml"
    ));
    let cal = Calibration::load(path).expect("example calibration");
    let h = cal.sample_period_s;
    assert!((h - 0.004).abs() < 1e-12, "250 Hz");
    let mut observer = cal.observer().expect("observer");
    let stiffness =
        Vector3::from_fn(|i, _| cal.axis.as_array()[i].observer.servo_stiffness_n_per_m);
    let bias = Vector3::from(cal.force_bias_n);
    let force_std = Vector3::from(cal.force_noise_std_n);
    let accels: Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> = cal
        .accelerometer
        .iter()
        .map(|a| {
            (
                Vector3::from(a.sensitivity_v_per_mps2),
                Vector3::from(a.offset_v),
                Vector3::from(a.noise_std_v),
            )
        })
        .collect();
    let n_acc = accels.len();
    assert!(n_acc >= 2, "two accelerometers, so one can fail");

    // Pose B, at rest: the specific force is −g in the tool frame.
    let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let sf = q.inverse_transform_vector(&Vector3::new(0.0, 0.0, 9.81));
    let reference = Vector3::new(0.8, 0.0, 0.6);

    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut volts = vec![Vector3::zeros(); n_acc];
    let mut stuck = vec![Vector3::zeros(); n_acc];
    let hours = 24usize;
    let per_hour = STEPS / hours as u64;
    // Per hour: sum of squared error (N²) and samples, outside the fault windows' aftermath
    // and inside; the worst |error| overall.
    let mut clean_sse = vec![0.0f64; hours];
    let mut clean_n = vec![0u64; hours];
    let mut all_sse = vec![0.0f64; hours];
    let mut worst = 0.0f64;
    // Per fault kind (slot % 7): squared error and samples inside its window, and the samples
    // it was flagged in (accelerometer excluded, force gated, gap).
    let mut kind_sse = [0.0f64; 7];
    let mut kind_n = [0u64; 7];
    let mut kind_flagged = [0u64; 7];
    let mut non_finite = 0u64;
    let mut t = 0.0;

    let ((), allocations) = counting_alloc::count_allocations(|| {
        for k in 0..STEPS {
            let f_w = contact(k, h);
            let f_t = q.inverse_transform_vector(&f_w);
            let position = reference - f_w.component_div(&stiffness);
            let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
            let mut force = sf * cal.mass_kg + f_t + bias;
            for i in 0..3 {
                force[i] += force_std[i] * normal();
            }
            for (v, (gain, offset, std)) in volts.iter_mut().zip(&accels) {
                for i in 0..3 {
                    v[i] = offset[i] + gain[i] * sf[i] + std[i] * normal();
                }
            }
            // The fault of this 180 s slot, if its window holds sample k.
            let slot = k / FAULT_EVERY;
            let into = k % FAULT_EVERY;
            let start = FAULT_EVERY / 2;
            let window = |samples: u64| into >= start && into < start + samples;
            let j = (slot as usize / 7) % n_acc;
            let axis = (slot as usize / 2) % 3;
            let mut dt = h;
            let kind = (slot % 7) as usize;
            let length = [1, 2_500, 5_000, 5_000, 5_000, 5_000, 1][kind];
            let in_fault = window(length);
            match slot % 7 {
                0 if window(1) => force[axis] = 1e9,
                1 if window(2_500) => force[axis] = force[axis].clamp(-100.0, 100.0),
                2 if window(5_000) => volts[j][axis] = accels[j].1[axis],
                3 if window(5_000) => {
                    if into == start {
                        stuck[j] = volts[j];
                    }
                    volts[j][axis] = stuck[j][axis];
                }
                4 if window(5_000) => {
                    volts[j][axis] += 0.05 * (into - start) as f64 * h;
                }
                5 if window(5_000) => {
                    let o = accels[j].1[axis];
                    volts[j][axis] = volts[j][axis].clamp(o - 0.01, o + 0.01);
                }
                6 if into == start => dt = 3.0 * h, // two samples missing before this one
                _ => {}
            }
            t += dt;
            let input = EstimatorInput {
                t,
                position_ref: &reference,
                position: &position,
                orientation: &q,
                force: &force,
                accelerometers: &volts,
            };
            let estimate = match observer.update_output(&input) {
                Ok(out) => {
                    if in_fault && !out.status.is_empty() {
                        kind_flagged[kind] += 1;
                    }
                    out.force_tool
                }
                Err(_) => {
                    non_finite += 1;
                    continue;
                }
            };
            observer.propagate(&reference);
            if !estimate.iter().all(|v| v.is_finite()) {
                non_finite += 1;
                continue;
            }
            let e2 = (estimate - f_t).norm_squared();
            let hour = (k / per_hour) as usize;
            all_sse[hour] += e2;
            if in_fault {
                kind_sse[kind] += e2;
                kind_n[kind] += 1;
            }
            // Outside the fault slot's first minute from its start: the healthy error.
            if !(start..start + 15_000).contains(&into) {
                clean_sse[hour] += e2;
                clean_n[hour] += 1;
            }
            worst = worst.max(e2.sqrt());
        }
    });
    assert_eq!(allocations, 0, "the observer's step must not allocate");
    assert_eq!(non_finite, 0, "no NaN, no inf, no error");
    let clean: Vec<f64> = (0..hours)
        .map(|i| (clean_sse[i] / clean_n[i] as f64).sqrt())
        .collect();
    let all: Vec<f64> = (0..hours)
        .map(|i| (all_sse[i] / per_hour as f64).sqrt())
        .collect();
    eprintln!("healthy RMS error per hour (N): {clean:.4?}");
    eprintln!("RMS error per hour, faults included (N): {all:.4?}");
    eprintln!("worst |error| {worst:.3e} N");
    eprintln!(
        "lone-drift exclusions: {}",
        observer.accelerometer_channels().lone_exclusions()
    );
    let kinds = [
        "force spike 1e9 N",
        "force clipped ±100 N",
        "accelerometer axis dead",
        "accelerometer axis stuck",
        "accelerometer axis drifting",
        "accelerometer axis saturated",
        "gap",
    ];
    let mut kind_rms = [0.0f64; 7];
    for (i, name) in kinds.iter().enumerate() {
        kind_rms[i] = (kind_sse[i] / kind_n[i].max(1) as f64).sqrt();
        eprintln!(
            "{name}: RMS error inside its windows {:.4} N over {} samples, flagged in {}",
            kind_rms[i], kind_n[i], kind_flagged[i]
        );
    }
    // A faulty accelerometer axis is excluded and the other accelerometer carries on: inside
    // the faults' windows the error stays that of the healthy hours (issue 13: ≤ 1.5×).
    let healthy = clean.iter().sum::<f64>() / hours as f64;
    for i in 2..6 {
        assert!(
            kind_rms[i] <= 1.5 * healthy,
            "{}: RMS {:.4} N inside its windows against {healthy:.4} N healthy",
            kinds[i],
            kind_rms[i]
        );
    }
    // No growing error: the last hours' healthy error is that of the first hours (each hour
    // holds the same mix of presses and faults).
    let first = (clean[0] + clean[1]) / 2.0;
    let last = (clean[hours - 2] + clean[hours - 1]) / 2.0;
    assert!(
        last <= 1.1 * first,
        "healthy error grew from {first:.4} N to {last:.4} N"
    );
    let spread =
        clean.iter().copied().fold(0.0, f64::max) / clean.iter().copied().fold(f64::MAX, f64::min);
    assert!(spread < 1.5, "hourly healthy errors vary by ×{spread:.2}");
    assert!(
        clean.iter().all(|&e| e < 2.0),
        "the healthy error stays small: {clean:?}"
    );
}
