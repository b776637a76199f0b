"""The typed interface (funnels.pyi) names exactly what the module has."""

import ast
import pathlib

import pytest

import funnels

STUB = pathlib.Path(__file__).resolve().parents[1] / "funnels.pyi"
PROTOCOLS = {"SkillEnvironment"}  # typing only: what Trainer.step accepts


def stub_tree():
    return ast.parse(STUB.read_text())


def test_every_stub_name_exists_at_run_time():
    for node in stub_tree().body:
        if isinstance(node, ast.ClassDef) and node.name not in PROTOCOLS:
            cls = getattr(funnels, node.name)
            assert cls.__doc__, node.name
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and not item.name.startswith("__"):
                    assert hasattr(cls, item.name), f"{node.name}.{item.name}"
        elif isinstance(node, ast.FunctionDef):
            assert callable(getattr(funnels, node.name)), node.name


def test_every_public_name_is_in_the_stub():
    names = {n.name for n in stub_tree().body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    public = {n for n in dir(funnels) if not n.startswith("_") and n != "funnels"}
    assert public <= names, public - names


def stub_fields(name):
    (cls,) = [n for n in stub_tree().body if isinstance(n, ast.ClassDef) and n.name == name]
    return {n.target.id for n in cls.body if isinstance(n, ast.AnnAssign)}


def test_the_parameter_stubs_name_every_field():
    assert stub_fields("FunnelParams") == set(funnels.FunnelParams().to_dict())
    assert stub_fields("TrainerParams") == set(funnels.TrainerParams().to_dict()) - {"funnel"}


def test_retired_fields_are_refused_unless_at_the_kept_value():
    # Measured and not adopted (docs/DECISIONS.md): the value the learner now always uses is
    # accepted and dropped, any other is refused by name with the last commit that ran it.
    assert funnels.FunnelParams(greedy_cap="None") == funnels.FunnelParams()
    assert funnels.TrainerParams(evaluation_policy="Greedy") == funnels.TrainerParams()
    for field, value, shown in [
        ("greedy_cap", "RealisedReturns", "RealisedReturns"),
        ("greedy_spread_penalty", 1.0, "1"),
        ("greedy_timeouts", "Fail", "Fail"),
        ("fail_timeouts", True, "true"),
        ("greedy_prior", "Chain", "Chain"),
        ("q_update", "BatchAverage", "BatchAverage"),
    ]:
        with pytest.raises(ValueError, match=f"`{field}: {shown}`.*689973c"):
            funnels.FunnelParams(**{field: value})
    assert "greedy_cap" not in funnels.FunnelParams().to_dict()
    assert "evaluation_policy" not in funnels.TrainerParams().to_dict()


def test_retry_values_are_always_written():
    assert funnels.FunnelParams().greedy_retry_values == 1
    assert funnels.FunnelParams(greedy_retry_values=2).to_dict()["greedy_retry_values"] == 2
    # 0 is written out, so the RON reads back as 0, not the default.
    off = funnels.FunnelParams(greedy_retry_values=0)
    assert off.to_dict()["greedy_retry_values"] == 0 and off.greedy_retry_values == 0
    assert "greedy_retry_values: 0" in off.to_ron()
    assert funnels.FunnelParams(off.to_dict()).greedy_retry_values == 0
