//! The demo's calibration step: the calibration procedure on the simulated calibration log, and
//! its errors against the scenario's truth (read only after calibrating).

use serde::{Deserialize, Serialize};

use super::DemoError;
use crate::calibration::Calibration;
use crate::log::Log;
use crate::scenario::Scenario;

/// What the calibration step hands back: the calibration and its Markdown report.
#[derive(Clone, Debug)]
pub struct CalibrationOutcome {
    /// The calibration file's content.
    pub calibration: Calibration,
    /// The human-readable calibration report (Markdown).
    pub report_markdown: String,
}

/// The calibration procedure (SPEC §5) on a calibration log, never its truth: the calibration and
/// its report.
pub fn calibrate_log(log: &Log) -> Result<CalibrationOutcome, DemoError> {
    let (calibration, provenance) =
        crate::calibration::calibrate(log, &crate::calibration::CalibrationSettings::default())?;
    let report_markdown = crate::calibration::render_report(&calibration, &provenance);
    Ok(CalibrationOutcome {
        calibration,
        report_markdown,
    })
}

/// Errors of the calibration against the scenario's truth (the demo owns the simulator).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationErrors {
    /// `(m̂ − m)/m`.
    pub mass_relative: f64,
    /// Worst `|K̂ − K|/K` over accelerometers and axes.
    pub sensitivity_relative_worst: f64,
    /// Worst `|V̂₀ − V₀|/K` over accelerometers and axes, m/s².
    pub offset_worst_mps2: f64,
    /// Worst `|b̂ − b|` over the tool axes, N.
    pub force_bias_worst_n: f64,
    /// Worst angle between a calibrated and the true accelerometer mounting, rad.
    #[serde(default)]
    pub mounting_worst_rad: f64,
    /// OE validation fit per world axis (calibration's own figure, on the step back), %.
    pub oe_validation_fit_percent: [f64; 3],
    /// Worst of the three, %.
    pub oe_validation_fit_worst_percent: f64,
    /// `(K̂ − M ωn²)/(M ωn²)` per world axis; `None` without a contact phase.
    pub stiffness_relative: Option<[f64; 3]>,
    /// Worst `|·|` of `stiffness_relative`.
    pub stiffness_relative_worst: Option<f64>,
}

impl CalibrationErrors {
    /// Compares `calibration` with the truth of `scenario`.
    pub fn of(calibration: &Calibration, scenario: &Scenario) -> Self {
        let mass_relative = (calibration.mass_kg - scenario.tool.mass_kg) / scenario.tool.mass_kg;
        let mut sensitivity_relative_worst: f64 = 0.0;
        let mut offset_worst_mps2: f64 = 0.0;
        for (est, truth) in calibration
            .accelerometer
            .iter()
            .zip(&scenario.accelerometer)
        {
            for i in 0..3 {
                let k = truth.sensitivity_v_per_mps2[i];
                sensitivity_relative_worst =
                    sensitivity_relative_worst.max(((est.sensitivity_v_per_mps2[i] - k) / k).abs());
                offset_worst_mps2 =
                    offset_worst_mps2.max(((est.offset_v[i] - truth.offset_v[i]) / k).abs());
            }
        }
        let mounting_worst_rad = calibration
            .accelerometer
            .iter()
            .zip(&scenario.accelerometer)
            .map(|(est, truth)| est.mounting().angle_to(&truth.mounting()))
            .fold(0.0, f64::max);
        let force_bias_worst_n = (0..3)
            .map(|i| (calibration.force_bias_n[i] - scenario.force_sensor.bias_n[i]).abs())
            .fold(0.0, f64::max);
        let axes = calibration.axis.as_array();
        let oe_validation_fit_percent = axes.map(|a| a.oe_fit_percent);
        let stiffness_relative = axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let wn = std::f64::consts::TAU * scenario.robot.natural_freq_hz[i];
                let k = scenario.robot.effective_mass_kg[i] * wn * wn;
                a.servo_stiffness_n_per_m.map(|est| (est - k) / k)
            })
            .collect::<Option<Vec<f64>>>()
            .map(|v| [v[0], v[1], v[2]]);
        Self {
            mass_relative,
            sensitivity_relative_worst,
            offset_worst_mps2,
            force_bias_worst_n,
            mounting_worst_rad,
            oe_validation_fit_percent,
            oe_validation_fit_worst_percent: oe_validation_fit_percent
                .into_iter()
                .fold(f64::INFINITY, f64::min),
            stiffness_relative_worst: stiffness_relative
                .map(|v| v.into_iter().map(f64::abs).fold(0.0, f64::max)),
            stiffness_relative,
        }
    }
}
