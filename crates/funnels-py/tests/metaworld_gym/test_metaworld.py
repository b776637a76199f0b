"""funnels.gym on real Meta-World tasks, on a tiny budget: the adapter, the demonstration
recorded from the task's scripted expert, and a `funnels.Trainer` run through the adapter.
Runs in the Meta-World virtual environment (scripts/test-metaworld)."""

import warnings

import numpy as np
import pytest

pytest.importorskip("metaworld.policies", reason="the Meta-World tests run in scripts/metaworld-env's venv")

import funnels  # noqa: E402
import funnels.gym as fg  # noqa: E402


@pytest.fixture(scope="module")
def drawer():
    warnings.simplefilter("ignore")  # the experts' "Constant(s) may be too high"
    adapter, task = fg.metaworld_adapter("drawer-open-v3", object_noise=0.25)
    demo = fg.metaworld_demonstration(adapter, task, report=None)
    skills, rec = demo.skills, demo.recording
    return adapter, task, skills, rec


def test_the_drawer_demonstration_is_cut_from_the_expert(drawer):
    adapter, task, skills, rec = drawer
    assert rec.success and rec.hand_cm.shape[1] == 3
    assert 3 <= len(skills) <= 6
    assert skills[0].gripper == -1.0 and all(s.gripper is None for s in skills[1:])
    # The last goal is where the expert's hand was when the drawer counted as open.
    assert np.linalg.norm(skills[-1].goal - rec.hand_cm[-1]) < 1e-9
    assert adapter.layout() == funnels.StateLayout(3, 4, 3)


def test_the_drawer_adapter_episode(drawer):
    adapter, task, skills, rec = drawer
    s0 = adapter.reset(7)
    # The hand settled before the probe: free along every axis.
    assert np.all(np.abs(s0.mode - 1.0) < 0.3), s0.mode
    assert s0.object[0] == pytest.approx(10.0, abs=0.2)  # fingers open: 10 cm apart
    elapsed, transitions = 0.0, []
    for s in skills:
        tr = adapter.execute(s)
        transitions.append(tr)
        elapsed += tr.duration
        assert np.all(np.isfinite(tr.next.to_array()))
        if tr.terminal == "goal":
            assert tr.reward == pytest.approx(-tr.distance / 100)
        else:
            assert tr.reward < -tr.distance / 100 - tr.duration + 1e-9  # the probe in full
        if tr.terminal:
            break
    assert elapsed == pytest.approx(adapter.elapsed_s) and elapsed <= adapter.params.time_limit_s
    # Seeded: the same seed gives the same episode.
    again = adapter.reset(7)
    assert np.array_equal(again.to_array(), s0.to_array())
    first = adapter.execute(skills[0])
    assert np.array_equal(first.next.to_array(), transitions[0].next.to_array())
    assert adapter.overhead() < 0.5  # the measured figure (docs/GYM.md) is a few per cent


def test_the_nominal_demonstration_succeeds_through_the_adapter(drawer):
    adapter, task, skills, rec = drawer
    nominal, _ = fg.metaworld_adapter("drawer-open-v3", object_noise=0.0)
    rate, wins = fg.evaluate_demonstration(nominal, skills, 2, first_seed=0)
    assert len(wins) == 2 and rate >= 0.5


def test_the_peg_close_is_moved_to_the_end_of_the_descent():
    warnings.simplefilter("ignore")
    adapter, task = fg.metaworld_adapter("peg-insert-side-v3", object_noise=0.0)
    demo = fg.metaworld_demonstration(adapter, task, report=None)
    skills, rec = demo.skills, demo.recording
    closing = [k for k in range(1, len(rec.gripper)) if rec.gripper[k] > 0 >= rec.gripper[k - 1]]
    assert len(closing) == 1
    k = closing[0]
    # The expert closes while still descending (the hand moves on downwards after step k) ...
    assert rec.hand_cm[k, 2] - rec.hand_cm[k:, 2].min() > 1.0
    (i,) = [i for i, s in enumerate(skills) if s.gripper is not None and s.gripper > 0]
    # ... and the skill that closes starts where the descent ends, at the lowest goal.
    start = skills[i - 1].goal
    assert start[2] == pytest.approx(rec.hand_cm[:, 2].min(), abs=1.0)


def test_metaworld_settings_are_checked():
    with pytest.raises(ValueError, match="not a Meta-World v3 task"):
        fg.MetaWorldTask("drawer-open-v2")
    with pytest.raises(ValueError, match="object_noise = 2"):
        fg.MetaWorldTask("drawer-open-v3", object_noise=2.0)


def test_a_tiny_training_run_on_the_drawer(drawer):
    adapter, task, skills, rec = drawer
    params = funnels.TrainerParams(
        seed=1, exploration_episodes=2, training_episodes=1, checkpoint_every=1,
        evaluation_episodes=1, validation_episodes=0,
    )
    trainer = funnels.Trainer(params, fg.demonstration_dicts(skills))
    events = []
    trainer.run(adapter, progress=lambda e: events.append(e["event"]))
    assert trainer.done
    assert 0.0 <= trainer.demonstration_success <= 1.0
    assert events.count("episode_finished") >= 4
    assert len(trainer.success_curve()) == 2


def test_the_example_runs_on_a_tiny_budget():
    import pathlib
    import subprocess
    import sys

    example = pathlib.Path(__file__).resolve().parents[4] / "examples" / "python" / "metaworld_task.py"
    out = subprocess.run(
        [sys.executable, str(example), "--exploration", "2", "--training", "1", "--evaluation", "1"],
        capture_output=True, text=True, timeout=600, check=True,
    ).stdout
    assert "demonstration: 4 skills cut from" in out and "open-loop success" in out
    assert "success curve: [(0, " in out and "recovery skills; adapter overhead" in out
    code = [line for line in example.read_text().splitlines()
            if line.strip() and not line.strip().startswith("#")]
    assert len(code) <= 40  # the bound on the user code a Meta-World task takes
