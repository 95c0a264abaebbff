//! Python bindings of forcefuse (module `forcefuse._forcefuse`, re-exported by the `forcefuse`
//! package): the calibration, the per-sample observer, offline estimation of a whole log, plans
//! and the paper's impedance controller (31).
//!
//! Units and frames are the library's: positions world, m; forces N (tool frame unless named
//! `_world`); orientations `R_WT` as quaternions `[w, x, y, z]`; accelerometers V.

use pyo3::prelude::*;

mod calibration;
mod control;
mod convert;
mod errors;
mod observer;
mod offline;

/// The extension module.
#[pymodule]
fn _forcefuse(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add(
        "ForcefuseError",
        m.py().get_type::<errors::ForcefuseError>(),
    )?;
    m.add_class::<calibration::PyCalibration>()?;
    m.add_class::<observer::PyObserver>()?;
    m.add_class::<observer::PyOutput>()?;
    m.add_class::<control::PyImpedanceController>()?;
    m.add_function(wrap_pyfunction!(calibration::calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(offline::observe, m)?)?;
    m.add_function(wrap_pyfunction!(offline::plan, m)?)?;
    Ok(())
}
