//! Criterion benchmarks of the numerics (see BENCHMARKS.md): DARE and CARE on the 4-state
//! observer-sized system of `tests/reference_vectors/bench_system.json` (Kalman dual
//! `(Aᵀ, Cᵀ, Q, R)`, 2 measurements), ZOH c2d of the 3-state robot axis (+1 input) and d2c back.

use criterion::{Criterion, criterion_group, criterion_main};
use forcefuse::lti::StateSpace;
use forcefuse::riccati::{solve_care, solve_dare};
use std::hint::black_box;

#[path = "../tests/integration/support/reference_vectors.rs"]
mod reference_vectors;
use reference_vectors::{load, mat};

fn numerics(c: &mut Criterion) {
    let v = load("bench_system.json");
    let (a, ad, cm, q, r) = (
        mat(&v["a"]),
        mat(&v["ad"]),
        mat(&v["c"]),
        mat(&v["q"]),
        mat(&v["r"]),
    );
    let (at, adt, ct) = (a.transpose(), ad.transpose(), cm.transpose());

    c.bench_function("dare_4x4", |bch| {
        bch.iter(|| {
            solve_dare(
                black_box(&adt),
                black_box(&ct),
                black_box(&q),
                black_box(&r),
            )
            .expect("DARE")
        })
    });
    c.bench_function("care_4x4", |bch| {
        bch.iter(|| {
            solve_care(black_box(&at), black_box(&ct), black_box(&q), black_box(&r)).expect("CARE")
        })
    });
    let robot = StateSpace::continuous(
        mat(&v["robot_a"]),
        mat(&v["robot_b"]),
        mat(&v["robot_c"]),
        mat(&v["robot_d"]),
    )
    .expect("robot model");
    let h = v["h"].as_f64().expect("h");
    c.bench_function("c2d_zoh_3state", |bch| {
        bch.iter(|| black_box(&robot).c2d_zoh(black_box(h)).expect("c2d"))
    });
    let disc = robot.c2d_zoh(h).expect("c2d");
    c.bench_function("d2c_zoh_3state", |bch| {
        bch.iter(|| black_box(&disc).d2c_zoh().expect("d2c"))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = numerics
}
criterion_main!(benches);
