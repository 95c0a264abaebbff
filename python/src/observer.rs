//! `forcefuse.Observer`: the real-time 3D contact-force observer, one sample at a time.

use forcefuse::observer::{AxisObserver, EstimatorInput, ForceObserver};
use nalgebra::Vector3;
use numpy::PyArray1;
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyString;

use crate::convert::{array, orientation, vec3};
use crate::errors::to_py;

/// The observer of a calibration. Per sample: `update` with the readings, then `propagate` with
/// the position reference sent for the coming period.
#[pyclass(name = "Observer", module = "forcefuse")]
pub struct PyObserver {
    pub(crate) inner: ForceObserver,
    /// This sample's accelerometer outputs, V (filled in place by `update`).
    volts: Vec<Vector3<f64>>,
}

impl PyObserver {
    /// A wrapper around an observer at rest.
    pub fn new(inner: ForceObserver) -> Self {
        let n = inner.sensors().fusion.accelerometers().len();
        Self {
            inner,
            volts: vec![Vector3::zeros(); n],
        }
    }

    /// The identified robot models' states `x̂` of the three world axes (the state the impedance
    /// controller feeds back).
    pub fn axis_states(&self) -> [Vector3<f64>; 3] {
        self.inner.axes().each_ref().map(AxisObserver::robot_state)
    }
}

/// The observer's estimate at one sample.
#[pyclass(name = "Output", module = "forcefuse", frozen)]
pub struct PyOutput {
    force_tool: Vector3<f64>,
    force_world: Vector3<f64>,
    transient: [bool; 3],
}

#[pymethods]
impl PyOutput {
    /// Contact force `F̂`, tool frame, N (a new NumPy array at each access).
    #[getter]
    fn force_tool<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, self.force_tool.as_slice())
    }

    /// Contact force `F̂`, world frame, N (a new NumPy array at each access).
    #[getter]
    fn force_world<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, self.force_world.as_slice())
    }

    /// `"transient"` when any world axis ran its contact-transient gains at this sample (a force
    /// innovation above threshold, an impact), else `"steady"`.
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> Bound<'py, PyString> {
        if self.transient.iter().any(|&t| t) {
            pyo3::intern!(py, "transient").clone()
        } else {
            pyo3::intern!(py, "steady").clone()
        }
    }

    /// Per world axis (x, y, z), whether it ran its transient gains at this sample.
    #[getter]
    fn transient(&self) -> (bool, bool, bool) {
        let [x, y, z] = self.transient;
        (x, y, z)
    }

    fn __repr__(&self) -> String {
        let f = self.force_tool;
        format!(
            "Output(force_tool=[{}, {}, {}], status={})",
            f.x,
            f.y,
            f.z,
            if self.transient.iter().any(|&t| t) {
                "transient"
            } else {
                "steady"
            }
        )
    }
}

#[pymethods]
impl PyObserver {
    /// Measurement update with this sample's readings: time `t` (s), measured `position` (world,
    /// m), `orientation_wxyz` (`R_WT`), the raw force-sensor reading `force` (tool frame, N) and
    /// the accelerometer outputs (V; a list of 3-vectors or an `(n, 3)` array, in calibration
    /// order). Must be followed by `propagate`.
    fn update(
        &mut self,
        t: f64,
        position: &Bound<'_, PyAny>,
        orientation_wxyz: &Bound<'_, PyAny>,
        force: &Bound<'_, PyAny>,
        accelerometers: &Bound<'_, PyAny>,
    ) -> PyResult<PyOutput> {
        let position = vec3(position, "position")?;
        let orientation = orientation(orientation_wxyz)?;
        let force = vec3(force, "force")?;
        crate::convert::accelerometers(accelerometers, &mut self.volts)?;
        let input = EstimatorInput {
            t,
            // `update` does not use the reference (it only checks it is finite).
            position_ref: &position,
            position: &position,
            orientation: &orientation,
            force: &force,
            accelerometers: &self.volts,
        };
        let (force_tool, force_world) = self.inner.update(&input).map_err(to_py)?;
        let axes = self.inner.axes();
        Ok(PyOutput {
            force_tool,
            force_world,
            transient: [0, 1, 2].map(|i| axes[i].in_transient()),
        })
    }

    /// Time update with the position reference (world, m) applied over the coming period.
    fn propagate(&mut self, reference: &Bound<'_, PyAny>) -> PyResult<()> {
        let r = vec3(reference, "reference")?;
        if !r.iter().all(|x| x.is_finite()) {
            return Err(crate::errors::bad_input(
                "reference: non-finite position reference",
            ));
        }
        self.inner.propagate(&r);
        Ok(())
    }

    /// Forget all state: the next `update` starts afresh from its sample.
    fn reset(&mut self) {
        use forcefuse::observer::ContactForceEstimator;
        self.inner.reset();
    }

    /// Sample period of the observer design, s.
    #[getter]
    fn sample_period_s(&self) -> f64 {
        self.inner.sample_period()
    }

    /// Number of accelerometers `update` expects.
    #[getter]
    fn accelerometers(&self) -> usize {
        self.volts.len()
    }

    /// The robot models' states `x̂` after the last update, one row per world axis (3×3).
    fn model_states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self
            .axis_states()
            .iter()
            .map(|s| s.as_slice().to_vec())
            .collect();
        PyArray2::from_vec2(py, &rows).expect("three rows of three")
    }
}
