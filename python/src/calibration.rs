//! `forcefuse.calibrate` and `forcefuse.Calibration`: the self-calibration on a recorded log and
//! the calibration file.

use std::path::PathBuf;

use forcefuse::calibration::{
    Calibration, CalibrationSettings, Provenance, calibrate as run_calibration, render_report,
};
use forcefuse::control::ImpedanceSettings;
use forcefuse::log::read_log;
use forcefuse::observer::ObserverTuning;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyType};

use crate::control::PyImpedanceController;
use crate::convert::{array, table_to_py};
use crate::errors::{bad_input, to_py, with_context};
use crate::observer::PyObserver;

/// A calibration (SPEC §8): tool mass, force-sensor bias, accelerometers, per-axis robot models
/// and observer designs.
#[pyclass(name = "Calibration", module = "forcefuse", frozen)]
pub struct PyCalibration {
    pub(crate) inner: Calibration,
    /// How it was obtained, when it was calibrated in this process (for the report).
    provenance: Option<Provenance>,
}

/// Observer tuning from a dict of its keys (those of the calibration file's `[tuning]` table).
fn tuning(dict: Option<&Bound<'_, PyDict>>) -> PyResult<ObserverTuning> {
    let Some(dict) = dict else {
        return Ok(ObserverTuning::default());
    };
    let mut table = toml::Table::new();
    for (key, value) in dict.iter() {
        let key: String = key
            .extract()
            .map_err(|_| bad_input("tuning: keys must be strings"))?;
        let value: f64 = value
            .extract()
            .map_err(|_| bad_input(format!("tuning: {key} must be a number")))?;
        table.insert(key, toml::Value::Float(value));
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| bad_input(format!("tuning: {}", e.message())))
}

/// Runs the self-calibration on the calibration log at `log` (CSV, SPEC §8; `true_` columns are
/// never read).
#[pyfunction]
#[pyo3(signature = (log, *, servo_stiffness_n_per_m=None, accelerometers=None, tuning=None))]
pub fn calibrate(
    py: Python<'_>,
    log: PathBuf,
    servo_stiffness_n_per_m: Option<f64>,
    accelerometers: Option<usize>,
    tuning: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyCalibration> {
    let settings = CalibrationSettings {
        servo_stiffness_n_per_m,
        expected_accelerometers: accelerometers,
        tuning: self::tuning(tuning)?,
    };
    let shown = log.display().to_string();
    py.detach(|| {
        let (data, _truth) =
            read_log(&log).map_err(|e| with_context(format!("reading {shown}"))(&e))?;
        let (inner, provenance) = run_calibration(&data, &settings)
            .map_err(|e| with_context(format!("calibrating from {shown}"))(&e))?;
        Ok(PyCalibration {
            inner,
            provenance: Some(provenance),
        })
    })
}

#[pymethods]
impl PyCalibration {
    /// Reads a calibration file (TOML).
    #[classmethod]
    fn load(_cls: &Bound<'_, PyType>, path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: Calibration::load(&path).map_err(to_py)?,
            provenance: None,
        })
    }

    /// Writes the calibration file; refuses to overwrite an existing file unless `force`.
    #[pyo3(signature = (path, *, force=false))]
    fn save(&self, path: PathBuf, force: bool) -> PyResult<()> {
        self.inner.save(&path, force).map_err(to_py)
    }

    /// The calibration file's TOML text.
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// Every number of the calibration, as in the file (nested dicts and lists).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let table: toml::Table = toml::from_str(&self.inner.to_toml())
            .map_err(|e| bad_input(format!("calibration as TOML: {e}")))?;
        table_to_py(py, &table)
    }

    /// The Markdown calibration report (what `forcefuse calibrate --report` writes). Only for a
    /// calibration made by `forcefuse.calibrate` in this process: a file does not keep the
    /// windows the report describes.
    fn report(&self) -> PyResult<String> {
        match &self.provenance {
            Some(p) => Ok(render_report(&self.inner, p)),
            None => Err(bad_input(
                "report: this calibration was loaded from a file, which does not keep the \
                 calibration run's windows; calibrate the log again to get its report",
            )),
        }
    }

    /// Sample period `h`, s.
    #[getter]
    fn sample_period_s(&self) -> f64 {
        self.inner.sample_period_s
    }

    /// Tool mass `m`, kg.
    #[getter]
    fn mass_kg(&self) -> f64 {
        self.inner.mass_kg
    }

    /// Standard uncertainty of the mass, kg.
    #[getter]
    fn mass_std_kg(&self) -> f64 {
        self.inner.mass_std_kg
    }

    /// Force-sensor bias `b`, tool frame, N.
    #[getter]
    fn force_bias_n<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, &self.inner.force_bias_n)
    }

    /// Number of accelerometers.
    #[getter]
    fn accelerometers(&self) -> usize {
        self.inner.accelerometer.len()
    }

    /// Robot time of the calibration motion program, s.
    #[getter]
    fn robot_time_s(&self) -> f64 {
        self.inner.robot_time_s
    }

    /// Things a person should know about this calibration.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings.clone()
    }

    /// A new observer at rest, as designed in the calibration.
    fn observer(&self) -> PyResult<PyObserver> {
        let observer = self.inner.observer().map_err(to_py)?;
        Ok(PyObserver::new(observer))
    }

    /// The paper's impedance controller (31) on the three world axes, designed on this
    /// calibration's robot models: target stiffness (N/m), damping (N·s/m) and inertia (kg),
    /// the LQR weights on the model output and on the command (1/m²), and the stiffest
    /// environment (N/m, 0: no check) on which the contact loop must keep every pole's damping
    /// ratio ≥ `min_contact_damping_ratio` (the damping is raised where it must be; default 0: the
    /// paper's controller, no check).
    #[pyo3(signature = (*, stiffness_n_per_m=None, damping_ns_per_m=None, mass_kg=None,
                        output_weight=None, command_weight=None,
                        max_environment_stiffness_n_per_m=None, min_contact_damping_ratio=None))]
    #[allow(clippy::too_many_arguments)]
    fn impedance_controller(
        &self,
        stiffness_n_per_m: Option<f64>,
        damping_ns_per_m: Option<f64>,
        mass_kg: Option<f64>,
        output_weight: Option<f64>,
        command_weight: Option<f64>,
        max_environment_stiffness_n_per_m: Option<f64>,
        min_contact_damping_ratio: Option<f64>,
    ) -> PyResult<PyImpedanceController> {
        let d = ImpedanceSettings::default();
        let settings = ImpedanceSettings {
            stiffness_n_per_m: stiffness_n_per_m.unwrap_or(d.stiffness_n_per_m),
            damping_ns_per_m: damping_ns_per_m.unwrap_or(d.damping_ns_per_m),
            mass_kg: mass_kg.unwrap_or(d.mass_kg),
            output_weight: output_weight.unwrap_or(d.output_weight),
            command_weight: command_weight.unwrap_or(d.command_weight),
            max_environment_stiffness_n_per_m: max_environment_stiffness_n_per_m
                .unwrap_or(d.max_environment_stiffness_n_per_m),
            min_contact_damping_ratio: min_contact_damping_ratio
                .unwrap_or(d.min_contact_damping_ratio),
        };
        PyImpedanceController::new(&self.inner, &settings)
    }

    fn __repr__(&self) -> String {
        format!(
            "Calibration(mass_kg={}, force_bias_n={:?}, accelerometers={}, sample_period_s={})",
            self.inner.mass_kg,
            self.inner.force_bias_n,
            self.inner.accelerometer.len(),
            self.inner.sample_period_s
        )
    }
}
