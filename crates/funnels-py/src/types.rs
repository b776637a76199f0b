//! The plain data the environment protocol exchanges: layouts, states, skills, transitions.

use funnel_core::{AugmentedState, Skill, StateLayout, Terminal, Transition};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use recovery::SkillOrigin;

use crate::convert::{Kind, finite, to_numpy, vector};
use crate::errors::value;

/// Dimensions of the parts of a state: `pose`, `object` and `mode` entries.
#[pyclass(name = "StateLayout", module = "funnels", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyStateLayout(pub StateLayout);

#[pymethods]
impl PyStateLayout {
    #[new]
    #[pyo3(signature = (pose, object = 0, mode = 0))]
    fn new(pose: usize, object: usize, mode: usize) -> PyResult<Self> {
        if pose == 0 {
            return Err(value(
                "StateLayout: `pose` must be >= 1 (skill goals live there)",
            ));
        }
        // Refused here, where it is made, not when a model is first fitted.
        let total = pose.saturating_add(object).saturating_add(mode);
        if total > funnel_core::MAX_STATE_DIM {
            return Err(value(format!(
                "StateLayout(pose={pose}, object={object}, mode={mode}): {total} entries, at most \
                 {} (funnel_core::MAX_STATE_DIM: every region holds a full covariance of the \
                 state's size)",
                funnel_core::MAX_STATE_DIM
            )));
        }
        Ok(Self(StateLayout { pose, object, mode }))
    }

    /// Pose entries.
    #[getter]
    fn pose(&self) -> usize {
        self.0.pose
    }

    /// Object entries.
    #[getter]
    fn object(&self) -> usize {
        self.0.object
    }

    /// Contact-mode entries.
    #[getter]
    fn mode(&self) -> usize {
        self.0.mode
    }

    /// Total entries of a flat state `[pose, object, mode]`.
    #[getter]
    fn dim(&self) -> usize {
        dim(self.0)
    }

    fn __repr__(&self) -> String {
        let l = self.0;
        format!(
            "StateLayout(pose={}, object={}, mode={})",
            l.pose, l.object, l.mode
        )
    }
}

/// Entries of a flat state `[pose, object, mode]`.
pub fn dim(l: StateLayout) -> usize {
    l.pose + l.object + l.mode
}

/// A layout argument: a `StateLayout` or a `(pose, object, mode)` tuple.
pub fn layout_arg(obj: &Bound<'_, PyAny>) -> PyResult<StateLayout> {
    if let Ok(l) = obj.cast::<PyStateLayout>() {
        return Ok(l.get().0);
    }
    let (pose, object, mode): (usize, usize, usize) = obj.extract().map_err(|_| {
        PyTypeError::new_err(
            "`layout` must be a funnels.StateLayout or a (pose, object, mode) tuple of \
             non-negative integers",
        )
    })?;
    PyStateLayout::new(pose, object, mode).map(|l| l.0)
}

/// An augmented state `z = <s, o_m>`: end-effector `pose`, `object` coordinates, and the
/// contact-mode observation `mode` (`o_m = diag(A)` of a probe).
#[pyclass(name = "AugmentedState", module = "funnels", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyAugmentedState(pub AugmentedState);

#[pymethods]
impl PyAugmentedState {
    #[new]
    #[pyo3(signature = (pose, object = None, mode = None))]
    fn new(
        pose: &Bound<'_, PyAny>,
        object: Option<&Bound<'_, PyAny>>,
        mode: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let part = |o: Option<&Bound<'_, PyAny>>, name: &str| match o {
            Some(o) => vector(o, name, None, Kind::Real),
            None => Ok(Vec::new()),
        };
        let state = AugmentedState::new(
            vector(pose, "pose", None, Kind::Real)?,
            part(object, "object")?,
            part(mode, "mode")?,
        );
        Ok(Self(state))
    }

    /// End-effector pose (cm in the task frame), float64 array.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_numpy(py, &self.0.pose)
    }

    /// Object coordinates, float64 array.
    #[getter]
    fn object<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_numpy(py, &self.0.object)
    }

    /// Contact-mode observation, float64 array.
    #[getter]
    fn mode<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_numpy(py, &self.0.mode)
    }

    /// The layout of this state.
    #[getter]
    fn layout(&self) -> PyStateLayout {
        PyStateLayout(self.0.layout())
    }

    /// The flat state `[pose, object, mode]`.
    fn to_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut flat = Vec::new();
        self.0.features_into(true, &mut flat);
        to_numpy(py, &flat)
    }

    fn __repr__(&self) -> String {
        let s = &self.0;
        format!(
            "AugmentedState(pose={:?}, object={:?}, mode={:?})",
            s.pose, s.object, s.mode
        )
    }
}

/// A state argument: an `AugmentedState` or a flat `[pose, object, mode]` array, checked
/// against `layout` (and, with `check_finite`, for NaN).
pub fn state_arg(
    obj: &Bound<'_, PyAny>,
    layout: StateLayout,
    name: &str,
    check_finite: bool,
) -> PyResult<AugmentedState> {
    let state = match obj.cast::<PyAugmentedState>() {
        Ok(s) => s.get().0.clone(),
        Err(_) => split(&vector(obj, name, Some(dim(layout)), Kind::Real)?, layout),
    };
    if state.layout() != layout {
        let l = state.layout();
        return Err(value(format!(
            "`{name}` has layout (pose={}, object={}, mode={}), expected (pose={}, object={}, \
             mode={})",
            l.pose, l.object, l.mode, layout.pose, layout.object, layout.mode
        )));
    }
    if check_finite {
        finite(name, &state.pose)?;
        finite(name, &state.object)?;
        finite(name, &state.mode)?;
    }
    Ok(state)
}

/// A flat `[pose, object, mode]` row as a state.
pub fn split(row: &[f64], l: StateLayout) -> AugmentedState {
    AugmentedState::new(
        row[..l.pose].to_vec(),
        row[l.pose..l.pose + l.object].to_vec(),
        row[l.pose + l.object..dim(l)].to_vec(),
    )
}

/// A straight-line Cartesian skill: its `id`, `goal` pose, optional `gripper` command and
/// where it came from (`origin`, from the run's skill library; unknown, `None`, for the skill
/// an environment's `execute` receives).
#[pyclass(name = "Skill", module = "funnels", frozen)]
#[derive(Clone)]
pub struct PySkill {
    /// The skill.
    pub skill: Skill,
    /// Its origin in the library, if known.
    pub origin: Option<SkillOrigin>,
}

#[pymethods]
impl PySkill {
    /// Identifier (demonstrated skills are 0, 1, ... in order).
    #[getter]
    fn id(&self) -> u32 {
        self.skill.id.0
    }

    /// Goal pose in the task frame, float64 array.
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_numpy(py, &self.skill.goal)
    }

    /// Gripper command, or `None` to keep the gripper as it is.
    #[getter]
    fn gripper(&self) -> Option<f64> {
        self.skill.gripper
    }

    /// Whether the skill was demonstrated (else the recovery heuristic generated it); `None`
    /// where the origin is unknown.
    #[getter]
    fn demonstrated(&self) -> Option<bool> {
        let demonstrated = |o: &SkillOrigin| matches!(o, SkillOrigin::Demonstration { .. });
        self.origin.as_ref().map(demonstrated)
    }

    /// Where the skill came from, as a dict, or `None` where it is unknown.
    #[getter]
    fn origin(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        crate::convert::to_py(py, &self.origin)
    }

    fn __repr__(&self) -> String {
        let s = &self.skill;
        format!(
            "Skill(id={}, goal={:?}, gripper={:?})",
            s.id.0, s.goal, s.gripper
        )
    }
}

/// What executing one skill produced: the next state (probed), reward, duration (s),
/// distance (cm) and `terminal` (`None`, `"goal"` or `"timeout"`).
#[pyclass(name = "Transition", module = "funnels", frozen)]
#[derive(Clone)]
pub struct PyTransition(pub Transition);

#[pymethods]
impl PyTransition {
    #[new]
    #[pyo3(signature = (next, reward, duration, distance = 0.0, terminal = None))]
    fn new(
        next: &Bound<'_, PyAny>,
        reward: f64,
        duration: f64,
        distance: f64,
        terminal: Option<&str>,
    ) -> PyResult<Self> {
        let next = match next.cast::<PyAugmentedState>() {
            Ok(s) => s.get().0.clone(),
            Err(_) => {
                return Err(PyTypeError::new_err(
                    "Transition: `next` must be a funnels.AugmentedState",
                ));
            }
        };
        Ok(Self(Transition {
            next,
            reward,
            duration,
            distance,
            terminal: terminal_arg(terminal)?,
        }))
    }

    /// The state after the skill.
    #[getter]
    fn next(&self) -> PyAugmentedState {
        PyAugmentedState(self.0.next.clone())
    }

    /// Reward `r = -d - [s' not in G] dt`.
    #[getter]
    fn reward(&self) -> f64 {
        self.0.reward
    }

    /// Duration, probing included, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.0.duration
    }

    /// Distance travelled, cm.
    #[getter]
    fn distance(&self) -> f64 {
        self.0.distance
    }

    /// `None`, `"goal"` or `"timeout"`.
    #[getter]
    fn terminal(&self) -> Option<&'static str> {
        terminal_name(self.0.terminal)
    }

    fn __repr__(&self) -> String {
        let t = &self.0;
        format!(
            "Transition(reward={}, duration={}, distance={}, terminal={:?})",
            t.reward, t.duration, t.distance, t.terminal
        )
    }
}

/// `None`, `"goal"` or `"timeout"` as a terminal.
pub fn terminal_arg(t: Option<&str>) -> PyResult<Option<Terminal>> {
    match t {
        None => Ok(None),
        Some("goal") => Ok(Some(Terminal::Goal)),
        Some("timeout") => Ok(Some(Terminal::Timeout)),
        Some(other) => Err(value(format!(
            "`terminal` = {other:?}: expected None, \"goal\" or \"timeout\""
        ))),
    }
}

/// A terminal's name.
pub fn terminal_name(t: Option<Terminal>) -> Option<&'static str> {
    t.map(|t| match t {
        Terminal::Goal => "goal",
        Terminal::Timeout => "timeout",
    })
}
