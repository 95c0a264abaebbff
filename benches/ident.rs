//! Criterion benchmark of OE identification: N = 2500, orders (3,3,1), on a servo step record
//! with 1 µm output noise (tests/reference_vectors/oe_bench.json, made by
//! tools/reference/make_oe_vectors.py; the same data are timed with SciPy by
//! tools/reference/time_oe_scipy.py).

use criterion::{Criterion, criterion_group, criterion_main};
use forcefuse::ident::{OeOptions, OeOrders, oe};
use serde::Deserialize;
use std::hint::black_box;

#[derive(Deserialize)]
struct BenchRecord {
    u: Vec<f64>,
    y: Vec<f64>,
}

fn bench_oe(c: &mut Criterion) {
    let text = include_str!("../tests/reference_vectors/oe_bench.json");
    let record: BenchRecord = serde_json::from_str(text).expect("benchmark record parses");
    assert_eq!(record.u.len(), 2500);
    let orders = OeOrders::new(3, 3, 1);
    let options = OeOptions::default();
    let model = oe(&record.u, &record.y, orders, &options).expect("benchmark record fits");
    eprintln!(
        "oe(3,3,1) on N = 2500: fit {:.5} %, {} steps, {:?}",
        model.fit_percent, model.iterations, model.stop_reason
    );
    c.bench_function("oe_n2500_331_servo_step", |b| {
        b.iter(|| oe(black_box(&record.u), black_box(&record.y), orders, &options))
    });
    // One search only, from the start of lowest loss (the behaviour before the ARX-start search).
    let single = OeOptions {
        search_from_arx: false,
        ..OeOptions::default()
    };
    c.bench_function("oe_n2500_331_servo_step_single_start", |b| {
        b.iter(|| oe(black_box(&record.u), black_box(&record.y), orders, &single))
    });
}

criterion_group!(benches, bench_oe);
criterion_main!(benches);
