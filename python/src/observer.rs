//! `forcefuse.Observer`: the real-time 3D contact-force observer, one sample at a time.

use forcefuse::observer::{AxisObserver, EstimatorInput, ForceObserver, Status};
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

    /// The identified robot models' states `x̂` of the three world axes.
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
    trust: Vector3<f64>,
    flags: Status,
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

    /// The status bit flags of this sample as an integer (the `status` column of `forcefuse
    /// observe`; bits in `docs/observer.md` §8: 1, 2, 4 transient x, y, z; 8, 16, 32 reduced
    /// trust x, y, z; 64 force reading gated; 128 accelerometer channel excluded; 256 sample gap).
    #[getter]
    fn flags(&self) -> u32 {
        self.flags.bits()
    }

    /// Trust in the robot model per world axis (x, y, z), in [0, 1]: 1 is the observer's own
    /// estimate, 0 the naive-fused one.
    #[getter]
    fn trust(&self) -> (f64, f64, f64) {
        (self.trust.x, self.trust.y, self.trust.z)
    }

    /// Per world axis (x, y, z), whether the trust is reduced (its status flag).
    #[getter]
    fn reduced_trust(&self) -> (bool, bool, bool) {
        let f = |i| self.flags.contains(Status::reduced_trust(i));
        (f(0), f(1), f(2))
    }

    /// Whether the force reading was gated (not used) at this sample.
    #[getter]
    fn force_gated(&self) -> bool {
        self.flags.contains(Status::FORCE_GATED)
    }

    /// Whether the time since the previous sample shows a gap (a dropped or late sample).
    #[getter]
    fn sample_gap(&self) -> bool {
        self.flags.contains(Status::SAMPLE_GAP)
    }

    /// Whether a faulty accelerometer channel (dead, stuck, saturated, spiking, drifting) is
    /// out of the fusion at this sample.
    #[getter]
    fn accelerometer_excluded(&self) -> bool {
        self.flags.contains(Status::ACCELEROMETER_EXCLUDED)
    }

    /// Whether a force-sensor channel (clipped, dead or stuck) is not used at this sample.
    #[getter]
    fn force_channel_excluded(&self) -> bool {
        self.flags.contains(Status::FORCE_CHANNEL_EXCLUDED)
    }

    fn __repr__(&self) -> String {
        let f = self.force_tool;
        let t = self.trust;
        format!(
            "Output(force_tool=[{}, {}, {}], trust=[{}, {}, {}], flags={}, status={})",
            f.x,
            f.y,
            f.z,
            t.x,
            t.y,
            t.z,
            self.flags.bits(),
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
    /// order). Must be followed by `propagate` (at the first sample the observer seats its
    /// model at rest on that reference).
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
        let out = self.inner.update_output(&input).map_err(to_py)?;
        Ok(PyOutput {
            force_tool: out.force_tool,
            force_world: out.force_world,
            transient: [0, 1, 2].map(|i| out.status.contains(Status::transient(i))),
            trust: out.trust,
            flags: out.status,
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
