//! Helpers shared by the calibration and observer tests.
#![allow(clippy::needless_range_loop)]

use forcefuse::calibration::{Calibration, CalibrationSettings, Provenance, calibrate};
use forcefuse::log::{Log, Truth};
use forcefuse::program::{CalibrationOptions, CalibrationProgram};
use forcefuse::scenario::Scenario;
use forcefuse::sim::simulate;
use nalgebra::Vector3;

/// The calibration program on `scenario`: the log and its ground truth.
pub fn calibration_log(scenario: &Scenario, contact: bool) -> (Log, Truth) {
    let options = CalibrationOptions {
        contact,
        tool_tip: Vector3::from(scenario.tool.tip_offset_m),
        ..CalibrationOptions::default()
    };
    let run = simulate(scenario, |start, h| {
        CalibrationProgram::new(start, h, &options)
    })
    .expect("the calibration program runs");
    (run.log, run.truth)
}

/// Errors of a calibration against the scenario it was run on (only tests compare with truth).
#[derive(Debug)]
pub struct Errors {
    pub mass_rel: f64,
    pub sensitivity_rel_worst: f64,
    /// Per accelerometer and axis: offset error in m/s² and the 3-standard-error bound of the
    /// hold mean in m/s² (noise σ/K over the shortest pure hold).
    pub offset: Vec<[(f64, f64); 3]>,
    pub bias_worst_n: f64,
    pub oe_fit_worst: f64,
    pub stiffness_rel_worst: Option<f64>,
}

pub fn errors(scenario: &Scenario, cal: &Calibration, pose_hold_samples: usize) -> Errors {
    let mass_rel = (cal.mass_kg / scenario.tool.mass_kg - 1.0).abs();
    let mut sensitivity_rel_worst: f64 = 0.0;
    let mut offset = Vec::new();
    for (a, t) in cal.accelerometer.iter().zip(&scenario.accelerometer) {
        let mut row = [(0.0, 0.0); 3];
        for i in 0..3 {
            let k = t.sensitivity_v_per_mps2[i];
            sensitivity_rel_worst =
                sensitivity_rel_worst.max((a.sensitivity_v_per_mps2[i] / k - 1.0).abs());
            let err = (a.offset_v[i] - t.offset_v[i]).abs() / k;
            let se3 = 3.0 * t.noise_std_v / k / (pose_hold_samples as f64).sqrt();
            row[i] = (err, se3);
        }
        offset.push(row);
    }
    let bias_worst_n = (0..3)
        .map(|i| (cal.force_bias_n[i] - scenario.force_sensor.bias_n[i]).abs())
        .fold(0.0, f64::max);
    let oe_fit_worst = cal
        .axis
        .as_array()
        .iter()
        .map(|a| a.oe_fit_percent)
        .fold(f64::INFINITY, f64::min);
    let stiffness_rel_worst = cal
        .axis
        .as_array()
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let r = &scenario.robot;
            let wn = 2.0 * std::f64::consts::PI * r.natural_freq_hz[i];
            let k_true = r.effective_mass_kg[i] * wn * wn;
            a.servo_stiffness_n_per_m.map(|k| (k / k_true - 1.0).abs())
        })
        .try_fold(0.0f64, |acc, e| e.map(|e| acc.max(e)));
    Errors {
        mass_rel,
        sensitivity_rel_worst,
        offset,
        bias_worst_n,
        oe_fit_worst,
        stiffness_rel_worst,
    }
}

/// Calibrate with default settings.
pub fn calibrate_default(log: &Log) -> (Calibration, Provenance) {
    calibrate(log, &CalibrationSettings::default()).expect("calibration succeeds")
}

/// Error variance per tool axis of the fused and of each single calibrated accelerometer
/// against the true specific force, over the rows of the step phases.
pub fn fused_vs_single(cal: &Calibration, log: &Log, truth: &Truth) -> ([f64; 3], Vec<[f64; 3]>) {
    let sensors = cal.sensor_model().expect("sensor model");
    let sf = [
        truth.column("true_sfx").expect("true_sfx"),
        truth.column("true_sfy").expect("true_sfy"),
        truth.column("true_sfz").expect("true_sfz"),
    ];
    let rows: Vec<usize> = log
        .segments()
        .into_iter()
        .filter(|s| s.name.starts_with("step_"))
        .flat_map(|s| s.start..s.end)
        .collect();
    let var = |e: &[f64]| {
        let m = e.iter().sum::<f64>() / e.len() as f64;
        e.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (e.len() as f64 - 1.0)
    };
    let n_acc = log.accelerometer_count();
    let mut fused = [0.0; 3];
    let mut single = vec![[0.0; 3]; n_acc];
    for i in 0..3 {
        let e: Vec<f64> = rows
            .iter()
            .map(|&k| {
                let volts: Vec<Vector3<f64>> = log.accelerometers.iter().map(|a| a[k]).collect();
                sensors.fusion.fuse(&volts).expect("fuse")[i] - sf[i][k]
            })
            .collect();
        fused[i] = var(&e);
        for j in 0..n_acc {
            let acc = &sensors.fusion.accelerometers()[j];
            let e: Vec<f64> = rows
                .iter()
                .map(|&k| acc.specific_force_tool(&log.accelerometers[j][k])[i] - sf[i][k])
                .collect();
            single[j][i] = var(&e);
        }
    }
    (fused, single)
}
