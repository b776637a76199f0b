//! `GreedyPolicy`: the deployed policy, with its episode's memory.

use funnel_core::{FunnelModel, GreedyPolicy, SkillId};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;
use crate::model::{PyFunnelModel, values_dict};
use crate::types::state_arg;

/// The policy the trainer evaluates and deploys: at each state the skill of the largest
/// greedy value the model's gate allows, a skill this episode already chose from the current
/// region valued by its retry value. `FunnelModel.policy()` makes one; `reset()` starts an
/// episode, `select(z)` returns the skill to run at `z` and counts it as a try.
#[pyclass(name = "GreedyPolicy", module = "funnels")]
pub struct PyGreedyPolicy {
    policy: GreedyPolicy<FunnelModel>,
}

impl PyGreedyPolicy {
    /// The policy of `model`, at the start of an episode.
    pub fn new(model: FunnelModel) -> Self {
        Self {
            policy: GreedyPolicy::new(model),
        }
    }
}

#[pymethods]
impl PyGreedyPolicy {
    /// Forgets the episode's tries: call it before every episode.
    fn reset(&mut self) {
        self.policy.reset();
    }

    /// The skill to run at `z` (a flat `[pose, object, mode]` array or an AugmentedState),
    /// counted as one more try of it from `z`'s region; `None` if the model has no funnels.
    fn select(&mut self, z: &Bound<'_, PyAny>) -> PyResult<Option<u32>> {
        let z = state_arg(z, self.policy.model().layout(), "z", true)?;
        let s = self.policy.select(&z).map_err(errors::funnel)?;
        Ok(s.map(|s| s.0))
    }

    /// The values `select` ranks at `z`, {skill id: value} (the tries are not changed).
    fn values<'py>(
        &mut self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let z = state_arg(z, self.policy.model().layout(), "z", true)?;
        let v = self.policy.values(&z).map_err(errors::funnel)?;
        values_dict(py, v)
    }

    /// How often this episode chose `skill` from `region`.
    fn tries(&self, region: usize, skill: u32) -> usize {
        self.policy.tries(region, SkillId(skill))
    }

    /// The model it ranks skills with (a copy).
    #[getter]
    fn model(&self) -> PyFunnelModel {
        PyFunnelModel::new(self.policy.model().clone())
    }

    fn __repr__(&self) -> String {
        let m = self.policy.model();
        format!(
            "GreedyPolicy({} regions, {} funnels)",
            m.regions().len(),
            m.funnels().len()
        )
    }
}
