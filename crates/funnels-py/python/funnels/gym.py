"""A Gymnasium-style arm as the trainer's environment (docs/GYM.md).

An environment whose action is an end-effector displacement (plus, optionally, a gripper
command) and whose observation holds the end-effector position becomes a `SkillEnvironment`
for `funnels.Trainer` through `GymAdapter`. The adapter owns, once, what every such adapter
repeats:

- the straight-line skill at `SkillParams.speed_cm_s` to a goal with seeded Gaussian goal
  noise, driven by a proportional law on the end-effector position read from the
  observation, with a per-step displacement cap and a cap on how far the commanded set point
  may lead the measured hand (the push in contact); the skill stops when the hand stalls
  short of its reference (in contact), then settles;
- the probe after reset (once the hand has settled) and after every skill: +/- `probe_cm`
  along x, y and z, each held until the hand settles, fitted by `funnels.contact_modes`;
- the success test, the time limit in simulated seconds and the timing and reward rules of
  docs/YOUR_ROBOT.md (`charge`, `make_transition`).

`GymSpec` says which observation entries are the pose and which the object features, with
their units and scales. `metaworld_adapter` builds the adapter for any Meta-World 3.x `*-v3`
task; `record_policy` and `cut_path` turn a scripted policy (for Meta-World the task's own
expert from `metaworld.policies`) into a demonstration of straight-line skills.

Only numpy is needed here; `metaworld` is imported by the Meta-World functions alone.
"""

from __future__ import annotations

import math
import pickle
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, NamedTuple, Sequence

import numpy as np

import funnels as _ext  # the package itself (typed by __init__.pyi)

__all__ = [
    "Demonstration",
    "demonstration_dicts",
    "hand_skills",
    "metaworld_demonstration",
    "Feature",
    "GymSpec",
    "SkillParams",
    "GymAdapter",
    "NonFiniteObservation",
    "Charge",
    "charge",
    "make_transition",
    "DemoSkill",
    "Recording",
    "record_policy",
    "douglas_peucker",
    "cut_path",
    "demonstration_from_policy",
    "evaluate_demonstration",
    "MetaWorldTask",
    "metaworld_spec",
    "metaworld_adapter",
    "metaworld_expert",
]


class NonFiniteObservation(_ext.SkillFailure, ValueError):
    """An observation entry the specification reads is NaN or infinite. A `ValueError`
    naming the entry; also a `funnels.SkillFailure`, so inside `Trainer.run` it ends the
    episode as a recorded environment failure (a diverged simulation) instead of the run."""


# --------------------------------------------------------------------------------------------
# The specification: which observation entries are what, with units.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Feature:
    """One object coordinate of the state: `scale * (obs[index] - obs[minus])` (`minus`
    `None`: `scale * obs[index]`). `scale` converts the observation's unit to the state's
    (e.g. 100 for metres to cm); `minus` makes it relative, e.g. an object's x minus the
    hand's x."""

    name: str
    index: int
    scale: float = 1.0
    minus: int | None = None
    unit: str = ""


@dataclass(frozen=True)
class GymSpec:
    """What the environment's observation and action are.

    - `hand`: the observation indices of the end-effector position x, y, z.
    - `hand_scale`: state units (cm) per observation unit of `hand` (100 for metres).
    - `features`: the object coordinates of the state (`Feature`s), in order; may be empty.
    - `action_scale_cm`: how far one unit of the action's displacement entries moves the
      end-effector's set point, cm (Meta-World: 1 cm; its `action_scale` is 0.01 m).
    - `action_xyz`: the action indices of the displacement along x, y, z.
    - `gripper_action`: the action index of the gripper command, or `None` (no gripper).
    - `gripper_feature`: the index in `features` of the gripper opening (read to let the
      fingers settle after a gripper command), or `None`.
    - `dt_s`: simulated seconds per `env.step`.
    - `success`: `success(obs, info) -> bool`, the goal test after a step (default:
      `bool(info["success"])`).
    """

    hand: tuple[int, int, int]
    dt_s: float
    hand_scale: float = 100.0
    features: tuple[Feature, ...] = ()
    action_scale_cm: float = 1.0
    action_xyz: tuple[int, int, int] = (0, 1, 2)
    gripper_action: int | None = 3
    gripper_feature: int | None = None
    success: Callable[[np.ndarray, dict], bool] | None = None

    def __post_init__(self) -> None:
        if len(self.hand) != 3:
            raise ValueError(f"GymSpec.hand: needs 3 observation indices, got {self.hand!r}")
        for i, k in enumerate(self.hand):
            _check_index(f"GymSpec.hand[{i}]", k)
        _check_positive("GymSpec.hand_scale", self.hand_scale)
        _check_positive("GymSpec.dt_s", self.dt_s)
        _check_positive("GymSpec.action_scale_cm", self.action_scale_cm)
        if len(self.action_xyz) != 3:
            raise ValueError(f"GymSpec.action_xyz: needs 3 action indices, got {self.action_xyz!r}")
        for i, k in enumerate(self.action_xyz):
            _check_index(f"GymSpec.action_xyz[{i}]", k)
        if self.gripper_action is not None:
            _check_index("GymSpec.gripper_action", self.gripper_action)
            if self.gripper_action in self.action_xyz:
                raise ValueError("GymSpec.gripper_action: is also one of action_xyz")
        for i, f in enumerate(self.features):
            if not isinstance(f, Feature):
                raise ValueError(f"GymSpec.features[{i}]: not a Feature: {f!r}")
            _check_index(f"GymSpec.features[{i}].index ({f.name})", f.index)
            if f.minus is not None:
                _check_index(f"GymSpec.features[{i}].minus ({f.name})", f.minus)
            if not math.isfinite(f.scale) or f.scale == 0:
                raise ValueError(f"GymSpec.features[{i}].scale ({f.name}) = {f.scale}: must be finite and non-zero")
        if self.gripper_feature is not None and not 0 <= self.gripper_feature < len(self.features):
            raise ValueError(
                f"GymSpec.gripper_feature = {self.gripper_feature}: not an index into the "
                f"{len(self.features)} features"
            )

    def check_observation_size(self, n: int) -> None:
        """Raises `ValueError` naming the first observation index at or beyond `n`."""
        named = [(f"hand[{i}]", k) for i, k in enumerate(self.hand)]
        for i, f in enumerate(self.features):
            named.append((f"features[{i}].index ({f.name})", f.index))
            if f.minus is not None:
                named.append((f"features[{i}].minus ({f.name})", f.minus))
        for name, k in named:
            if k >= n:
                raise ValueError(
                    f"GymSpec.{name} = {k}: out of range for an observation of {n} entries"
                )

    def check_action_space(self, space: Any) -> None:
        """Refuses an action space that is not a 1-D box with the displacement entries
        (and the gripper entry) inside it, each range containing 0 (no motion)."""
        low, high, shape = (getattr(space, a, None) for a in ("low", "high", "shape"))
        if low is None or high is None or shape is None:
            raise ValueError(
                f"action space {space!r}: not a Box (an end-effector displacement, plus a "
                "gripper command, is needed)"
            )
        low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        if len(shape) != 1:
            raise ValueError(f"action space: shape {tuple(shape)}, a 1-D Box is needed")
        n = int(shape[0])
        wanted = list(self.action_xyz) + ([self.gripper_action] if self.gripper_action is not None else [])
        if len(set(wanted)) != len(wanted):
            raise ValueError(f"GymSpec: action indices {wanted} repeat an entry")
        for name, k in [(f"action_xyz[{i}]", a) for i, a in enumerate(self.action_xyz)] + (
            [("gripper_action", self.gripper_action)] if self.gripper_action is not None else []
        ):
            if k >= n:
                raise ValueError(f"GymSpec.{name} = {k}: out of range for an action of {n} entries")
        extra = sorted(set(range(n)) - set(wanted))
        if extra:
            raise ValueError(
                f"action space: entries {extra} are neither a displacement nor the gripper "
                f"(an action of {n} entries; the spec uses {wanted})"
            )
        for i, k in enumerate(self.action_xyz):
            if not (math.isfinite(low[k]) and math.isfinite(high[k]) and low[k] < 0 < high[k]):
                raise ValueError(
                    f"action space: entry {k} (action_xyz[{i}]) ranges over [{low[k]}, {high[k]}]: "
                    "a displacement needs finite bounds around 0"
                )

    def pose_cm(self, obs: np.ndarray) -> np.ndarray:
        """The end-effector position in the state's units (cm)."""
        return obs[list(self.hand)] * self.hand_scale

    def object_features(self, obs: np.ndarray) -> np.ndarray:
        out = np.empty(len(self.features))
        for i, f in enumerate(self.features):
            v = obs[f.index] - (obs[f.minus] if f.minus is not None else 0.0)
            out[i] = f.scale * v
        return out

    def is_success(self, obs: np.ndarray, info: dict) -> bool:
        if self.success is not None:
            return bool(self.success(obs, info))
        return bool(info.get("success", False))


def _check_index(name: str, k: Any) -> None:
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 0:
        raise ValueError(f"{name} = {k!r}: must be a non-negative integer index")


def _check_positive(name: str, v: Any) -> None:
    if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} = {v!r}: must be a finite number > 0")


def _check_non_negative(name: str, v: Any) -> None:
    if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} = {v!r}: must be a finite number >= 0")


# --------------------------------------------------------------------------------------------
# How the skills and the probe drive it.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SkillParams:
    """The skill, the probe and the clock (cm, s); docs/GYM.md gives every default's reason.

    Motion: a reference moves along the straight line from the hand to the goal plus
    Gaussian goal noise (`goal_noise_cm` per axis, drawn from the episode's seed) at
    `speed_cm_s`. The commanded set point is the reference plus a correction that a
    proportional law on the measured hand error adjusts every step (`correction += gain *
    (reference - hand)`, at most `push_cap_cm` long); the set point moves at most
    `step_cap_cm` per step and never leads the measured hand by more than `push_cap_cm` (the
    push in contact). Stall: the hand moving slower than `stall_speed_cm_s` while more than
    `stall_lag_cm` behind the reference for `stall_window_s` ends the line; the reference then
    stays `press_cm` ahead of the hand along the lag. Settle: until the hand (after a gripper
    command, also the opening) moved slower than `settle_speed_cm_s` for `settle_window_s`, at
    most `settle_timeout_s` (`gripper_timeout_s` after a gripper command,
    `reset_settle_s` after a reset). Probe: +/- `probe_cm` along x, y, z, each held (and
    released) until settled, at most `probe_settle_timeout_s`. Clock: `time_limit_s` of
    simulated time per episode.
    """

    speed_cm_s: float = 20.0
    goal_noise_cm: float = 1.0
    gain: float = 0.03
    damping: float = 0.0
    step_cap_cm: float = 1.0
    push_cap_cm: float = 2.0
    stall_speed_cm_s: float = 1.0
    stall_lag_cm: float = 1.0
    stall_window_s: float = 0.1
    press_cm: float = 0.5
    settle_speed_cm_s: float = 1.0
    settle_window_s: float = 0.05
    settle_timeout_s: float = 0.5
    gripper_timeout_s: float = 0.6
    probe_cm: float = 0.5
    probe_settle_timeout_s: float = 0.15
    time_limit_s: float = 30.0
    reset_settle_s: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "speed_cm_s", "gain", "step_cap_cm", "push_cap_cm", "stall_speed_cm_s",
            "stall_lag_cm", "stall_window_s", "settle_speed_cm_s", "settle_window_s",
            "settle_timeout_s", "probe_cm", "probe_settle_timeout_s", "time_limit_s",
        ):
            _check_positive(f"SkillParams.{name}", getattr(self, name))
        for name in ("goal_noise_cm", "damping", "press_cm", "gripper_timeout_s", "reset_settle_s"):
            _check_non_negative(f"SkillParams.{name}", getattr(self, name))
        if self.gain > 1.0:
            raise ValueError(f"SkillParams.gain = {self.gain}: must lie in (0, 1]")


# --------------------------------------------------------------------------------------------
# The timing and reward rules of docs/YOUR_ROBOT.md, once.
# --------------------------------------------------------------------------------------------


class Charge(NamedTuple):
    """What one skill costs: `duration_s` charged to the episode, `reward`, `terminal`
    (`"goal"`, `"timeout"` or `None`) and the episode's time after it, `elapsed_s`."""

    duration_s: float
    reward: float
    terminal: Literal["goal", "timeout"] | None
    elapsed_s: float


def charge(
    motion_s: float,
    probe_s: float,
    distance_cm: float,
    in_goal: bool,
    elapsed_s: float,
    time_limit_s: float,
) -> Charge:
    """The rules of docs/YOUR_ROBOT.md (and experiments' `charged_time`):

    - the time charged is the motion and the probe after it, never past the time limit
      (`elapsed_s` is the episode's time when the skill started), and without the probe when
      the skill ended in the goal (the episode ended with the motion);
    - the reward is `r = -d - [s' not in G] dt` with `d` in metres and `dt` the motion plus
      the probe *in full* (a failed skill's probe is charged in full to the reward);
    - `terminal` is `"goal"` in the goal, else `"timeout"` once the motion and probe reach the
      limit, else `None`.
    """
    for name, v in (("motion_s", motion_s), ("probe_s", probe_s), ("distance_cm", distance_cm),
                    ("elapsed_s", elapsed_s)):
        _check_non_negative(f"charge: {name}", v)
    _check_positive("charge: time_limit_s", time_limit_s)
    budget = max(0.0, time_limit_s - elapsed_s)
    full = motion_s + probe_s
    if in_goal:
        charged = min(motion_s, budget)
        reward = -distance_cm / 100.0
        terminal: Literal["goal", "timeout"] | None = "goal"
    else:
        charged = min(full, budget)
        reward = -distance_cm / 100.0 - full
        terminal = "timeout" if elapsed_s + full >= time_limit_s else None
    return Charge(charged, reward, terminal, elapsed_s + charged)


def make_transition(state: _ext.AugmentedState, distance_cm: float, c: Charge) -> _ext.Transition:
    """The `funnels.Transition` of a skill that reached `state` and cost `c`."""
    return _ext.Transition(state, c.reward, c.duration_s, distance_cm, c.terminal)


# --------------------------------------------------------------------------------------------
# The adapter.
# --------------------------------------------------------------------------------------------


class DemoSkill(NamedTuple):
    """A skill as `GymAdapter.execute` reads it (`funnels.Skill` has the same fields)."""

    goal: np.ndarray
    gripper: float | None = None


class _Stop(Exception):
    """The time budget of the current phase ran out."""


class GymAdapter:
    """A Gymnasium-style environment as `funnels.Trainer`'s `SkillEnvironment`.

    `env` has `step(action) -> (obs, reward, terminated, truncated, info)` and an
    `action_space` Box; `reset_env(env, rng) -> obs` starts an episode (default:
    `env.reset(seed=...)` with a seed drawn from `rng`, the episode's generator, so that every
    draw of the episode comes from the trainer's seed). `initial_gripper` is the gripper
    command in force after a reset (Meta-World: -1, open). `stats` counts the wall-clock time
    spent in `env.step` against the adapter's own (`overhead()`).
    """

    def __init__(
        self,
        env: Any,
        spec: GymSpec,
        params: SkillParams | None = None,
        reset_env: Callable[[Any, np.random.Generator], np.ndarray] | None = None,
        initial_gripper: float | None = None,
    ):
        if not isinstance(spec, GymSpec):
            raise ValueError(f"spec: not a GymSpec: {spec!r}")
        self.params = params if params is not None else SkillParams()
        if not isinstance(self.params, SkillParams):
            raise ValueError(f"params: not SkillParams: {self.params!r}")
        if initial_gripper is not None and not math.isfinite(initial_gripper):
            raise ValueError(f"initial_gripper = {initial_gripper!r}: must be finite")
        self.env, self.spec = env, spec
        spec.check_action_space(env.action_space)
        shape = getattr(getattr(env, "observation_space", None), "shape", None)
        self._obs_n: int | None = None
        if shape is not None:
            if len(shape) != 1:
                raise ValueError(f"observation space: shape {tuple(shape)}, a 1-D Box is needed")
            spec.check_observation_size(int(shape[0]))
            self._obs_n = int(shape[0])
        self._reset_env = reset_env
        self._initial_gripper = initial_gripper
        self._perturbations = _ext.probe_perturbations(self.params.probe_cm)
        dt, p = spec.dt_s, self.params
        self._steps = {
            "stall": max(1, round(p.stall_window_s / dt)),
            "settle_window": max(1, round(p.settle_window_s / dt)),
            "settle": max(1, round(p.settle_timeout_s / dt)),
            "probe": max(1, round(p.probe_settle_timeout_s / dt)),
            "gripper": round(p.gripper_timeout_s / dt),
            "reset": round(p.reset_settle_s / dt),
        }
        self._hand_idx = list(spec.hand)
        used = list(spec.hand)
        for f in spec.features:
            used += [f.index] + ([f.minus] if f.minus is not None else [])
        self._used = sorted(set(used))
        self._action = np.zeros(int(env.action_space.shape[0]), dtype=np.float32)
        self._xyz = list(spec.action_xyz)
        self._ax = 1.0 / spec.action_scale_cm
        self.rng = np.random.default_rng(0)
        self.obs: np.ndarray = np.zeros(0)
        self.info: dict = {}
        self.elapsed_s = 0.0
        self.gripper = initial_gripper
        # The controller's state, in cm as Python floats (3 entries each): the measured hand,
        # the reference, the set point it commands and the correction.
        self._h = [0.0, 0.0, 0.0]
        self._ref = [0.0, 0.0, 0.0]
        self._sp = [0.0, 0.0, 0.0]
        self._corr = [0.0, 0.0, 0.0]
        self._budget: int | None = None
        self._phase_start = 0
        self._success = False
        self._travelled = 0.0
        # Wall-clock accounting: every env.step (`steps`, `step_s`), and per skill (`execute`)
        # the env.step time and the adapter's own time around it; resets (env.reset, the
        # settle and the probe) in `reset_s`.
        self.stats: dict[str, Any] = {
            "steps": 0, "step_s": 0.0, "skills": 0, "skill_steps": 0, "skill_step_s": 0.0,
            "skill_adapter_s": 0.0, "resets": 0, "reset_s": 0.0,
            "motion_steps": 0, "settle_steps": 0, "probe_steps": 0,
        }
        self._kind = "settle_steps"  # which of the three counts the next env.step

    # -- the environment protocol ------------------------------------------------------------

    def layout(self) -> _ext.StateLayout:
        return _ext.StateLayout(pose=3, object=len(self.spec.features), mode=3)

    def reset(self, seed: int) -> _ext.AugmentedState:
        t0 = time.perf_counter()
        self.rng = np.random.default_rng(seed)  # every draw of the episode from `seed`
        if self._reset_env is not None:
            obs = self._reset_env(self.env, self.rng)
        else:
            obs, _ = self.env.reset(seed=int(self.rng.integers(2**31)))
        self._observe(obs, {})
        self.elapsed_s = 0.0
        self.gripper = self._initial_gripper
        self._sp = list(self._h)
        self._ref = list(self._h)
        self._corr = [0.0, 0.0, 0.0]
        self._budget, self._phase_start, self._success, self._travelled = None, 0, False, 0.0
        # The reset is free (as in the Rust tasks): let the hand settle, then probe (a probe
        # of a hand still moving after the reset reads motion, not contact).
        self._kind = "settle_steps"
        self._settle(self._steps["reset"], motion=False)
        self._ref = list(self._h)
        mode, _ = self._probe()
        self._success = False
        state = self.state(mode)
        self.stats["reset_s"] += time.perf_counter() - t0
        self.stats["resets"] += 1
        return state

    def execute(self, skill: Any) -> _ext.Transition:
        t0 = time.perf_counter()
        s = self.stats
        step_before = s["step_s"]
        goal = np.asarray(skill.goal, dtype=float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"skill goal {goal!r}: needs 3 finite entries (cm)")
        noisy = goal + self.rng.normal(0.0, self.params.goal_noise_cm, 3)
        p = self.params
        # The motion (gripper, line, settle) stops at the time limit or at the goal.
        self._budget = max(0, math.floor((p.time_limit_s - self.elapsed_s) / self.spec.dt_s + 1e-9))
        self._phase_start = s["steps"]
        self._success = False
        self._travelled = 0.0
        try:
            g = skill.gripper
            if g is not None and (self.gripper is None or abs(g - self.gripper) > 1e-9):
                self.gripper = float(g)
                self._kind = "settle_steps"
                self._settle(self._steps["gripper"], gripper=True)
            self._line([float(v) for v in noisy])
        except _Stop:
            pass
        motion_steps = s["steps"] - self._phase_start
        distance = self._travelled
        self._budget = None
        mode, probe_steps = self._probe()
        c = charge(
            motion_steps * self.spec.dt_s,
            probe_steps * self.spec.dt_s,
            distance,
            self._success,
            self.elapsed_s,
            p.time_limit_s,
        )
        self.elapsed_s = c.elapsed_s
        tr = make_transition(self.state(mode), distance, c)
        s["skills"] += 1
        s["skill_steps"] += motion_steps + probe_steps
        s["skill_step_s"] += s["step_s"] - step_before
        s["skill_adapter_s"] += time.perf_counter() - t0 - (s["step_s"] - step_before)
        return tr

    # -- reading the observation ------------------------------------------------------------

    def hand(self) -> np.ndarray:
        """The end-effector position, cm."""
        return np.array(self._h)

    def state(self, mode: np.ndarray) -> _ext.AugmentedState:
        feats = self.spec.object_features(self.obs)
        return _ext.AugmentedState(np.array(self._h), feats if len(feats) else None, mode)

    def _observe(self, obs: Any, info: dict) -> None:
        if type(obs) is not np.ndarray or obs.dtype != np.float64:
            obs = np.asarray(obs, dtype=float)
        if obs.ndim != 1:
            raise ValueError(f"observation: shape {obs.shape}, a flat array is needed")
        if obs.shape[0] != self._obs_n:
            self.spec.check_observation_size(obs.shape[0])
            self._obs_n = obs.shape[0]
        o = obs.tolist()
        for k in self._used:
            if not math.isfinite(o[k]):
                raise NonFiniteObservation(
                    f"observation entry {k} = {o[k]} is not finite (the specification "
                    f"reads entries {self._used})"
                )
        sc = self.spec.hand_scale
        i, j, k = self._hand_idx
        self._h = [o[i] * sc, o[j] * sc, o[k] * sc]
        self.obs, self.info = obs, info

    # -- control ----------------------------------------------------------------------------

    def _step(self) -> None:
        """One `env.step` towards the reference `self._ref` (cm). The set point is the
        reference plus a correction that a proportional law on the measured hand error
        adjusts each step (`correction += gain * (reference - hand)`, which removes the lag
        and sag of the simulated hand behind its set point; the correction is bounded by
        `push_cap_cm`); the set point moves at most `step_cap_cm` per step and never leads the
        measured hand by more than `push_cap_cm`."""
        p = self.params
        h, r, c, sp = self._h, self._ref, self._corr, self._sp
        g, cap = p.gain, p.push_cap_cm
        c0, c1, c2 = c[0] + g * (r[0] - h[0]), c[1] + g * (r[1] - h[1]), c[2] + g * (r[2] - h[2])
        n = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if n > cap:
            f = cap / n
            c0, c1, c2 = c0 * f, c1 * f, c2 * f
        self._corr = [c0, c1, c2]
        u0, u1, u2 = r[0] + c0 - sp[0], r[1] + c1 - sp[1], r[2] + c2 - sp[2]
        n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if n > p.step_cap_cm:
            f = p.step_cap_cm / n
            u0, u1, u2 = u0 * f, u1 * f, u2 * f
        l0, l1, l2 = sp[0] + u0 - h[0], sp[1] + u1 - h[1], sp[2] + u2 - h[2]
        n = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
        if n > cap:
            f = cap / n
            l0, l1, l2 = l0 * f, l1 * f, l2 * f
        new = [h[0] + l0, h[1] + l1, h[2] + l2]
        a = self._action
        ax, (i, j, k) = self._ax, self._xyz
        a[i], a[j], a[k] = (new[0] - sp[0]) * ax, (new[1] - sp[1]) * ax, (new[2] - sp[2]) * ax
        self._sp = new
        if self.spec.gripper_action is not None:
            a[self.spec.gripper_action] = 0.0 if self.gripper is None else self.gripper
        t = time.perf_counter()
        obs, _, terminated, truncated, info = self.env.step(a.copy())
        self.stats["step_s"] += time.perf_counter() - t
        self.stats["steps"] += 1
        self.stats[self._kind] += 1
        self._observe(obs, info)
        h2 = self._h
        self._travelled += math.dist(h, h2)
        if self.spec.is_success(self.obs, info):
            self._success = True
        elif terminated or truncated:
            raise _ext.SkillFailure("the environment ended its episode (terminated or truncated)")

    def _tick(self) -> None:
        """Before a motion step: stop at the goal or at the end of the time budget."""
        if self._success:
            raise _Stop
        if self._budget is not None and self.stats["steps"] - self._phase_start >= self._budget:
            raise _Stop

    def _opening(self) -> float:
        f = self.spec.features[self.spec.gripper_feature or 0]
        v = self.obs[f.index] - (self.obs[f.minus] if f.minus is not None else 0.0)
        return float(f.scale * v)

    def _settle(self, max_steps: int, gripper: bool = False, motion: bool = True) -> None:
        """Holds the reference until the hand (with `gripper`, also the opening) moved less
        than `settle_speed_cm_s` for `settle_window_s`, at most `max_steps`. A motion's
        settle stops at the goal and at the time budget; the probe's does not."""
        tol = self.params.settle_speed_cm_s * self.spec.dt_s
        window = self._steps["settle_window"]
        gripper = gripper and self.spec.gripper_feature is not None
        calm, prev_o = 0, self._opening() if gripper else 0.0
        for _ in range(max_steps):
            if motion:
                self._tick()
            prev = self._h
            self._step()
            still = math.dist(prev, self._h) < tol
            if gripper:
                o = self._opening()
                still = still and abs(o - prev_o) < tol
                prev_o = o
            calm = calm + 1 if still else 0
            if calm >= window:
                return

    def _line(self, goal: list[float]) -> None:
        """The straight line from the hand to `goal` at `speed_cm_s`, ended early by a stall
        (the hand slower than `stall_speed_cm_s` while more than `stall_lag_cm` behind its
        reference for `stall_window_s`: the reference then stays `press_cm` ahead of the hand
        along the lag), then a settle."""
        p = self.params
        start = list(self._h)
        d = [goal[0] - start[0], goal[1] - start[1], goal[2] - start[2]]
        n = max(1, math.ceil(math.hypot(*d) / (p.speed_cm_s * self.spec.dt_s)))
        slow, lag_min, window = p.stall_speed_cm_s * self.spec.dt_s, p.stall_lag_cm, self._steps["stall"]
        stalled = 0
        self._kind = "motion_steps"
        for i in range(1, n + 1):
            self._tick()
            s = i / n
            self._ref = [start[0] + d[0] * s, start[1] + d[1] * s, start[2] + d[2] * s]
            prev = self._h
            self._step()
            h = self._h
            lag = [self._ref[0] - h[0], self._ref[1] - h[1], self._ref[2] - h[2]]
            nl = math.hypot(*lag)
            if math.dist(prev, h) < slow and nl > lag_min:
                stalled += 1
                if stalled >= window:
                    f = min(p.press_cm, nl) / nl
                    self._ref = [h[0] + lag[0] * f, h[1] + lag[1] * f, h[2] + lag[2] * f]
                    break
            else:
                stalled = 0
        self._kind = "settle_steps"
        self._settle(self._steps["settle"])

    def _probe(self) -> tuple[np.ndarray, int]:
        """`o_m = diag(A)` of `dx = A dx_d` over +/- probe_cm along x, y, z, each held until
        the hand settles, then back. Returns the mode and the steps it took. A success during
        the probe counts (as in the Rust tasks, the goal test reads the probed state)."""
        steps0 = self.stats["steps"]
        self._kind = "probe_steps"
        hold, dx = list(self._ref), []
        for dx_d in self._perturbations:
            x0 = self._h
            self._ref = [hold[0] + dx_d[0], hold[1] + dx_d[1], hold[2] + dx_d[2]]
            self._settle(self._steps["probe"], motion=False)
            h = self._h
            dx.append((h[0] - x0[0], h[1] - x0[1], h[2] - x0[2]))
            self._ref = list(hold)
            self._settle(self._steps["probe"], motion=False)
        mode = _ext.contact_modes(self._perturbations, np.array(dx))
        return mode, int(self.stats["steps"] - steps0)

    def overhead(self) -> float:
        """The adapter's own wall-clock time in `execute` (everything but `env.step`) as a
        fraction of the time its `env.step` calls took, over every skill so far."""
        s = self.stats
        return s["skill_adapter_s"] / s["skill_step_s"] if s["skill_step_s"] else 0.0


# --------------------------------------------------------------------------------------------
# Demonstrations from a scripted policy.
# --------------------------------------------------------------------------------------------


@dataclass
class Recording:
    """A policy's run: the hand path `hand_cm` (`(n + 1, 3)`, the state's units, from the
    first observation on), the gripper command of each of the `n` steps (`gripper`, `None`
    without a gripper entry), whether and at which step the success test first passed."""

    hand_cm: np.ndarray
    gripper: np.ndarray | None
    success: bool
    success_step: int | None
    dt_s: float


def record_policy(
    env: Any,
    policy: Callable[[np.ndarray], Any],
    spec: GymSpec,
    first_obs: np.ndarray,
    max_steps: int = 500,
    after_success_s: float = 0.0,
) -> Recording:
    """Runs `policy` (any callable observation -> action) on `env` from `first_obs` (the
    observation its reset returned) for at most `max_steps` steps, stopping
    `after_success_s` after the first success, and records the hand path and the gripper
    commands."""
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r}: must be an integer >= 1")
    _check_non_negative("after_success_s", after_success_s)
    spec.check_action_space(env.action_space)
    obs = np.asarray(first_obs, dtype=float)
    spec.check_observation_size(obs.shape[0])
    hand, grip = [spec.pose_cm(obs)], []
    success_step, extra = None, round(after_success_s / spec.dt_s)
    for k in range(max_steps):
        action = np.asarray(policy(obs), dtype=np.float32)
        if spec.gripper_action is not None:
            grip.append(float(action[spec.gripper_action]))
        obs, _, terminated, truncated, info = env.step(action)
        obs = np.asarray(obs, dtype=float)
        p = spec.pose_cm(obs)
        if not np.all(np.isfinite(p)):
            raise NonFiniteObservation(f"observation at step {k}: the hand {p} is not finite")
        hand.append(p)
        if success_step is None and spec.is_success(obs, info):
            success_step = k + 1
        if success_step is not None and k + 1 >= success_step + extra:
            break
        if terminated or truncated:
            break
    return Recording(
        np.array(hand), np.array(grip) if spec.gripper_action is not None else None,
        success_step is not None, success_step, spec.dt_s,
    )


def douglas_peucker(points: np.ndarray, tolerance: float) -> list[int]:
    """The indices of the Ramer-Douglas-Peucker simplification of a polyline: the first and
    last points, and recursively the point farthest from the segment joining the ends of a
    run while that distance exceeds `tolerance` (the distance to the segment, not the line,
    so that a path going out and back keeps its turning point)."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or len(pts) == 0:
        raise ValueError(f"douglas_peucker: points of shape {pts.shape}, need (n, d) with n >= 1")
    if not np.all(np.isfinite(pts)):
        raise ValueError("douglas_peucker: points must be finite")
    _check_positive("douglas_peucker: tolerance", tolerance)
    n = len(pts)
    if n <= 2:
        return list(range(n))
    keep = {0, n - 1}
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = pts[i], pts[j]
        ab = b - a
        inner = pts[i + 1:j]
        den = float(ab @ ab)
        if den > 0:
            t = np.clip((inner - a) @ ab / den, 0.0, 1.0)
            d = np.linalg.norm(inner - (a + t[:, None] * ab), axis=1)
        else:
            d = np.linalg.norm(inner - a, axis=1)
        m = int(np.argmax(d))
        if d[m] > tolerance:
            k = i + 1 + m
            keep.add(k)
            stack += [(i, k), (k, j)]
    return sorted(keep)


def cut_path(
    rec: Recording,
    tolerance_cm: float = 2.0,
    hold_s: float = 0.25,
    min_segment_cm: float = 1.0,
    gripper_change: float = 0.1,
) -> list[DemoSkill]:
    """Cuts a recorded path into straight-line skills (docs/GYM.md, "Cutting"):

    1. the corners: the Douglas-Peucker vertices of the hand path at `tolerance_cm`;
    2. each gripper change (a command differing from the previous step's by more than
       `gripper_change`) at step `k`: if the hand moves on (more than `min_segment_cm` within
       the `hold_s` after `k`), the change is placed where the motion under way ends: the
       first vertex after `k` farther than `tolerance_cm` from the hand at `k` (a vertex
       within the tolerance is the corner the hand is already at, so the motion under way is
       the next one). If the hand stays, the change is placed at `k`, which becomes a vertex
       unless one lies within `min_segment_cm` of it (that one takes the change);
    3. vertices within `min_segment_cm` of the previous one are merged into it (keeping a
       gripper change);
    4. skill `i` goes to vertex `i + 1`; it carries the gripper command placed at its start
       (the first skill: the recording's first command), applied before its motion, as the
       Rust tasks apply a skill's gripper command.
    """
    _check_positive("cut_path: tolerance_cm", tolerance_cm)
    _check_positive("cut_path: hold_s", hold_s)
    _check_non_negative("cut_path: min_segment_cm", min_segment_cm)
    _check_positive("cut_path: gripper_change", gripper_change)
    path = np.asarray(rec.hand_cm, dtype=float)
    if len(path) < 2:
        raise ValueError("cut_path: the recording has no step")
    verts = douglas_peucker(path, tolerance_cm)
    hold = max(1, round(hold_s / rec.dt_s))
    placed: dict[int, float] = {}
    g = rec.gripper
    if g is not None and len(g):
        for k in range(1, len(g)):
            if abs(g[k] - g[k - 1]) <= gripper_change:
                continue
            here = path[k]
            moving = np.max(np.linalg.norm(path[k:k + hold + 1] - here, axis=1)) > min_segment_cm
            if moving:
                # The end of the motion under way: the first vertex after k farther than the
                # tolerance from the hand (one within it is the corner the hand is at).
                stop = next(
                    (v for v in verts if v > k and np.linalg.norm(path[v] - here) > tolerance_cm),
                    verts[-1],
                )
            else:
                stop = k
                near = min(verts, key=lambda v: np.linalg.norm(path[v] - here))
                if near != 0 and np.linalg.norm(path[near] - here) <= min_segment_cm:
                    stop = near
                else:
                    verts = sorted(set(verts) | {k})
            placed[stop] = float(g[k])
    # Merge vertices too close to the previous kept one (a change moves to the kept one).
    kept = [verts[0]]
    for v in verts[1:]:
        if np.linalg.norm(path[v] - path[kept[-1]]) < min_segment_cm and v != verts[-1]:
            if v in placed:
                placed[kept[-1]] = placed.pop(v)
            continue
        kept.append(v)
    first = float(g[0]) if g is not None and len(g) else None
    skills = []
    for i in range(1, len(kept)):
        start = kept[i - 1]
        grip = placed.get(start, first if i == 1 else None)
        skills.append(DemoSkill(path[kept[i]].copy(), grip))
    return skills


def demonstration_dicts(skills: Sequence[DemoSkill]) -> list[dict]:
    """The `demonstration` argument of `funnels.Trainer` for these skills."""
    return [{"goal": np.asarray(s.goal, dtype=float), "gripper": s.gripper} for s in skills]


def evaluate_demonstration(
    adapter: GymAdapter, skills: Sequence[Any], episodes: int, first_seed: int = 0
) -> tuple[float, list[bool]]:
    """Runs the skills open loop through `adapter` (as the trainer's exploration does: to
    the end unless the goal or the time limit ends the episode) over seeds `first_seed`,
    `first_seed + 1`, ...; returns the success rate and each episode's success."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes = {episodes!r}: must be an integer >= 1")
    wins = []
    for e in range(episodes):
        adapter.reset(first_seed + e)
        ok = False
        for s in skills:
            tr = adapter.execute(s)
            if tr.terminal is not None:
                ok = tr.terminal == "goal"
                break
        wins.append(ok)
    return sum(wins) / episodes, wins


# --------------------------------------------------------------------------------------------
# Meta-World 3.x.
# --------------------------------------------------------------------------------------------


def metaworld_spec(dt_s: float, action_scale_m: float = 0.01, object_scale: float = 1.0) -> GymSpec:
    """The specification of Meta-World's documented observation for any `*-v3` task: the
    hand position `obs[0:3]` (m, as cm), the gripper opening `obs[3]` (Meta-World's finger
    distance over 0.1 m, clipped to [0, 1]; as the finger distance in cm, times 10) and the
    first object's position `obs[4:7]` relative to the hand (cm, times `object_scale`).
    Action: the displacement `a[0:3]` (one unit moves the mocap set point by
    `action_scale_m`) and the gripper effort `a[3]` (-1 open, +1 closed)."""
    _check_positive("metaworld_spec: object_scale", object_scale)
    feats = (Feature("gripper_opening", 3, 10.0, None, "cm"),) + tuple(
        Feature(f"object_{ax}_rel", 4 + i, 100.0 * object_scale, i, "cm")
        for i, ax in enumerate("xyz")
    )
    return GymSpec(
        hand=(0, 1, 2),
        dt_s=dt_s,
        hand_scale=100.0,
        features=feats,
        action_scale_cm=action_scale_m * 100.0,
        action_xyz=(0, 1, 2),
        gripper_action=3,
        gripper_feature=0,
    )


class MetaWorldTask:
    """A Meta-World `*-v3` task with object-position noise set through its public API.

    Meta-World draws a task's object (and for some tasks goal) positions, its `rand_vec`,
    uniformly in a per-task box, once per `Task`; `MT1(name)` gives 50 such tasks and
    `env.set_task(task)` applies one. It has no public setting for the width of that box.
    So: the centre and half-widths of the box are estimated from the 50 `MT1` tasks (the
    unbiased range of a uniform sample), and each episode builds its own `Task` (the public
    `metaworld.types.Task`, with the same pickled data `MT1` writes and its own `rand_vec`:
    the centre plus `object_noise` times the half-widths times a uniform draw in [-1, 1]
    from the episode's seed). `object_noise = 1` is Meta-World's own randomisation, 0 the
    nominal scene. No private attribute is read or written; the public `max_path_length`
    is raised so that probing can run past Meta-World's 500-step horizon.
    """

    def __init__(self, name: str, object_noise: float = 0.0, seed: int = 0):
        import metaworld  # noqa: PLC0415  (optional dependency)
        from metaworld.types import Task  # noqa: PLC0415

        _check_non_negative("MetaWorldTask: object_noise", object_noise)
        if object_noise > 1:
            raise ValueError(f"MetaWorldTask: object_noise = {object_noise}: must lie in [0, 1]")
        if name not in metaworld.MT1.ENV_NAMES:
            raise ValueError(f"MetaWorldTask: {name!r} is not a Meta-World v3 task")
        mt1 = metaworld.MT1(name, seed=seed)
        self.name, self.object_noise, self._Task = name, float(object_noise), Task
        self.env = mt1.train_classes[name]()
        self.env.max_path_length = 10**9
        self._data = pickle.loads(mt1.train_tasks[0].data)
        vecs = np.array([pickle.loads(t.data)["rand_vec"] for t in mt1.train_tasks], dtype=float)
        lo, hi = vecs.min(axis=0), vecs.max(axis=0)
        n = len(vecs)
        pad = (hi - lo) / max(1, n - 1)  # the unbiased range of a uniform sample
        self.centre = (lo + hi) / 2.0
        self.half_width = (hi - lo + 2 * pad) / 2.0

    def rand_vec(self, rng: np.random.Generator | None) -> np.ndarray:
        """The nominal `rand_vec` (`rng` `None`) or one drawn with the noise."""
        if rng is None or self.object_noise == 0:
            return self.centre.copy()
        u = rng.uniform(-1.0, 1.0, self.centre.shape)
        return self.centre + self.object_noise * self.half_width * u

    def reset_env(self, env: Any, rng: np.random.Generator | None) -> np.ndarray:
        data = dict(self._data, rand_vec=self.rand_vec(rng))
        env.set_task(self._Task(env_name=self.name, data=pickle.dumps(data)))
        obs, _ = env.reset()
        return np.asarray(obs, dtype=float)

    def spec(self, object_scale: float = 1.0) -> GymSpec:
        return metaworld_spec(float(self.env.dt), float(self.env.action_scale), object_scale)


def metaworld_expert(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """The task's scripted expert (`metaworld.policies.ENV_POLICY_MAP`) as a callable."""
    from metaworld.policies import ENV_POLICY_MAP  # noqa: PLC0415

    if name not in ENV_POLICY_MAP:
        raise ValueError(f"metaworld_expert: no scripted policy for {name!r}")
    cls: Any = ENV_POLICY_MAP[name]
    return cls().get_action


def metaworld_adapter(
    name: str,
    object_noise: float = 0.0,
    params: SkillParams | None = None,
    object_scale: float = 1.0,
) -> tuple[GymAdapter, MetaWorldTask]:
    """The adapter for Meta-World task `name` (e.g. `"drawer-open-v3"`) with
    `object_noise` (a fraction of Meta-World's own object-position range, see
    `MetaWorldTask`), and the task."""
    task = MetaWorldTask(name, object_noise)
    adapter = GymAdapter(task.env, task.spec(object_scale), params, task.reset_env, initial_gripper=-1.0)
    return adapter, task


@dataclass
class Demonstration:
    """A demonstration cut from a recorded policy: the `skills`, the `recording` they were
    cut from and, when it was checked, the skills' open-loop `success_rate` through the
    adapter over `episodes` seeded episodes (from `first_seed`)."""

    skills: list[DemoSkill]
    recording: Recording
    success_rate: float | None = None
    episodes: int = 0
    first_seed: int = 0

    def trainer_demonstration(self) -> list[dict]:
        """The `demonstration` argument of `funnels.Trainer`."""
        return demonstration_dicts(self.skills)

    def summary(self) -> str:
        s = (f"demonstration: {len(self.skills)} skills cut from a {len(self.recording.hand_cm) - 1}-step "
             f"recording")
        if self.success_rate is not None:
            s += (f"; open-loop success {self.success_rate:.3f} over {self.episodes} seeded episodes "
                  f"(seeds {self.first_seed}..{self.first_seed + self.episodes - 1})")
        return s


def demonstration_from_policy(
    adapter: GymAdapter,
    policy: Callable[[np.ndarray], Any],
    reset: Callable[[], np.ndarray],
    tolerance_cm: float = 2.0,
    episodes: int = 0,
    first_seed: int = 1_000_000,
    report: Callable[[str], Any] | None = print,
    max_steps: int = 500,
    after_success_s: float = 0.1,
    waypoints: Sequence[Any] | None = None,
    **cut: Any,
) -> Demonstration:
    """Records `policy` on the adapter's environment from `reset()` (an observation), cuts
    its path into skills (`cut_path`, Douglas-Peucker at `tolerance_cm`) or, with
    `waypoints` (goals in cm, or `(goal, gripper)` pairs), takes those skills by hand instead;
    then, with `episodes` > 0, runs them open loop through the adapter over that many seeded
    episodes and `report`s the success (default: printed). Raises `ValueError` if the policy
    did not succeed."""
    if not isinstance(episodes, int) or episodes < 0:
        raise ValueError(f"episodes = {episodes!r}: must be an integer >= 0")
    rec = record_policy(adapter.env, policy, adapter.spec, reset(), max_steps, after_success_s)
    if waypoints is not None:
        skills = hand_skills(waypoints)
    else:
        if not rec.success:
            raise ValueError(f"the scripted policy did not succeed within {max_steps} steps")
        skills = cut_path(rec, tolerance_cm, **cut)
    demo = Demonstration(skills, rec)
    if episodes:
        demo.success_rate, _ = evaluate_demonstration(adapter, skills, episodes, first_seed)
        demo.episodes, demo.first_seed = episodes, first_seed
    if report is not None:
        report(demo.summary())
    return demo


def hand_skills(waypoints: Sequence[Any]) -> list[DemoSkill]:
    """Skills from hand-written waypoints: each a goal (3 entries, cm) or `(goal, gripper)`."""
    out = []
    for i, w in enumerate(waypoints):
        goal, grip = (w, None)
        if isinstance(w, tuple) and len(w) == 2 and np.ndim(w[0]) == 1:
            goal, grip = w
        g = np.asarray(goal, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"waypoints[{i}]: a goal needs 3 finite entries (cm), got {goal!r}")
        if grip is not None and not math.isfinite(grip):
            raise ValueError(f"waypoints[{i}]: the gripper command {grip!r} is not finite")
        out.append(DemoSkill(g, None if grip is None else float(grip)))
    if not out:
        raise ValueError("waypoints: none given")
    return out


def metaworld_demonstration(
    adapter: GymAdapter, task: MetaWorldTask, tolerance_cm: float = 2.0, episodes: int = 0, **kw: Any
) -> Demonstration:
    """The task's scripted expert (`metaworld.policies`) recorded in the nominal scene (the
    centre of the object-position range), cut into skills, and, with `episodes` > 0, checked
    through the adapter (with its noise) over that many seeded episodes."""
    return demonstration_from_policy(
        adapter, metaworld_expert(task.name), lambda: task.reset_env(task.env, None), tolerance_cm,
        episodes, **kw,
    )
