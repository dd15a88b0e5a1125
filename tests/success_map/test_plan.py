"""The run plan and the controller specs: built once, frozen, validated, extensible by one entry."""

from __future__ import annotations

import dataclasses
import pickle

import pytest
from map_helpers import SMALL, TINY, run

from ballcatch_env import BallCatchConfig
from benchmarks.success_map import BUILTINS, DEFAULT_CONTROLLERS, ControllerSpec, Plan, main, parse_spec
from benchmarks.success_map.specs import Builtin
from benchmarks.success_map.summary import SUMMARY_FIELDS


def test_plan_is_frozen_and_holds_one_config_per_plant():
    plan = Plan.build(TINY, ["lqr", "bench_policies:make_lqr"], ["linear", "nonlinear"], 2, 3,
                      {"catch_radius": 0.2})
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.seed = 4
    assert plan.configs == (BallCatchConfig(catch_radius=0.2, dynamics="linear"),
                            BallCatchConfig(catch_radius=0.2, dynamics="nonlinear"))
    assert plan.config("nonlinear").dynamics == "nonlinear"
    assert all(isinstance(s, ControllerSpec) and s.fingerprint for s in plan.controllers)
    assert plan.labels == ["lqr", "bench_policies:make_lqr"] and plan.n_episodes == 4 * 2 * 2 * 2
    chunks = plan.chunks(set())
    assert {c.config for c in chunks} == set(plan.configs)  # the config object, not JSON
    assert pickle.loads(pickle.dumps(chunks[0])) == chunks[0]
    keys = plan.cell_keys(plan.controllers[0], "linear")
    assert plan.chunks(set(keys)) and len(plan.chunks(set(keys))) == len(chunks) - 1


def test_specs_are_parsed_once_into_objects_that_know_their_label():
    assert parse_spec("lqr") == ControllerSpec("lqr", "builtin", "lqr")
    assert parse_spec("pkg.mod:attr").label == "pkg.mod:attr"
    spec = parse_spec("lqr")
    assert parse_spec(spec) is spec
    resolved = spec.resolve()
    assert resolved.fingerprint and resolved.resolve().fingerprint == resolved.fingerprint
    with pytest.raises(ValueError, match="unknown controller"):
        parse_spec("pid")
    with pytest.raises(TypeError):
        parse_spec(3)
    assert DEFAULT_CONTROLLERS == ("mpc", "lqr", "ppo")


def test_a_builtin_controller_is_one_registry_entry(tmp_path, monkeypatch):
    import bench_policies

    entry = Builtin("coast", ("controllers",), lambda model, dynamics: bench_policies.coast(), default=False)
    monkeypatch.setitem(BUILTINS, "coast", entry)
    res = run(tmp_path / "c", grid=SMALL, controllers=["lqr", "coast"])
    assert {r["controller"] for r in res.rows} == {"lqr", "coast"}
    assert all(r["fallbacks"] == r["steps"] for r in res.rows if r["controller"] == "coast")


def test_a_summary_column_is_one_entry(tmp_path, monkeypatch):
    monkeypatch.setitem(SUMMARY_FIELDS, "longest_episode", lambda rows: max(r["steps"] for r in rows))
    res = run(tmp_path / "s")
    (record,) = res.summary["results"]
    assert record["longest_episode"] == max(r["steps"] for r in res.rows)


def test_a_plugin_with_a_syntax_error_is_one_cli_line(tmp_path, monkeypatch, capsys):
    src = tmp_path / "src"
    src.mkdir()
    (src / "broken_plugin.py").write_text("def policy(:\n    pass\n")
    monkeypatch.syspath_prepend(str(src))
    with pytest.raises(ImportError, match="syntax error"):
        parse_spec("broken_plugin:policy").resolve()
    assert main(["--grid", TINY, "--controllers", "lqr", "--policy", "broken_plugin:policy",
                 "--out", str(tmp_path / "o"), "--no-progress", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "syntax error" in err and "broken_plugin.py" in err and len(err.splitlines()) == 1
