"""The Maze example (examples/python/maze_mujoco.py) on a tiny budget."""

import importlib.util

import numpy as np
import pytest

from conftest import ROOT

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def maze():
    path = ROOT / "examples" / "python" / "maze_mujoco.py"
    spec = importlib.util.spec_from_file_location("maze_mujoco", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_demonstration_is_the_task_files(maze):
    goals = maze.maze_demonstration()
    assert len(goals) == 6 and goals[0] == [0.0, 12.3, 0.0] and goals[-1] == [0.0, 48.0, 0.0]


def test_the_probe_reads_free_space_and_walls(maze):
    env = maze.MazeEnv()
    z = env.reset(0)
    np.testing.assert_allclose(z.pose, 0.0, atol=0.05)
    assert np.all(np.abs(z.mode - 1.0) < 0.1)  # free in x, y and z at the start
    skill = next(s for s in _skills(maze) if s.id == 0)
    t = env.execute(skill)
    assert t.duration > 0 and t.distance > 5 and t.terminal is None


def _skills(maze):
    import funnels

    trainer = funnels.Trainer({"seed": 0}, maze.maze_demonstration())
    return trainer.skills


def test_a_tiny_run_prints_both_successes(maze, capsys, tmp_path):
    args = ["--exploration", "4", "--training", "2", "--checkpoint-every", "2",
            "--evaluation", "2", "--quiet", "--save", str(tmp_path / "run.ron")]
    assert maze.main(args) == 0
    out = capsys.readouterr().out
    assert "demonstration success:" in out and "trained policy success:" in out
    assert (tmp_path / "run.ron").exists()
