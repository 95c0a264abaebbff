//! `Simulator::step` does not allocate once the sample is sized.

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use forcefuse::cell::Plane;
use forcefuse::cell::{Command, RobotCell, Sample};
use forcefuse::scenario::Scenario;
use forcefuse::sim::Simulator;
use nalgebra::Vector3;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn step_does_not_allocate() {
    let mut s = Scenario::paper_default();
    s.tool.com_offset_m = Some([0.0, 0.0, 0.1]);
    let p0 = s.initial_position();
    let wall = Plane {
        point: p0 + Vector3::new(0.003, 0.0, 0.0),
        normal: -Vector3::x(),
    };
    let mut sim = Simulator::new(&s, &[wall]).unwrap();
    let mut out = Sample::zeros(sim.accelerometer_count());
    let mut command = Command {
        position_ref: p0,
        orientation_ref: forcefuse::frames::pose_a(),
    };
    sim.step(&command, &mut out).unwrap();
    let ((), allocations) = counting_alloc::count_allocations(|| {
        for k in 0..2000 {
            command.position_ref.x = p0.x + 0.01 * (k as f64 * 0.01).sin();
            // Reorient too, so the orientation servo runs.
            command.orientation_ref = if k < 1000 {
                forcefuse::frames::pose_a()
            } else {
                forcefuse::frames::pose_b()
            };
            sim.step(&command, &mut out).unwrap();
        }
    });
    assert_eq!(allocations, 0, "allocations during 2000 steps");
    // The loop did real work: contact happened, torques were read.
    assert!(out.torque.is_some());
    assert!(out.t > 7.9);
}

#[test]
fn step_with_every_optional_key_does_not_allocate() {
    let mut s = Scenario::paper_default();
    s.tool.com_offset_m = Some([0.0, 0.0, 0.1]);
    s.tool.x_compliance = Some(forcefuse::scenario::Compliance {
        stiffness_n_per_m: 20000.0,
        damping_ns_per_m: 300.0,
    });
    s.robot.integral_gain_per_s = 5.0;
    s.robot.cross_coupling = [[1.0, 0.03, 0.0], [0.05, 1.0, 0.0], [0.0, -0.02, 1.0]];
    s.robot.payload_compensated = false;
    s.robot.flex_freq_hz = 25.0;
    s.robot.orientation_noise_std_rad = 5e-6;
    s.force_sensor.latency_s = 0.004;
    for a in &mut s.accelerometer {
        a.latency_s = 0.002;
        a.position_m = [0.05, 0.0, 0.15];
    }
    s.timing.jitter_std_s = 2e-4;
    s.timing.drop_probability = 0.01;
    let p0 = s.initial_position();
    let mut sim = Simulator::new(&s, &[]).unwrap();
    let mut out = Sample::zeros(sim.accelerometer_count());
    let mut command = Command {
        position_ref: p0,
        orientation_ref: forcefuse::frames::pose_b(),
    };
    sim.step(&command, &mut out).unwrap();
    let ((), allocations) = counting_alloc::count_allocations(|| {
        for k in 0..2000 {
            command.position_ref.x = p0.x + 0.01 * (k as f64 * 0.01).sin();
            command.orientation_ref = if k < 1000 {
                forcefuse::frames::pose_b()
            } else {
                forcefuse::frames::pose_a()
            };
            sim.step(&command, &mut out).unwrap();
        }
    });
    assert_eq!(allocations, 0, "allocations during 2000 steps");
    assert!(out.torque.is_some());
}
