//! Helpers shared by the simulator tests.

use forcefuse::cell::{Command, RobotCell, Sample};
use forcefuse::scenario::{Fault, FaultKind, Scenario};
use forcefuse::sim::Simulator;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The paper's cell with every noise, quantisation and encoder noise turned off.
pub fn noise_free() -> Scenario {
    let mut s = Scenario::paper_default();
    s.force_sensor.noise_std_n = 0.0;
    s.force_sensor.quantum_n = 0.0;
    s.force_sensor.torque_noise_std_nm = 0.0;
    s.force_sensor.torque_quantum_nm = 0.0;
    for a in &mut s.accelerometer {
        a.noise_std_v = 0.0;
        a.adc_bits = 0;
    }
    s.robot.position_noise_std_m = 0.0;
    s
}

/// The one-key world `scenarios/keys/<key>.toml` (`docs/worlds.md`).
pub fn key_world(key: &str) -> Scenario {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/keys/{key}.toml"));
    Scenario::load(&path).expect("key world")
}

/// Hold `command` for `steps` samples, collecting each reading and the ground truth.
pub fn hold(
    sim: &mut Simulator,
    command: &Command,
    steps: usize,
) -> (Vec<Sample>, Vec<forcefuse::sim::GroundTruth>) {
    let mut out = Sample::zeros(sim.accelerometer_count());
    let mut samples = Vec::with_capacity(steps);
    let mut truth = Vec::with_capacity(steps);
    for _ in 0..steps {
        sim.step(command, &mut out).expect("step");
        samples.push(out.clone());
        truth.push(sim.truth());
    }
    (samples, truth)
}

/// Sample mean and standard error of the mean of each component.
pub fn mean_and_se(values: &[Vector3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<Vector3<f64>>() / n;
    let var = values
        .iter()
        .map(|v| (v - mean).component_mul(&(v - mean)))
        .sum::<Vector3<f64>>()
        / (n - 1.0);
    (mean, var.map(|v| (v / n).sqrt()))
}

/// `Rz(yaw)·Ry(pitch)·Rx(roll)` as a matrix.
pub fn rpy(r: [f64; 3]) -> Matrix3<f64> {
    (UnitQuaternion::from_axis_angle(&Vector3::z_axis(), r[2])
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), r[1])
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r[0]))
    .to_rotation_matrix()
    .into_inner()
}

/// A `[[fault]]` entry on `channel` over `[start_s, start_s + duration_s)`, without parameters.
pub fn fault(channel: &str, kind: FaultKind, start_s: f64, duration_s: f64) -> Fault {
    Fault {
        channel: channel.to_string(),
        kind,
        start_s,
        duration_s,
        value_n: None,
        value_v: None,
        level_n: None,
        level_v: None,
        rate_v_per_s: None,
    }
}
