//! `FunnelModel`: fit from arrays or logs, queries, save / load in the command line's RON.

use std::path::PathBuf;

use funnel_core::{
    AugmentedState, Experience, FitReport, FunnelError, FunnelModel, QueryScratch, RegionOrigin,
    SkillId,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::convert::{to_numpy, to_numpy_shaped, to_py};
use crate::errors;
use crate::log::{Arrays, from_arrays, read};
use crate::params::{PyFunnelParams, funnel_params};
use crate::policy::PyGreedyPolicy;
use crate::types::{PyStateLayout, layout_arg, state_arg};

/// The learned multimodal transition model (regions, funnels, rewards and values) with its
/// policy. Fit it with `FunnelModel.fit` (arrays) or `FunnelModel.fit_log` (a CSV / RON
/// log); `save` / `load` use the command line's RON model format.
#[pyclass(name = "FunnelModel", module = "funnels")]
pub struct PyFunnelModel {
    /// The model.
    pub model: FunnelModel,
    scratch: QueryScratch,
    report: Option<FitReport>,
}

impl PyFunnelModel {
    /// Wraps a model.
    pub fn new(model: FunnelModel) -> Self {
        Self {
            model,
            scratch: QueryScratch::default(),
            report: None,
        }
    }

    fn fitted(experiences: &[Experience], params: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let config = funnel_params(params, None)?;
        let (model, report) = FunnelModel::fit(experiences, &config).map_err(errors::funnel)?;
        Ok(Self {
            report: Some(report),
            ..Self::new(model)
        })
    }

    /// `query` at `z` as a dict {skill id: value}.
    fn values_at<'py>(
        &mut self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
        query: ValueQuery,
    ) -> PyResult<Bound<'py, PyDict>> {
        let z = self.state(z)?;
        let v = query(&self.model, &z, &mut self.scratch).map_err(errors::funnel)?;
        values_dict(py, v)
    }

    fn state(&self, z: &Bound<'_, PyAny>) -> PyResult<funnel_core::AugmentedState> {
        state_arg(z, self.model.layout(), "z", true)
    }
}

/// A per-skill value query of the model ([`FunnelModel::q_values`],
/// [`FunnelModel::greedy_values`]).
type ValueQuery = for<'s> fn(
    &FunnelModel,
    &AugmentedState,
    &'s mut QueryScratch,
) -> Result<&'s [(SkillId, f64)], FunnelError>;

pub(crate) fn values_dict<'py>(
    py: Python<'py>,
    values: &[(SkillId, f64)],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (s, v) in values {
        d.set_item(s.0, v)?;
    }
    Ok(d)
}

#[pymethods]
impl PyFunnelModel {
    /// Learns a model from `n` experiences `<z, a, r, z'>` given as arrays: `z` and `z_next`
    /// `(n, layout.dim)` flat states `[pose, object, mode]`, `a` `(n,)` integer skill ids,
    /// `r` `(n,)` rewards, `done` `(n,)` booleans (goal reached), `timeout` `(n,)` booleans
    /// (time limit reached; default none), `duration` `(n,)` seconds (default 0). `layout` is
    /// a `StateLayout` or a `(pose, object, mode)` tuple; `params` a `FunnelParams`, a dict
    /// or `None` (the defaults). Identical to Rust's `FunnelModel::fit` on the same data.
    #[staticmethod]
    #[pyo3(signature = (z, a, r, z_next, done, layout, params = None, *, timeout = None, duration = None))]
    fn fit(
        z: &Bound<'_, PyAny>,
        a: &Bound<'_, PyAny>,
        r: &Bound<'_, PyAny>,
        z_next: &Bound<'_, PyAny>,
        done: &Bound<'_, PyAny>,
        layout: &Bound<'_, PyAny>,
        params: Option<&Bound<'_, PyAny>>,
        timeout: Option<&Bound<'_, PyAny>>,
        duration: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let arrays = Arrays {
            z,
            a,
            r,
            z_next,
            done,
            timeout,
            duration,
        };
        let experiences = from_arrays(&arrays, layout_arg(layout)?)?;
        Self::fitted(&experiences, params)
    }

    /// Learns a model from a log the command line reads (CSV, or RON if `.ron`).
    #[staticmethod]
    #[pyo3(signature = (path, params = None))]
    fn fit_log(path: PathBuf, params: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Self::fitted(&read(&path)?, params)
    }

    /// Updates the model with the experiences seen so far (the log it was fitted on,
    /// possibly longer). Returns the update's report; on error the model is unchanged.
    #[pyo3(signature = (z, a, r, z_next, done, *, timeout = None, duration = None))]
    fn update(
        &mut self,
        py: Python<'_>,
        z: &Bound<'_, PyAny>,
        a: &Bound<'_, PyAny>,
        r: &Bound<'_, PyAny>,
        z_next: &Bound<'_, PyAny>,
        done: &Bound<'_, PyAny>,
        timeout: Option<&Bound<'_, PyAny>>,
        duration: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let arrays = Arrays {
            z,
            a,
            r,
            z_next,
            done,
            timeout,
            duration,
        };
        let experiences = from_arrays(&arrays, self.model.layout())?;
        let report = self.model.update(&experiences).map_err(errors::funnel)?;
        let out = to_py(py, &report)?;
        self.report = Some(report);
        Ok(out)
    }

    /// The report of the fit or update that made this model (`None` if loaded).
    #[getter]
    fn fit_report(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        match &self.report {
            Some(r) => to_py(py, r),
            None => Ok(py.None()),
        }
    }

    /// The greedy skill at `z` (a flat `[pose, object, mode]` array or an AugmentedState);
    /// `None` if the model has no funnels.
    fn greedy(&mut self, z: &Bound<'_, PyAny>) -> PyResult<Option<u32>> {
        let z = self.state(z)?;
        let s = self.model.greedy(&z, &mut self.scratch);
        Ok(s.map_err(errors::funnel)?.map(|s| s.0))
    }

    /// The deployed policy over this model (a copy of it): the trainer's greedy policy,
    /// which remembers its episode; call `reset()` before each episode and `select(z)` at
    /// each state.
    fn policy(&self) -> PyGreedyPolicy {
        PyGreedyPolicy::new(self.model.clone())
    }

    /// A skill drawn from the softmax policy at `z` with a ChaCha8 stream seeded by `seed`
    /// (the same draw as Rust's `model.sample(z, &mut ChaCha8Rng::seed_from_u64(seed), ..)`).
    fn sample(&mut self, z: &Bound<'_, PyAny>, seed: u64) -> PyResult<Option<u32>> {
        let z = self.state(z)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let s = self.model.sample(&z, &mut rng, &mut self.scratch);
        Ok(s.map_err(errors::funnel)?.map(|s| s.0))
    }

    /// `Q(z, a)` for every selectable skill at `z`: {skill id: value}.
    fn q_values<'py>(
        &mut self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.values_at(py, z, FunnelModel::q_values)
    }

    /// The values the greedy policy ranks at `z`: {skill id: value}.
    fn greedy_values<'py>(
        &mut self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.values_at(py, z, FunnelModel::greedy_values)
    }

    /// The current region `argmax_r phi_r(z)`.
    fn current_region(&mut self, z: &Bound<'_, PyAny>) -> PyResult<usize> {
        let z = self.state(z)?;
        self.model
            .current_region(&z, &mut self.scratch)
            .map_err(errors::funnel)
    }

    /// `ln phi_r(z)` for every region, float64 array.
    fn region_log_densities<'py>(
        &mut self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let z = self.state(z)?;
        let v = self
            .model
            .region_log_densities(&z, &mut self.scratch)
            .map_err(errors::funnel)?;
        to_numpy(py, v)
    }

    /// The regions: dicts with `mean` (d,), `cov` (d, d) and `origin`.
    fn regions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for r in self.model.regions() {
            let g = &r.gaussian;
            let d = PyDict::new(py);
            d.set_item("mean", to_numpy(py, g.mean())?)?;
            d.set_item("cov", to_numpy_shaped(py, g.cov(), (g.dim(), g.dim()))?)?;
            let (kind, n) = match r.origin {
                RegionOrigin::Clustered { samples } => ("clustered", samples),
                RegionOrigin::Novel { experience } => ("novel", experience),
            };
            d.set_item("origin", kind)?;
            d.set_item(
                if kind == "novel" {
                    "experience"
                } else {
                    "samples"
                },
                n,
            )?;
            out.append(d)?;
        }
        Ok(out)
    }

    /// The funnels: dicts with `region`, `skill`, `reward`, `q`, `q_greedy` (`None` without
    /// greedy values) and `q_retries` (empty without retry values).
    fn funnels(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_py(py, &self.model.funnels())
    }

    /// Skill ids with at least one funnel, ascending.
    fn skills(&self) -> Vec<u32> {
        self.model.skills().map(|s| s.0).collect()
    }

    /// The state layout the model expects.
    #[getter]
    fn layout(&self) -> PyStateLayout {
        PyStateLayout(self.model.layout())
    }

    /// The parameters it was learned with.
    #[getter]
    fn params(&self) -> PyFunnelParams {
        PyFunnelParams(self.model.config().clone())
    }

    /// Experiences the model has been updated with.
    #[getter]
    fn experiences_seen(&self) -> usize {
        self.model.experiences_seen()
    }

    /// The model as RON text (the command line's model format).
    fn to_ron(&self) -> PyResult<String> {
        self.model.to_ron().map_err(errors::funnel)
    }

    /// A model from RON text written by `to_ron`, `save` or the command line.
    #[staticmethod]
    fn from_ron(text: &str) -> PyResult<Self> {
        FunnelModel::from_ron(text)
            .map(Self::new)
            .map_err(errors::funnel)
    }

    /// Writes the model to `path` (RON, atomically), readable by `experiments inspect`.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        errors::write_atomic(&path, &self.to_ron()?)
    }

    /// Loads a model file written by `save` or by `experiments fit`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text = errors::read_text(&path)?;
        FunnelModel::from_ron(&text).map(Self::new).map_err(|e| {
            let cause = funnel_core::error_chain(&e);
            errors::value(format!("{}: {cause}", path.display()))
        })
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyFunnelModel>()
            .is_ok_and(|o| o.try_borrow().is_ok_and(|o| o.model == self.model))
    }

    fn __repr__(&self) -> String {
        let m = &self.model;
        format!(
            "FunnelModel({} regions, {} funnels, {} experiences)",
            m.regions().len(),
            m.funnels().len(),
            m.experiences_seen()
        )
    }
}
