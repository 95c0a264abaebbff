//! Criterion benchmark of the whole calibration computation on the default calibration log
//! (see BENCHMARKS.md).
use criterion::{Criterion, criterion_group, criterion_main};
use forcefuse::calibration::{CalibrationSettings, calibrate};
use forcefuse::program::{CalibrationOptions, CalibrationProgram};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use std::hint::black_box;

fn bench_calibrate(c: &mut Criterion) {
    let scenario = Scenario::paper_default();
    let options = CalibrationOptions::default();
    let run = simulate(&scenario, |start, h| {
        CalibrationProgram::new(start, h, &options)
    })
    .expect("the calibration program runs");
    eprintln!(
        "default calibration log: {} rows, robot time {:.3} s (paper: ~40 s)",
        run.summary.rows, run.summary.duration_s
    );
    let settings = CalibrationSettings::default();
    c.bench_function("calibrate_default_log", |b| {
        b.iter(|| calibrate(black_box(&run.log), &settings).expect("calibrates"))
    });
}

criterion_group!(benches, bench_calibrate);
criterion_main!(benches);
