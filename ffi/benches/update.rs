//! Criterion: one observer sample through the C ABI (`ff_observer_update` then
//! `ff_observer_propagate`) next to the Rust `ForceObserver::update` then `propagate`, same
//! calibration (`examples/data/calibration.toml`), same inputs (BENCHMARKS.md).

use std::ffi::CString;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use forcefuse::{Calibration, EstimatorInput};
use forcefuse_c::*;
use nalgebra::{UnitQuaternion, Vector3};

const CALIBRATION: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../examples/data/calibration.toml"
);

/// 4096 samples of a tool pointing down, moving and pushed (pose B, two accelerometers).
fn rows() -> Vec<ff_input> {
    (0..4096)
        .map(|k| {
            let t = k as f64 * 0.004;
            let a = (t * 7.0).sin();
            ff_input {
                t,
                position: [0.8 + 0.1 * (t * 2.0).sin() - 1e-3, 0.01 * t, 0.6],
                orientation_wxyz: [0.0, 1.0, 0.0, 0.0],
                force: [5.0 + 13.0 * a, -3.0 + (k % 5) as f64 * 0.05, -119.5],
                accelerometer_count: 2,
                accelerometers: std::ptr::null(),
            }
        })
        .collect()
}

fn volts(k: usize) -> [[f64; 3]; 2] {
    let a = (k as f64 * 0.004 * 7.0).sin();
    [
        [2.5 + 0.05 * a, 2.47, 2.53 - 0.49],
        [2.52 + 0.1 * a, 2.46, 2.49 - 0.98],
    ]
}

fn reference(r: &ff_input) -> [f64; 3] {
    [r.position[0] + 1e-3, r.position[1], r.position[2]]
}

fn bench(c: &mut Criterion) {
    let rows = rows();
    let volts: Vec<[[f64; 3]; 2]> = (0..rows.len()).map(volts).collect();

    let path = CString::new(CALIBRATION).unwrap();
    let obs = unsafe { ff_observer_new_from_file(path.as_ptr(), std::ptr::null_mut()) };
    assert!(!obs.is_null() && unsafe { ff_observer_accelerometer_count(obs) } == 2);
    let mut k = 0usize;
    c.bench_function("ff_observer_update + propagate (C ABI)", |b| {
        b.iter(|| {
            let i = k & 4095;
            k = k.wrapping_add(1);
            let mut input = rows[i];
            input.accelerometers = volts[i].as_ptr();
            let mut out = ff_output {
                force_tool: [0.0; 3],
                force_world: [0.0; 3],
                trust: [0.0; 3],
                status: 0,
            };
            let code = unsafe { ff_observer_update(obs, black_box(&input), &mut out) };
            let r = reference(&rows[i]);
            let code = code | unsafe { ff_observer_propagate(obs, r.as_ptr()) };
            assert_eq!(code, FF_OK);
            black_box(out)
        })
    });
    unsafe { ff_observer_free(obs) };

    let mut observer = Calibration::load(CALIBRATION.as_ref())
        .unwrap()
        .observer()
        .unwrap();
    let q = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0));
    let mut k = 0usize;
    c.bench_function("ForceObserver::update + propagate (Rust)", |b| {
        b.iter(|| {
            let i = k & 4095;
            k = k.wrapping_add(1);
            let r = &rows[i];
            let position = Vector3::from(r.position);
            let force = Vector3::from(r.force);
            let v = volts[i].map(Vector3::from);
            let input = EstimatorInput {
                t: r.t,
                position_ref: &position,
                position: &position,
                orientation: &q,
                force: &force,
                accelerometers: &v,
            };
            let out = observer.update(black_box(&input)).unwrap();
            observer.propagate(&Vector3::from(reference(r)));
            black_box(out)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
