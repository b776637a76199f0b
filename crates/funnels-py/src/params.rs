//! `FunnelParams` and `TrainerParams` from keyword arguments or a dict, validated by the
//! Rust `check()`.

use funnel_core::{FunnelConfig, FunnelParams};
use pyo3::exceptions::{PyAttributeError, PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyList, PyString, PyTuple};
use recovery::{TrainerConfig, TrainerParams};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value as Json};

use crate::convert::json_to_py;
use crate::errors::{self, value};

/// The parameters as a JSON map with every field.
fn to_json<T: Serialize>(v: &T) -> PyResult<Map<String, Json>> {
    match serde_json::to_value(v) {
        Ok(Json::Object(m)) => Ok(m),
        Ok(_) => Err(PyRuntimeError::new_err(
            "parameters did not serialise to a map",
        )),
        Err(e) => Err(PyRuntimeError::new_err(e.to_string())),
    }
}

/// A Python value as JSON for field `field` (numbers, bools, strings, None, lists, dicts,
/// and `FunnelParams`).
fn py_to_json(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<Json> {
    if obj.is_none() {
        return Ok(Json::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Json::Bool(b.is_true()));
    }
    if let Ok(p) = obj.cast::<PyFunnelParams>() {
        return Ok(Json::Object(to_json(p.get().0.params())?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Json::String(s.to_str()?.to_owned()));
    }
    if !obj.is_instance_of::<PyFloat>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Json::from(i));
        }
        if let Ok(u) = obj.extract::<u64>() {
            return Ok(Json::from(u));
        }
    }
    if let Ok(f) = obj.extract::<f64>() {
        return serde_json::Number::from_f64(f)
            .map(Json::Number)
            .ok_or_else(|| value(format!("invalid parameter `{field}` = {f}: must be finite")));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return dict_to_json(d, field).map(Json::Object);
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items: PyResult<Vec<Json>> = obj.try_iter()?.map(|i| py_to_json(&i?, field)).collect();
        return items.map(Json::Array);
    }
    Err(PyTypeError::new_err(format!(
        "invalid parameter `{field}`: a {} is not a number, bool, str, None, list or dict",
        obj.get_type().name()?
    )))
}

fn dict_to_json(d: &Bound<'_, PyDict>, owner: &str) -> PyResult<Map<String, Json>> {
    let mut m = Map::new();
    for (k, v) in d.iter() {
        let k: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("{owner}: parameter names must be str")))?;
        let j = py_to_json(&v, &k)?;
        m.insert(k, j);
    }
    Ok(m)
}

/// Whether `field` is a retired field of `owner` (`FunnelParams` or `TrainerParams`): its
/// value goes to the Rust reader, which drops the value the learner now always uses and
/// refuses any other by name.
fn retired(owner: &str, field: &str) -> bool {
    let named = |table: &[funnel_core::migrate::Retired]| table.iter().any(|r| r.key.name == field);
    match owner {
        "FunnelParams" => named(&funnel_core::RETIRED_FUNNEL_FIELDS),
        "TrainerParams" => named(&recovery::RETIRED_TRAINER_FIELDS),
        _ => false,
    }
}

/// `base` with the fields of `changes` replaced; an unknown field or a value of the wrong
/// type is a `ValueError` naming the field.
fn with_fields<T: Serialize + DeserializeOwned>(
    base: &T,
    changes: Map<String, Json>,
    owner: &str,
) -> PyResult<T> {
    let defaults = to_json(base)?;
    let mut merged = defaults.clone();
    for (k, v) in changes {
        if owner == "FunnelParams" && recovery::MOVED_FROM_FUNNEL.iter().any(|m| m.name == k) {
            return Err(value(format!(
                "FunnelParams: `{k}` is no longer a funnel parameter; it is a TrainerParams \
                 parameter now: TrainerParams({k}=...)"
            )));
        }
        if !defaults.contains_key(&k) && !retired(owner, &k) {
            let known: Vec<&str> = defaults.keys().map(String::as_str).collect();
            return Err(value(format!(
                "{owner}: unknown parameter `{k}`; the parameters are: {}",
                known.join(", ")
            )));
        }
        let mut one = defaults.clone();
        one.insert(k.clone(), v.clone());
        if let Err(e) = serde_json::from_value::<T>(Json::Object(one)) {
            // A retired field's message names the field and its value already.
            return Err(value(if retired(owner, &k) {
                format!("{owner}: {e}")
            } else {
                format!("invalid parameter `{k}` = {v}: {e}")
            }));
        }
        merged.insert(k, v);
    }
    serde_json::from_value(Json::Object(merged)).map_err(|e| value(format!("{owner}: {e}")))
}

/// The merged fields of an optional dict and keyword arguments (keywords win).
fn fields(
    values: Option<&Bound<'_, PyAny>>,
    kwargs: Option<&Bound<'_, PyDict>>,
    owner: &str,
) -> PyResult<Map<String, Json>> {
    let mut m = Map::new();
    if let Some(v) = values {
        let d = v.cast::<PyDict>().map_err(|_| {
            PyTypeError::new_err(format!("{owner}() takes a dict or keyword arguments"))
        })?;
        m.extend(dict_to_json(d, owner)?);
    }
    if let Some(k) = kwargs {
        m.extend(dict_to_json(k, owner)?);
    }
    Ok(m)
}

/// `Owner(field=value, ...)` with Python reprs of the values.
fn repr_of<T: Serialize>(py: Python<'_>, v: &T, owner: &str) -> PyResult<String> {
    let mut items = Vec::new();
    for (k, j) in to_json(v)? {
        let value = json_to_py(py, &j)?.into_bound(py).repr()?.to_string();
        items.push(format!("{k}={value}"));
    }
    Ok(format!("{owner}({})", items.join(", ")))
}

fn getattr_of<T: Serialize>(py: Python<'_>, v: &T, name: &str, owner: &str) -> PyResult<Py<PyAny>> {
    match to_json(v)?.get(name) {
        Some(j) => json_to_py(py, j),
        None => Err(PyAttributeError::new_err(format!(
            "{owner} has no parameter `{name}`"
        ))),
    }
}

/// Hyperparameters of funnel learning and value fitting, checked.
///
/// `FunnelParams(eps_s=2.0, gamma=0.9)` or `FunnelParams({"eps_s": 2.0})`; every field has
/// the paper's default (docs/MODEL.md). Enum fields take their Rust names as strings
/// (`q_update="TargetAverage"`, `gate="Region"`). A bad value raises `ValueError` naming
/// the field.
#[pyclass(name = "FunnelParams", module = "funnels", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyFunnelParams(pub FunnelConfig);

/// Checked funnel parameters from a dict and keyword arguments.
pub fn funnel_params(
    values: Option<&Bound<'_, PyAny>>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<FunnelConfig> {
    if let Some(v) = values
        && let Ok(p) = v.cast::<PyFunnelParams>()
    {
        let base = p.get().0.params().clone();
        let changes = fields(None, kwargs, "FunnelParams")?;
        return with_fields(&base, changes, "FunnelParams")?
            .check()
            .map_err(errors::funnel);
    }
    let changes = fields(values, kwargs, "FunnelParams")?;
    with_fields(&FunnelParams::default(), changes, "FunnelParams")?
        .check()
        .map_err(errors::funnel)
}

#[pymethods]
impl PyFunnelParams {
    #[new]
    #[pyo3(signature = (values = None, **kwargs))]
    fn new(
        values: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        funnel_params(values, kwargs).map(Self)
    }

    /// A copy with the given fields changed (validated again).
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let changes = fields(None, kwargs, "FunnelParams")?;
        let p = with_fields(self.0.params(), changes, "FunnelParams")?;
        p.check().map(Self).map_err(errors::funnel)
    }

    /// Every field as a dict.
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &Json::Object(to_json(self.0.params())?))
    }

    /// The parameters as RON, the format of the command line's `--config` file.
    fn to_ron(&self) -> PyResult<String> {
        ron::ser::to_string_pretty(self.0.params(), ron::ser::PrettyConfig::default())
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    fn __getattr__(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
        getattr_of(py, self.0.params(), name, "FunnelParams")
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_of(py, self.0.params(), "FunnelParams")
    }
}

/// Everything a training run needs, checked: `funnel` (a `FunnelParams` or a dict), `seed`,
/// episode counts, checkpoint schedule and policies (docs/MODEL.md, recovery's
/// `TrainerParams`). A bad value raises `ValueError` naming the field.
#[pyclass(name = "TrainerParams", module = "funnels", frozen)]
#[derive(Clone)]
pub struct PyTrainerParams(pub TrainerConfig);

fn trainer_params(base: &TrainerParams, changes: Map<String, Json>) -> PyResult<TrainerConfig> {
    let mut changes = changes;
    if let Some(Json::Object(f)) = changes.get("funnel") {
        let funnel = with_fields(&base.funnel, f.clone(), "FunnelParams")?;
        changes.insert("funnel".into(), Json::Object(to_json(&funnel)?));
    }
    with_fields(base, changes, "TrainerParams")?
        .check()
        .map_err(errors::recovery)
}

#[pymethods]
impl PyTrainerParams {
    #[new]
    #[pyo3(signature = (values = None, **kwargs))]
    pub fn new(
        values: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let changes = fields(values, kwargs, "TrainerParams")?;
        trainer_params(&TrainerParams::default(), changes).map(Self)
    }

    /// A copy with the given fields changed (validated again).
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let changes = fields(None, kwargs, "TrainerParams")?;
        trainer_params(self.0.params(), changes).map(Self)
    }

    /// The funnel parameters.
    #[getter]
    fn funnel(&self) -> PyFunnelParams {
        PyFunnelParams(self.0.funnel().clone())
    }

    /// Every field as a dict (`funnel` as a nested dict).
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &Json::Object(to_json(self.0.params())?))
    }

    fn __getattr__(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
        getattr_of(py, self.0.params(), name, "TrainerParams")
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyTrainerParams>()
            .is_ok_and(|o| o.get().0 == self.0)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_of(py, self.0.params(), "TrainerParams")
    }
}
