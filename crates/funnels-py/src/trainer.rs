//! `Trainer`: the training and evaluation loop over a Python environment object.

use std::path::PathBuf;

use funnel_core::{Skill, SkillId, StateLayout};
use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use recovery::{Step, Trainer};

use crate::convert::{Kind, to_py, vector};
use crate::env::{PyEnv, PyObserver, Shared};
use crate::errors::{self, value};
use crate::model::PyFunnelModel;
use crate::params::PyTrainerParams;
use crate::types::{PySkill, layout_arg};

/// Runs `f` inside a one-worker rayon pool whose worker is the calling thread: the Python
/// environment object is called from the thread that called `step` (signals such as Ctrl-C
/// reach it, thread-bound resources such as GL contexts keep working), and evaluations run
/// their episodes one after another (the results do not depend on the thread count). One
/// pool per calling thread, kept for the thread's lifetime.
fn on_this_thread<T>(f: impl FnOnce() -> T + Send) -> PyResult<T>
where
    T: Send,
{
    thread_local! {
        static POOL: Result<rayon::ThreadPool, String> = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .use_current_thread()
            .build()
            .map_err(|e| e.to_string());
    }
    POOL.with(|pool| match pool {
        Ok(pool) => Ok(pool.install(f)),
        Err(e) => Err(PyRuntimeError::new_err(format!(
            "cannot set up the trainer's thread pool: {e}"
        ))),
    })
}

/// A demonstration item: a goal, or a dict with `goal` and optional `gripper`.
fn demo_skill(index: usize, item: &Bound<'_, PyAny>) -> PyResult<Skill> {
    let name = format!("demonstration[{index}]");
    let (goal, gripper) = match item.cast::<pyo3::types::PyDict>() {
        Ok(d) => {
            let goal = d
                .get_item("goal")?
                .ok_or_else(|| value(format!("`{name}` is a dict without `goal`")))?;
            let gripper = d
                .get_item("gripper")?
                .map(|g| g.extract::<Option<f64>>())
                .transpose()?;
            (vector(&goal, &name, None, Kind::Real)?, gripper.flatten())
        }
        Err(_) => (vector(item, &name, None, Kind::Real)?, None),
    };
    Ok(Skill {
        id: SkillId(index as u32),
        goal,
        gripper,
    })
}

fn env_layout(env: &Bound<'_, PyAny>) -> PyResult<StateLayout> {
    let layout = env.call_method0("layout").map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyAttributeError>(env.py()) {
            PyTypeError::new_err(
                "the environment needs the methods layout(), reset(seed) and execute(skill)",
            )
        } else {
            e
        }
    })?;
    layout_arg(&layout)
}

/// A training run: exploration with the demonstration, the initial model, training
/// episodes with recovery skills, and frozen evaluations at the checkpoints, driven by a
/// Python environment object. Results are identical to the Rust trainer's for the same
/// environment behaviour, and identical after `save` / `load` at any step.
#[pyclass(name = "Trainer", module = "funnels")]
pub struct PyTrainer(Trainer);

impl PyTrainer {
    fn step_inner(
        &mut self,
        env: &Bound<'_, PyAny>,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Step> {
        if self.0.next_step() == Step::Done {
            return Ok(Step::Done);
        }
        let shared = Shared::new(
            env.clone().unbind(),
            progress.map(|p| p.clone().unbind()),
            env_layout(env)?,
        );
        let backup = self.0.clone();
        let trainer = &mut self.0;
        let result = on_this_thread(|| {
            let mut env = PyEnv(shared.clone());
            let factory = || Ok(PyEnv(shared.clone()));
            let mut observer = PyObserver(shared.clone());
            trainer.step(&mut env, &factory, &mut observer)
        })?;
        if let Some(e) = shared.take_error() {
            self.0 = backup;
            return Err(e);
        }
        result.map_err(errors::recovery)
    }
}

#[pymethods]
impl PyTrainer {
    #[new]
    fn new(params: &Bound<'_, PyAny>, demonstration: &Bound<'_, PyAny>) -> PyResult<Self> {
        let config = match params.cast::<PyTrainerParams>() {
            Ok(p) => p.get().0.clone(),
            Err(_) => PyTrainerParams::new(Some(params), None)?.0,
        };
        let skills: PyResult<Vec<Skill>> = demonstration
            .try_iter()
            .map_err(|_| PyTypeError::new_err("`demonstration` must be a sequence of goals"))?
            .enumerate()
            .map(|(k, item)| demo_skill(k, &item?))
            .collect();
        Trainer::new(config, skills?)
            .map(Self)
            .map_err(errors::recovery)
    }

    /// Runs the next unit of work on `env` and returns what it was (a dict, see `next_step`).
    /// `progress`, if given, is called with every event (a dict with `event` and `data`).
    /// An exception raised by `env` or `progress` propagates and leaves the trainer as it
    /// was before the call.
    #[pyo3(signature = (env, progress = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        env: &Bound<'_, PyAny>,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let step = self.step_inner(env, progress)?;
        to_py(py, &step)
    }

    /// Runs the rest of the run; with `save_path`, saves the run state there (atomically)
    /// after every step, so an interrupted run resumes with `Trainer.load(save_path)`.
    #[pyo3(signature = (env, progress = None, save_path = None))]
    fn run(
        &mut self,
        env: &Bound<'_, PyAny>,
        progress: Option<&Bound<'_, PyAny>>,
        save_path: Option<PathBuf>,
    ) -> PyResult<()> {
        while self.step_inner(env, progress)? != Step::Done {
            if let Some(path) = &save_path {
                self.save(path.clone())?;
            }
        }
        Ok(())
    }

    /// What `step` will do next, e.g. `{"Explore": {"episode": 0}}`, `"FitInitialModel"`,
    /// `"EvaluateDemonstration"`, `{"Evaluate": {"checkpoint": 0}}`, `{"Train": {...}}`,
    /// `"Done"`.
    #[getter]
    fn next_step(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_py(py, &self.0.next_step())
    }

    /// Whether the run is complete.
    #[getter]
    fn done(&self) -> bool {
        self.0.next_step() == Step::Done
    }

    /// The run's parameters.
    #[getter]
    fn params(&self) -> PyTrainerParams {
        PyTrainerParams(self.0.config().clone())
    }

    /// A copy of the current model (`None` before the initial fit).
    #[getter]
    fn model(&self) -> Option<PyFunnelModel> {
        self.0.model().cloned().map(PyFunnelModel::new)
    }

    /// A copy of the model to run the robot with once the run is done: the model the last
    /// checkpoint deployed with validation, else the current model (`None` before the first
    /// checkpoint).
    #[getter]
    fn deployed_model(&self) -> Option<PyFunnelModel> {
        self.0.deployed_model().cloned().map(PyFunnelModel::new)
    }

    /// The skill library: demonstrated skills, then generated ones.
    #[getter]
    fn skills(&self) -> Vec<PySkill> {
        let library = self.0.library();
        library
            .skills()
            .iter()
            .map(|s| PySkill {
                skill: s.clone(),
                origin: library.origin(s.id).cloned(),
            })
            .collect()
    }

    /// Every experience so far as arrays (the arguments of `FunnelModel.fit`).
    fn experiences<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        crate::log::to_arrays(py, self.0.experiences())
    }

    /// Records of the exploration episodes (dicts).
    #[getter]
    fn exploration(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_py(py, &self.0.exploration())
    }

    /// Records of the training episodes (dicts).
    #[getter]
    fn training(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_py(py, &self.0.training())
    }

    /// The checkpoints so far: dicts with `index`, `training_episodes`, `skills`,
    /// `regions`, `success_rate` and the `evaluation`'s episodes (of the model the checkpoint
    /// deployed), `validation` (the fitted model's validation episodes, or `None`),
    /// `validation_success_rate` (or `None`), `deployed` (the checkpoint whose model it
    /// deployed) and `robot_cost` (what the robot executed up to it: `exploration`,
    /// `training` and `validation` episodes, `probes`, `robot_time_s`).
    #[getter]
    fn checkpoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for c in self.0.checkpoints() {
            let cost = self.0.robot_cost(c.index).unwrap_or_default();
            out.append(checkpoint_dict(py, c, &cost)?)?;
        }
        Ok(out)
    }

    /// The demonstration's success rate on the evaluation episodes (`None` until evaluated).
    #[getter]
    fn demonstration_success(&self) -> Option<f64> {
        self.0.demonstration_baseline().map(|e| e.success_rate())
    }

    /// The demonstration baseline: the evaluation of the demonstrated sequence run open loop
    /// on the evaluation episodes (a dict with its `episodes` and `success_rate`), `None`
    /// until evaluated.
    #[getter]
    fn demonstration_baseline<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(e) = self.0.demonstration_baseline() else {
            return Ok(None);
        };
        let d = to_py(py, e)?.into_bound(py);
        d.set_item("success_rate", e.success_rate())?;
        Ok(Some(d))
    }

    /// The skill library as RON (the Rust `SkillLibrary::to_ron`, the `library.ron` of an
    /// `experiments` run folder): every skill with its origin, source and target regions,
    /// rule and episode.
    fn library_ron(&self) -> PyResult<String> {
        self.0.library().to_ron().map_err(errors::recovery)
    }

    /// (training episodes, success rate) per checkpoint.
    fn success_curve(&self) -> Vec<(usize, f64)> {
        self.0.success_curve()
    }

    /// Writes the whole run state to `path` (RON, atomically); `Trainer.load` resumes it.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let text = self.0.save().map_err(errors::recovery)?;
        errors::write_atomic(&path, &text)
    }

    /// Loads a run written by `save` (or by the Rust `Trainer::save`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text = errors::read_text(&path)?;
        Trainer::load(&text).map(Self).map_err(|e| {
            let cause = funnel_core::error_chain(&e);
            value(format!("{}: {cause}", path.display()))
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "Trainer(next={:?}, skills={}, experiences={})",
            self.0.next_step(),
            self.0.library().len(),
            self.0.experiences().len()
        )
    }
}

/// The seed the trainer hands to the environment's `reset` for episode `episode` of `phase`
/// in the run with seed `run` (the Rust `recovery::environment_seed`): `phase` is
/// `"exploration"`, `"training"`, `"evaluation"` (every checkpoint's evaluation and the
/// demonstration baseline share these seeds) or `"validation"`. A tool that runs episodes on
/// its own (a baseline, a replay) sees the very same initial states and noise.
#[pyfunction]
pub fn environment_seed(run: u64, phase: &str, episode: usize) -> PyResult<u64> {
    let phase = match phase {
        "exploration" => recovery::Phase::Exploration,
        "training" => recovery::Phase::Training,
        "evaluation" => recovery::Phase::Evaluation { checkpoint: 0 },
        "validation" => recovery::Phase::Validation { checkpoint: 0 },
        other => {
            return Err(value(format!(
                "phase = {other:?}: must be \"exploration\", \"training\", \"evaluation\" or \"validation\""
            )));
        }
    };
    Ok(recovery::environment_seed(run, phase, episode))
}

/// A checkpoint as `Trainer.checkpoints` and the `checkpoint_evaluated` event give it.
pub(crate) fn checkpoint_dict<'py>(
    py: Python<'py>,
    c: &recovery::Checkpoint,
    cost: &recovery::RobotCost,
) -> PyResult<Bound<'py, PyAny>> {
    let d = to_py(py, c)?.into_bound(py);
    d.set_item("success_rate", c.evaluation.success_rate())?;
    let validation = c.validation.as_ref().map(|v| v.success_rate());
    d.set_item("validation_success_rate", validation)?;
    d.set_item("deployed", c.deployed_checkpoint())?;
    d.set_item("robot_cost", to_py(py, cost)?)?;
    Ok(d)
}
