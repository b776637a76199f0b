"""Trainer over a Python environment: a run, progress events, an environment that raises,
save / load and resume with identical results."""

import numpy as np
import pytest

import funnels
from conftest import DEMONSTRATION, WallEnv, tiny_trainer_params


def summary(t: funnels.Trainer):
    model = t.model
    return (
        t.success_curve(),
        t.demonstration_success,
        t.checkpoints,
        t.training,
        t.exploration,
        model.to_ron() if model else None,
        [(s.id, list(s.goal)) for s in t.skills],
    )


@pytest.fixture(scope="module")
def finished():
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    events = []
    t.run(WallEnv(), progress=events.append)
    return t, events


def test_a_run_completes_with_checkpoints(finished):
    t, events = finished
    assert t.done and t.next_step == "Done"
    assert [c["training_episodes"] for c in t.checkpoints] == [0, 3, 6]
    assert 0.0 <= t.demonstration_success <= 1.0
    assert len(t.exploration) == 12 and len(t.training) == 6
    kinds = {e["event"] for e in events}
    assert {"step_started", "episode_finished", "model_updated", "checkpoint_evaluated",
            "demonstration_evaluated"} <= kinds
    ex = t.experiences()
    assert ex["z"].shape[1] == 4 and ex["layout"] == funnels.StateLayout(2, 0, 2)
    again = funnels.FunnelModel.fit(ex["z"], ex["a"], ex["r"], ex["z_next"], ex["done"], ex["layout"],
                                    t.params.funnel, timeout=ex["timeout"], duration=ex["duration"])
    assert again.experiences_seen == t.model.experiences_seen


def test_checkpoints_report_their_validation_and_the_model_they_deployed(finished):
    t, _ = finished
    cs = t.checkpoints
    assert cs[0]["deployed"] == 0
    for k, c in enumerate(cs):
        assert len(c["validation"]["episodes"]) == 4
        assert c["validation_success_rate"] == sum(
            e["end"] == "Goal" for e in c["validation"]["episodes"]) / 4
        if k > 0:
            before = cs[k - 1]["deployed"]
            keeps = cs[before]["validation_success_rate"] > c["validation_success_rate"]
            assert c["deployed"] == (before if keeps else k)
    # What the robot executed up to each checkpoint: 12 exploration episodes, the training
    # episodes so far and 4 validation episodes per checkpoint, evaluations not counted.
    for k, c in enumerate(cs):
        cost = c["robot_cost"]
        assert (cost["exploration"], cost["training"], cost["validation"]) == (
            12, c["training_episodes"], 4 * (k + 1))
        runs = t.exploration + t.training[:c["training_episodes"]] + [
            e for d in cs[:k + 1] for e in d["validation"]["episodes"]]
        assert cost["robot_time_s"] == pytest.approx(sum(e["duration"] for e in runs))
        assert 0 < cost["probes"] <= sum(len(e["skills"]) for e in runs)
    last = cs[-1]["deployed"]
    assert (t.deployed_model.to_ron() == t.model.to_ron()) == (last == len(cs) - 1)
    off = funnels.Trainer(tiny_trainer_params(validation_episodes=0), DEMONSTRATION)
    assert off.deployed_model is None
    off.run(WallEnv())
    assert off.deployed_model.to_ron() == off.model.to_ron()
    assert all(c["validation"] is None and c["deployed"] == c["index"] for c in off.checkpoints)
    assert off.training == t.training
    with pytest.raises(ValueError, match="validation_episodes"):
        funnels.TrainerParams(validation_episodes=-1)


def test_resume_after_save_and_load_is_identical(finished, tmp_path):
    full, _ = finished
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    env = WallEnv()
    path = tmp_path / "run.ron"
    for _ in range(18):  # into the training episodes
        t.step(env)
    t.save(path)
    resumed = funnels.Trainer.load(path)
    assert summary(resumed) == summary(t)
    resumed.run(WallEnv(), save_path=path)
    assert summary(resumed) == summary(full)
    assert summary(funnels.Trainer.load(path)) == summary(full)


def test_an_exception_in_the_environment_reaches_the_caller_and_changes_nothing(finished):
    full, _ = finished
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    env = WallEnv()
    for _ in range(16):
        t.step(env)
    before = summary(t)
    step = t.next_step
    broken = WallEnv(raise_at=2)
    with pytest.raises(RuntimeError, match="lost its connection") as info:
        t.step(broken)
    assert any(entry.name == "execute" for entry in info.traceback)
    assert summary(t) == before and t.next_step == step
    t.run(WallEnv())
    assert summary(t) == summary(full)


def test_an_exception_in_the_progress_callback_propagates():
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)

    def progress(event):
        if event["event"] == "episode_finished":
            raise KeyError("stop")

    with pytest.raises(KeyError, match="stop"):
        t.step(WallEnv(), progress)
    assert t.next_step == {"Explore": {"episode": 0}}


def test_skill_failure_is_a_recorded_failure():
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    t.step(WallEnv(fail_at=1))
    (record,) = t.exploration
    assert "EnvironmentError" in record["end"] and "emergency stop" in str(record["end"])


class WrongState(WallEnv):
    def reset(self, seed):
        return funnels.AugmentedState([0.0, 0.0, 0.0], None, [1.0, 1.0])


class NotAState(WallEnv):
    def reset(self, seed):
        return (0.0, 0.0)


class NoLayout:
    def reset(self, seed):
        return None


@pytest.mark.parametrize("env, error", [(WrongState(), TypeError), (NotAState(), TypeError), (NoLayout(), TypeError)])
def test_bad_environments_raise(env, error):
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    with pytest.raises(error):
        t.step(env)
    assert t.exploration == []


def test_bad_demonstrations_and_params_raise(tmp_path):
    with pytest.raises(ValueError, match="no skills"):
        funnels.Trainer(tiny_trainer_params(), [])
    with pytest.raises(ValueError, match="demonstration"):
        funnels.Trainer(tiny_trainer_params(), [[1.0, 2.0], [1.0]])
    with pytest.raises(ValueError):
        funnels.Trainer(tiny_trainer_params(), [[np.nan, 0.0]])
    with pytest.raises(ValueError, match="`checkpoint_every`"):
        funnels.Trainer({"checkpoint_every": 0}, DEMONSTRATION)
    with pytest.raises(TypeError):
        funnels.Trainer(tiny_trainer_params(), 5)
    t = funnels.Trainer({"seed": 1}, [{"goal": [30.0, 0.0], "gripper": None}, [30.0, 10.0]])
    assert [s.id for s in t.skills] == [0, 1] and t.skills[0].demonstrated
    with pytest.raises(TypeError):  # pose of 3 against goals of 2
        t.step(WrongState())
    (tmp_path / "run.ron").write_text("(format_version: 1")
    with pytest.raises(ValueError, match="run.ron"):
        funnels.Trainer.load(tmp_path / "run.ron")


class Recording(WallEnv):
    def __init__(self):
        super().__init__()
        self.threads = set()

    def execute(self, skill):
        import threading

        self.threads.add(threading.get_ident())
        return super().execute(skill)


def test_the_environment_runs_on_the_calling_thread():
    import threading

    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    env = Recording()
    for _ in range(15):  # exploration, the fit, both evaluations
        t.step(env)
    assert env.threads == {threading.get_ident()}
    other = Recording()
    worker = threading.Thread(target=lambda: t.step(other))
    worker.start()
    worker.join()
    assert len(other.threads) == 1 and other.threads != env.threads
    assert len(t.training) == 1


def test_keyboard_interrupt_stops_a_step_cleanly():
    class Interrupted(WallEnv):
        def execute(self, skill):
            raise KeyboardInterrupt

    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    with pytest.raises(KeyboardInterrupt):
        t.step(Interrupted())
    assert t.exploration == []


def test_a_nan_state_is_a_recorded_failure_as_in_rust():
    class Diverging(WallEnv):
        def execute(self, skill):
            t = super().execute(skill)
            return funnels.Transition(funnels.AugmentedState([np.nan, 0.0], None, [1.0, 1.0]),
                                      t.reward, t.duration, t.distance, t.terminal)

    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    t.step(Diverging())
    (record,) = t.exploration
    assert "EnvironmentError" in record["end"]


def test_a_callback_that_calls_the_busy_trainer_undoes_the_step():
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    with pytest.raises(RuntimeError, match="borrowed"):
        t.step(WallEnv(), lambda event: t.done)
    assert t.exploration == [] and not t.done


class SeedLog(WallEnv):
    """WallEnv that remembers every seed its `reset` was given."""

    def __init__(self):
        super().__init__()
        self.seeds = []

    def reset(self, seed):
        self.seeds.append(seed)
        return super().reset(seed)


def test_events_carry_what_the_trainer_reports():
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    events = []
    t.run(WallEnv(), progress=events.append)
    checkpoints = [e["data"] for e in events if e["event"] == "checkpoint_evaluated"]
    assert checkpoints == t.checkpoints  # validation_success_rate and deployed included
    assert all("validation_success_rate" in c and "deployed" in c for c in checkpoints)
    (demo,) = [e["data"] for e in events if e["event"] == "demonstration_evaluated"]
    assert demo == t.demonstration_baseline
    assert demo["success_rate"] == t.demonstration_success
    assert len(demo["episodes"]) == t.params.evaluation_episodes
    assert funnels.Trainer(tiny_trainer_params(), DEMONSTRATION).demonstration_baseline is None
    library = t.library_ron()  # the Rust SkillLibrary::to_ron, an experiments run's library.ron
    assert library.count("Demonstration(") == len(DEMONSTRATION)
    assert library.count("goal:") == len(t.skills)


def test_environment_seed_is_the_seed_the_trainer_resets_with():
    params = tiny_trainer_params()
    env = SeedLog()
    t = funnels.Trainer(params, DEMONSTRATION)
    phases = []
    while not t.done:
        step = t.next_step
        before = len(env.seeds)
        t.step(env)
        phases.append((step, env.seeds[before:]))
    p = t.params
    seed = lambda phase, k: funnels.environment_seed(p.seed, phase, k)  # noqa: E731
    explore = [s for step, seeds in phases if isinstance(step, dict) and "Explore" in step for s in seeds]
    assert explore == [seed("exploration", k) for k in range(p.exploration_episodes)]
    train = [s for step, seeds in phases if isinstance(step, dict) and "Train" in step for s in seeds]
    assert train == [seed("training", k) for k in range(p.training_episodes)]
    evaluation = [seed("evaluation", k) for k in range(p.evaluation_episodes)]
    validation = [seed("validation", k) for k in range(p.validation_episodes)]
    (demo,) = [seeds for step, seeds in phases if step == "EvaluateDemonstration"]
    assert demo == evaluation  # the demonstration baseline faces the evaluation episodes
    for step, seeds in phases:
        if isinstance(step, dict) and "Evaluate" in step:
            # Each checkpoint validates its fitted model, then evaluates the deployed one.
            assert sorted(seeds) == sorted(validation + evaluation), step
    assert len(set(evaluation) | set(validation)) == len(evaluation) + len(validation)
    with pytest.raises(ValueError, match='phase = "demo"'):
        funnels.environment_seed(1, "demo", 0)


def test_progress_gets_every_episode_as_it_ends_also_inside_evaluations():
    env = SeedLog()
    t = funnels.Trainer(tiny_trainer_params(), DEMONSTRATION)
    resets_when_reported = []

    def progress(event):
        if event["event"] == "episode_finished":
            resets_when_reported.append((event["data"]["phase"], len(env.seeds)))

    t.run(env, progress=progress)
    # Each episode is reported right after its own reset, before the next one starts.
    assert [n for _, n in resets_when_reported] == list(range(1, len(env.seeds) + 1))
    phases = {str(p) for p, _ in resets_when_reported}
    assert any("Evaluation" in p for p in phases) and any("Validation" in p for p in phases)
