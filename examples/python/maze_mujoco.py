"""The Maze of the paper as a Python environment on the `mujoco` package, trained with
`funnels.Trainer`: the Python counterpart of docs/YOUR_ROBOT.md.

A rod end-effector on three slide joints (assets/tasks/maze_floating.xml) escapes a 2-D maze.
This file has its own control, the same recipe as the Rust crate sim-mujoco: a Cartesian
PD (impedance) law on the slide joints with gravity compensation, straight-line skills at
5 cm/s to goals with 1 cm of Gaussian action noise, a stop when the rod stalls in contact
(then a bounded push of 0.5 cm), a settle, and a probe of +/-0.5 cm along x, y and z whose
displacements `funnels.contact_modes` fits (`o_m = diag(A)`). The demonstration is the
Maze's, read from assets/tasks/maze.ron. It prints the demonstration's success and the
trained policy's.

    python examples/python/maze_mujoco.py                 # a short run (a few minutes)
    python examples/python/maze_mujoco.py --exploration 4 --training 2 --evaluation 2  # tiny

Needs `pip install ./crates/funnels-py mujoco==3.17.0` (README, "From Python").
"""

from __future__ import annotations

import argparse
import pathlib
import re
import sys
import time

import mujoco
import numpy as np

import funnels

ROOT = pathlib.Path(__file__).resolve().parents[2]
TASKS = ROOT / "assets" / "tasks"

# Controller and skill settings (cm, s), the defaults of sim-mujoco (docs/SIMULATION.md).
OMEGA, ZETA, MAX_FORCE_N = 60.0, 1.0, 40.0
SPEED_CM_S, NOISE_CM = 5.0, 1.0
SETTLE_SPEED_CM_S, SETTLE_WINDOW_S, SETTLE_TIMEOUT_S = 0.2, 0.02, 0.3
STALL_SPEED_CM_S, STALL_WINDOW_S, STALL_LAG_CM, PRESS_CM = 0.5, 0.1, 0.3, 0.5
PROBE_CM = 0.5
# The task (assets/tasks/maze.ron): goal y >= 41 cm, 60 s per episode, distance in metres.
GOAL_Y_CM, TIME_LIMIT_S = 41.0, 60.0


def maze_demonstration(path: pathlib.Path = TASKS / "maze.ron") -> list[list[float]]:
    """The goals (cm) of the Maze's demonstration in the task file."""
    text = path.read_text()
    block = re.search(r"\n\s*demonstration:\s*\[(.*?)\]", text, re.S)
    if block is None:
        raise ValueError(f"{path}: no `demonstration: [...]`")
    goals = re.findall(r"goal_cm:\s*\(([^)]*)\)", block.group(1))
    return [[float(v) for v in g.split(",")] for g in goals]


class MazeEnv:
    """The Maze on the floating rod: `funnels.Trainer`'s environment protocol."""

    def __init__(self, xml: pathlib.Path = TASKS / "maze_floating.xml"):
        self.model = mujoco.MjModel.from_xml_path(str(xml))
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep
        dofs = [self.model.joint(n).dofadr[0] for n in ("ee_x", "ee_y", "ee_z")]
        qpos = [self.model.joint(n).qposadr[0] for n in ("ee_x", "ee_y", "ee_z")]
        self.dofs, self.qpos = np.array(dofs), np.array(qpos)
        self.mass = float(self.model.body("rod").mass[0])
        # The task frame is the site "task" at the rod tip's start; its axes are the world's.
        self.origin_m = self.model.site("task").pos.copy() - self.model.body("rod").pos
        self.perturbations = funnels.probe_perturbations(PROBE_CM)
        self.rng = np.random.default_rng(0)
        self.target = np.zeros(3)  # desired tip position, m (joint coordinates)
        self.target_vel = np.zeros(3)
        self.elapsed = 0.0

    # -- the robot: position, control, stepping -------------------------------------------

    def pos(self) -> np.ndarray:
        return self.data.qpos[self.qpos]

    def vel(self) -> np.ndarray:
        return self.data.qvel[self.dofs]

    def cm(self) -> np.ndarray:
        """The tip in the task frame, cm."""
        return (self.pos() - self.origin_m) * 100.0

    def step(self) -> None:
        """One physics step under the impedance law F = m (w^2 e - 2 zeta w (v - v_d))."""
        e = self.target - self.pos()
        f = self.mass * (OMEGA**2 * e - 2 * ZETA * OMEGA * (self.vel() - self.target_vel))
        norm = np.linalg.norm(f)
        if norm > MAX_FORCE_N:
            f *= MAX_FORCE_N / norm
        self.data.qfrc_applied[self.dofs] = f + self.data.qfrc_bias[self.dofs]
        mujoco.mj_step(self.model, self.data)
        if not np.all(np.isfinite(self.data.qpos)):
            raise funnels.SkillFailure("the simulation diverged")

    def settle(self) -> None:
        """Holds the target until the tip is still for a window, or the timeout."""
        self.target_vel = np.zeros(3)
        calm, tol = 0, SETTLE_SPEED_CM_S / 100
        for _ in range(round(SETTLE_TIMEOUT_S / self.dt)):
            self.step()
            calm = calm + 1 if np.linalg.norm(self.vel()) < tol else 0
            if calm > round(SETTLE_WINDOW_S / self.dt):
                return

    def press(self) -> None:
        """After a stall: hold the contact with a push of at most PRESS_CM along the lag."""
        lag = self.target - self.pos()
        n = np.linalg.norm(lag)
        if n > 0:
            self.target = self.pos() + lag / n * min(PRESS_CM / 100, n)
        self.target_vel = np.zeros(3)

    def move(self, goal_cm: np.ndarray, budget_s: float) -> float:
        """A straight line to `goal_cm` at SPEED_CM_S; stops on a stall in contact. Returns
        the distance travelled, cm."""
        start, end = self.pos().copy(), goal_cm / 100.0 + self.origin_m
        delta = end - start
        steps = max(1, int(np.ceil(np.linalg.norm(delta) / (SPEED_CM_S / 100) / self.dt)))
        vel = delta / (steps * self.dt)
        budget = int(budget_s / self.dt)
        stalled, travelled, prev = 0, 0.0, self.pos().copy()
        for i in range(1, min(steps, budget) + 1):
            self.target = start + delta * (i / steps)
            self.target_vel = vel if i < steps else np.zeros(3)
            self.step()
            travelled += np.linalg.norm(self.pos() - prev)
            prev = self.pos().copy()
            slow = np.linalg.norm(self.vel()) < STALL_SPEED_CM_S / 100
            lagging = np.linalg.norm(self.target - self.pos()) > STALL_LAG_CM / 100
            stalled = stalled + 1 if slow and lagging and self.data.ncon > 0 else 0
            if stalled >= round(STALL_WINDOW_S / self.dt):
                self.press()
                break
        self.settle()
        if np.linalg.norm(self.target - self.pos()) > STALL_LAG_CM / 100 and self.data.ncon > 0:
            self.press()  # blocked short of the goal without a detected stall
        return 100.0 * (travelled + np.linalg.norm(self.pos() - prev))

    def probe(self) -> np.ndarray:
        """`o_m = diag(A)` of `dx = A dx_d` over the perturbations, each settled out and back."""
        hold, dx = self.target.copy(), []
        for dx_d in self.perturbations:
            x0 = self.pos().copy()
            self.target = hold + dx_d / 100.0
            self.settle()
            dx.append((self.pos() - x0) * 100.0)
            self.target = hold.copy()
            self.settle()
        return funnels.contact_modes(self.perturbations, np.array(dx))

    def observe(self) -> funnels.AugmentedState:
        pose = self.cm()
        return funnels.AugmentedState(pose, None, self.probe())

    # -- the environment protocol -----------------------------------------------------------

    def layout(self) -> funnels.StateLayout:
        return funnels.StateLayout(pose=3, object=0, mode=3)

    def reset(self, seed: int) -> funnels.AugmentedState:
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self.rng = np.random.default_rng(seed)  # every draw of the episode from `seed`
        self.target, self.target_vel = self.pos().copy(), np.zeros(3)
        self.elapsed = 0.0
        return self.observe()  # the probe at reset is free, as in the Rust task

    def execute(self, skill: funnels.Skill) -> funnels.Transition:
        t0 = self.data.time
        goal = skill.goal + self.rng.normal(0.0, NOISE_CM, 3)
        distance_cm = self.move(goal, max(0.0, TIME_LIMIT_S - self.elapsed))
        state = self.observe()
        duration = self.data.time - t0
        self.elapsed += duration
        in_goal = bool(state.pose[1] >= GOAL_Y_CM)
        terminal = "goal" if in_goal else ("timeout" if self.elapsed >= TIME_LIMIT_S else None)
        reward = -distance_cm / 100.0 - (0.0 if in_goal else duration)  # r = -d - [s' not in G] dt
        return funnels.Transition(state, reward, duration, distance_cm, terminal)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--exploration", type=int, default=30, help="exploration episodes (N)")
    ap.add_argument("--training", type=int, default=20, help="training episodes")
    ap.add_argument("--checkpoint-every", type=int, default=10, help="K")
    ap.add_argument("--evaluation", type=int, default=20, help="evaluation episodes per checkpoint (M)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--save", type=pathlib.Path, help="save the run state here after every step")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    params = funnels.TrainerParams(
        seed=args.seed,
        exploration_episodes=args.exploration,
        training_episodes=args.training,
        checkpoint_every=args.checkpoint_every,
        evaluation_episodes=args.evaluation,
    )
    trainer = funnels.Trainer(params, maze_demonstration())
    started = time.perf_counter()

    def progress(event: dict) -> None:
        kind, data = event["event"], event["data"]
        if args.quiet:
            return
        if kind == "skill_generated":
            print(f"  new skill {data.id}: goal {np.round(data.goal, 1)} ({data.origin})")
        elif kind == "checkpoint_evaluated":
            print(f"checkpoint {data['index']} after {data['training_episodes']} training "
                  f"episodes: success {data['success_rate']:.2f} ({data['skills']} skills)")

    trainer.run(MazeEnv(), progress=progress, save_path=args.save)
    final = trainer.success_curve()[-1][1]
    print(f"demonstration success: {trainer.demonstration_success:.3f}")
    print(f"trained policy success: {final:.3f}")
    print(f"{len(trainer.skills) - len(maze_demonstration())} recovery skills, "
          f"{time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
