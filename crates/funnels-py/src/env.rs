//! A Python object as a [`SkillEnvironment`], and a Python callable as an [`Observer`].
//!
//! The first exception a Python call raises (other than [`SkillFailure`]) is kept; every
//! later call fails at once without entering Python, so the Rust step ends quickly, and
//! the trainer restores its state and re-raises that exception.

use std::sync::{Arc, Mutex, PoisonError};

use funnel_core::{AugmentedState, Skill, SkillEnvironment, StateLayout, Transition};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use recovery::{Event, Observer};

use crate::convert::to_py;
use crate::errors::SkillFailure;
use crate::types::{PyAugmentedState, PySkill, PyTransition};

/// What the environment adapter and the observer share.
pub struct Shared {
    env: Py<PyAny>,
    progress: Option<Py<PyAny>>,
    layout: StateLayout,
    error: Mutex<Option<PyErr>>,
}

impl Shared {
    /// Shared state for one step.
    pub fn new(env: Py<PyAny>, progress: Option<Py<PyAny>>, layout: StateLayout) -> Arc<Self> {
        Arc::new(Self {
            env,
            progress,
            layout,
            error: Mutex::new(None),
        })
    }

    fn failed(&self) -> bool {
        self.error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .is_some()
    }

    fn keep(&self, e: PyErr) {
        let mut slot = self.error.lock().unwrap_or_else(PoisonError::into_inner);
        slot.get_or_insert(e);
    }

    /// The exception a Python call raised, if any.
    pub fn take_error(&self) -> Option<PyErr> {
        self.error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take()
    }
}

/// The error a Python environment call reports to the Rust loop.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct EnvError(String);

/// A Python environment object (`layout()`, `reset(seed)`, `execute(skill)`).
#[derive(Clone)]
pub struct PyEnv(pub Arc<Shared>);

impl PyEnv {
    fn call<T>(&self, f: impl FnOnce(&Bound<'_, PyAny>) -> PyResult<T>) -> Result<T, EnvError> {
        if self.0.failed() {
            return Err(EnvError(
                "aborted after an exception in the environment".into(),
            ));
        }
        Python::attach(|py| match f(self.0.env.bind(py)) {
            Ok(v) => Ok(v),
            Err(e) if e.is_instance_of::<SkillFailure>(py) => Err(EnvError(e.to_string())),
            Err(e) => {
                let message = e.to_string();
                self.0.keep(e);
                Err(EnvError(message))
            }
        })
    }
}

/// The state a Python `reset` returned.
fn state_of(out: &Bound<'_, PyAny>, layout: StateLayout, what: &str) -> PyResult<AugmentedState> {
    let s = out.cast::<PyAugmentedState>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{what} must return a funnels.AugmentedState, got {}",
            out.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))
    })?;
    let state = s.get().0.clone();
    check_layout(&state, layout, what)?;
    Ok(state)
}

fn check_layout(state: &AugmentedState, layout: StateLayout, what: &str) -> PyResult<()> {
    let l = state.layout();
    if l != layout {
        return Err(PyTypeError::new_err(format!(
            "{what} returned a state with layout (pose={}, object={}, mode={}); the \
             environment's layout() is (pose={}, object={}, mode={})",
            l.pose, l.object, l.mode, layout.pose, layout.object, layout.mode
        )));
    }
    Ok(())
}

impl SkillEnvironment for PyEnv {
    type Error = EnvError;

    fn layout(&self) -> StateLayout {
        self.0.layout
    }

    fn reset(&mut self, seed: u64) -> Result<AugmentedState, EnvError> {
        let layout = self.0.layout;
        self.call(|env| state_of(&env.call_method1("reset", (seed,))?, layout, "reset()"))
    }

    fn execute(&mut self, skill: &Skill) -> Result<Transition, EnvError> {
        let layout = self.0.layout;
        self.call(|env| {
            let skill = PySkill {
                skill: skill.clone(),
                origin: None,
            };
            let out = env.call_method1("execute", (skill,))?;
            let t = out
                .cast::<PyTransition>()
                .map_err(|_| PyTypeError::new_err("execute() must return a funnels.Transition"))?;
            let t = t.get().0.clone();
            check_layout(&t.next, layout, "execute()")?;
            Ok(t)
        })
    }
}

/// Reports a run's events to a Python callable as dicts.
pub struct PyObserver(pub Arc<Shared>);

fn event_dict<'py>(py: Python<'py>, event: &Event<'_>) -> PyResult<Option<Bound<'py, PyAny>>> {
    let (kind, body) = match event {
        Event::StepStarted { step } => ("step_started", to_py(py, step)?),
        Event::EpisodeFinished { record } => ("episode_finished", to_py(py, record)?),
        Event::SkillGenerated { skill, origin, .. } => (
            "skill_generated",
            PySkill {
                skill: (*skill).clone(),
                origin: Some((*origin).clone()),
            }
            .into_pyobject(py)?
            .into_any()
            .unbind(),
        ),
        Event::ModelUpdated { report, .. } => ("model_updated", to_py(py, report)?),
        Event::CheckpointEvaluated { checkpoint, cost } => (
            "checkpoint_evaluated",
            crate::trainer::checkpoint_dict(py, checkpoint, cost)?.unbind(),
        ),
        Event::DemonstrationEvaluated { evaluation } => {
            // The same dict as `Trainer.demonstration_baseline`.
            let d = to_py(py, *evaluation)?.into_bound(py);
            d.set_item("success_rate", evaluation.success_rate())?;
            ("demonstration_evaluated", d.unbind())
        }
        _ => return Ok(None),
    };
    let d = PyDict::new(py);
    d.set_item("event", kind)?;
    d.set_item("data", body)?;
    Ok(Some(d.into_any()))
}

impl Observer for PyObserver {
    fn observe(&mut self, event: &Event<'_>) {
        let Some(progress) = &self.0.progress else {
            return;
        };
        if self.0.failed() {
            return;
        }
        let result = Python::attach(|py| {
            if let Some(d) = event_dict(py, event)? {
                progress.bind(py).call1((d,))?;
            }
            Ok::<_, PyErr>(())
        });
        if let Err(e) = result {
            self.0.keep(e);
        }
    }
}
