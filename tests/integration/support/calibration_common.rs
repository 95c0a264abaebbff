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

/// How many standard errors a property test over many random cases allows an estimate to be
/// off. A test compares a few hundred estimates per run (50 cases × up to 4 accelerometers × 3
/// axes); at 5 standard errors a correct estimator with an honest standard error fails a run with
/// probability ≈ 375 × 5.7e-7 ≈ 2e-4 (Bonferroni), so 200 fresh runs pass. At 3 standard errors
/// one run in two would fail by chance. The standard errors themselves are checked to be honest
/// (RMS of the normalised errors near 1) by `standard_errors_are_honest`.
pub const FAMILY_Z: f64 = 5.0;

/// Errors of a calibration against the scenario it was run on (only tests compare with truth).
#[derive(Debug)]
pub struct Errors {
    pub mass_rel: f64,
    /// The mass's relative standard error as the calibration reports it.
    pub mass_rel_se: f64,
    pub sensitivity_rel_worst: f64,
    /// Per accelerometer and axis: the offset's signed error and the calibration's standard
    /// error for it, both in m/s² (volts over the true sensitivity).
    pub offset: Vec<[(f64, f64); 3]>,
    pub bias_worst_n: f64,
    pub oe_fit_worst: f64,
    /// Per world axis: the servo stiffness's signed relative error and its relative standard
    /// error as the calibration reports it (`None`: no contact record on that axis).
    pub stiffness: [Option<(f64, f64)>; 3],
    pub stiffness_rel_worst: Option<f64>,
    /// Per accelerometer: the angle of the rotation between the calibrated and the true mounting,
    /// rad, and that angle's standard error, `√(Σ σ_i²)` over the standard errors the calibration
    /// reports for the small rotation about each tool axis (the RMS of the angle when they are
    /// honest).
    pub mounting: Vec<(f64, f64)>,
    /// Per accelerometer and tool axis: the mounting's small-rotation error in units of the
    /// standard error the calibration reports for it.
    pub mounting_z: Vec<[f64; 3]>,
}

pub fn errors(scenario: &Scenario, cal: &Calibration) -> Errors {
    let mass_rel = (cal.mass_kg / scenario.tool.mass_kg - 1.0).abs();
    let mut sensitivity_rel_worst: f64 = 0.0;
    let mut offset = Vec::new();
    for (a, t) in cal.accelerometer.iter().zip(&scenario.accelerometer) {
        let mut row = [(0.0, 0.0); 3];
        for i in 0..3 {
            let k = t.sensitivity_v_per_mps2[i];
            sensitivity_rel_worst =
                sensitivity_rel_worst.max((a.sensitivity_v_per_mps2[i] / k - 1.0).abs());
            let err = (a.offset_v[i] - t.offset_v[i]) / k;
            row[i] = (err, a.offset_std_v[i] / k);
        }
        offset.push(row);
    }
    let (mut mounting, mut mounting_z) = (Vec::new(), Vec::new());
    for (a, t) in cal.accelerometer.iter().zip(&scenario.accelerometer) {
        let (est, truth) = (a.mounting(), t.mounting());
        let se = a.mounting_std_rad.iter().map(|s| s * s).sum::<f64>().sqrt();
        mounting.push((est.angle_to(&truth), se));
        let d = (est * truth.inverse()).scaled_axis();
        mounting_z.push(std::array::from_fn(|i| d[i] / a.mounting_std_rad[i]));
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
    let axes = cal.axis.as_array();
    let stiffness: [Option<(f64, f64)>; 3] = std::array::from_fn(|i| {
        let r = &scenario.robot;
        let wn = 2.0 * std::f64::consts::PI * r.natural_freq_hz[i];
        let k_true = r.effective_mass_kg[i] * wn * wn;
        let a = &axes[i];
        match (a.servo_stiffness_n_per_m, a.servo_stiffness_std_n_per_m) {
            (Some(k), Some(se)) => Some((k / k_true - 1.0, se / k_true)),
            _ => None,
        }
    });
    let stiffness_rel_worst = stiffness
        .iter()
        .try_fold(0.0f64, |acc, e| e.map(|(e, _)| acc.max(e.abs())));
    Errors {
        mass_rel,
        mass_rel_se: cal.mass_std_kg / scenario.tool.mass_kg,
        sensitivity_rel_worst,
        offset,
        bias_worst_n,
        oe_fit_worst,
        stiffness,
        stiffness_rel_worst,
        mounting,
        mounting_z,
    }
}

/// Calibrate with default settings.
pub fn calibrate_default(log: &Log) -> (Calibration, Provenance) {
    calibrate(log, &CalibrationSettings::default()).expect("calibration succeeds")
}

/// The fusion against the best single accelerometer on one tool axis.
#[derive(Debug, Clone, Copy)]
pub struct FusionAxis {
    /// Error variance of the fused specific force against the truth over the step phases, (m/s²)².
    pub fused_var: f64,
    /// The same for the best single calibrated accelerometer.
    pub best_var: f64,
    /// Standard error of `fused_var − best_var` from the samples (means of 50-sample blocks, so
    /// that the errors' correlation in time is accounted for).
    pub diff_se: f64,
    /// Noise variance of the fused output the fusion weights give, from the scenario's noise:
    /// `Σ w_j² (σ_j / K_j)²`. Printed, not asserted: the weights minimise the whole error
    /// (calibration errors included), so the noise alone can be a few % above the best single
    /// accelerometer's (3 % seen in a fresh run) while the whole error is below.
    pub fused_noise_var: f64,
    /// The smallest single-accelerometer noise variance `min (σ_j / K_j)²`.
    pub best_noise_var: f64,
}

/// Block length (samples) of the standard error of a variance difference.
const BLOCK: usize = 50;

/// Per tool axis, the fused specific force against the best single accelerometer, over the rows
/// of the step phases.
pub fn fusion_vs_best_single(
    scenario: &Scenario,
    cal: &Calibration,
    log: &Log,
    truth: &Truth,
) -> [FusionAxis; 3] {
    let sensors = cal.sensor_model().expect("sensor model");
    let fusion = &sensors.fusion;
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
    let centred = |e: Vec<f64>| {
        let m = e.iter().sum::<f64>() / e.len() as f64;
        e.into_iter().map(|v| v - m).collect::<Vec<f64>>()
    };
    let var = |e: &[f64]| e.iter().map(|v| v * v).sum::<f64>() / (e.len() as f64 - 1.0);
    std::array::from_fn(|i| {
        let fused: Vec<f64> = centred(
            rows.iter()
                .map(|&k| {
                    let volts: Vec<Vector3<f64>> =
                        log.accelerometers.iter().map(|a| a[k]).collect();
                    fusion.fuse(&volts).expect("fuse")[i] - sf[i][k]
                })
                .collect(),
        );
        let singles: Vec<Vec<f64>> = fusion
            .accelerometers()
            .iter()
            .enumerate()
            .map(|(j, acc)| {
                centred(
                    rows.iter()
                        .map(|&k| acc.specific_force_tool(&log.accelerometers[j][k])[i] - sf[i][k])
                        .collect(),
                )
            })
            .collect();
        let best = singles
            .iter()
            .min_by(|a, b| var(a).total_cmp(&var(b)))
            .expect("one accelerometer");
        let blocks: Vec<f64> = fused
            .chunks_exact(BLOCK)
            .zip(best.chunks_exact(BLOCK))
            .map(|(f, b)| f.iter().zip(b).map(|(f, b)| f * f - b * b).sum::<f64>() / BLOCK as f64)
            .collect();
        let nb = blocks.len() as f64;
        let mean = blocks.iter().sum::<f64>() / nb;
        let block_var = blocks.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (nb - 1.0);
        let noise: Vec<f64> = fusion
            .accelerometers()
            .iter()
            .zip(&scenario.accelerometer)
            .map(|(acc, a)| {
                let k = acc.sensitivity[i];
                (a.noise_std_v / k).powi(2)
            })
            .collect();
        FusionAxis {
            fused_var: var(&fused),
            best_var: var(best),
            diff_se: (block_var / nb).sqrt(),
            fused_noise_var: fusion
                .weights()
                .iter()
                .zip(&noise)
                .map(|(w, n)| w[i] * w[i] * n)
                .sum(),
            best_noise_var: noise.iter().copied().fold(f64::INFINITY, f64::min),
        }
    })
}
