"""Shared data, a toy environment and the Rust reference binary for the `funnels` tests."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import funnels

ROOT = pathlib.Path(__file__).resolve().parents[3]
LAYOUT = funnels.StateLayout(pose=2, object=0, mode=2)


def chain_data(n_episodes: int = 30, seed: int = 7) -> dict:
    """Experiences of a two-skill chain with a wall: skill 0 from near the origin to about
    (10, 0), where a third of the episodes end against a wall (mode x about 0); skill 1 on
    to the goal about (10, 10). Deterministic in `seed`."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n_episodes):
        z0 = np.r_[rng.normal(0, 0.3, 2), 1 + rng.normal(0, 0.02, 2)]
        blocked = rng.random() < 0.35
        p1 = [7.0, -2.0] if blocked else [10.0, 0.0]
        z1 = np.r_[np.array(p1) + rng.normal(0, 0.3, 2), [0.05 if blocked else 1.0, 1.0] + rng.normal(0, 0.02, 2)]
        rows.append((z0, 0, -1.0 - rng.random(), z1, False))
        goal = not blocked
        p2 = [10.0, 10.0] if goal else [7.5, -1.5]
        z2 = np.r_[np.array(p2) + rng.normal(0, 0.3, 2), 1 + rng.normal(0, 0.02, 2)]
        rows.append((z1, 1, -0.5 if goal else -3.0, z2, goal))
    z, a, r, zn, done = zip(*rows)
    return {
        "z": np.array(z),
        "a": np.array(a, dtype=np.int64),
        "r": np.array(r),
        "z_next": np.array(zn),
        "done": np.array(done),
        "duration": np.full(len(rows), 1.5),
    }


def _floats(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _state(row, layout: funnels.StateLayout) -> str:
    p, o = layout.pose, layout.object
    return f"(pose: {_floats(row[:p])}, object: {_floats(row[p:p + o])}, mode: {_floats(row[p + o:])})"


def write_ron_log(path: pathlib.Path, data: dict, layout: funnels.StateLayout = LAYOUT) -> None:
    """Writes experiences as the command line's RON log (a list of `Experience`)."""
    items = []
    for i in range(len(data["a"])):
        terminal = "Some(Goal)" if data["done"][i] else "None"
        items.append(
            f"(z: {_state(data['z'][i], layout)}, skill: ({int(data['a'][i])}), "
            f"reward: {float(data['r'][i])!r}, z_next: {_state(data['z_next'][i], layout)}, "
            f"duration: {float(data['duration'][i])!r}, terminal: {terminal})"
        )
    path.write_text("[\n" + ",\n".join(items) + "\n]\n")


def write_csv_log(path: pathlib.Path, data: dict, layout: funnels.StateLayout = LAYOUT) -> None:
    """Writes experiences as the command line's CSV log."""
    cols = ["skill", "reward", "duration", "terminal"]
    for w in ("z", "z_next"):
        cols += [f"{w}.pose.{k}" for k in range(layout.pose)]
        cols += [f"{w}.mode.{k}" for k in range(layout.mode)]
    lines = [",".join(cols)]
    for i in range(len(data["a"])):
        cells = [str(int(data["a"][i])), repr(float(data["r"][i])), repr(float(data["duration"][i]))]
        cells.append("goal" if data["done"][i] else "")
        cells += [repr(float(v)) for v in data["z"][i]] + [repr(float(v)) for v in data["z_next"][i]]
        lines.append(",".join(cells))
    path.write_text("# written by the funnels tests\n" + "\n".join(lines) + "\n")


@pytest.fixture(scope="session")
def reference_bin() -> pathlib.Path:
    """The Rust reference example (FUNNELS_REFERENCE, or built here with cargo)."""
    given = os.environ.get("FUNNELS_REFERENCE")
    if given:
        return pathlib.Path(given)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target" / "py"))
    subprocess.run(
        ["cargo", "build", "--release", "--locked", "-q", "-p", "funnels-py", "--example", "reference"],
        cwd=ROOT,
        check=True,
        env={**os.environ, "CARGO_TARGET_DIR": str(target)},
    )
    return target / "release" / "examples" / "reference"


def run_reference(binary, log, params_ron, queries, repeat=1, model=None) -> dict:
    """Runs the reference binary and returns its JSON."""
    args = [str(binary), str(log), str(params_ron), str(queries), str(repeat)]
    if model is not None:
        args.append(str(model))
    out = subprocess.run(args, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


class WallEnv:
    """A point in the plane (cm) with a wall at x = 20 for y < -0.3 and 1 cm of action
    noise: the Python twin of crates/recovery/examples/your_robot.rs."""

    def __init__(self, fail_at: int | None = None, raise_at: int | None = None):
        self.rng = np.random.default_rng(0)
        self.pos = np.zeros(2)
        self.elapsed = 0.0
        self.calls = 0
        self.fail_at = fail_at
        self.raise_at = raise_at

    def layout(self):
        return funnels.StateLayout(2, 0, 2)

    def observe(self) -> funnels.AugmentedState:
        against = abs(self.pos[0] - 19.95) < 1e-9
        mode = np.array([0.05 if against else 1.0, 1.0]) + self.rng.normal(0, 0.02, 2)
        return funnels.AugmentedState(self.pos.copy(), None, mode)

    def reset(self, seed: int) -> funnels.AugmentedState:
        self.rng = np.random.default_rng(seed)
        self.pos = np.zeros(2)
        self.elapsed = 0.0
        return self.observe()

    def execute(self, skill: funnels.Skill) -> funnels.Transition:
        self.calls += 1
        if self.raise_at is not None and self.calls == self.raise_at:
            raise RuntimeError("the robot's driver lost its connection")
        if self.fail_at is not None and self.calls == self.fail_at:
            raise funnels.SkillFailure("emergency stop")
        target = skill.goal + self.rng.normal(0, 1.0, 2)
        p = self.pos
        end, blocked = target, False
        if p[0] < 20 and target[0] > 20:
            s = (20 - p[0]) / (target[0] - p[0])
            y = p[1] + s * (target[1] - p[1])
            if y < -0.3:
                end, blocked = np.array([19.95, y]), True
        travelled = float(np.hypot(*(end - p)))
        self.pos = np.array(end, dtype=float)
        duration = travelled / 10 + (2.0 if blocked else 0.0) + 1.0
        self.elapsed += duration
        goal = bool(self.pos[0] > 25 and self.pos[1] > 8)
        terminal = "goal" if goal else ("timeout" if self.elapsed >= 20 else None)
        reward = -travelled / 100 - (0.0 if goal else duration)
        return funnels.Transition(self.observe(), reward, duration, travelled, terminal)


DEMONSTRATION = [[30.0, 0.0], [30.0, 10.0]]


def tiny_trainer_params(**changes) -> funnels.TrainerParams:
    base = dict(
        seed=3,
        exploration_episodes=12,
        training_episodes=6,
        checkpoint_every=3,
        evaluation_episodes=6,
        validation_episodes=4,
    )
    base.update(changes)
    return funnels.TrainerParams(**base)
