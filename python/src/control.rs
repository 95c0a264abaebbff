//! `forcefuse.ImpedanceController`: the paper's impedance control (31) with the observer in the
//! loop, one sample at a time.

use forcefuse::calibration::Calibration;
use forcefuse::control::{ImpedanceController, ImpedanceSettings};
use forcefuse::observer::AxisObserver;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{array, vec3};
use crate::errors::{bad_input, to_py};

/// Impedance control on the three world axes (paper (31)): per axis `r = −L x̂ + l_r (p_d + x_c)`
/// with the compliant displacement `x_c` of the target impedance `M ẍ_c + D ẋ_c + K x_c = −F̂`
/// and `x̂` the state of the identified model driven by `r` and `F̂` (a reference model).
///
/// Per sample: `out = obs.update(...)`, `r = ctl.command(desired, out.force_world)`,
/// `obs.propagate(r)`, and send `r` to the robot.
#[pyclass(name = "ImpedanceController", module = "forcefuse")]
pub struct PyImpedanceController {
    inner: ImpedanceController,
    settings: ImpedanceSettings,
}

impl PyImpedanceController {
    /// The controller designed on the robot models of `calibration`'s observer designs.
    pub fn new(calibration: &Calibration, settings: &ImpedanceSettings) -> PyResult<Self> {
        let observer = calibration.observer().map_err(to_py)?;
        let designs = observer.axes().each_ref().map(AxisObserver::design);
        Ok(Self {
            inner: ImpedanceController::new(designs, settings).map_err(to_py)?,
            settings: *settings,
        })
    }
}

#[pymethods]
impl PyImpedanceController {
    /// The position reference to send (world, m) at this sample, from the desired position
    /// `desired` (world, m) and the contact-force estimate `force_world` (world, N); then
    /// advances the reference models and the target impedance by one sample. The first command
    /// starts the reference models at rest on `desired`; the LQR acts on those models, never
    /// on the measured motion.
    fn command<'py>(
        &mut self,
        py: Python<'py>,
        desired: &Bound<'_, PyAny>,
        force_world: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let desired = vec3(desired, "desired")?;
        let force = vec3(force_world, "force_world")?;
        if !desired.iter().chain(force.iter()).all(|x| x.is_finite()) {
            return Err(bad_input("command: non-finite desired position or force"));
        }
        let r = self.inner.command(&desired, &force);
        Ok(array(py, r.as_slice()))
    }

    /// The compliant displacements `x_c` now, world, m.
    #[getter]
    fn compliant_displacement<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let axes = self.inner.axes();
        array(py, &[0, 1, 2].map(|i| axes[i].compliant_displacement()))
    }

    /// The LQR state-feedback gains `L`, one row per world axis (3×3).
    #[getter]
    fn lqr_gain<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .axes()
            .iter()
            .map(|a| a.lqr_gain().iter().copied().collect())
            .collect();
        PyArray2::from_vec2(py, &rows).expect("three rows of three")
    }

    /// The position gains `l_r` of the three world axes.
    #[getter]
    fn position_gain<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let axes = self.inner.axes();
        array(py, &[0, 1, 2].map(|i| axes[i].position_gain()))
    }

    /// The target damping each world axis runs, N·s/m: the requested one, or more where the
    /// contact loop needed it to stay damped up to `max_environment_stiffness_n_per_m`.
    #[getter]
    fn damping_ns_per_m<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let axes = self.inner.axes();
        array(py, &[0, 1, 2].map(|i| axes[i].damping_ns_per_m()))
    }

    /// The settings as requested: target stiffness (N/m), damping (N·s/m), inertia (kg), LQR
    /// weights, the stiffest environment (N/m) and the contact loop's smallest damping ratio.
    fn settings(&self) -> std::collections::BTreeMap<&'static str, f64> {
        let s = &self.settings;
        [
            ("stiffness_n_per_m", s.stiffness_n_per_m),
            ("damping_ns_per_m", s.damping_ns_per_m),
            ("mass_kg", s.mass_kg),
            ("output_weight", s.output_weight),
            ("command_weight", s.command_weight),
            (
                "max_environment_stiffness_n_per_m",
                s.max_environment_stiffness_n_per_m,
            ),
            ("min_contact_damping_ratio", s.min_contact_damping_ratio),
        ]
        .into_iter()
        .collect()
    }
}
