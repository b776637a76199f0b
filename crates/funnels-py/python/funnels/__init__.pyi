"""Robust manipulation from multimodal transition models (funnels) and recovery skills.

The Rust core of the framework for Python: the funnel model (`FunnelModel`), its
hyperparameters (`FunnelParams`, `TrainerParams`), the contact probe's fit
(`contact_modes`) and the training loop with recovery skills (`Trainer`) driven by a Python
environment object. Units as in the Rust crates: positions in cm in the task frame,
durations in seconds, contact modes dimensionless. Documentation: docs/PYTHON.md.

Every bad input raises a Python exception: `ValueError` for a bad value (the message names
the field or argument), `TypeError` for a wrong type or dtype, `OSError` for files.
"""

from os import PathLike
from typing import Any, Callable, Literal, Mapping, Protocol, Sequence, TypeAlias

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike: TypeAlias = npt.ArrayLike
FloatArray: TypeAlias = npt.NDArray[np.float64]
StrPath: TypeAlias = str | PathLike[str]
State: TypeAlias = "AugmentedState | ArrayLike"
Event: TypeAlias = dict[str, Any]

class SkillFailure(Exception):
    """Raise it in an environment's `reset` or `execute` to end the episode as a recorded
    failure (a diverged simulation, a robot fault), as a Rust environment's error does.
    Any other exception aborts `Trainer.step` and reaches its caller."""

class StateLayout:
    """Dimensions of the parts of a state: `pose`, `object` and `mode` entries."""

    def __init__(self, pose: int, object: int = 0, mode: int = 0) -> None:
        """`pose` >= 1 (skill goals live in pose space)."""
    @property
    def pose(self) -> int:
        """End-effector pose entries (the skill-goal space)."""
    @property
    def object(self) -> int:
        """Object coordinates."""
    @property
    def mode(self) -> int:
        """Contact-mode entries."""
    @property
    def dim(self) -> int:
        """Entries of a flat state `[pose, object, mode]`."""

class AugmentedState:
    """The augmented state `z = <s, o_m>` of the paper: end-effector `pose` (cm, task
    frame), `object` coordinates, and the contact-mode observation `mode` (`diag(A)`)."""

    def __init__(
        self, pose: ArrayLike, object: ArrayLike | None = None, mode: ArrayLike | None = None
    ) -> None: ...
    @property
    def pose(self) -> FloatArray: ...
    @property
    def object(self) -> FloatArray: ...
    @property
    def mode(self) -> FloatArray: ...
    @property
    def layout(self) -> StateLayout: ...
    def to_array(self) -> FloatArray:
        """The flat state `[pose, object, mode]`."""

class Skill:
    """A straight-line Cartesian skill, as the trainer hands it to `execute`."""

    @property
    def id(self) -> int:
        """Identifier; demonstrated skills are 0, 1, ... in order."""
    @property
    def goal(self) -> FloatArray:
        """Goal pose in the task frame (cm), before the environment's action noise."""
    @property
    def gripper(self) -> float | None:
        """Gripper command, or `None` to keep the gripper as it is."""
    @property
    def demonstrated(self) -> bool | None:
        """Whether it is a demonstrated skill (else a generated recovery skill); `None` for
        the skill `execute` receives, whose origin is not passed."""
    @property
    def origin(self) -> dict[str, Any] | None:
        """Where it came from, as the run's skill library records it:
        `{"Demonstration": {"index": k}}` or
        `{"Recovery": {"from_region", "to_region", "rule", "episode"}}`; `None` for the skill
        `execute` receives."""

class Transition:
    """What executing one skill produced (the return value of `execute`)."""

    def __init__(
        self,
        next: AugmentedState,
        reward: float,
        duration: float,
        distance: float = 0.0,
        terminal: Literal["goal", "timeout"] | None = None,
    ) -> None:
        """`next`: the state after the skill, probed; `reward`: `-d - [s' not in G] dt`;
        `duration`: seconds, probing included; `distance`: cm travelled; `terminal`:
        `"goal"` if `next` is in the goal region, `"timeout"` once the time limit ran out."""
    @property
    def next(self) -> AugmentedState: ...
    @property
    def reward(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def distance(self) -> float: ...
    @property
    def terminal(self) -> Literal["goal", "timeout"] | None: ...

class FunnelParams:
    """Hyperparameters of funnel learning and value fitting, validated by the Rust
    `FunnelParams::check` (docs/MODEL.md documents every field). The recovery heuristic's
    `successor_threshold` and `p_gen` are `TrainerParams` fields; passing them here raises
    `ValueError` saying so.

    `FunnelParams(eps_s=2.0)` or `FunnelParams({"eps_s": 2.0})`; unset fields keep the
    paper's defaults. Enum fields take their Rust names: `q_update` `"PerSample"` or
    `"TargetAverage"`; `gate` `"Literal"` or `"Region"`. A bad value raises `ValueError`
    naming the field; so does a retired field (measured and not adopted, docs/DECISIONS.md)
    set to anything but the value the learner now always uses. Fields are attributes
    (`params.gamma`)."""

    eps_s: float
    eps_phi: float
    min_samples: int
    use_contact_modes: bool
    mode_distance_weight: float
    cov_floor_pose: float
    cov_floor_mode: float
    gamma: float
    alpha: float
    tolerance: float
    max_sweeps: int
    q_update: str
    gate: str
    novelty: bool
    novelty_quantile: float
    novelty_var_pose: float
    novelty_var_mode: float
    temperature: float
    greedy_prior_count: float
    greedy_retry_values: int  # retry values per funnel, 0 to 16 (default 1); 0 turns them off

    def __init__(self, values: Mapping[str, Any] | FunnelParams | None = None, **kwargs: Any) -> None: ...
    def replace(self, **kwargs: Any) -> FunnelParams:
        """A copy with the given fields changed, validated again."""
    def to_dict(self) -> dict[str, Any]:
        """Every field."""
    def to_ron(self) -> str:
        """The parameters as RON: the command line's `--config` file format."""

class TrainerParams:
    """Everything a training run needs, validated by the Rust `TrainerParams::check`:
    `funnel` (a `FunnelParams` or a dict of its fields), `seed`, `exploration_episodes`,
    `training_episodes`, `checkpoint_every`, `evaluation_episodes`,
    `evaluate_demonstration`, `max_steps`, `successor_threshold` (the successor threshold
    `h`, paper 0.1), `p_gen` (the probability per skill selection of generating a recovery
    skill, paper 0.1), `reuse_radius` (cm or `None`),
    `validation_episodes` (validation episodes per checkpoint that decide whether it deploys
    its newly fitted model or keeps the one deployed so far; 0 deploys every new model). A bad value
    raises `ValueError` naming the field; the repr is a valid constructor call."""

    seed: int
    exploration_episodes: int
    training_episodes: int
    checkpoint_every: int
    evaluation_episodes: int
    evaluate_demonstration: bool
    max_steps: int
    successor_threshold: float
    p_gen: float
    reuse_radius: float | None
    validation_episodes: int

    def __init__(self, values: Mapping[str, Any] | None = None, **kwargs: Any) -> None: ...
    @property
    def funnel(self) -> FunnelParams: ...
    def replace(self, **kwargs: Any) -> TrainerParams:
        """A copy with the given fields changed, validated again."""
    def to_dict(self) -> dict[str, Any]:
        """Every field (`funnel` as a nested dict)."""

class FunnelModel:
    """The learned multimodal transition model: regions (input Gaussians), funnels
    (region, skill) with rewards and values, and the policy over them.

    A query state `z` is an `AugmentedState` or a flat float array `[pose, object, mode]`
    of length `layout.dim`; a wrong length or a NaN raises `ValueError`."""

    @staticmethod
    def fit(
        z: ArrayLike,
        a: ArrayLike,
        r: ArrayLike,
        z_next: ArrayLike,
        done: ArrayLike,
        layout: StateLayout | tuple[int, int, int],
        params: FunnelParams | Mapping[str, Any] | None = None,
        *,
        timeout: ArrayLike | None = None,
        duration: ArrayLike | None = None,
    ) -> FunnelModel:
        """Learns a model from `n` experiences `<z, a, r, z'>`: `z` and `z_next` `(n,
        layout.dim)` real arrays, `a` `(n,)` integer skill ids, `r` `(n,)` rewards, `done`
        `(n,)` booleans (the goal was reached), `timeout` `(n,)` booleans (the time limit
        ended the episode; default none), `duration` `(n,)` seconds (default 0). The same
        computation as Rust's `FunnelModel::fit`, with identical results."""
    @staticmethod
    def fit_log(path: StrPath, params: FunnelParams | Mapping[str, Any] | None = None) -> FunnelModel:
        """Learns a model from an experience log the command line reads (`experiments fit
        --experiences`): CSV with the documented header, or RON if the name ends in `.ron`."""
    def update(
        self,
        z: ArrayLike,
        a: ArrayLike,
        r: ArrayLike,
        z_next: ArrayLike,
        done: ArrayLike,
        *,
        timeout: ArrayLike | None = None,
        duration: ArrayLike | None = None,
    ) -> dict[str, Any]:
        """Updates the model with all experiences so far (the data it was fitted on,
        possibly longer) and returns the update's report; on error it is unchanged."""
    @property
    def fit_report(self) -> dict[str, Any] | None:
        """What the fit or update that made this model did (`None` when loaded)."""
    def greedy(self, z: State) -> int | None:
        """The greedy skill at `z` (`None` if the model has no funnels) by first-try values:
        the deployed policy's first choice in an episode. To run the robot, use `policy()`,
        which remembers the episode's tries as the trainer's evaluation does."""
    def policy(self) -> GreedyPolicy:
        """The deployed policy over (a copy of) this model, at the start of an episode."""
    def sample(self, z: State, seed: int) -> int | None:
        """A skill from the softmax policy at `z`, drawn from a ChaCha8 stream seeded by
        `seed` (the same draw as Rust with `ChaCha8Rng::seed_from_u64(seed)`)."""
    def q_values(self, z: State) -> dict[int, float]:
        """`Q(z, a)` for every skill the gate allows at `z`."""
    def greedy_values(self, z: State) -> dict[int, float]:
        """The values the greedy policy ranks at `z` (pessimistic, see
        `greedy_prior_count`)."""
    def current_region(self, z: State) -> int:
        """`argmax_r phi_r(z)`."""
    def region_log_densities(self, z: State) -> FloatArray:
        """`ln phi_r(z)` for every region."""
    def regions(self) -> list[dict[str, Any]]:
        """Every region: `mean` (d,), `cov` (d, d), `origin` (`"clustered"` with `samples`
        or `"novel"` with `experience`)."""
    def funnels(self) -> list[dict[str, Any]]:
        """Every funnel: `region`, `skill`, `reward`, `q`, `q_greedy` (None without greedy
        values) and `q_retries` (empty without retry values, `greedy_retry_values`)."""
    def skills(self) -> list[int]:
        """Skill ids with at least one funnel, ascending."""
    @property
    def layout(self) -> StateLayout: ...
    @property
    def params(self) -> FunnelParams: ...
    @property
    def experiences_seen(self) -> int: ...
    def to_ron(self) -> str:
        """The model as RON text: the command line's model format."""
    @staticmethod
    def from_ron(text: str) -> FunnelModel: ...
    def save(self, path: StrPath) -> None:
        """Writes the model (RON, atomically); `experiments inspect` reads it."""
    @staticmethod
    def load(path: StrPath) -> FunnelModel:
        """Loads a model written by `save` or by `experiments fit`."""

class GreedyPolicy:
    """The policy the trainer evaluates, validates and deploys: at each state the skill of
    the largest greedy value the model's gate allows, where a skill this episode already
    chose from the current region is valued by that funnel's retry value (`q_retries`,
    `greedy_retry_values`). It remembers the episode's tries; `reset()` starts a new one."""

    def reset(self) -> None:
        """Forgets the episode's tries: call it before every episode."""
    def select(self, z: State) -> int | None:
        """The skill to run at `z`, counted as one more try of it from `z`'s region
        (`None` if the model has no funnels)."""
    def values(self, z: State) -> dict[int, float]:
        """The values `select` ranks at `z` (the tries are not changed)."""
    def tries(self, region: int, skill: int) -> int:
        """How often this episode chose `skill` from `region`."""
    @property
    def model(self) -> FunnelModel:
        """The model it ranks skills with (a copy)."""

class SkillEnvironment(Protocol):
    """What `Trainer.step` drives: a robot or a simulator (the Rust `SkillEnvironment`)."""

    def layout(self) -> StateLayout | tuple[int, int, int]:
        """Dimensions of the states it produces."""
    def reset(self, seed: int) -> AugmentedState:
        """Starts an episode whose random draws all come from `seed`; returns the initial
        state, probed."""
    def execute(self, skill: Skill) -> Transition:
        """Executes `skill` (with action noise), probes the contact mode at the end, and
        reports the transition."""

class Trainer:
    """A training run: exploration with the demonstration, the initial model, training
    episodes with recovery skills, and frozen evaluations at the checkpoints.

    Every random draw comes from streams seeded by (seed, phase, episode): the same
    environment behaviour gives the same results as the Rust trainer, and `save` / `load`
    after any step resume with identical results. Evaluations run their episodes one after
    another on the one environment object."""

    def __init__(
        self,
        params: TrainerParams | Mapping[str, Any],
        demonstration: Sequence[ArrayLike | Mapping[str, Any]],
    ) -> None:
        """`demonstration`: the skill goals in order, each a pose array or a dict with
        `goal` and `gripper`."""
    def step(self, env: SkillEnvironment, progress: Callable[[Event], object] | None = None) -> Any:
        """Runs the next unit of work (see `next_step`) and returns what it was.

        `progress`, if given, receives every event as `{"event": kind, "data": ...}` with
        kind one of `step_started`, `episode_finished` (as each episode ends, also inside
        evaluations and validations), `skill_generated`, `model_updated`,
        `checkpoint_evaluated`, `demonstration_evaluated`. An exception raised by `env` (other
        than `SkillFailure`) or by `progress` propagates with its traceback and leaves the
        trainer exactly as it was before the call."""
    def run(
        self,
        env: SkillEnvironment,
        progress: Callable[[Event], object] | None = None,
        save_path: StrPath | None = None,
    ) -> None:
        """Steps until the run is done; with `save_path`, saves the run state there after
        every step (resume with `Trainer.load(save_path)`)."""
    @property
    def next_step(self) -> Any:
        """`{"Explore": {"episode": k}}`, `"FitInitialModel"`, `"EvaluateDemonstration"`,
        `{"Evaluate": {"checkpoint": k}}`, `{"Train": {"episode": k}}` or `"Done"`."""
    @property
    def done(self) -> bool: ...
    @property
    def params(self) -> TrainerParams: ...
    @property
    def model(self) -> FunnelModel | None:
        """A copy of the current model."""
    @property
    def deployed_model(self) -> FunnelModel | None:
        """A copy of the model to run the robot with once the run is done: the model the last
        checkpoint deployed (with validation), or the current model."""
    @property
    def skills(self) -> list[Skill]:
        """The skill library: demonstrated skills, then generated ones."""
    def experiences(self) -> dict[str, Any]:
        """Every experience so far as arrays: the arguments of `FunnelModel.fit`."""
    @property
    def exploration(self) -> list[dict[str, Any]]:
        """Records of the exploration episodes."""
    @property
    def training(self) -> list[dict[str, Any]]:
        """Records of the training episodes."""
    @property
    def checkpoints(self) -> list[dict[str, Any]]:
        """The checkpoints so far, each with `success_rate`, `validation_success_rate`,
        `deployed` and `robot_cost` (what the robot executed up to it: `exploration`,
        `training` and `validation` episodes, `probes`, `robot_time_s`; evaluations not
        counted)."""
    @property
    def demonstration_success(self) -> float | None:
        """The demonstration's success rate on the evaluation episodes."""
    @property
    def demonstration_baseline(self) -> dict[str, Any] | None:
        """The demonstration run open loop on the evaluation episodes: `{"episodes": [record,
        ...], "success_rate": ...}` (`None` until evaluated)."""
    def library_ron(self) -> str:
        """The skill library as RON (the Rust `SkillLibrary::to_ron`): every skill with its
        origin; the `library.ron` of a run folder of `experiments`."""
    def success_curve(self) -> list[tuple[int, float]]:
        """(training episodes, success rate) per checkpoint."""
    def save(self, path: StrPath) -> None:
        """Writes the whole run state (RON, the Rust `Trainer::save` format), atomically."""
    @staticmethod
    def load(path: StrPath) -> Trainer:
        """Resumes a run written by `save`."""

def contact_modes(dx_desired: ArrayLike, dx_actual: ArrayLike, rank_tolerance: float = 1e-6) -> FloatArray:
    """The contact-mode observation `o_m = diag(A)` of the least-squares fit of
    `dx_actual = A dx_desired` over probe samples: two `(n, 3)` arrays (cm), n >= 3 spanning
    x, y and z. About 1 along a free axis, about 0 along an axis blocked both ways."""

def probe_fit(dx_desired: ArrayLike, dx_actual: ArrayLike, rank_tolerance: float = 1e-6) -> dict[str, Any]:
    """The whole fit: `a` (3, 3), `diag` (3,) and `residual_cm`."""

def probe_perturbations(size_cm: float = 0.5) -> FloatArray:
    """The probe's default perturbations: `+/- size_cm` along x, y and z, `(6, 3)`."""

def environment_seed(run: int, phase: str, episode: int) -> int:
    """The seed `Trainer` hands to `reset` for episode `episode` of `phase` (`"exploration"`,
    `"training"`, `"evaluation"`, shared by every checkpoint's evaluation and the
    demonstration baseline, or `"validation"`) in the run with seed `run`: the Rust
    `recovery::environment_seed`, so that a baseline run outside the trainer sees the very
    same episodes."""

def load_experiences(path: StrPath) -> dict[str, Any]:
    """Reads an experience log the command line reads (CSV, or RON if `.ron`) into the
    arguments of `FunnelModel.fit`: `z`, `a`, `r`, `z_next`, `done`, `timeout`,
    `duration` and `layout`."""
