"""funnels.gym without a simulator: the timing and reward rules, the path cutting and the
refusal of bad specifications, on small stand-in environments. In the Meta-World virtual
environment (scripts/test-metaworld) with the other tests of this folder."""

import math

import numpy as np
import pytest

pytest.importorskip("metaworld.policies", reason="the Meta-World tests run in scripts/metaworld-env's venv")
gymnasium = pytest.importorskip("gymnasium")

import funnels  # noqa: E402
import funnels.gym as fg  # noqa: E402

Box, Discrete = gymnasium.spaces.Box, gymnasium.spaces.Discrete


class PointEnv:
    """A hand that follows its set point exactly but for a rigid wall at x = 5 cm: the
    observation is [x, y, z] in metres, the action a displacement of the set point, 1 cm per
    unit."""

    def __init__(self, action_space=None, obs_n=3, nan_at=None, nan_above_y_m=None):
        self.action_space = action_space or Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = Box(-np.inf, np.inf, (obs_n,), np.float64)
        self.p = np.zeros(obs_n)
        self.setpoint = np.zeros(3)
        self.steps = 0
        self.nan_at = nan_at
        self.nan_above_y_m = nan_above_y_m

    def reset(self, seed=None):
        self.p[:] = 0.0
        self.setpoint[:] = 0.0
        return self.p.copy(), {}

    def step(self, a):
        self.steps += 1
        self.setpoint += np.asarray(a[:3], dtype=float) * 0.01
        self.p[:3] = self.setpoint
        self.p[0] = min(self.p[0], 0.05)
        obs = self.p.copy()
        if self.nan_at is not None and self.steps >= self.nan_at:
            obs[1] = np.nan
        if self.nan_above_y_m is not None and obs[1] > self.nan_above_y_m:
            obs[1] = np.nan  # a simulation diverging during the second skill
        return obs, 0.0, False, False, {"success": bool(self.p[1] > 0.1)}


def point_spec(**kw):
    return fg.GymSpec(hand=(0, 1, 2), dt_s=0.01, gripper_action=None, **kw)


def test_charge_follows_the_rules_of_your_robot():
    # A failed skill: motion and probe charged up to the limit, the probe in full in the reward.
    c = fg.charge(2.0, 1.0, 30.0, False, elapsed_s=18.5, time_limit_s=20.0)
    assert c.duration_s == pytest.approx(1.5) and c.elapsed_s == pytest.approx(20.0)
    assert c.reward == pytest.approx(-0.3 - 3.0) and c.terminal == "timeout"
    # A goal: the probe is not charged, no time term in the reward.
    g = fg.charge(2.0, 1.0, 30.0, True, elapsed_s=5.0, time_limit_s=20.0)
    assert (g.duration_s, g.reward, g.terminal, g.elapsed_s) == (2.0, pytest.approx(-0.3), "goal", 7.0)
    # Neither: the whole time, no terminal.
    n = fg.charge(2.0, 1.0, 10.0, False, elapsed_s=0.0, time_limit_s=20.0)
    assert (n.duration_s, n.terminal) == (3.0, None) and n.reward == pytest.approx(-3.1)
    tr = fg.make_transition(funnels.AugmentedState([0, 0, 0], None, [1, 1, 1]), 10.0, n)
    assert (tr.reward, tr.duration, tr.distance, tr.terminal) == (n.reward, 3.0, 10.0, None)
    with pytest.raises(ValueError, match="motion_s"):
        fg.charge(-1.0, 1.0, 0.0, False, 0.0, 20.0)


def test_douglas_peucker_keeps_corners_and_turning_points():
    t = np.linspace(0, 1, 21)[:, None]
    path = np.vstack([t * [10, 0, 0], [10, 0, 0] + t[1:] * [0, 10, 0]])
    assert fg.douglas_peucker(path, 0.5) == [0, 20, 40]
    down_up = np.vstack([t * [0, 0, -10], [0, 0, -10] + t[1:] * [0, 0, 10]])
    assert fg.douglas_peucker(down_up, 0.5) == [0, 20, 40]  # out and back: the bottom kept
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="tolerance"):
            fg.douglas_peucker(path, bad)


def test_a_gripper_change_while_moving_goes_to_where_the_motion_ends():
    # Down 10 cm in 20 steps, closing at step 12 while still descending, then sideways.
    t = np.linspace(0, 1, 21)[:, None]
    path = np.vstack([t * [0, 0, -10], [0, 0, -10] + t[1:] * [10, 0, 0]])
    grip = np.r_[np.full(12, -1.0), np.full(28, 1.0)]
    rec = fg.Recording(path, grip, True, 40, 0.05)
    skills = fg.cut_path(rec, tolerance_cm=0.5)
    assert [list(np.round(s.goal, 6)) for s in skills] == [[0, 0, -10], [10, 0, -10]]
    assert [s.gripper for s in skills] == [-1.0, 1.0]  # closes at the bottom, not mid-air
    # A change while the hand is still is placed where it happened.
    hold = np.vstack([path[:21], np.repeat(path[20:21], 10, axis=0), path[21:]])
    grip2 = np.r_[np.full(25, -1.0), np.full(24, 1.0)]
    skills2 = fg.cut_path(fg.Recording(hold, grip2, True, 49, 0.05), tolerance_cm=0.5)
    assert [s.gripper for s in skills2] == [-1.0, 1.0]
    assert np.allclose(skills2[0].goal, [0, 0, -10])
    # A change at a corner while moving belongs to the motion that starts there: approach
    # along x, close 0.5 cm before the corner, descend, lift.
    path3 = np.vstack([t * [10, 0, 0], [10, 0, 0] + t[1:] * [0, 0, -10], [10, 0, -10] + t[1:] * [0, 0, 10]])
    grip3 = np.r_[np.full(19, -1.0), np.full(41, 1.0)]
    skills3 = fg.cut_path(fg.Recording(path3, grip3, True, 60, 0.05), tolerance_cm=1.0)
    assert [list(np.round(s.goal, 6)) for s in skills3] == [[10, 0, 0], [10, 0, -10], [10, 0, 0]]
    assert [s.gripper for s in skills3] == [-1.0, None, 1.0]  # closes at the bottom
    with pytest.raises(ValueError, match="tolerance_cm"):
        fg.cut_path(rec, tolerance_cm=0.0)


def test_the_adapter_runs_skills_with_the_rules():
    ad = fg.GymAdapter(PointEnv(), point_spec(), fg.SkillParams(goal_noise_cm=0.0, time_limit_s=5.0),
                       reset_env=lambda env, rng: env.reset()[0])
    assert ad.layout() == funnels.StateLayout(3, 0, 3)
    s0 = ad.reset(3)
    assert np.allclose(s0.mode, 1.0, atol=0.1)  # a free hand, settled before the probe
    tr = ad.execute(fg.DemoSkill(np.array([10.0, 0.0, 0.0])))  # the wall stops it at x = 5
    assert tr.next.pose[0] == pytest.approx(5.0, abs=0.05) and tr.terminal is None
    assert tr.next.mode[0] < 0.2 and tr.next.mode[1] > 0.8  # blocked along x, free along y
    assert tr.reward == pytest.approx(-tr.distance / 100 - tr.duration)
    goal = ad.execute(fg.DemoSkill(np.array([5.0, 12.0, 0.0])))
    assert goal.terminal == "goal" and goal.reward == pytest.approx(-goal.distance / 100)
    assert ad.elapsed_s <= 5.0
    assert 0 < ad.overhead()


def test_the_time_limit_ends_a_skill():
    ad = fg.GymAdapter(PointEnv(), point_spec(), fg.SkillParams(goal_noise_cm=0.0, time_limit_s=1.0),
                       reset_env=lambda env, rng: env.reset()[0])
    ad.reset(0)
    tr = ad.execute(fg.DemoSkill(np.array([0.0, -100.0, 0.0])))  # 5 s at 20 cm/s
    assert tr.terminal == "timeout" and tr.duration == pytest.approx(1.0)
    assert tr.next.pose[1] == pytest.approx(-20.0, abs=1.0)


def test_bad_specifications_are_refused_naming_the_field():
    with pytest.raises(ValueError, match=r"GymSpec.hand\[2\] = 3: out of range for an observation of 3"):
        fg.GymAdapter(PointEnv(), fg.GymSpec(hand=(0, 1, 3), dt_s=0.01, gripper_action=None))
    feat = fg.Feature("lid", 7)
    with pytest.raises(ValueError, match=r"features\[0\].index \(lid\) = 7"):
        fg.GymAdapter(PointEnv(), point_spec(features=(feat,)))
    with pytest.raises(ValueError, match="not a Box"):
        fg.GymAdapter(PointEnv(action_space=Discrete(4)), point_spec())
    with pytest.raises(ValueError, match="entries \\[3\\] are neither a displacement nor the gripper"):
        fg.GymAdapter(PointEnv(action_space=Box(-1.0, 1.0, (4,), np.float32)), point_spec())
    with pytest.raises(ValueError, match="a displacement needs finite bounds around 0"):
        fg.GymAdapter(PointEnv(action_space=Box(0.0, 1.0, (3,), np.float32)), point_spec())
    with pytest.raises(ValueError, match="gripper_action = 3: out of range"):
        fg.GymAdapter(PointEnv(), fg.GymSpec(hand=(0, 1, 2), dt_s=0.01))
    with pytest.raises(ValueError, match=r"GymSpec.hand\[1\] = -1"):
        fg.GymSpec(hand=(0, -1, 2), dt_s=0.01)
    with pytest.raises(ValueError, match="GymSpec.dt_s"):
        fg.GymSpec(hand=(0, 1, 2), dt_s=0.0)
    with pytest.raises(ValueError, match="SkillParams.speed_cm_s = -5"):
        fg.SkillParams(speed_cm_s=-5)
    with pytest.raises(ValueError, match="SkillParams.probe_cm = nan"):
        fg.SkillParams(probe_cm=math.nan)
    with pytest.raises(ValueError, match="SkillParams.goal_noise_cm"):
        fg.SkillParams(goal_noise_cm=-1.0)


def test_a_non_finite_observation_is_a_value_error_and_a_recorded_failure():
    ad = fg.GymAdapter(PointEnv(nan_at=5), point_spec(), reset_env=lambda env, rng: env.reset()[0])
    with pytest.raises(ValueError, match="observation entry 1 = nan is not finite"):
        ad.reset(0)
    assert issubclass(fg.NonFiniteObservation, funnels.SkillFailure)


def test_waypoints_by_hand():
    skills = fg.hand_skills([[1, 2, 3], (np.array([4.0, 5, 6]), 1.0)])
    assert [s.gripper for s in skills] == [None, 1.0]
    assert fg.demonstration_dicts(skills)[1]["gripper"] == 1.0
    with pytest.raises(ValueError, match=r"waypoints\[1\]: a goal needs 3 finite entries"):
        fg.hand_skills([[1, 2, 3], [1, 2]])
    with pytest.raises(ValueError, match=r"waypoints\[0\]: a goal needs 3 finite entries"):
        fg.hand_skills([[math.inf, 0, 0]])


def test_a_non_finite_observation_inside_a_run_is_a_recorded_failure():
    env = PointEnv(nan_above_y_m=0.06)
    ad = fg.GymAdapter(env, point_spec(), reset_env=lambda e, rng: e.reset()[0])
    params = funnels.TrainerParams(seed=1, exploration_episodes=1, training_episodes=0,
                                   evaluation_episodes=1, validation_episodes=0)
    trainer = funnels.Trainer(params, [[3.0, 0.0, 0.0], [3.0, 12.0, 0.0]])
    ends = []
    trainer.run(ad, progress=lambda e: ends.append(e["data"]) if e["event"] == "episode_finished" else None)
    assert trainer.done and ends
    assert all(e["end"] != "Goal" for e in ends)
    assert "observation entry 1 = nan is not finite" in repr(ends[0]["end"])
    assert ends[0]["skills"] == [0, 1]  # recorded up to the failing skill
