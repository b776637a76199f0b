//! Reading numpy arrays (or anything numpy can read) into Rust, and numbers and JSON-like
//! values back to Python.

use pyo3::buffer::PyBuffer;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyDict, PyList};
use serde_json::Value as Json;

use crate::errors::value;

/// Which numpy dtype kinds an argument accepts.
#[derive(Clone, Copy)]
pub enum Kind {
    /// Real numbers: unsigned, signed or floating point.
    Real,
    /// Integers (unsigned or signed).
    Integer,
    /// Booleans, or integers 0 and 1.
    Flag,
}

impl Kind {
    fn accepts(self, kind: &str) -> bool {
        match self {
            Kind::Real => matches!(kind, "u" | "i" | "f"),
            Kind::Integer => matches!(kind, "u" | "i"),
            Kind::Flag => matches!(kind, "b" | "u" | "i"),
        }
    }

    fn expected(self) -> &'static str {
        match self {
            Kind::Real => "real numbers (an integer or float dtype)",
            Kind::Integer => "integers",
            Kind::Flag => "booleans",
        }
    }
}

/// A float64 array in C order with its shape.
pub struct Array {
    /// The values, row-major.
    pub data: Vec<f64>,
    /// The shape.
    pub shape: Vec<usize>,
}

/// The `numpy` module, imported once.
pub fn numpy(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static NUMPY: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
    NUMPY
        .get_or_try_init(py, || py.import("numpy").map(Bound::unbind))
        .map(|m| m.bind(py))
}

/// Reads `obj` as a float64 array whose dtype kind `kind` accepts; `name` names the
/// argument in errors.
pub fn array(obj: &Bound<'_, PyAny>, name: &str, kind: Kind) -> PyResult<Array> {
    let py = obj.py();
    let np = numpy(py)?;
    let arr = np
        .call_method1("asarray", (obj,))
        .map_err(|e| PyTypeError::new_err(format!("`{name}` cannot be read as an array: {e}")))?;
    let dtype = arr.getattr("dtype")?;
    let k: String = dtype.getattr("kind")?.extract()?;
    if !kind.accepts(&k) {
        return Err(PyTypeError::new_err(format!(
            "`{name}` has dtype {}; expected {}",
            dtype.str()?,
            kind.expected()
        )));
    }
    let arr = np.call_method1(
        "ascontiguousarray",
        (arr.call_method1("astype", ("float64",))?,),
    )?;
    let buf = PyBuffer::<f64>::get(&arr)?;
    Ok(Array {
        data: buf.to_vec(py)?,
        shape: buf.shape().to_vec(),
    })
}

fn shape_text(shape: &[usize]) -> String {
    let parts: Vec<String> = shape.iter().map(usize::to_string).collect();
    format!("({})", parts.join(", "))
}

/// A 2-D array with `cols` columns (and `rows` rows when given): (values, rows).
pub fn matrix(
    obj: &Bound<'_, PyAny>,
    name: &str,
    rows: Option<usize>,
    cols: usize,
) -> PyResult<(Vec<f64>, usize)> {
    let a = array(obj, name, Kind::Real)?;
    let ok = a.shape.len() == 2 && a.shape[1] == cols && rows.is_none_or(|r| a.shape[0] == r);
    if !ok {
        let want = rows.map_or("n".to_string(), |r| r.to_string());
        return Err(value(format!(
            "`{name}` must have shape ({want}, {cols}), got {}",
            shape_text(&a.shape)
        )));
    }
    Ok((a.data, a.shape[0]))
}

/// A 1-D array (of length `len` when given).
pub fn vector(
    obj: &Bound<'_, PyAny>,
    name: &str,
    len: Option<usize>,
    kind: Kind,
) -> PyResult<Vec<f64>> {
    let a = array(obj, name, kind)?;
    if a.shape.len() != 1 || len.is_some_and(|n| a.shape[0] != n) {
        let want = len.map_or("n".to_string(), |n| n.to_string());
        return Err(value(format!(
            "`{name}` must have shape ({want},), got {}",
            shape_text(&a.shape)
        )));
    }
    Ok(a.data)
}

/// Fails with a `ValueError` naming `name` and the index if a value is NaN or infinite.
pub fn finite(name: &str, values: &[f64]) -> PyResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(value(format!(
            "`{name}` holds a NaN or infinite value at flat index {i}"
        ))),
        None => Ok(()),
    }
}

/// A flag vector (booleans or 0/1) of length `len`.
pub fn flags(obj: &Bound<'_, PyAny>, name: &str, len: usize) -> PyResult<Vec<bool>> {
    let v = vector(obj, name, Some(len), Kind::Flag)?;
    v.iter()
        .enumerate()
        .map(|(i, &x)| match x {
            0.0 => Ok(false),
            1.0 => Ok(true),
            _ => Err(value(format!(
                "`{name}`[{i}] = {x}: expected a boolean (0 or 1)"
            ))),
        })
        .collect()
}

/// A 1-D float64 numpy array holding `values`.
pub fn to_numpy<'py>(py: Python<'py>, values: &[f64]) -> PyResult<Bound<'py, PyAny>> {
    numpy(py)?.call_method1("array", (PyList::new(py, values)?, "float64"))
}

/// A float64 numpy array of `shape` holding `values` (row-major).
pub fn to_numpy_shaped<'py>(
    py: Python<'py>,
    values: &[f64],
    shape: (usize, usize),
) -> PyResult<Bound<'py, PyAny>> {
    to_numpy(py, values)?.call_method1("reshape", (shape.0, shape.1))
}

/// A JSON-like value as a Python object (`None`, bool, int, float, str, list, dict).
pub fn json_to_py(py: Python<'_>, v: &Json) -> PyResult<Py<PyAny>> {
    Ok(match v {
        Json::Null => py.None(),
        Json::Bool(b) => PyBool::new(py, *b).to_owned().into_any().unbind(),
        Json::Number(n) => match (n.as_u64(), n.as_i64()) {
            (Some(u), _) => u.into_pyobject(py)?.into_any().unbind(),
            (None, Some(i)) => i.into_pyobject(py)?.into_any().unbind(),
            _ => n
                .as_f64()
                .unwrap_or(f64::NAN)
                .into_pyobject(py)?
                .into_any()
                .unbind(),
        },
        Json::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        Json::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(json_to_py(py, item)?)?;
            }
            list.into_any().unbind()
        }
        Json::Object(map) => {
            let dict = PyDict::new(py);
            for (k, item) in map {
                dict.set_item(k, json_to_py(py, item)?)?;
            }
            dict.into_any().unbind()
        }
    })
}

/// Any serialisable Rust value as a Python object, through its JSON form.
pub fn to_py<T: serde::Serialize>(py: Python<'_>, v: &T) -> PyResult<Py<PyAny>> {
    let json = serde_json::to_value(v)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    json_to_py(py, &json)
}
