//! `forcefuse.observe` (the observer and every baseline over a whole log, as `forcefuse
//! observe`) and `forcefuse.plan` (a motion program's plan, as `forcefuse plan`).

use std::path::PathBuf;

use forcefuse::experiment::ExperimentOptions;
use forcefuse::frames::Axis;
use forcefuse::log::read_log;
use forcefuse::observer::{estimate_offline, run_observer};
use forcefuse::plan::{CellDescription, PLAN_COLUMNS, Plan, PlanProgram};
use forcefuse::program::{Approach, CalibrationOptions, FreeContactOptions};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::calibration::PyCalibration;
use crate::errors::{bad_input, to_py, with_context};

/// Column name of estimator `name` on `axis`, as `forcefuse observe` writes it.
fn estimate_column(name: &str, axis: Axis) -> String {
    if name == "observer" {
        format!("f{axis}_hat")
    } else {
        format!("f{axis}_{name}")
    }
}

/// The observer (from rest) and every baseline run over the log at `log`: a dict of NumPy arrays
/// with the columns `forcefuse observe` writes (`t`, `fx_hat fy_hat fz_hat`, then each
/// baseline's `fx_<name> fy_<name> fz_<name>`; tool frame, N; then the observer's `status`, bit
/// flags as float64, and `trust_x trust_y trust_z`).
#[pyfunction]
pub fn observe<'py>(
    py: Python<'py>,
    calibration: PyRef<'_, PyCalibration>,
    log: PathBuf,
) -> PyResult<Bound<'py, PyDict>> {
    let cal = calibration.inner.clone();
    let shown = log.display().to_string();
    let (t, columns) = py.detach(|| -> PyResult<_> {
        let (data, _truth) =
            read_log(&log).map_err(|e| with_context(format!("reading {shown}"))(&e))?;
        let observer = cal.observer().map_err(to_py)?;
        let estimates = estimate_offline(&data, observer).map_err(to_py)?;
        let outputs =
            run_observer(&data, &mut cal.observer().map_err(to_py)?).map_err(to_py)?;
        let mut columns = Vec::with_capacity(3 * estimates.len() + 4);
        for (name, series) in &estimates {
            for axis in Axis::ALL {
                let values: Vec<f64> = series.iter().map(|f| f[axis.index()]).collect();
                columns.push((estimate_column(name, axis), values));
            }
        }
        let status: Vec<f64> = outputs.iter().map(|o| f64::from(o.status.bits())).collect();
        columns.push(("status".to_string(), status));
        for axis in Axis::ALL {
            let trust: Vec<f64> = outputs.iter().map(|o| o.trust[axis.index()]).collect();
            columns.push((format!("trust_{axis}"), trust));
        }
        Ok((data.t, columns))
    })?;
    let out = PyDict::new(py);
    out.set_item("t", t.into_pyarray(py))?;
    for (name, values) in columns {
        out.set_item(name, values.into_pyarray(py))?;
    }
    Ok(out)
}

/// The program of `forcefuse plan --program PROGRAM [--axis AXIS]`.
fn plan_program(program: &str, axis: Option<&str>) -> PyResult<PlanProgram> {
    let approach = |axis: Option<&str>| -> PyResult<Approach> {
        let Some(axis) = axis else {
            return Err(bad_input(format!(
                "program {program} needs axis=\"x\"|\"y\"|\"z\"|\"oblique\""
            )));
        };
        axis.parse::<Approach>().map_err(bad_input)
    };
    match program {
        "calibration" => match axis {
            Some(_) => Err(bad_input(
                "axis applies to the free-contact and experiment programs only",
            )),
            None => Ok(PlanProgram::Calibration),
        },
        "free-contact" => Ok(PlanProgram::FreeContact(approach(axis)?)),
        "experiment" => Ok(PlanProgram::Experiment(approach(axis)?)),
        other => Err(bad_input(format!(
            "program must be calibration, free-contact or experiment, got `{other}`"
        ))),
    }
}

/// The plan of `program` for the cell described by `cell` (a CELL.toml; default: the default
/// scenario's cell for the program), as `forcefuse plan` writes it: a dict of the plan's columns
/// (`t`, `pref_*` world m, `qref_*`, as NumPy arrays; `phase` a list of str; `guard_force_n` N,
/// NaN where the row has no guard).
#[pyfunction]
#[pyo3(signature = (program, *, cell=None, axis=None))]
pub fn plan<'py>(
    py: Python<'py>,
    program: &str,
    cell: Option<PathBuf>,
    axis: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let kind = plan_program(program, axis)?;
    let plan = py.detach(|| -> PyResult<Plan> {
        let cell = match &cell {
            Some(path) => CellDescription::load(path)
                .map_err(|e| with_context(format!("reading {}", path.display()))(&e))?,
            None => CellDescription::default_for(kind).map_err(to_py)?,
        };
        match kind {
            PlanProgram::Calibration => Plan::calibration(&cell, &CalibrationOptions::default()),
            PlanProgram::FreeContact(approach) => {
                Plan::free_contact(&cell, &FreeContactOptions::approach(approach))
            }
            PlanProgram::Experiment(approach) => {
                Plan::free_contact(&cell, &ExperimentOptions::paper(approach).trajectory)
            }
        }
        .map_err(to_py)
    })?;
    plan_dict(py, &plan)
}

/// A plan's columns as a dict.
fn plan_dict<'py>(py: Python<'py>, plan: &Plan) -> PyResult<Bound<'py, PyDict>> {
    let rows = &plan.rows;
    let column =
        |f: &dyn Fn(&forcefuse::plan::PlanRow) -> f64| -> Vec<f64> { rows.iter().map(f).collect() };
    let numeric: [Vec<f64>; 8] = [
        column(&|r| r.t),
        column(&|r| r.position_ref.x),
        column(&|r| r.position_ref.y),
        column(&|r| r.position_ref.z),
        column(&|r| r.orientation_ref.w),
        column(&|r| r.orientation_ref.i),
        column(&|r| r.orientation_ref.j),
        column(&|r| r.orientation_ref.k),
    ];
    let out = PyDict::new(py);
    for (name, values) in PLAN_COLUMNS.iter().zip(numeric) {
        out.set_item(*name, values.into_pyarray(py))?;
    }
    let phases: Vec<&str> = rows.iter().map(|r| r.phase.name()).collect();
    out.set_item(PLAN_COLUMNS[8], phases)?;
    out.set_item(
        PLAN_COLUMNS[9],
        column(&|r| r.guard_force_n.unwrap_or(f64::NAN)).into_pyarray(py),
    )?;
    Ok(out)
}
