"""The typed interface (funnels.pyi) names exactly what the module has."""

import ast
import pathlib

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


def test_a_field_left_out_of_model_files_at_its_default_can_be_set():
    assert funnels.FunnelParams().greedy_cap == "None"
    p = funnels.FunnelParams(greedy_cap="RealisedReturns")
    assert p.greedy_cap == "RealisedReturns"
    assert p.to_dict()["greedy_cap"] == "RealisedReturns"
    assert funnels.TrainerParams().to_dict()["funnel"]["greedy_cap"] == "None"
    assert funnels.FunnelParams().greedy_spread_penalty == 0.0
    q = funnels.FunnelParams(greedy_spread_penalty=1.0)
    assert q.to_dict()["greedy_spread_penalty"] == 1.0
    assert funnels.TrainerParams().to_dict()["funnel"]["greedy_spread_penalty"] == 0.0
    assert funnels.FunnelParams().greedy_timeouts == "Bootstrap"
    assert funnels.FunnelParams(greedy_timeouts="Fail").to_dict()["greedy_timeouts"] == "Fail"
    assert funnels.FunnelParams().fail_timeouts is False
    # Always written out, so the RON reads back as set.
    on = funnels.FunnelParams(fail_timeouts=True)
    assert on.to_dict()["fail_timeouts"] is True
    assert "fail_timeouts: true" in on.to_ron()
    assert funnels.FunnelParams(on.to_dict()).fail_timeouts is True
    assert funnels.TrainerParams().to_dict()["funnel"]["fail_timeouts"] is False
    assert funnels.FunnelParams().greedy_retry_values == 1
    assert funnels.FunnelParams(greedy_retry_values=2).to_dict()["greedy_retry_values"] == 2
    # 0 is written out, so the RON reads back as 0, not the default.
    off = funnels.FunnelParams(greedy_retry_values=0)
    assert off.to_dict()["greedy_retry_values"] == 0 and off.greedy_retry_values == 0
    assert "greedy_retry_values: 0" in off.to_ron()
    assert funnels.FunnelParams(off.to_dict()).greedy_retry_values == 0
