//! Conversions between Python values (NumPy arrays, lists, tuples) and the library's types. The
//! per-sample readers fill fixed-size values and never allocate on the Rust side.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::bad_input;

/// Copies `n` values of a float64 NumPy vector (any strides) into `out`; `Ok(false)` if `obj` is
/// not a float64 NumPy vector.
fn from_f64_array(obj: &Bound<'_, PyAny>, name: &str, out: &mut [f64]) -> PyResult<bool> {
    let Ok(array) = obj.cast::<PyArray1<f64>>() else {
        return Ok(false);
    };
    if array.len() != out.len() {
        return Err(bad_input(format!(
            "{name}: expected {} values, got {}",
            out.len(),
            array.len()
        )));
    }
    // SAFETY: the GIL is held and no Python code runs while the values are copied, so nothing
    // can write to or free the array meanwhile.
    match unsafe { array.as_slice() } {
        Ok(values) => out.copy_from_slice(values),
        Err(_) => {
            for (i, v) in out.iter_mut().enumerate() {
                // SAFETY: as above; `i` is within the checked length.
                *v = unsafe { *array.uget([i]) };
            }
        }
    }
    Ok(true)
}

/// `N` floats from a NumPy vector, a list or a tuple.
pub fn floats<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let mut out = [0.0; N];
    if from_f64_array(obj, name, &mut out)? {
        return Ok(out);
    }
    obj.extract::<[f64; N]>()
        .map_err(|_| bad_input(format!("{name}: expected a sequence of {N} numbers")))
}

/// A 3-vector from a NumPy vector, a list or a tuple.
pub fn vec3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vector3<f64>> {
    floats::<3>(obj, name).map(Vector3::from)
}

/// Largest accepted deviation of a quaternion's squared norm from 1.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;

/// An orientation `R_WT` from `[w, x, y, z]`, used as given (as the log reader does) once its
/// norm is checked to be 1.
pub fn orientation(obj: &Bound<'_, PyAny>) -> PyResult<UnitQuaternion<f64>> {
    let [w, x, y, z] = floats::<4>(obj, "orientation_wxyz")?;
    let q = Quaternion::new(w, x, y, z);
    let n2 = q.norm_squared();
    if !n2.is_finite() {
        // The observer reports non-finite inputs with the sample's time.
        return Ok(UnitQuaternion::new_unchecked(q));
    }
    if (n2 - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(bad_input(format!(
            "orientation_wxyz: not a unit quaternion (norm {})",
            n2.sqrt()
        )));
    }
    Ok(UnitQuaternion::new_unchecked(q))
}

/// Fills `out` (one entry per accelerometer, V) from an `(n, 3)` NumPy array or a sequence of
/// 3-vectors.
pub fn accelerometers(obj: &Bound<'_, PyAny>, out: &mut [Vector3<f64>]) -> PyResult<()> {
    let n = out.len();
    if let Ok(array) = obj.cast::<PyArray2<f64>>() {
        if array.shape() != [n, 3] {
            return Err(bad_input(format!(
                "accelerometers: expected shape ({n}, 3), got {:?}",
                array.shape()
            )));
        }
        for (j, v) in out.iter_mut().enumerate() {
            for i in 0..3 {
                // SAFETY: the GIL is held, no Python code runs, indices are within the shape.
                v[i] = unsafe { *array.uget([j, i]) };
            }
        }
        return Ok(());
    }
    let count = obj.len().map_err(|_| {
        bad_input("accelerometers: expected a list of 3-vectors or an (n, 3) array")
    })?;
    if count != n {
        return Err(bad_input(format!(
            "accelerometers: the calibration has {n}, got {count}"
        )));
    }
    for (j, v) in out.iter_mut().enumerate() {
        *v = vec3(&obj.get_item(j)?, "accelerometers[j]")?;
    }
    Ok(())
}

/// A new NumPy vector.
pub fn array<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// A TOML value as a Python value (tables become dicts, arrays lists).
pub fn toml_to_py<'py>(py: Python<'py>, value: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(toml_to_py(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(table) => table_to_py(py, table)?.into_any(),
    })
}

/// A TOML table as a Python dict.
pub fn table_to_py<'py>(py: Python<'py>, table: &toml::Table) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    for (key, value) in table {
        dict.set_item(key, toml_to_py(py, value)?)?;
    }
    Ok(dict)
}
