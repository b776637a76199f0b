"""The paper's protocol on Meta-World tasks through `funnels.Trainer` (docs/GYM.md, "The
benchmark"):

    python -m funnels.bench metaworld --tasks drawer-open-v3 push-v3 --runs 3 --out DIR

For every (task, condition, run) it records the task's scripted expert, cuts it into the
demonstration (`funnels.gym.metaworld_demonstration`), then runs the trainer (exploration,
the initial model, training with recovery skills, checkpoints with validation and frozen
evaluations) through `funnels.gym.GymAdapter`, saving after every step, and evaluates the
baselines on the same evaluation episodes (the same environment seeds as the trainer's
evaluations, `funnels.environment_seed`): the demonstration with retries and the scripted
expert closed loop. Run `k` has seed `seed + k` in every condition (paired). An interrupted
command resumes where it stopped when run again with the same arguments.

The results folder has the layout of the Rust `experiments` command
(crates/experiments/src/layout.rs), so that `experiments summarize DIR` and `experiments
figures DIR` read it:

    DIR/experiment.ron           the grid and its parameters; a rerun must match it
    DIR/summary.csv              one row per (task, robot, condition, policy, checkpoint, run)
    DIR/report.md                the results table, with the baselines
    DIR/runs/TASK-sawyer-CONDITION-runK/
        state.ron                the trainer's whole state after every step (resume)
        model-checkpoint-C.ron   the model fitted by checkpoint C
        timing.ron               wall time, time in env.step and env.step calls
        run.lock                 held (flock) by the process writing the run
        baselines.csv            the baselines' evaluation episodes (this command's own)
        library.ron, episodes.csv, done   when the run is done

`summary.csv` has the rows `experiments summarize` writes (`demo`, `mdp`, `mdp_recovery`,
`validation`) and the baselines' rows, policies `demo_retry` and `expert` at checkpoint 0.

With `--workers N`, the episodes of a step that do not depend on each other (exploration, the
demonstration baseline, validations, evaluations) and the baselines' run on N worker
processes; the trainer is served what they ran (`AheadEnv`), so the results are identical to
one process.
"""

from __future__ import annotations

import argparse
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

import funnels
import funnels.gym as fg

__all__ = [
    "TaskSetting",
    "METAWORLD_TASKS",
    "SIX_TASKS",
    "RetryRule",
    "Protocol",
    "retry_demonstration",
    "expert_episode",
    "BaselineEpisode",
    "WorkerPool",
    "AheadEnv",
    "evaluate_baselines",
    "run_metaworld",
    "main",
]

ROBOT = "sawyer"  # Meta-World's arm (the `robot` column of summary.csv)
CONDITIONS = {"contact_modes": ("ContactModes", True), "no_contact_modes": ("NoContactModes", False)}


@dataclass(frozen=True)
class TaskSetting:
    """The noise of a Meta-World task: `object_noise` (a fraction of Meta-World's own
    object-position range, `funnels.gym.MetaWorldTask`) and the goal noise of every skill
    (`goal_noise_cm`, per axis)."""

    object_noise: float
    goal_noise_cm: float = 1.0


# The settings of docs/GYM.md ("Measured"): the demonstration succeeds in 50-75 % of 100-200
# seeded episodes at each (the paper's regime, 50-85 %).
METAWORLD_TASKS: dict[str, TaskSetting] = {
    "drawer-open-v3": TaskSetting(1.0),
    "door-open-v3": TaskSetting(1.0),
    "window-open-v3": TaskSetting(0.5),
    "peg-insert-side-v3": TaskSetting(0.0),
    "push-v3": TaskSetting(0.1),
    "assembly-v3": TaskSetting(0.1),
}
SIX_TASKS = list(METAWORLD_TASKS)


@dataclass(frozen=True)
class RetryRule:
    """The demonstration with retries: after each skill, while the hand is farther than
    `tolerance_cm` from the skill's goal, the skill runs again, at most `k` times, then the
    sequence goes on. Fixed before any evaluation episode was looked at: 3 cm is where 1 cm
    of goal noise per axis alone leaves the hand in 3 % of executions (the norm of a 3-D
    standard normal exceeds 3 with probability 0.029), so a retry answers a skill that
    missed, not the noise; `k = 2` retries per skill."""

    k: int = 2
    tolerance_cm: float = 3.0

    def __post_init__(self) -> None:
        if not isinstance(self.k, int) or isinstance(self.k, bool) or self.k < 0:
            raise ValueError(f"RetryRule.k = {self.k!r}: must be an integer >= 0")
        if not isinstance(self.tolerance_cm, (int, float)) or not math.isfinite(self.tolerance_cm) \
                or self.tolerance_cm <= 0:
            raise ValueError(f"RetryRule.tolerance_cm = {self.tolerance_cm!r}: must be a finite number > 0")


# Episode counts beyond these are refused where they are given (a typo such as 10**12
# evaluation episodes would otherwise run for ever).
MAX_RUNS = 1000
MAX_EPISODES = 100_000


@dataclass(frozen=True)
class Protocol:
    """The paper's protocol (Sec. V-A) with this project's defaults (`TrainerParams`):
    `exploration` episodes of the demonstration, `training` episodes with recovery skills,
    a checkpoint every `checkpoint_every` training episodes with `validation` validation and
    `evaluation` evaluation episodes (and the demonstration, open loop, on the same
    evaluation episodes)."""

    exploration: int = 50
    training: int = 100
    checkpoint_every: int = 25
    evaluation: int = 100
    validation: int = 50

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            low = 1 if f.name in ("checkpoint_every", "evaluation") else 0
            if not isinstance(v, int) or isinstance(v, bool) or not low <= v <= MAX_EPISODES:
                raise ValueError(f"Protocol.{f.name} = {v!r}: must be an integer in [{low}, {MAX_EPISODES}]")

    def trainer_params(self, seed: int, contact_modes: bool) -> funnels.TrainerParams:
        return funnels.TrainerParams(
            seed=seed, exploration_episodes=self.exploration, training_episodes=self.training,
            checkpoint_every=self.checkpoint_every, evaluation_episodes=self.evaluation,
            validation_episodes=self.validation, funnel={"use_contact_modes": contact_modes},
        )


# --------------------------------------------------------------------------------------------
# The baselines.
# --------------------------------------------------------------------------------------------


class BaselineEpisode(NamedTuple):
    """One baseline episode: whether it reached the goal, its simulated duration and how many
    skills it executed (0 for the expert)."""

    success: bool
    duration_s: float
    skills: int


def retry_demonstration(adapter: fg.GymAdapter, skills: Sequence[Any], seed: int, rule: RetryRule) -> BaselineEpisode:
    """One episode of the demonstration with retries (`RetryRule`) from `adapter.reset(seed)`:
    each skill, then the same skill again while the hand is farther than the tolerance from
    its goal, at most `rule.k` times; the episode ends at the goal, at the time limit or
    after the last skill."""
    adapter.reset(seed)
    duration, executed = 0.0, 0
    for s in skills:
        goal = np.asarray(s.goal, dtype=float)
        for attempt in range(rule.k + 1):
            tr = adapter.execute(s)
            duration += tr.duration
            executed += 1
            if tr.terminal is not None:
                return BaselineEpisode(tr.terminal == "goal", float(duration), executed)
            if float(np.linalg.norm(np.asarray(tr.next.pose) - goal)) <= rule.tolerance_cm:
                break
    return BaselineEpisode(False, float(duration), executed)


def expert_episode(adapter: fg.GymAdapter, task: fg.MetaWorldTask, expert: Callable[[np.ndarray], Any],
                   seed: int) -> BaselineEpisode:
    """One episode of the task's scripted expert, closed loop, on the scene `adapter.reset(seed)`
    makes (the same object-position draw: the adapter's first draw from the episode's
    generator), within the same time limit in simulated seconds; no goal noise (the expert
    has no goals). Success: the first step the task reports success."""
    rng = np.random.default_rng(seed)  # the adapter's episode generator, as in GymAdapter.reset
    obs = task.reset_env(task.env, rng)
    steps = max(1, math.floor(adapter.params.time_limit_s / adapter.spec.dt_s + 1e-9))
    rec = fg.record_policy(task.env, expert, adapter.spec, obs, steps, 0.0)
    n = rec.success_step if rec.success_step is not None else len(rec.hand_cm) - 1
    return BaselineEpisode(bool(rec.success), float(n * adapter.spec.dt_s), 0)


_WORKER: dict[str, Any] = {}


def _worker_env(name: str, setting: TaskSetting) -> tuple[fg.GymAdapter, fg.MetaWorldTask]:
    key = f"{name}/{setting}"
    if key not in _WORKER:
        warnings.simplefilter("ignore")  # the experts' "Constant(s) may be too high"
        _WORKER.clear()
        _WORKER[key] = fg.metaworld_adapter(name, setting.object_noise,
                                            fg.SkillParams(goal_noise_cm=setting.goal_noise_cm))
    return _WORKER[key]


def _baseline_job(job: tuple) -> tuple[str, int, BaselineEpisode]:
    name, setting, policy, episode, seed, skills, rule = job
    adapter, task = _worker_env(name, setting)
    if policy == "demo_retry":
        out = retry_demonstration(adapter, [fg.DemoSkill(np.array(g), gr) for g, gr in skills], seed, rule)
    elif policy == "expert":
        out = expert_episode(adapter, task, fg.metaworld_expert(name), seed)
    else:
        raise ValueError(f"baseline policy {policy!r}: not demo_retry or expert")
    return policy, episode, out


class WorkerPool:
    """Worker processes (`spawn`), each with its own copy of the task's environment, kept
    for the whole command. Every episode they run is seeded, so what they return is what
    this process would have computed."""

    def __init__(self, workers: int):
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 2:
            raise ValueError(f"workers = {workers!r}: a pool needs an integer >= 2")
        import multiprocessing as mp  # noqa: PLC0415
        from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

        self.workers = workers
        self._ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self._ex.submit(fn, *args)

    def close(self) -> None:
        self._ex.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def evaluate_baselines(
    name: str,
    setting: TaskSetting,
    skills: Sequence[fg.DemoSkill],
    run_seed: int,
    episodes: int,
    rule: RetryRule = RetryRule(),
    pool: WorkerPool | None = None,
    policies: Sequence[str] = ("demo_retry", "expert"),
    done: dict[tuple[str, int], BaselineEpisode] | None = None,
    on_episode: Callable[[str, int, int, BaselineEpisode], Any] | None = None,
) -> dict[tuple[str, int], BaselineEpisode]:
    """The baselines on evaluation episodes `0..episodes` of the run with seed `run_seed`
    (environment seeds `funnels.environment_seed(run_seed, "evaluation", e)`, the trainer's
    evaluation episodes): `{(policy, episode): BaselineEpisode}`. With a `pool` the episodes
    run on its worker processes; as every episode is seeded, the results are those of one
    process. `done` holds episodes already run (skipped); `on_episode(policy, episode, seed,
    result)` is called as each ends, in episode order."""
    plain = [(np.asarray(s.goal, dtype=float).tolist(), s.gripper) for s in skills]
    out = dict(done or {})
    jobs = [
        (name, setting, p, e, funnels.environment_seed(run_seed, "evaluation", e), plain, rule)
        for p in policies for e in range(episodes) if (p, e) not in out
    ]
    if pool is None:
        results: Any = map(_baseline_job, jobs)
    else:
        futures = [pool.submit(_baseline_job, j) for j in jobs]
        results = (f.result() for f in futures)
    for job, (policy, e, res) in zip(jobs, results):
        out[(policy, e)] = res
        if on_episode is not None:
            on_episode(policy, e, job[4], res)
    return out


# --------------------------------------------------------------------------------------------
# The trainer's evaluation episodes on the pool: computed ahead, served to the trainer.
# --------------------------------------------------------------------------------------------


_STATS = ("step_s", "steps", "motion_steps", "settle_steps", "probe_steps")


def _state_data(z: Any) -> tuple:
    obj = np.asarray(z.object, dtype=float)
    return (np.asarray(z.pose, dtype=float).tolist(), obj.tolist() if obj.size else None,
            np.asarray(z.mode, dtype=float).tolist())


def _state(d: tuple) -> funnels.AugmentedState:
    return funnels.AugmentedState(d[0], d[1], d[2])


def _episode_job(name: str, setting: TaskSetting, seed: int, demo: list | None, model_ron: str | None,
                 library: dict[int, tuple] | None, max_steps: int) -> dict:
    """One episode in a worker, as the trainer would run it: the demonstration open loop
    (`demo`, a list of (id, goal, gripper)) or the deployed policy of `model_ron`
    (`GreedyPolicy`) over `library`. Returns its trace: the initial state and every (skill id,
    goal, gripper, transition). An exception ends the trace where it happened (the trainer's
    own environment then runs the rest, and raises or records it)."""
    adapter, _ = _worker_env(name, setting)
    s0 = {k: adapter.stats[k] for k in _STATS}
    trace: dict[str, Any] = {"start": None, "steps": []}
    try:
        z = adapter.reset(seed)
        trace["start"] = _state_data(z)
        policy = funnels.FunnelModel.from_ron(model_ron).policy() if model_ron is not None else None
        if policy is not None:
            policy.reset()
        for k in range(max_steps):
            if policy is None:
                if demo is None or k >= len(demo):
                    break
                sid, goal, grip = demo[k]
            else:
                sid = policy.select(z)
                if sid is None or library is None or sid not in library:
                    break
                goal, grip = library[sid]
            tr = adapter.execute(fg.DemoSkill(np.array(goal, dtype=float), grip))
            trace["steps"].append((sid, goal, grip, (_state_data(tr.next), tr.reward, tr.duration,
                                                      tr.distance, tr.terminal)))
            if tr.terminal is not None:
                break
            z = tr.next
    except Exception:  # noqa: BLE001  (left to the trainer's own environment)
        pass
    trace["stats"] = {k: adapter.stats[k] - s0[k] for k in _STATS}
    return trace


def _trace_success(trace: dict) -> bool:
    return bool(trace["steps"]) and trace["steps"][-1][3][4] == "goal"


class AheadEnv:
    """The trainer's environment for one step whose episodes were computed ahead on a
    `WorkerPool` (`prepare`): `reset(seed)` of an episode computed ahead returns its initial
    state and `execute(skill)` its transitions as long as the trainer asks for the skills
    the worker ran; at the first other request (a guess that was wrong, a trace cut short by
    an error) the live environment replays the episode so far and runs the rest. So a step
    gives exactly what the live environment alone gives, whatever was guessed; a guess only
    decides how much of the work the pool did.

    Which episodes: every remaining exploration episode (the demonstration open loop) at
    the first exploration step, the demonstration baseline's, and at a checkpoint the
    validation episodes of the newly fitted model and then the evaluation episodes of the
    model the checkpoint will deploy (guessed by the rule of docs/DECISIONS.md section 28:
    the new model if it validated at least as well as the deployed one)."""

    def __init__(self, env: fg.GymAdapter, pool: WorkerPool, name: str, setting: TaskSetting,
                 log: Callable[[str], Any] | None = None):
        self.env, self.pool, self.name, self.setting, self.log = env, pool, name, setting, log
        self._pending: dict[int, Any] = {}
        self._trace: dict | None = None
        self._pos, self._seed = 0, 0
        self.served = self.replayed = self.live = 0
        self.remote = {k: 0.0 for k in _STATS}

    def layout(self) -> funnels.StateLayout:
        return self.env.layout()

    def _submit(self, seeds: Sequence[int], what: str, **job: Any) -> list:
        futures, new = [], []
        for s in seeds:
            if s not in self._pending:
                self._pending[s] = self.pool.submit(_episode_job, self.name, self.setting, s,
                                                    job.get("demo"), job.get("model"), job.get("library"),
                                                    job["max_steps"])
                new.append(self._pending[s])
            futures.append(self._pending[s])
        if self.log is not None and new:
            total, log = len(new), self.log
            done = [0]

            def tick(_f: Any) -> None:
                done[0] += 1
                if done[0] % 10 == 0 or done[0] == total:
                    log(f"  {what}: {done[0]}/{total} episodes")

            for f in new:
                f.add_done_callback(tick)
        return futures

    def prepare(self, trainer: funnels.Trainer, demo: Sequence[Any]) -> None:
        """Starts, on the pool, the episodes the trainer's next step will run."""
        p, step = trainer.params, trainer.next_step
        seed = lambda phase, k: funnels.environment_seed(p.seed, phase, k)  # noqa: E731
        plain = [(int(k), np.asarray(s.goal, dtype=float).tolist(), s.gripper) for k, s in enumerate(demo)]
        if isinstance(step, dict) and "Explore" in step:
            first = step["Explore"]["episode"]
            self._submit([seed("exploration", k) for k in range(first, p.exploration_episodes)],
                         "exploration", demo=plain, max_steps=p.max_steps)
        elif step == "EvaluateDemonstration":
            self._submit([seed("evaluation", k) for k in range(p.evaluation_episodes)],
                         "demonstration", demo=plain, max_steps=p.max_steps)
        elif isinstance(step, dict) and "Evaluate" in step:
            library = {int(s.id): (np.asarray(s.goal, dtype=float).tolist(), s.gripper) for s in trainer.skills}
            fitted, deployed = trainer.model, trainer.deployed_model
            if fitted is None:
                return
            model = fitted
            if p.validation_episodes > 0:
                val = self._submit([seed("validation", k) for k in range(p.validation_episodes)], "validation",
                                   model=fitted.to_ron(), library=library, max_steps=p.max_steps)
                rate = sum(_trace_success(f.result()) for f in val) / len(val)
                cs = trainer.checkpoints
                if cs and deployed is not None:
                    best = cs[cs[-1]["deployed"]]["validation_success_rate"]
                    if best is not None and rate < best:
                        model = deployed
            self._submit([seed("evaluation", k) for k in range(p.evaluation_episodes)], "evaluation",
                         model=model.to_ron(), library=library, max_steps=p.max_steps)

    def finish(self, trainer: funnels.Trainer) -> None:
        """After a step: drops what it did not use (but the exploration episodes still to
        come)."""
        self._trace = None
        nxt = trainer.next_step
        if isinstance(nxt, dict) and "Explore" in nxt:
            return
        for f in self._pending.values():
            f.cancel()
        self._pending.clear()

    def reset(self, seed: int) -> funnels.AugmentedState:
        fut = self._pending.pop(seed, None)
        self._trace = None
        if fut is not None:
            trace = fut.result()
            for k in _STATS:
                self.remote[k] += trace["stats"][k]
            if trace["start"] is not None:
                self._trace, self._pos, self._seed = trace, 0, seed
                self.served += 1
                return _state(trace["start"])
        self.live += 1
        return self.env.reset(seed)

    def execute(self, skill: Any) -> funnels.Transition:
        t = self._trace
        if t is not None:
            steps = t["steps"]
            if self._pos < len(steps):
                sid, goal, grip, (nxt, reward, duration, distance, terminal) = steps[self._pos]
                if (int(skill.id) == sid and np.asarray(skill.goal, dtype=float).tolist() == goal
                        and skill.gripper == grip):
                    self._pos += 1
                    return funnels.Transition(_state(nxt), reward, duration, distance, terminal)
            # Not what the worker ran: the live environment replays the episode so far.
            self.replayed += 1
            self.env.reset(self._seed)
            for _sid, goal, grip, _ in steps[: self._pos]:
                self.env.execute(fg.DemoSkill(np.array(goal, dtype=float), grip))
            self._trace = None
        return self.env.execute(skill)


# --------------------------------------------------------------------------------------------
# Files in the layout of crates/experiments.
# --------------------------------------------------------------------------------------------


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _ron_value(v: Any) -> str:
    if v is None:
        return "None"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        r = repr(v)
        return r if any(c in r for c in ".eEn") else r + ".0"
    if isinstance(v, str):
        return v  # an enum variant
    raise TypeError(f"no RON form for {v!r}")


_OPTIONAL = {"reuse_radius"}  # Option<f64> fields of TrainerParams


def trainer_params_ron(p: funnels.TrainerParams, indent: str = "    ") -> str:
    """`TrainerParams` as the RON block `experiment.ron` holds (`funnel` from
    `FunnelParams.to_ron`, the Rust serialisation)."""
    d = p.to_dict()
    funnel = p.funnel.to_ron().strip()
    lines = ["("]
    for k, v in d.items():
        if k == "funnel":
            body = funnel.replace("\n", "\n" + indent * 2)
            lines.append(f"{indent * 2}funnel: {body},")
        elif k in _OPTIONAL and v is not None:
            lines.append(f"{indent * 2}{k}: Some({_ron_value(v)}),")
        else:
            lines.append(f"{indent * 2}{k}: {_ron_value(v)},")
    lines.append(f"{indent})")
    return "\n".join(lines)


def experiment_ron(tasks: Sequence[str], conditions: Sequence[str], runs: int, seed: int,
                   params: funnels.TrainerParams, training: Sequence[int], fingerprints: Sequence[str]) -> str:
    """`DIR/experiment.ron` in the form of crates/experiments' `Experiment`."""
    q = lambda xs: "".join(f"\n        {x}," for x in xs)  # noqa: E731
    return (
        "(\n"
        f"    tasks: [{q(json.dumps(t) for t in tasks)}\n    ],\n"
        f"    robot: Sawyer,\n"
        f"    conditions: [{q(CONDITIONS[c][0] for c in conditions)}\n    ],\n"
        f"    runs: {runs},\n"
        f"    seed: {seed},\n"
        f"    params: {trainer_params_ron(params)},\n"
        f"    training_episodes: [{q(str(n) for n in training)}\n    ],\n"
        f"    task_fingerprints: [{q(json.dumps(f) for f in fingerprints)}\n    ],\n"
        ")\n"
    )


def task_fingerprint(name: str, setting: TaskSetting, skills: Sequence[fg.DemoSkill], params: fg.SkillParams) -> str:
    """16 hex digits of a hash of what makes the task: its name, noise, skill parameters,
    the demonstration and Meta-World's version (a results folder refuses another task under
    the same name)."""
    import metaworld  # noqa: PLC0415

    blob = json.dumps({
        "name": name, "setting": dataclasses.asdict(setting), "params": dataclasses.asdict(params),
        "demonstration": [[list(map(float, s.goal)), s.gripper] for s in skills],
        "metaworld": getattr(metaworld, "__version__", "?"),
    }, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _end_name(end: Any) -> str:
    """How an episode ended, as episodes.csv spells it."""
    if isinstance(end, dict):
        (k,) = end
        return "environment_error" if k == "EnvironmentError" else k.lower()
    return str(end).lower()


def _success(record: dict) -> bool:
    return record["end"] == "Goal"


def _mean(xs: Sequence[float]) -> float:
    return sum(xs) / len(xs) if xs else 0.0


def episodes_csv(t: funnels.Trainer) -> str:
    """Every episode of a run, as crates/experiments' `episodes_csv` writes it."""
    seed = t.params.seed
    rows = ["phase,checkpoint,episode,env_seed,end,success,duration_s,return,skills,generated"]

    def row(phase: str, seed_phase: str, checkpoint: str, r: dict) -> None:
        ids = lambda v: " ".join(str(int(k)) for k in v)  # noqa: E731
        rows.append(
            f"{phase},{checkpoint},{r['episode']},{funnels.environment_seed(seed, seed_phase, r['episode'])},"
            f"{_end_name(r['end'])},{'true' if _success(r) else 'false'},{r['duration']:.3f},"
            f"{r['total_reward']:.4f},{ids(r['skills'])},{ids(r['generated'])}"
        )

    for r in t.exploration:
        row("exploration", "exploration", "", r)
    for r in t.training:
        row("training", "training", "", r)
    demo = t.demonstration_baseline
    for r in demo["episodes"] if demo else []:
        row("demonstration", "evaluation", "", r)
    for c in t.checkpoints:
        for r in (c["validation"] or {}).get("episodes", []):
            row("validation", "validation", str(c["training_episodes"]), r)
        for r in c["evaluation"]["episodes"]:
            row("evaluation", "evaluation", str(c["training_episodes"]), r)
    return "\n".join(rows) + "\n"


SUMMARY_HEADER = ("task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s,"
                  "exploration,training,validation,probes,robot_time_h")

_NO_COST = {"exploration": 0, "training": 0, "validation": 0, "probes": 0, "robot_time_s": 0.0}


def _summary_row(task: str, cond: str, policy: str, checkpoint: int, run: int,
                 successes: Sequence[bool], durations: Sequence[float], cost: dict = _NO_COST) -> str:
    """One row; `cost` is a checkpoint's `robot_cost` (zero for the baselines, which learn
    nothing)."""
    n, k = len(successes), sum(bool(s) for s in successes)
    rate = k / n if n else 0.0
    return (f"{task},{ROBOT},{cond},{policy},{checkpoint},{run},{n},{k},{rate:.4f},{_mean(durations):.3f},"
            f"{cost['exploration']},{cost['training']},{cost['validation']},{cost['probes']},"
            f"{cost['robot_time_s'] / 3600:.3f}")


def summary_rows(task: str, cond: str, run: int, t: funnels.Trainer,
                 baselines: dict[tuple[str, int], BaselineEpisode]) -> list[str]:
    """The rows of one finished run: those of crates/experiments' `write_summary`, then the
    baselines' (`demo_retry`, `expert`, checkpoint 0)."""
    out = []
    ev = lambda e: ([_success(r) for r in e["episodes"]], [r["duration"] for r in e["episodes"]])  # noqa: E731
    demo = t.demonstration_baseline
    if demo is not None:
        out.append(_summary_row(task, cond, "demo", 0, run, *ev(demo)))
    for c in t.checkpoints:
        policy = "mdp" if c["index"] == 0 else "mdp_recovery"
        cost = c["robot_cost"]
        out.append(_summary_row(task, cond, policy, c["training_episodes"], run, *ev(c["evaluation"]), cost))
        if c["validation"] is not None:
            out.append(_summary_row(task, cond, "validation", c["training_episodes"], run, *ev(c["validation"]),
                                    cost))
    for policy in ("demo_retry", "expert"):
        eps = sorted((e, b) for (p, e), b in baselines.items() if p == policy)
        if eps:
            out.append(_summary_row(task, cond, policy, 0, run, [b.success for _, b in eps],
                                    [b.duration_s for _, b in eps]))
    return out


def read_baselines(path: Path) -> dict[tuple[str, int], BaselineEpisode]:
    out: dict[tuple[str, int], BaselineEpisode] = {}
    if not path.exists():
        return out
    lines = path.read_text().splitlines()
    for line in lines[1:]:
        if not line.strip():
            continue
        policy, episode, _seed, success, duration, skills = line.split(",")
        out[(policy, int(episode))] = BaselineEpisode(success == "true", float(duration), int(skills))
    return out


BASELINES_HEADER = "policy,episode,env_seed,success,duration_s,skills"


def _baseline_line(policy: str, episode: int, seed: int, b: BaselineEpisode) -> str:
    return f"{policy},{episode},{seed},{'true' if b.success else 'false'},{b.duration_s:.3f},{b.skills}"


# --------------------------------------------------------------------------------------------
# The command.
# --------------------------------------------------------------------------------------------


@dataclass
class _Timing:
    wall_s: float = 0.0
    physics_s: float = 0.0
    threads: int = 1
    motion_steps: int = 0
    settle_steps: int = 0
    probe_steps: int = 0

    @staticmethod
    def read(path: Path) -> "_Timing":
        if not path.exists():
            return _Timing()
        text = path.read_text().strip().strip("()")
        vals = {k.strip(): v for k, v in (kv.split(":") for kv in text.split(",") if kv.strip())}
        t = _Timing()
        for k, v in vals.items():
            setattr(t, k, int(v) if k.endswith(("steps", "threads")) else float(v))
        return t

    def ron(self) -> str:
        return (f"(wall_s:{self.wall_s!r},physics_s:{self.physics_s!r},threads:{self.threads},"
                f"motion_steps:{self.motion_steps},settle_steps:{self.settle_steps},probe_steps:{self.probe_steps})")


def _lock(run_dir: Path) -> Any:
    f = open(run_dir / "run.lock", "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        return None
    return f


def _step_name(step: Any) -> str:
    if isinstance(step, dict):
        (k, v), = step.items()
        return f"{k} {next(iter(v.values()))}"
    return str(step)


def run_cell(out: Path, name: str, setting: TaskSetting, cond: str, run: int, seed: int, protocol: Protocol,
             demo: fg.Demonstration, adapter: fg.GymAdapter, rule: RetryRule, pool: WorkerPool | None,
             log: Callable[[str], Any], baselines: bool = True) -> str:
    """Runs (or resumes) one run to completion and its baselines; returns "done", "ran" or
    "locked" (another process is writing it)."""
    cell = f"{name}-{ROBOT}-{cond}-run{run}"
    cdir = out / "runs" / cell
    if (cdir / "done").exists():
        return "done"
    cdir.mkdir(parents=True, exist_ok=True)
    lock = _lock(cdir)
    if lock is None:
        return "locked"
    try:
        if (cdir / "done").exists():
            return "done"
        state = cdir / "state.ron"
        if state.exists():
            trainer = funnels.Trainer.load(state)
            ours = [list(map(float, s.goal)) for s in demo.skills]
            theirs = [list(map(float, s.goal)) for s in trainer.skills[: len(demo.skills)]]
            if ours != theirs:
                raise ValueError(f"{state}: its demonstration differs from the one recorded now; "
                                 f"delete {cdir} to rerun it")
        else:
            trainer = funnels.Trainer(protocol.trainer_params(seed + run, CONDITIONS[cond][1]),
                                      demo.trainer_demonstration())
        timing = _Timing.read(cdir / "timing.ron")
        timing.threads = 1 if pool is None else pool.workers
        ahead = None if pool is None else AheadEnv(adapter, pool, name, setting, log)
        while not trainer.done:
            step = trainer.next_step
            before, t0 = len(trainer.checkpoints), time.perf_counter()
            s0 = dict(adapter.stats)
            r0 = dict(ahead.remote) if ahead is not None else {}
            if ahead is not None:
                ahead.prepare(trainer, demo.skills)
            try:
                trainer.step(adapter if ahead is None else ahead)
            finally:
                if ahead is not None:
                    ahead.finish(trainer)
            if len(trainer.checkpoints) > before and trainer.model is not None:
                trainer.model.save(cdir / f"model-checkpoint-{before}.ron")
            trainer.save(state)
            s = adapter.stats
            timing.wall_s += time.perf_counter() - t0
            timing.physics_s += s["step_s"] - s0["step_s"]
            for k in ("motion", "settle", "probe"):
                timing.__dict__[f"{k}_steps"] += s[f"{k}_steps"] - s0[f"{k}_steps"]
            if ahead is not None:
                timing.physics_s += ahead.remote["step_s"] - r0["step_s"]
                for k in ("motion", "settle", "probe"):
                    timing.__dict__[f"{k}_steps"] += int(ahead.remote[f"{k}_steps"] - r0[f"{k}_steps"])
            _write_atomic(cdir / "timing.ron", timing.ron())
            extra = "" if ahead is None else f"; pool: {ahead.served} served, {ahead.replayed} replayed, {ahead.live} live"
            log(f"{cell}: {_step_name(step)} ({time.perf_counter() - t0:.1f} s{extra})")
        if baselines:
            bpath = cdir / "baselines.csv"
            done = read_baselines(bpath)
            if not bpath.exists():
                _write_atomic(bpath, BASELINES_HEADER + "\n")
            with open(bpath, "a") as f:
                def keep(policy: str, e: int, s: int, b: BaselineEpisode) -> None:
                    f.write(_baseline_line(policy, e, s, b) + "\n")
                    f.flush()

                t0 = time.perf_counter()
                evaluate_baselines(name, setting, demo.skills, seed + run, protocol.evaluation, rule,
                                   pool, done=done, on_episode=keep)
                log(f"{cell}: baselines ({time.perf_counter() - t0:.1f} s)")
        _write_atomic(cdir / "library.ron", trainer.library_ron())
        _write_atomic(cdir / "episodes.csv", episodes_csv(trainer))
        _write_atomic(cdir / "done", "")
        return "ran"
    finally:
        lock.close()


def write_summary(out: Path, cells: Sequence[tuple[str, str, int]]) -> int:
    """`DIR/summary.csv` from every finished run; returns how many."""
    rows, finished = [SUMMARY_HEADER], 0
    for name, cond, run in cells:
        cdir = out / "runs" / f"{name}-{ROBOT}-{cond}-run{run}"
        if not (cdir / "done").exists():
            continue
        finished += 1
        t = funnels.Trainer.load(cdir / "state.ron")
        rows += summary_rows(name, cond, run, t, read_baselines(cdir / "baselines.csv"))
    _write_atomic(out / "summary.csv", "\n".join(rows) + "\n")
    return finished


def report(summary: str) -> str:
    """`DIR/report.md`: per task and condition, every policy's success at checkpoint 0 and the
    learned policy's at its last checkpoint (mean ± sd over runs, %), and the learned
    policy's paired differences from the initial model and the retry baseline (points, with
    their standard errors)."""
    lines = summary.strip().splitlines()
    if not lines or lines[0] != SUMMARY_HEADER:
        raise ValueError("summary.csv: unexpected header")
    rates: dict[tuple[str, str], dict[str, dict[int, float]]] = {}
    last: dict[tuple[str, str], int] = {}
    episodes: dict[tuple[str, str], int] = {}
    for line in lines[1:]:
        task, _robot, cond, policy, ckpt, run, n, _k, rate = line.split(",")[:9]
        key = (task, cond)
        if policy == "mdp_recovery":
            if int(ckpt) > last.get(key, -1):
                last[key] = int(ckpt)
                rates.setdefault(key, {}).pop("final", None)
            if int(ckpt) < last[key]:
                continue
            policy = "final"
        if policy == "validation":
            continue
        if policy == "demo":
            episodes[key] = int(n)
        rates.setdefault(key, {}).setdefault(policy, {})[int(run)] = float(rate)

    def fmt(v: dict[int, float] | None) -> str:
        if not v:
            return "-"
        xs = list(v.values())
        m = sum(xs) / len(xs)
        sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
        return f"{100 * m:.1f} ± {100 * sd:.1f}"

    def paired(a: dict[int, float] | None, b: dict[int, float] | None) -> str:
        if not a or not b:
            return "-"
        d = [100 * (a[r] - b[r]) for r in a if r in b]
        if not d:
            return "-"
        m = sum(d) / len(d)
        if len(d) < 2:
            return f"{m:+.1f} (one run)"
        se = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1) / len(d))
        return f"{m:+.1f} (se {se:.1f})"

    s = ["# Meta-World: the learned policy beside the baselines", "",
         "Success rates in %, mean ± sd over runs, every policy on the same evaluation episodes "
         "(the same environment seeds) of each run. demo: the demonstration open loop; retry: "
         "with retries (RetryRule); expert: Meta-World's scripted policy closed loop; initial: "
         "the initial model (checkpoint 0); final: the model the last checkpoint deployed. "
         "Paired differences in points, standard error over runs.", "",
         "| task | condition | runs | eval episodes | demo | retry | expert | initial | final "
         "| final - initial | final - retry | final - demo |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in sorted(rates):
        r = rates[key]
        runs = len(r.get("demo", r.get("mdp", {})))
        s.append(f"| {key[0]} | {key[1]} | {runs} | {episodes.get(key, '-')} | {fmt(r.get('demo'))} "
                 f"| {fmt(r.get('demo_retry'))} | {fmt(r.get('expert'))} | {fmt(r.get('mdp'))} "
                 f"| {fmt(r.get('final'))} | {paired(r.get('final'), r.get('mdp'))} "
                 f"| {paired(r.get('final'), r.get('demo_retry'))} | {paired(r.get('final'), r.get('demo'))} |")
    return "\n".join(s) + "\n"


def run_metaworld(
    tasks: Sequence[str],
    runs: int,
    out: Path,
    conditions: Sequence[str] = ("contact_modes",),
    seed: int = 0,
    protocol: Protocol = Protocol(),
    rule: RetryRule = RetryRule(),
    workers: int = 1,
    settings: dict[str, TaskSetting] | None = None,
    baselines: bool = True,
    log: Callable[[str], Any] = print,
) -> int:
    """The benchmark: every (task, condition, run) into `out` (resumable), then
    summary.csv and report.md. Returns the number of finished runs. With `workers > 1`, the
    episodes the trainer's steps can run independently (exploration, the demonstration
    baseline, validations, evaluations) and the baselines' run on a pool of that many worker
    processes (`AheadEnv`), with results identical to one process."""
    if not isinstance(workers, int) or isinstance(workers, bool) or not 1 <= workers <= 64:
        raise ValueError(f"workers = {workers!r}: must be an integer in [1, 64]")
    if not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise ValueError(f"runs = {runs!r}: must be an integer in [1, {MAX_RUNS}]")
    if not tasks:
        raise ValueError("tasks: none given")
    for c in conditions:
        if c not in CONDITIONS:
            raise ValueError(f"condition {c!r}: must be one of {sorted(CONDITIONS)}")
    settings = dict(METAWORLD_TASKS, **(settings or {}))
    for name in tasks:
        if name not in settings:
            raise ValueError(f"task {name!r}: no noise setting; give one (--object-noise) or use one "
                             f"of {sorted(METAWORLD_TASKS)}")
    warnings.simplefilter("ignore")  # the experts' "Constant(s) may be too high"
    prepared = {}
    for name in tasks:
        st = settings[name]
        params = fg.SkillParams(goal_noise_cm=st.goal_noise_cm)
        adapter, task = fg.metaworld_adapter(name, st.object_noise, params)
        demo = fg.metaworld_demonstration(adapter, task, report=None)
        prepared[name] = (st, adapter, demo, task_fingerprint(name, st, demo.skills, params))
        log(f"{name}: {demo.summary()}")
    p0 = protocol.trainer_params(0, True)
    exp = experiment_ron(tasks, conditions, runs, seed, p0, [protocol.training] * len(tasks),
                         [prepared[n][3] for n in tasks])
    out.mkdir(parents=True, exist_ok=True)
    path = out / "experiment.ron"
    if path.exists():
        old = path.read_text()
        if old != exp:
            diff = next(((a, b) for a, b in zip(old.splitlines(), exp.splitlines()) if a != b), ("length", ""))
            raise ValueError(f"{path} describes a different experiment; use another --out folder, or delete "
                             f"it to start over (first difference: `{diff[0].strip()}` here, "
                             f"`{diff[1].strip()}` asked)")
    else:
        _write_atomic(path, exp)
    cells = [(n, c, r) for n in tasks for c in conditions for r in range(runs)]
    locked = []
    pool = WorkerPool(workers) if workers > 1 else None
    try:
        for name, cond, run in cells:
            st, adapter, demo, _ = prepared[name]
            if run_cell(out, name, st, cond, run, seed, protocol, demo, adapter, rule, pool, log,
                        baselines) == "locked":
                locked.append(f"{name}-{ROBOT}-{cond}-run{run}")
    finally:
        if pool is not None:
            pool.close()
    finished = write_summary(out, cells)
    _write_atomic(out / "report.md", report((out / "summary.csv").read_text()))
    log(f"{finished} of {len(cells)} runs finished; wrote {out / 'summary.csv'} and {out / 'report.md'}")
    if locked:
        log(f"left alone, another process is writing them (runs/NAME/run.lock): {', '.join(locked)}")
    return finished


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m funnels.bench", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="suite", required=True)
    mw = sub.add_parser("metaworld", help="the protocol on Meta-World v3 tasks")
    mw.add_argument("--tasks", nargs="+", default=SIX_TASKS,
                    help=f"Meta-World v3 task names (default: the six, {' '.join(SIX_TASKS)})")
    mw.add_argument("--runs", type=int, default=3)
    mw.add_argument("--out", type=Path, required=True)
    mw.add_argument("--both-conditions", action="store_true", help="with and without contact modes")
    mw.add_argument("--no-contact-modes", action="store_true", help="only without contact modes")
    mw.add_argument("--seed", type=int, default=0, help="run k has seed SEED + k")
    d = Protocol()
    for f in dataclasses.fields(Protocol):
        mw.add_argument(f"--{f.name.replace('_', '-')}", type=int, default=getattr(d, f.name))
    mw.add_argument("--object-noise", type=float, default=None,
                    help="one object noise for every task (default: each task's, funnels.bench.METAWORLD_TASKS)")
    mw.add_argument("--goal-noise-cm", type=float, default=None)
    mw.add_argument("--retry-k", type=int, default=RetryRule().k)
    mw.add_argument("--retry-tolerance-cm", type=float, default=RetryRule().tolerance_cm)
    mw.add_argument("--workers", type=int, default=1,
                    help="worker processes for the episodes of exploration, evaluations, validations "
                         "and baselines (results identical to one process)")
    mw.add_argument("--no-baselines", action="store_true")
    args = ap.parse_args(argv)
    conditions = (["contact_modes", "no_contact_modes"] if args.both_conditions
                  else ["no_contact_modes"] if args.no_contact_modes else ["contact_modes"])
    try:
        protocol = Protocol(**{f.name: getattr(args, f.name) for f in dataclasses.fields(Protocol)})
        rule = RetryRule(args.retry_k, args.retry_tolerance_cm)
        settings = {}
        for name in args.tasks:
            base = METAWORLD_TASKS.get(name, TaskSetting(0.0))
            if args.object_noise is not None or (args.goal_noise_cm is not None and name in METAWORLD_TASKS):
                settings[name] = TaskSetting(
                    base.object_noise if args.object_noise is None else args.object_noise,
                    base.goal_noise_cm if args.goal_noise_cm is None else args.goal_noise_cm)
        t0 = time.perf_counter()
        run_metaworld(args.tasks, args.runs, args.out, conditions, args.seed, protocol, rule, args.workers,
                      settings, not args.no_baselines, log=lambda m: print(m, flush=True))
        print(f"wall time {time.perf_counter() - t0:.0f} s", flush=True)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
