//! Criterion benchmarks of the real-time path (see BENCHMARKS.md): one observer step for three
//! axes (fusion, frames, three 7-state filters), next to the baselines on the same inputs, and
//! the impedance controller's command.

use criterion::{Criterion, criterion_group, criterion_main};
use forcefuse::accel::{Accelerometer, AccelerometerFusion};
use forcefuse::observer::design::paper_cell::example_design;
use forcefuse::observer::{
    Baseline, BaselineKind, ContactForceEstimator, EstimatorInput, ForceObserver, SensorModel,
};
use nalgebra::Vector3;
use std::hint::black_box;

struct Row {
    pref: Vector3<f64>,
    pos: Vector3<f64>,
    force: Vector3<f64>,
    volts: [Vector3<f64>; 2],
}

fn rows() -> Vec<Row> {
    (0..4096)
        .map(|k| {
            let t = k as f64 * 0.004;
            let a = (t * 7.0).sin();
            // A little sensor noise on every channel: a channel that reads the same value again
            // and again is a stuck one, which the observer would exclude.
            let noise = ((k * 7919) % 13) as f64 / 13.0 - 0.5;
            let n = Vector3::repeat(noise);
            Row {
                pref: Vector3::new(0.8 + 0.1 * (t * 2.0).sin(), 0.01 * t, 0.6),
                pos: Vector3::new(0.8 + 0.1 * (t * 2.0).sin() - 1e-3, 0.01 * t, 0.6),
                force: Vector3::new(5.0 + 13.0 * a, -3.0 + (k % 5) as f64 * 0.05, 8.0 - 127.5)
                    + n * 0.05,
                volts: [
                    Vector3::new(2.5 + 0.05 * a, 2.47, 2.53 - 0.49) + n * 0.002,
                    Vector3::new(2.52 + 0.1 * a, 2.46, 2.49 - 0.98) + n * 0.002,
                ],
            }
        })
        .collect()
}

/// The tool at rest in pose B (tool z down), touching nothing, with a little deterministic
/// sensor noise: the readings the sensor model predicts, so the steady (quiet) path runs.
fn rows_at_rest() -> Vec<Row> {
    let sensors = sensors();
    let g = forcefuse::frames::gravity_world();
    let rot = forcefuse::frames::pose_b().to_rotation_matrix();
    let specific_force_tool = rot.inverse() * (-g);
    (0..4096)
        .map(|k| {
            let noise = ((k * 7919) % 13) as f64 / 13.0 - 0.5;
            let force = sensors.force_bias
                + specific_force_tool * sensors.mass
                + Vector3::repeat(0.05 * noise);
            let volts = [0, 1].map(|j| {
                let a = &sensors.fusion.accelerometers()[j];
                a.offset
                    + a.sensitivity.component_mul(&specific_force_tool)
                    + Vector3::repeat(0.002 * noise)
            });
            Row {
                pref: Vector3::new(0.8, 0.0, 0.6),
                pos: Vector3::new(0.8, 0.0, 0.6 + 1e-6 * noise),
                force,
                volts,
            }
        })
        .collect()
}

fn sensors() -> SensorModel {
    let acc = vec![
        Accelerometer::new(
            1,
            Vector3::new(0.051, 0.049, 0.05),
            Vector3::new(2.5, 2.47, 2.53),
        )
        .unwrap(),
        Accelerometer::new(
            2,
            Vector3::new(0.102, 0.097, 0.1),
            Vector3::new(2.52, 2.46, 2.49),
        )
        .unwrap(),
    ];
    SensorModel {
        mass: 13.0,
        force_bias: Vector3::new(5.0, -3.0, 8.0),
        fusion: AccelerometerFusion::new(acc, &[Vector3::repeat(0.0036), Vector3::repeat(0.0144)])
            .unwrap(),
    }
}

fn bench_estimator(
    c: &mut Criterion,
    name: &str,
    rows: &[Row],
    est: &mut dyn ContactForceEstimator,
) {
    let q = forcefuse::frames::pose_b();
    let mut k = 0usize;
    c.bench_function(name, |b| {
        b.iter(|| {
            let r = &rows[k & 4095];
            k = k.wrapping_add(1);
            let input = EstimatorInput {
                t: 0.0,
                position_ref: &r.pref,
                position: &r.pos,
                orientation: &q,
                force: &r.force,
                accelerometers: &r.volts,
            };
            black_box(est.estimate(black_box(&input)).unwrap())
        })
    });
}

fn observer_step(c: &mut Criterion) {
    let d = example_design();
    let mut observer = ForceObserver::new(sensors(), [d.clone(), d.clone(), d]);
    let moving = rows();
    let at_rest = rows_at_rest();
    bench_estimator(c, "observer step (3 axes)", &moving, &mut observer);
    let d = example_design();
    let mut observer = ForceObserver::new(sensors(), [d.clone(), d.clone(), d]);
    bench_estimator(c, "observer step at rest (3 axes)", &at_rest, &mut observer);
    for kind in [BaselineKind::NaiveFused, BaselineKind::LowPass] {
        let mut b = Baseline::new(kind, sensors(), 0.004).unwrap();
        bench_estimator(
            c,
            &format!("baseline {} step (3 axes)", kind.name()),
            &moving,
            &mut b,
        );
    }
}

/// The impedance controller's command for three axes (reference models, LQR, target
/// impedances), the step the closed loop adds to the observer's.
fn impedance_command(c: &mut Criterion) {
    use forcefuse::{ImpedanceController, ImpedanceSettings};
    let d = example_design();
    let mut controller =
        ImpedanceController::new([&d, &d, &d], &ImpedanceSettings::paper()).expect("controller");
    let rows = rows();
    let mut k = 0usize;
    c.bench_function("impedance command (3 axes)", |b| {
        b.iter(|| {
            let r = &rows[k & 4095];
            k = k.wrapping_add(1);
            black_box(controller.command(black_box(&r.pref), black_box(&r.force)))
        })
    });
}

criterion_group!(benches, observer_step, impedance_command);
criterion_main!(benches);
