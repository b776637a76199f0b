"""FunnelModel: fit and queries identical to Rust, save / load, logs, bad inputs."""

import numpy as np
import pytest

import funnels
from conftest import LAYOUT, chain_data, run_reference, write_csv_log, write_ron_log


def fit(data, params=None, **kw):
    return funnels.FunnelModel.fit(
        data["z"], data["a"], data["r"], data["z_next"], data["done"], LAYOUT, params,
        duration=data["duration"], **kw,
    )


def queries(data):
    rng = np.random.default_rng(11)
    picks = rng.choice(len(data["z"]), 12, replace=False)
    near = data["z"][picks] + rng.normal(0, 0.5, (12, 4))
    return np.vstack([near, [[50.0, 50.0, 1.0, 1.0]]])  # and a far outlier


@pytest.mark.parametrize("params", [{}, {"use_contact_modes": False, "greedy_prior_count": 0.0}])
def test_fit_and_queries_are_identical_to_rust(tmp_path, reference_bin, params):
    data = chain_data()
    p = funnels.FunnelParams(params)
    model = fit(data, p)
    log, ron_params, qfile = tmp_path / "log.ron", tmp_path / "params.ron", tmp_path / "q.csv"
    write_ron_log(log, data)
    ron_params.write_text(p.to_ron())
    zs = queries(data)
    qfile.write_text("\n".join(",".join(repr(float(v)) for v in z) for z in zs) + "\n")
    model.save(tmp_path / "model.ron")
    rust = run_reference(reference_bin, log, ron_params, qfile, model=tmp_path / "model.ron")
    assert rust["same_as_file"] is True
    assert model.to_ron() == rust["model_ron"]
    for i, z in enumerate(zs):
        assert model.greedy(z) == rust["greedy"][i]
        assert model.q_values(z) == {s: v for s, v in rust["q_values"][i]}
        assert model.sample(z, i) == rust["sample"][i]


def test_model_reads_like_the_cli(tmp_path):
    data = chain_data()
    model = fit(data)
    assert len(model.regions()) >= 3 and model.skills() == [0, 1]
    assert model.experiences_seen == len(data["a"])
    assert model.fit_report["regions"] == len(model.regions())
    r = model.regions()[0]
    assert r["mean"].shape == (4,) and r["cov"].shape == (4, 4)
    z = data["z"][0]
    assert model.greedy(z) == 0
    assert model.greedy(funnels.AugmentedState(z[:2], None, z[2:])) == 0
    assert set(model.q_values(z)) <= {0, 1}
    assert model.region_log_densities(z).shape == (len(model.regions()),)
    path = tmp_path / "model.ron"
    model.save(path)
    assert path.read_text().startswith("ModelFile(")
    again = funnels.FunnelModel.load(path)
    assert again == model and again.to_ron() == model.to_ron()
    assert again.fit_report is None and again.layout == LAYOUT


def test_logs_fit_the_same_model(tmp_path):
    data = chain_data()
    model = fit(data)
    write_csv_log(tmp_path / "log.csv", data)
    write_ron_log(tmp_path / "log.ron", data)
    assert funnels.FunnelModel.fit_log(tmp_path / "log.csv") == model
    assert funnels.FunnelModel.fit_log(str(tmp_path / "log.ron")) == model
    loaded = funnels.load_experiences(tmp_path / "log.csv")
    np.testing.assert_array_equal(loaded["z"], data["z"])
    np.testing.assert_array_equal(loaded["done"], data["done"])
    assert loaded["layout"] == LAYOUT


def test_update_keeps_regions_and_counts_experiences():
    data = chain_data(20)
    model = fit({k: v[:20] for k, v in data.items()})
    report = model.update(data["z"], data["a"], data["r"], data["z_next"], data["done"])
    assert model.experiences_seen == 40 and report["funnels"] >= 2


def bad(data, **changes):
    d = dict(data)
    d.update(changes)
    return d


@pytest.mark.parametrize(
    "change, error, match",
    [
        (dict(z=np.zeros((60, 3))), ValueError, r"`z` must have shape \(n, 4\)"),
        (dict(z_next=np.zeros((59, 4))), ValueError, "z_next"),
        (dict(a=np.zeros(59, dtype=int)), ValueError, "`a`"),
        (dict(a=np.full(60, 0.5)), TypeError, "`a`"),
        (dict(a=np.full(60, -1)), ValueError, "`a`"),
        (dict(r=np.full(60, np.nan)), ValueError, "`r`"),
        (dict(r=np.array(["x"] * 60)), TypeError, "`r`"),
        (dict(done=np.full(60, 2)), ValueError, "`done`"),
        (dict(z=np.full((60, 4), np.inf)), ValueError, "not finite"),
        (dict(z=np.zeros((0, 4)), z_next=np.zeros((0, 4)), a=[], r=[], done=[], duration=[]), ValueError, "no experiences"),
        (dict(z="abc"), TypeError, "`z`"),
        (dict(z=[[1, 2], [3]]), TypeError, "`z`"),
        (dict(duration=np.full(60, -1.0)), ValueError, "duration"),
    ],
)
def test_bad_arrays_raise(change, error, match):
    with pytest.raises(error, match=match):
        fit(bad(chain_data(), **change))


def test_bad_layouts_params_and_queries_raise(tmp_path):
    data = chain_data()
    with pytest.raises(TypeError, match="layout"):
        funnels.FunnelModel.fit(data["z"], data["a"], data["r"], data["z_next"], data["done"], "2,0,2")
    with pytest.raises(ValueError, match="pose"):
        funnels.StateLayout(0, 0, 2)
    # Beyond the state-size cap: refused where it is made, naming the cap.
    with pytest.raises(ValueError, match=r"StateLayout\(pose=1000000, object=0, mode=3\): 1000003 entries, at most 64"):
        funnels.StateLayout(pose=10**6, object=0, mode=3)
    with pytest.raises(ValueError, match="at most 64"):
        funnels.StateLayout(60, 2, 3)
    assert funnels.StateLayout(60, 1, 3).dim == 64
    with pytest.raises(ValueError, match="`gamma`"):
        fit(data, {"gamma": 3.0})
    with pytest.raises(ValueError, match="done"):
        fit(data, timeout=data["done"])
    model = fit(data)
    for z in ([1.0, 2.0], np.zeros((2, 4)), [np.nan, 0, 1, 1], [], "z"):
        with pytest.raises((ValueError, TypeError)):
            model.greedy(z)
    with pytest.raises(ValueError, match="layout"):
        model.greedy(funnels.AugmentedState([0, 0, 0], None, [1, 1]))
    with pytest.raises(OverflowError):
        model.sample(data["z"][0], -1)
    with pytest.raises(FileNotFoundError):
        funnels.FunnelModel.load(tmp_path / "missing.ron")
    (tmp_path / "broken.ron").write_text("ModelFile(format_version: 1, params: (")
    with pytest.raises(ValueError, match="broken.ron"):
        funnels.FunnelModel.load(tmp_path / "broken.ron")
    (tmp_path / "log.csv").write_text("skill,reward\n0,1\n")
    with pytest.raises(ValueError, match="header"):
        funnels.FunnelModel.fit_log(tmp_path / "log.csv")


def near(p, k):
    """The Rust tests' `near`: points on a golden-angle spiral within 0.2 of `p`."""
    a, r = k * 2.399963, 0.2 * ((k % 5) + 1) / 5
    return [p[0] + r * np.cos(a), p[1] + r * np.sin(a)]


def retried_in_place(params=None):
    """funnel-core's `retried_in_place`: at A skill 0 reaches the goal in 10 episodes and in
    10 others leaves the robot at A twice until the time runs out; skill 1 goes from A to M
    and skill 2 from M to the goal, 10 episodes each; every reward -1."""
    A, M, G = [0.0, 0.0], [10.0, 0.0], [20.0, 0.0]
    free = [1.0, 1.0]
    rows = []  # (z, a, z', goal, timeout)
    for k in range(10):
        rows.append((near(A, k), 0, near(G, k), True, False))
        again = near(A, k + 10)
        rows.append((near(A, k + 20), 0, again, False, False))
        rows.append((again, 0, near(A, k + 30), False, True))
        rows.append((near(A, k + 40), 1, near(M, k), False, False))
        rows.append((near(M, k + 10), 2, near(G, k + 10), True, False))
    z = np.array([p + free for p, *_ in rows])
    z_next = np.array([q + free for _, _, q, *_ in rows])
    a = np.array([s for _, s, *_ in rows], dtype=np.int64)
    done = np.array([g for *_, g, _ in rows])
    timeout = np.array([t for *_, t in rows])
    n = len(rows)
    return funnels.FunnelModel.fit(
        z, a, -np.ones(n), z_next, done, LAYOUT, params, timeout=timeout, duration=np.ones(n)
    )


def test_the_policy_values_a_retry_by_the_records_retries():
    # The hand-computed values of funnel-core's test: -4.204 for a first try of skill 0,
    # -5.681 for a retry, below skill 1's -5.083 (timeouts that bootstrap).
    model = retried_in_place({})
    z = np.array([0.0, 0.0, 1.0, 1.0])
    region = model.current_region(z)
    policy = model.policy()
    assert model.greedy(z) == 0 and abs(model.greedy_values(z)[0] - -4.204) < 0.002
    assert policy.select(z) == 0 and policy.tries(region, 0) == 1
    again = policy.values(z)
    assert abs(again[0] - -5.681) < 0.002 and abs(again[1] - -5.083) < 0.002
    assert policy.select(z) == 1 and policy.tries(region, 1) == 1
    policy.reset()
    assert policy.tries(region, 0) == 0 and policy.select(z) == 0
    assert policy.model.to_ron() == model.to_ron()
    # One value per funnel (-4.770 for skill 0): the retry ranks skill 0 again.
    one = retried_in_place({"greedy_retry_values": 0}).policy()
    assert one.select(z) == 0 and one.select(z) == 0
    with pytest.raises(ValueError, match="z"):
        policy.select(np.array([0.0, float("nan"), 1.0, 1.0]))
