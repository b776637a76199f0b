"""FunnelParams / TrainerParams: defaults, keywords and dicts, the Rust check()."""

import math

import pytest

import funnels


def test_defaults_are_the_rust_defaults():
    p = funnels.FunnelParams()
    assert p.eps_s == 2.0 and p.min_samples == 3 and p.gamma == 0.95
    assert p.q_update == "TargetAverage" and p.gate == "Region"
    t = funnels.TrainerParams()
    assert t.exploration_episodes == 50 and t.reuse_radius == 0.5
    assert t.funnel == p


def test_keywords_and_dicts_agree():
    a = funnels.FunnelParams(eps_s=3, gamma=0.9, q_update="PerSample")
    b = funnels.FunnelParams({"eps_s": 3.0, "gamma": 0.9, "q_update": "PerSample"})
    assert a == b and a.eps_s == 3.0
    assert a.replace(gamma=0.5).gamma == 0.5 and a.gamma == 0.9
    assert funnels.FunnelParams(a.to_dict()) == a
    t = funnels.TrainerParams(funnel={"gamma": 0.8}, seed=4, reuse_radius=None)
    assert t.funnel.gamma == 0.8 and t.funnel.eps_s == 2.0 and t.reuse_radius is None
    assert funnels.TrainerParams(funnel=a).funnel == a
    assert "eps_s: 3.0" in a.to_ron()


@pytest.mark.parametrize(
    "field, value",
    [
        ("gamma", 1.5),
        ("alpha", 0.0),
        ("eps_s", -1.0),
        ("min_samples", 0),
        ("weight_floor", 0.5),
        ("temperature", math.nan),
        ("eps_phi", math.inf),
        ("min_samples", -1),
        ("min_samples", 2.5),
        ("gamma", "high"),
        ("q_update", "Sometimes"),
        ("use_contact_modes", 3.0),
    ],
)
def test_a_bad_funnel_value_names_its_field(field, value):
    # `field` alone, or `field: value` for a retired field.
    with pytest.raises(ValueError, match=f"`{field}[`:]"):
        funnels.FunnelParams(**{field: value})


@pytest.mark.parametrize(
    "field, value",
    [
        ("exploration_episodes", 0),
        ("checkpoint_every", 0),
        ("evaluation_episodes", 0),
        ("max_steps", 0),
        ("reuse_radius", -1.0),
        ("p_gen", 2.0),
        ("successor_threshold", 1.0),
        ("seed", -3),
        ("evaluation_policy", "Softmax"),
        ("greedy_repeat_limit", 3),
    ],
)
def test_a_bad_trainer_value_names_its_field(field, value):
    with pytest.raises(ValueError, match=f"`{field}[`:]"):
        funnels.TrainerParams(**{field: value})


def test_the_heuristics_parameters_are_trainer_parameters():
    t = funnels.TrainerParams(p_gen=0.0, successor_threshold=0.2)
    assert t.p_gen == 0.0 and t.successor_threshold == 0.2
    assert funnels.TrainerParams().p_gen == 0.1
    assert funnels.TrainerParams().successor_threshold == 0.1
    for field in ("p_gen", "successor_threshold"):
        with pytest.raises(ValueError, match=f"`{field}` is no longer a funnel parameter.*TrainerParams"):
            funnels.FunnelParams(**{field: 0.5})
        with pytest.raises(ValueError, match=f"`{field}` is no longer a funnel parameter"):
            funnels.TrainerParams(funnel={field: 0.5})
    with pytest.raises(AttributeError):
        funnels.FunnelParams().p_gen


def test_nested_funnel_errors_name_the_inner_field():
    with pytest.raises(ValueError, match="`gamma`"):
        funnels.TrainerParams(funnel={"gamma": 2.0})


def test_unknown_fields_and_types():
    with pytest.raises(ValueError, match="unknown parameter `epsilon`"):
        funnels.FunnelParams(epsilon=1.0)
    with pytest.raises(ValueError, match="unknown parameter `nope`"):
        funnels.TrainerParams({"nope": 1})
    with pytest.raises(TypeError):
        funnels.FunnelParams(eps_s=object())
    with pytest.raises(TypeError):
        funnels.FunnelParams([1, 2])
    with pytest.raises(AttributeError):
        funnels.FunnelParams().no_such_field


def test_the_repr_is_a_constructor_call():
    p = funnels.FunnelParams(gamma=0.9, gate="Literal")
    assert eval(repr(p), {"FunnelParams": funnels.FunnelParams}) == p
    t = funnels.TrainerParams(funnel=p, seed=5, reuse_radius=None)
    again = eval(repr(t), {"TrainerParams": funnels.TrainerParams})
    assert again == t and again.funnel == p
