//! Arguments in, arrays out.
//!
//! Inputs are array-likes: a float64 numpy array is read in place (a
//! C-contiguous one without a copy), an integer or float32 array is
//! converted to float64, lists and tuples go through `numpy.asarray`. A
//! complex, boolean, string or object array is refused with
//! `tandem.InvalidTypeError`; a wrong shape or a non-finite value with
//! `tandem.ValidationError`; both name the argument.
//!
//! Outputs are new float64 arrays in C order.

use std::ops::Deref;

use nalgebra::{Dim, Matrix, RawStorage};
use numpy::ndarray::Array2;
use numpy::{
    PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArray1, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyDict, PyString};

use crate::errors::{invalid, invalid_type};

/// The numbers of a 1-D argument: the array's own memory when it is a
/// C-contiguous float64 array, a converted copy otherwise.
pub enum Floats<'py> {
    View(PyReadonlyArray1<'py, f64>),
    Owned(Vec<f64>),
}

impl Deref for Floats<'_> {
    type Target = [f64];

    fn deref(&self) -> &[f64] {
        match self {
            // Only contiguous views are kept (see `floats`).
            Floats::View(a) => a.as_slice().unwrap_or(&[]),
            Floats::Owned(v) => v,
        }
    }
}

static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!("({})", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// The argument as a float64 numpy array of any shape (converted if need be).
pub fn f64_array<'py>(obj: &Bound<'py, PyAny>, field: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let py = obj.py();
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a.dtype();
        return match dtype.kind() {
            b'f' | b'i' | b'u' => Ok(a.call_method1("astype", ("float64",))?.cast_into::<PyArrayDyn<f64>>()?),
            _ => Err(invalid_type(
                field,
                format!(
                    "expected real numbers (float64), got an array of dtype {}",
                    dtype.str()?
                ),
            )),
        };
    }
    if obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() {
        return Err(invalid_type(field, "expected numbers, got a string"));
    }
    if obj.is_none() {
        return Err(invalid_type(field, "expected numbers, got None"));
    }
    let asarray = ASARRAY.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("numpy")?.getattr("asarray")?.unbind())
    })?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    match asarray.bind(py).call((obj,), Some(&kwargs)) {
        Ok(a) => Ok(a.cast_into::<PyArrayDyn<f64>>()?),
        Err(e) => Err(invalid_type(
            field,
            format!(
                "expected an array of numbers, got {} ({})",
                obj.get_type().name()?,
                e.value(py)
            ),
        )),
    }
}

fn check_finite(field: &str, v: &[f64]) -> PyResult<()> {
    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(invalid(field, format!("component {i} is not finite ({x})")));
    }
    Ok(())
}

/// A 1-D argument of any length; finite when `finite` is set.
pub fn floats<'py>(obj: &Bound<'py, PyAny>, field: &str, finite: bool) -> PyResult<Floats<'py>> {
    let a = f64_array(obj, field)?;
    if a.ndim() != 1 {
        return Err(invalid(
            field,
            format!("expected a 1-D array, got shape {}", shape_text(a.shape())),
        ));
    }
    let out = if a.is_c_contiguous() {
        // 1-D: the cast cannot fail.
        let a1 = a.cast_into::<PyArray1<f64>>()?;
        Floats::View(a1.try_readonly().map_err(|e| invalid(field, e))?)
    } else {
        Floats::Owned(
            a.try_readonly()
                .map_err(|e| invalid(field, e))?
                .as_array()
                .iter()
                .copied()
                .collect(),
        )
    };
    if finite {
        check_finite(field, &out)?;
    }
    Ok(out)
}

/// A 1-D argument of length n with finite components.
pub fn vector<'py>(obj: &Bound<'py, PyAny>, field: &str, n: usize) -> PyResult<Floats<'py>> {
    let v = floats(obj, field, false)?;
    if v.len() != n {
        return Err(invalid(field, format!("expected shape ({n},), got ({},)", v.len())));
    }
    check_finite(field, &v)?;
    Ok(v)
}

/// A 1-D argument of length n that may hold ±inf (bounds), never NaN.
pub fn bounds(obj: &Bound<'_, PyAny>, field: &str, n: usize) -> PyResult<Vec<f64>> {
    let v = floats(obj, field, false)?;
    if v.len() != n {
        return Err(invalid(field, format!("expected shape ({n},), got ({},)", v.len())));
    }
    if let Some(i) = v.iter().position(|x| x.is_nan()) {
        return Err(invalid(field, format!("component {i} is NaN")));
    }
    Ok(v.to_vec())
}

/// A 3-vector.
pub fn vec3(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<nalgebra::Vector3<f64>> {
    let v = vector(obj, field, 3)?;
    Ok(nalgebra::Vector3::new(v[0], v[1], v[2]))
}

/// A finite matrix of the given shape, row-major.
pub fn matrix(obj: &Bound<'_, PyAny>, field: &str, rows: usize, cols: Option<usize>) -> PyResult<(usize, Vec<f64>)> {
    let a = f64_array(obj, field)?;
    let shape = a.shape().to_vec();
    let ok = shape.len() == 2 && shape[0] == rows && cols.is_none_or(|c| shape[1] == c);
    if !ok {
        let want = match cols {
            Some(c) => format!("({rows}, {c})"),
            None => format!("({rows}, n)"),
        };
        return Err(invalid(
            field,
            format!("expected shape {want}, got {}", shape_text(&shape)),
        ));
    }
    let ro = a.try_readonly().map_err(|e| invalid(field, e))?;
    let v: Vec<f64> = ro.as_array().iter().copied().collect();
    check_finite(field, &v)?;
    Ok((shape[1], v))
}

/// A list of finite rows of n numbers (an (k, n) array-like), row-major.
pub fn rows(obj: &Bound<'_, PyAny>, field: &str, n: usize) -> PyResult<Vec<Vec<f64>>> {
    let a = f64_array(obj, field)?;
    let shape = a.shape().to_vec();
    if shape.len() != 2 || shape[1] != n {
        return Err(invalid(
            field,
            format!("expected shape (k, {n}), got {}", shape_text(&shape)),
        ));
    }
    let ro = a.try_readonly().map_err(|e| invalid(field, e))?;
    let v: Vec<f64> = ro.as_array().iter().copied().collect();
    check_finite(field, &v)?;
    Ok(v.chunks(n).map(<[f64]>::to_vec).collect())
}

/// A rotation matrix (3 × 3, orthonormal to 1e−6, det > 0).
pub fn rotation(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<nalgebra::Matrix3<f64>> {
    let (_, v) = matrix(obj, field, 3, Some(3))?;
    let r = nalgebra::Matrix3::from_row_slice(&v);
    let off = (r.transpose() * r - nalgebra::Matrix3::identity()).amax();
    if off > 1e-6 || r.determinant() <= 0.0 {
        return Err(invalid(
            field,
            format!(
                "must be a rotation matrix (‖RᵀR − I‖ = {off:e}, det = {})",
                r.determinant()
            ),
        ));
    }
    Ok(r)
}

/// A pose from `position` and either `rotation` (3 × 3) or `rpy` (roll,
/// pitch, yaw: URDF convention), identity when neither is given.
pub fn pose(
    position: Option<&Bound<'_, PyAny>>,
    rotation: Option<&Bound<'_, PyAny>>,
    rpy: Option<&Bound<'_, PyAny>>,
    field: &str,
) -> PyResult<tandem::Transform> {
    let p = match position {
        Some(p) => vec3(p, &format!("{field}position"))?,
        None => nalgebra::Vector3::zeros(),
    };
    let r = match (rotation, rpy) {
        (Some(_), Some(_)) => {
            return Err(invalid(&format!("{field}rotation"), "give rotation or rpy, not both"));
        }
        (Some(r), None) => self::rotation(r, &format!("{field}rotation"))?,
        (None, Some(rpy)) => {
            let a = vec3(rpy, &format!("{field}rpy"))?;
            *tandem::math::transform_from_xyz_rpy([0.0; 3], [a.x, a.y, a.z])
                .rotation
                .matrix()
        }
        (None, None) => nalgebra::Matrix3::identity(),
    };
    Ok(tandem::Transform::from_parts(
        nalgebra::Translation3::from(p),
        nalgebra::Rotation3::from_matrix_unchecked(r),
    ))
}

/// A matrix and a vector (e.g. `(G, h)`).
pub type MatrixVector<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// Two vectors (e.g. an axis and a point on it).
pub type TwoVectors<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// A new 1-D array.
pub fn arr1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A new 2-D array (C order) of a nalgebra matrix.
pub fn arr2<'py, R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    py: Python<'py>,
    m: &Matrix<f64, R, C, S>,
) -> Bound<'py, PyArray2<f64>> {
    let (r, c) = m.shape();
    let a = Array2::from_shape_fn((r, c), |(i, j)| m[(i, j)]);
    PyArray2::from_owned_array(py, a)
}

/// A new 2-D array from row-major data.
pub fn arr2_rows<'py>(py: Python<'py>, rows: usize, cols: usize, v: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a =
        Array2::from_shape_vec((rows, cols), v).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, a))
}

/// The 4 × 4 homogeneous matrix of a pose.
pub fn homogeneous<'py>(py: Python<'py>, t: &tandem::Transform) -> Bound<'py, PyArray2<f64>> {
    arr2(py, &t.to_homogeneous())
}

/// A row name (`position`, `pose`, `planar`, `planar_position`).
pub fn task_rows(name: &str, field: &str) -> PyResult<tandem::TaskRows> {
    tandem::TaskRows::from_name(name).map_err(|_| {
        invalid(
            field,
            format!("unknown task rows '{name}'; expected one of position, pose, planar, planar_position"),
        )
    })
}

/// A manipulability measure (`whole`, `arm`, `product`).
pub fn measure(name: &str, field: &str) -> PyResult<tandem::Measure> {
    match name {
        "whole" => Ok(tandem::Measure::Whole),
        "arm" => Ok(tandem::Measure::Arm),
        "product" => Ok(tandem::Measure::Product),
        other => Err(invalid(
            field,
            format!("unknown measure '{other}'; expected one of whole, arm, product"),
        )),
    }
}

/// A JSON value as Python objects (`null` → None; numbers → int or float).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::IntoPyObjectExt;
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_bound_py_any(py)?,
        Value::Number(n) => {
            if let Some(i) = n.as_u64() {
                i.into_bound_py_any(py)?
            } else if let Some(i) = n.as_i64() {
                i.into_bound_py_any(py)?
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?
            }
        }
        Value::String(s) => s.into_bound_py_any(py)?,
        Value::Array(a) => {
            let items = a.iter().map(|x| json_to_py(py, x)).collect::<PyResult<Vec<_>>>()?;
            pyo3::types::PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A serialisable value as Python objects, through JSON (non-finite floats
/// become None, as in the files the command-line tool writes).
pub fn to_py_object<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let value = serde_json::to_value(v).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    json_to_py(py, &value)
}
