//! Simulator throughput: 60 s of simulated time at h = 4 ms, 16 substeps, two accelerometers
//! (the default scenario), free motion with a moving reference and a screen contact.
use criterion::{Criterion, criterion_group, criterion_main};
use forcefuse::cell::Plane;
use forcefuse::cell::{Command, RobotCell, Sample};
use forcefuse::scenario::Scenario;
use forcefuse::sim::Simulator;
use nalgebra::Vector3;

fn sixty_seconds(c: &mut Criterion) {
    let scenario = Scenario::paper_default();
    let p0 = scenario.initial_position();
    let wall = Plane {
        point: p0 + Vector3::new(0.02, 0.0, 0.0),
        normal: -Vector3::x(),
    };
    let steps = (60.0 / scenario.sample_period_s).round() as usize;
    c.bench_function("simulate_60s_h4ms_16sub_2acc", |b| {
        b.iter(|| {
            let mut sim = Simulator::new(&scenario, &[wall]).expect("valid scenario");
            let mut out = Sample::zeros(sim.accelerometer_count());
            let mut command = Command {
                position_ref: p0,
                orientation_ref: scenario.initial_orientation(),
            };
            for k in 0..steps {
                // 0.5 Hz, 30 mm sine along x: in and out of contact every period.
                let t = k as f64 * scenario.sample_period_s;
                command.position_ref.x = p0.x + 0.03 * (std::f64::consts::PI * t).sin();
                sim.step(&command, &mut out).expect("step");
            }
            std::hint::black_box(out.force)
        })
    });
}

criterion_group!(benches, sixty_seconds);
criterion_main!(benches);
