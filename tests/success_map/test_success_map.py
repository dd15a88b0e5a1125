"""The success-rate benchmark: grids, episodes, outputs, resume, plug-ins, executors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import bench_policies
import numpy as np
import pytest
from map_helpers import REQUIRED, SMALL, TINY, check_available, interrupt_after, read_csv, run, untimed

from ballcatch_env import BallCatchConfig, BallCatchEnv
from benchmarks.success_map import (
    COLUMNS,
    CSV_COLUMNS,
    PRESETS,
    ChunkFailures,
    ResultStore,
    main,
    parse_env_kwargs,
    parse_grid,
    parse_spec,
    seed_of,
)
from benchmarks.success_map import workers as workers_module
from controllers import LQRController


# ------------------------------------------------------------------ grid parsing
def test_paper_preset_is_the_authors_grid():
    g = parse_grid("paper")
    assert g.name == "paper"
    assert g.p_z0.values.tolist() == list(range(-8, 9, 2))
    assert g.p_x0.values.tolist() == list(range(-8, 9, 2))
    assert g.v_bz.values.tolist() == list(range(-2, 11, 2))  # relative v_z0 in {-10, ..., 2}
    assert g.n_cells == len(g.cells) == 567


def test_default_preset_parses_and_round_trips():
    g = parse_grid("default")
    assert g.name == "default" and g.n_cells == len(g.cells)
    again = parse_grid(g.spec())
    assert again.cells == g.cells and again.name == "custom"
    for name in PRESETS:
        assert parse_grid(name).n_cells > 0


def test_explicit_spec_any_order_ends_included_and_cell_order():
    g = parse_grid(" v_bz=1:1:1 , p_x0=-1:1:3,p_z0=0:2.5:2")
    assert g.p_x0.values.tolist() == [-1.0, 0.0, 1.0]
    assert g.p_z0.values.tolist() == [0.0, 2.5]
    assert g.v_bz.values.tolist() == [1.0]
    assert g.shape == (1, 2, 3)
    cells = g.cells
    assert cells[0] == (0.0, -1.0, 1.0) and cells[1] == (0.0, 0.0, 1.0) and cells[3] == (2.5, -1.0, 1.0)
    for i, (z, x, v) in enumerate(cells):
        iv, iz, ix = g.index(i)
        assert (g.v_bz.values[iv], g.p_z0.values[iz], g.p_x0.values[ix]) == (v, z, x)
    assert parse_grid("p_z0=-1e0:+1.:3,p_x0=.5:.5:1,v_bz=0:0:1").p_z0.values.tolist() == [-1, 0, 1]


@pytest.mark.parametrize("spec", [
    "", "nope", "paper2",
    "p_z0=0:1:2,p_x0=0:1:2",                      # missing v_bz
    "p_z0=0:1:2,p_x0=0:1:2,v_bz=0:1:2,p_z0=0:1:2",  # duplicate
    "p_z0=0:1:2,p_x0=0:1:2,v_by=0:1:2",            # unknown axis
    "p_z0=0:1:0,p_x0=0:1:2,v_bz=0:1:2",            # NUM 0
    "p_z0=0:1:2.5,p_x0=0:1:2,v_bz=0:1:2",          # NUM not an integer
    "p_z0=0:1:-2,p_x0=0:1:2,v_bz=0:1:2",           # negative NUM
    "p_z0=1:0:2,p_x0=0:1:2,v_bz=0:1:2",            # START > STOP
    "p_z0=0:1:1,p_x0=0:1:2,v_bz=0:1:2",            # one value, two ends
    "p_z0=1:1:3,p_x0=0:1:2,v_bz=0:1:2",            # several values, one end
    "p_z0=0:1,p_x0=0:1:2,v_bz=0:1:2",              # two fields
    "p_z0=a:1:2,p_x0=0:1:2,v_bz=0:1:2",            # not a number
    "p_z0=0:inf:2,p_x0=0:1:2,v_bz=0:1:2",
    "p_z0=0:1:2,,p_x0=0:1:2,v_bz=0:1:2",
    "p_z0=0:1:5000,p_x0=0:1:2,v_bz=0:1:2",         # too many values
])
def test_bad_grid_specs_raise_value_error(spec):
    with pytest.raises(ValueError):
        parse_grid(spec)


def test_grid_spec_must_be_a_string():
    with pytest.raises(TypeError):
        parse_grid(3)


def test_env_kwargs_parsing():
    kw = parse_env_kwargs("obs_noise_std=0.01, p_y0_range=(-0.2, 0.2),constraints=paper")
    assert kw == {"obs_noise_std": 0.01, "p_y0_range": (-0.2, 0.2), "constraints": "paper"}
    assert parse_env_kwargs(None) == {} and parse_env_kwargs(" ") == {}
    for bad in ("dt", "=1", "dt=0.1,dt=0.2", "p_y0_range=(0,1", "1x=2"):
        with pytest.raises(ValueError):
            parse_env_kwargs(bad)


@pytest.mark.parametrize("kwargs, exc", [
    ({"controllers": []}, ValueError),
    ({"controllers": "lqr"}, TypeError),
    ({"controllers": ["lqr", "lqr"]}, ValueError),
    ({"controllers": ["pid"]}, ValueError),
    ({"dynamics": ["quadratic"]}, ValueError),
    ({"dynamics": "linear"}, TypeError),
    ({"episodes_per_cell": 0}, ValueError),
    ({"seed": -1}, ValueError),
    ({"env_kwargs": {"dynamics": "linear"}}, ValueError),
    ({"env_kwargs": {"catch_radius": -1.0}}, ValueError),
    ({"env_kwargs": {"no_such_field": 1}}, TypeError),
    ({"grid": "p_z0=-30:0:2,p_x0=0:1:2,v_bz=0:0:1"}, ValueError),  # past the failure bound
    ({"chunk_cells": 0}, ValueError),
    ({"executor": "dask"}, ValueError),
    ({"workers": 0}, ValueError),
])
def test_bad_benchmark_arguments_raise_before_running(tmp_path, kwargs, exc):
    with pytest.raises(exc):
        run(tmp_path / "out", **kwargs)
    assert not (tmp_path / "out" / "episodes.csv").exists()


# ------------------------------------------------------------------ end to end
def test_tiny_map_outputs(tmp_path):
    out = tmp_path / "tiny"
    res = run(out, controllers=["lqr", "bench_policies:make_lqr"], episodes_per_cell=2, seed=3)
    rows = read_csv(out / "episodes.csv")
    assert list(rows[0]) == CSV_COLUMNS and set(REQUIRED) <= set(rows[0])
    assert len(rows) == 2 * 4 * 2
    assert {r["controller"] for r in rows} == {"lqr", "bench_policies:make_lqr"}
    # seeds: recorded, derived from the base seed and the cell/episode index
    first = [r for r in rows if r["controller"] == "lqr"]
    assert [int(r["seed"]) for r in first] == [seed_of(3, c, e, 2) for c in range(4) for e in range(2)]
    for r in rows:
        assert r["success"] in ("0", "1")
        if r["success"] == "1":
            assert float(r["catch_time"]) > 0 and float(r["min_distance"]) <= 0.1
            assert r["outcome"] == "caught"
        else:
            assert math.isnan(float(r["catch_time"])) and float(r["min_distance"]) > 0.1
        assert float(r["compute_ms_max"]) >= float(r["compute_ms_mean"]) > 0
        assert int(r["fallbacks"]) == 0 and 1 <= int(r["steps"]) <= 30
    # the plug-in is the same LQR: identical episodes
    plug = [r for r in rows if r["controller"] != "lqr"]
    anon = lambda rs: untimed([{**r, "controller": ""} for r in rs])  # noqa: E731
    assert anon(first) == anon(plug)
    assert 0 < sum(int(r["success"]) for r in first) < len(first)  # the tiny grid is not trivial

    summary = json.loads((out / "summary.json").read_text())
    assert summary["grid"]["spec"] == parse_grid(TINY).spec()
    assert summary["episodes_per_cell"] == 2 and summary["seed"] == 3
    assert "numpy" in summary["versions"] and "gymnasium" in summary["versions"]
    by = {r["controller"]: r for r in summary["results"]}
    assert by["lqr"]["cells"] == 4 and by["lqr"]["episodes"] == 8
    assert by["lqr"]["successes"] == sum(int(r["success"]) for r in first)
    assert by["lqr"]["success_rate"] == pytest.approx(by["lqr"]["successes"] / 8)
    clean = sum(r["success"] == "1" and r["constraint_violations"] == "0" for r in first)
    assert by["lqr"]["clean_successes"] == clean <= by["lqr"]["successes"]
    caught = [float(r["catch_time"]) for r in first if r["success"] == "1"]
    assert by["lqr"]["mean_catch_time"] == pytest.approx(np.mean(caught))
    for name in ("success_map_linear.png", "success_diff_linear.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert res.files["map_linear"] == out / "success_map_linear.png"


def test_episodes_match_single_env_rollouts(tmp_path):
    """The batched chunk runner reproduces hand-run single-env episodes exactly."""
    res = run(tmp_path / "m", grid=SMALL, episodes_per_cell=2, seed=5, chunk_cells=4,
              env_kwargs={"obs_noise_std": 0.01})
    assert 0 < sum(r["success"] for r in res.rows) < len(res.rows)
    env = BallCatchEnv(obs_noise_std=0.01)
    lqr = LQRController(env.model)
    for r in res.rows:
        obs, info = env.reset(seed=r["seed"], options={k: r[k] for k in ("p_z0", "p_x0", "v_bz")})
        assert info["p_y0"] == r["p_y0"]
        dmin, steps = np.inf, 0
        while True:
            obs, _, term, trunc, info = env.step(lqr.predict(obs)[0])
            steps += 1
            dmin = min(dmin, info["distance"])
            if term or trunc:
                break
        assert r["success"] == int(info["is_success"]) and r["steps"] == steps
        assert r["min_distance"] == pytest.approx(dmin, rel=1e-12)
        assert r["constraint_violations"] == info["constraint_violations"]
        if info["is_success"]:
            assert r["catch_time"] == pytest.approx(info["catch_time"], rel=1e-12)
            assert r["catch_speed"] == pytest.approx(info["catch_speed"], rel=1e-12)


def test_nonlinear_and_both_plants(tmp_path):
    res = run(tmp_path / "nl", grid=SMALL, dynamics=["linear", "nonlinear"])
    assert {r["dynamics"] for r in res.rows} == {"linear", "nonlinear"}
    assert len(res.rows) == 2 * 18
    lin = [r["success"] for r in res.rows if r["dynamics"] == "linear"]
    nl = [r["success"] for r in res.rows if r["dynamics"] == "nonlinear"]
    assert lin != nl  # the plants differ
    assert {(r["controller"], r["dynamics"]) for r in res.summary["results"]} == {
        ("lqr", "linear"), ("lqr", "nonlinear")}
    assert (tmp_path / "nl" / "success_map_nonlinear.png").is_file()


# ------------------------------------------------------------------ plug-ins
def test_plugin_forms(tmp_path):
    """An object with predict, a zero-arg factory, a model factory, a non-batched policy."""
    res = run(tmp_path / "p", grid=SMALL, controllers=["lqr", "bench_policies:coast",
                                                        "bench_policies:coast_instance",
                                                        "bench_policies:SingleObservationLQR"])
    by = {}
    for r in res.rows:
        by.setdefault(r["controller"], []).append(r)
    strip = lambda rs: untimed([{**r, "controller": "", "fallbacks": 0} for r in rs])  # noqa: E731
    assert strip(by["bench_policies:SingleObservationLQR"]) == strip(by["lqr"])
    assert strip(by["bench_policies:coast"]) == strip(by["bench_policies:coast_instance"])
    assert strip(by["bench_policies:coast"]) != strip(by["lqr"])
    # fallbacks are counted from last_info: the coasting policy reports one per step
    assert all(r["fallbacks"] == r["steps"] for r in by["bench_policies:coast"])
    assert all(r["fallbacks"] == 0 for r in by["lqr"])


@pytest.mark.parametrize("spec, exc", [
    ("no_such_module_xyz:policy", ImportError),
    ("bench_policies:no_such_attr", ImportError),
    ("missing/agent.zip", FileNotFoundError),
])
def test_unavailable_plugins_fail_early(tmp_path, spec, exc):
    with pytest.raises(exc):
        run(tmp_path / "x", controllers=[spec])


def test_plugin_without_predict_raises(tmp_path):
    with pytest.raises(TypeError, match="neither an object with predict"):
        run(tmp_path / "x", controllers=["bench_policies:not_a_policy"])
    assert not (tmp_path / "x" / "cells").exists()
    with pytest.raises(ChunkFailures, match="no predict method"):
        run(tmp_path / "y", controllers=["bench_policies:returns_none"])


def _save_agent(path: Path, stats: Path | None) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: BallCatchEnv()]))
    PPO("MlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu",
        policy_kwargs={"net_arch": [8]}).save(path)
    if stats is not None:
        stats.parent.mkdir(parents=True, exist_ok=True)
        venv.obs_rms.mean[:] = np.linspace(-1.0, 1.0, 8)  # statistics that change the actions
        venv.obs_rms.var[:] = 4.0
        venv.save(stats)


def _replay(res, label: str, policy) -> None:
    """The stored rows of ``label`` equal hand-run episodes of ``policy``."""
    for r in [r for r in res.rows if r["controller"] == label]:
        env = BallCatchEnv()
        obs, _ = env.reset(seed=r["seed"], options={k: r[k] for k in ("p_z0", "p_x0", "v_bz")})
        steps, done, dmin = 0, False, np.inf
        while not done:
            obs, _, term, trunc, info = env.step(policy.predict(obs, deterministic=True)[0])
            steps, done, dmin = steps + 1, term or trunc, min(dmin, info["distance"])
        assert (r["steps"], r["success"]) == (steps, int(info["is_success"]))
        assert r["min_distance"] == pytest.approx(dmin, rel=1e-6)


def test_sb3_zip_policy(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    import controllers

    bare, normed = tmp_path / "bare_agent.zip", tmp_path / "normed_agent.zip"
    _save_agent(bare, None)
    _save_agent(normed, tmp_path / "normed_agent_vecnormalize.pkl")
    # an agent without statistics is refused, naming where they were looked for
    with pytest.raises(ValueError, match="bare_agent_vecnormalize.pkl.*--no-normalize"):
        run(tmp_path / "z", controllers=[str(bare)])
    assert not (tmp_path / "z").exists()
    res = run(tmp_path / "z", controllers=[str(normed)])
    raw = run(tmp_path / "raw", controllers=[str(bare)], normalize=False)
    assert parse_spec(str(bare), normalize=False).label == "bare_agent" and len(res.rows) == 4
    _replay(res, "normed_agent", controllers.PPOPolicy.load(normed))
    _replay(raw, "bare_agent", PPO.load(bare, device="cpu"))


def test_rl_zoo_run_directory_and_its_statistics(tmp_path, capsys):
    """rl-zoo writes <run>/BallCatch-v0.zip and <run>/BallCatch-v0/vecnormalize.pkl."""
    pytest.importorskip("stable_baselines3")
    import controllers

    zoo = tmp_path / "logs" / "ppo" / "BallCatch-v0_1"
    zoo.mkdir(parents=True)
    _save_agent(zoo / "BallCatch-v0.zip", zoo / "BallCatch-v0" / "vecnormalize.pkl")
    by_dir = run(tmp_path / "dir", controllers=[str(zoo)])
    by_zip = run(tmp_path / "zip", controllers=[str(zoo / "BallCatch-v0.zip")])
    assert {r["controller"] for r in by_dir.rows} == {"BallCatch-v0_1"}
    assert untimed([{**r, "controller": ""} for r in by_dir.rows]) == untimed(
        [{**r, "controller": ""} for r in by_zip.rows])
    # the statistics are applied: the same agent through PPOPolicy with them
    stats = (zoo / "BallCatch-v0" / "vecnormalize.pkl").read_bytes()
    (zoo / "BallCatch-v0_vecnormalize.pkl").write_bytes(stats)
    _replay(by_dir, "BallCatch-v0_1", controllers.PPOPolicy.load(zoo / "BallCatch-v0.zip"))
    # without them: refused on the CLI with one line naming the file looked for
    (zoo / "BallCatch-v0_vecnormalize.pkl").unlink()
    (zoo / "BallCatch-v0" / "vecnormalize.pkl").unlink()
    assert main(["--grid", TINY, "--controllers", "", "--policy", str(zoo), "--out", str(tmp_path / "c"),
                 "--no-progress", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "BallCatch-v0/vecnormalize.pkl" in err and "--no-normalize" in err and len(err.splitlines()) == 1
    assert main(["--grid", TINY, "--controllers", "", "--policy", str(zoo), "--out", str(tmp_path / "c"),
                 "--no-progress", "--workers", "1", "--no-normalize", "--no-plots"]) == 0


def test_policies_run_with_one_torch_thread(tmp_path):
    torch = pytest.importorskip("torch")
    bench_policies.TORCH_THREADS.clear()
    torch.set_num_threads(2)
    for _ in range(2):  # the second run reuses the cached policy, in a new worker thread
        run(tmp_path / f"t{_}", controllers=["bench_policies:TorchThreads"])
    assert bench_policies.TORCH_THREADS and set(bench_policies.TORCH_THREADS) == {1}


def test_builtin_availability_check_imports_no_controller():
    import subprocess
    import sys

    code = ("import sys; from benchmarks.success_map import parse_spec\n"
            "for spec in ('mpc', 'lqr', 'ppo'):\n"
            "    assert parse_spec(spec).resolve(('linear', 'nonlinear')).fingerprint\n"
            "print(sorted(m for m in ('controllers', 'scipy', 'torch', 'clarabel') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_builtin_availability_names_a_missing_module(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "clarabel" else real(name, *a))
    with pytest.raises(ImportError, match="mpc controller needs the module 'clarabel'"):
        check_available("mpc")
    check_available("lqr")  # does not need clarabel


def test_ppo_builtin_availability_is_checked_up_front(tmp_path):
    try:
        check_available("ppo", ("linear",))
    except ImportError as exc:
        assert "ppo" in str(exc)
        with pytest.raises(ImportError, match="ppo"):
            run(tmp_path / "x", controllers=["lqr", "ppo"])
        assert not (tmp_path / "x" / "cells").exists()  # nothing ran
    else:
        res = run(tmp_path / "x", controllers=["ppo"])
        assert len(res.rows) == 4


def test_ppo_builtin_loads_the_agent_of_each_plant(tmp_path, monkeypatch):
    """``ppo`` means PPOPolicy.load("default") on the linear plant, .load("nonlinear") on the other."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import controllers.ppo

    agents = tmp_path / "agents"
    agents.mkdir()
    for name in ("default", "nonlinear"):
        venv = VecNormalize(DummyVecEnv([lambda: BallCatchEnv()]))
        PPO("MlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu",
            policy_kwargs={"net_arch": [8]}).save(agents / f"{name}.zip")
        venv.save(agents / f"{name}_vecnormalize.pkl")
    monkeypatch.setattr(controllers.ppo, "AGENTS_DIR", agents)
    monkeypatch.setattr(workers_module, "CACHE", workers_module.ControllerCache())
    loaded = []
    real_load = controllers.ppo.PPOPolicy.load.__func__

    def spy(cls, name_or_path="default", device="cpu"):
        loaded.append(name_or_path)
        return real_load(cls, name_or_path, device)

    monkeypatch.setattr(controllers.ppo.PPOPolicy, "load", classmethod(spy))
    res = run(tmp_path / "ppo", controllers=["ppo"], dynamics=["linear", "nonlinear"])
    assert sorted(loaded) == ["default", "nonlinear"]
    assert len(res.rows) == 8 and all(r["compute_ms_mean"] > 0 for r in res.rows)


def test_mpc_controller_records_fallbacks_and_compute(tmp_path):
    try:
        check_available("mpc")
    except ImportError as exc:
        pytest.skip(f"controllers.MPCController not available yet: {exc}")
    res = run(tmp_path / "mpc", controllers=["mpc", "lqr"])
    mpc = [r for r in res.rows if r["controller"] == "mpc"]
    assert len(mpc) == 4
    assert all(r["compute_ms_mean"] > 0 and r["fallbacks"] >= 0 for r in mpc)
    assert (tmp_path / "mpc" / "success_diff_linear.png").is_file()


# ------------------------------------------------------------------ resume
def test_resume_after_crash_skips_finished_chunks(tmp_path, monkeypatch):
    spec = "bench_policies:crashing"
    full = run(tmp_path / "full", grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    n_chunks = math.ceil(18 / 2)
    assert full.chunks_run == n_chunks

    out = tmp_path / "crashed"
    monkeypatch.setenv(bench_policies.CRASH_ENV, "0.5")  # the 6 cells with p_x0 = 0.5 crash
    with pytest.raises(ChunkFailures) as info:
        run(out, grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    failed = len(info.value.failures)
    assert 0 < failed < n_chunks
    assert not (out / "episodes.csv").exists()
    stored = ResultStore(out).load()
    assert len(list((out / "cells").glob("*.csv"))) == n_chunks - failed
    assert all(r["p_x0"] != 0.5 for rows in stored.values() for r in rows)

    monkeypatch.delenv(bench_policies.CRASH_ENV)
    resumed = run(out, grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    assert resumed.chunks_run == failed
    assert resumed.cells_reused == 18 - sum(len(c.cells) for c, _ in info.value.failures)
    assert untimed(read_csv(out / "episodes.csv")) == untimed(read_csv(tmp_path / "full" / "episodes.csv"))
    # a third run reuses everything
    before = read_csv(out / "episodes.csv")
    again = run(out, grid=SMALL, controllers=[spec], chunk_cells=2, episodes_per_cell=2)
    assert again.chunks_run == 0 and again.cells_reused == 18
    assert read_csv(out / "episodes.csv") == before  # timings included: nothing was recomputed


def test_interrupt_keeps_finished_chunks(tmp_path):
    out = tmp_path / "int"
    with pytest.raises(KeyboardInterrupt):
        run(out, grid=SMALL, chunk_cells=4, on_chunk_done=interrupt_after(3))
    assert len(list((out / "cells").glob("*.csv"))) == 3
    assert not list((out / "cells").glob(".*tmp"))  # no partial files
    resumed = run(out, grid=SMALL, chunk_cells=4)
    assert resumed.chunks_run == math.ceil(18 / 4) - 3 and resumed.cells_reused == 12


def test_changed_config_does_not_reuse_cells(tmp_path):
    out = tmp_path / "cfg"
    base = run(out, grid=SMALL)
    assert base.chunks_run > 0
    for kw in ({"env_kwargs": {"catch_radius": 0.2}}, {"seed": 1}, {"episodes_per_cell": 2},
               {"dynamics": ["nonlinear"]}):
        res = run(out, grid=SMALL, **kw)
        assert res.cells_reused == 0, kw
    bigger = run(out, grid=SMALL, env_kwargs={"catch_radius": 0.2})
    assert bigger.chunks_run == 0
    wide = [r["success"] for r in bigger.rows]
    assert sum(wide) >= sum(r["success"] for r in base.rows)
    # unchanged config after all that: still fully reused, same results
    again = run(out, grid=SMALL)
    assert again.chunks_run == 0 and untimed(again.rows) == untimed(base.rows)


def test_changed_plugin_code_does_not_reuse_cells(tmp_path, monkeypatch):
    src = tmp_path / "src"
    src.mkdir()
    module = src / "bench_tmp_plugin.py"
    module.write_text("from controllers import LQRController as make\n")
    monkeypatch.syspath_prepend(str(src))
    out = tmp_path / "out"
    assert run(out, controllers=["bench_tmp_plugin:make"]).cells_reused == 0
    assert run(out, controllers=["bench_tmp_plugin:make"]).cells_reused == 4
    module.write_text("from controllers import LQRController as make  # edited\n")
    assert run(out, controllers=["bench_tmp_plugin:make"]).cells_reused == 0


# ------------------------------------------------------------------ determinism, executors
def test_same_seed_same_csv_other_seed_other_draws(tmp_path):
    kw = {"grid": SMALL, "episodes_per_cell": 2, "env_kwargs": {"obs_noise_std": 0.05}}
    a = run(tmp_path / "a", seed=7, **kw)
    b = run(tmp_path / "b", seed=7, chunk_cells=5, **kw)  # other chunking: same episodes
    c = run(tmp_path / "c", seed=8, **kw)
    csv_a, csv_b = (untimed(read_csv(tmp_path / d / "episodes.csv")) for d in "ab")
    assert csv_a == csv_b
    assert [r["p_y0"] for r in a.rows] != [r["p_y0"] for r in c.rows]
    assert [r["seed"] for r in a.rows] != [r["seed"] for r in c.rows]
    assert len(b.rows) == len(a.rows) == 36


def test_process_pool_matches_inline(tmp_path):
    kw = {"grid": SMALL, "controllers": ["lqr", "bench_policies:make_lqr"], "chunk_cells": 3}
    inline = run(tmp_path / "one", workers=1, **kw)
    pooled = run(tmp_path / "two", workers=2, **kw)
    assert pooled.chunks_run == inline.chunks_run == 12
    assert untimed(pooled.rows) == untimed(inline.rows)
    assert run(tmp_path / "two", workers=2, **kw).chunks_run == 0  # resumes with a pool, too


def _chunk(n_cells: int, episodes: int = 1):
    from benchmarks.success_map import Chunk

    return Chunk(parse_spec("lqr"), "linear", BallCatchConfig(),
                 tuple((i, 0.0, 0.0, 3.0) for i in range(n_cells)),
                 tuple(tuple(range(i * episodes, (i + 1) * episodes)) for i in range(n_cells)),
                 tuple(f"k{i}" for i in range(n_cells)))


def test_take_piece_cuts_the_tail_finer_and_loses_no_cell():
    from collections import deque

    from benchmarks.success_map.executors import MIN_PIECE_EPISODES, take_piece

    queue = deque([_chunk(64) for _ in range(6)])
    pieces = []
    while queue:
        pieces.append(take_piece(queue, workers=2, back=len(pieces) % 2 == 1))
    sizes = [len(p.cells) for p in pieces]
    assert sizes[:2] == [64, 64]  # whole chunks while plenty is queued
    assert min(sizes) >= MIN_PIECE_EPISODES and sizes[-1] < 32  # small pieces at the end
    assert sum(sizes) == 6 * 64
    for p in pieces:  # each cell keeps its seeds and key
        assert all(k == f"k{c[0]}" and s == (c[0],) for c, s, k in zip(p.cells, p.seeds, p.keys))
    # several episodes per cell: the smallest piece still holds MIN_PIECE_EPISODES episodes
    queue = deque([_chunk(16, episodes=4)])
    piece = take_piece(queue, workers=8)
    assert piece.n_episodes == MIN_PIECE_EPISODES and len(queue[0].cells) == 14
    queue = deque([_chunk(3)])
    assert len(take_piece(queue, workers=2).cells) == 3 and not queue  # too small to cut


def test_pieces_of_cut_chunks_match_inline_and_resume(tmp_path):
    kw = {"grid": "p_z0=-2:2:6,p_x0=-1:1:4,v_bz=3:3:1", "controllers": ["lqr"], "chunk_cells": 20}
    inline = run(tmp_path / "one", workers=1, **kw)
    pooled = run(tmp_path / "two", workers=2, **kw)
    assert inline.chunks_run == 2 and pooled.chunks_run > 2  # the 20-cell chunk was cut
    assert untimed(pooled.rows) == untimed(inline.rows)
    assert run(tmp_path / "two", workers=2, **kw).chunks_run == 0


def test_heatmaps_drawn_by_the_pool(tmp_path, assert_png):
    res = run(tmp_path / "p", workers=2, controllers=["lqr", "bench_policies:make_lqr"], chunk_cells=1)
    for name in ("map_linear", "diff_linear"):
        assert_png(res.files[name], min_colours=10)
    assert json.loads((tmp_path / "p" / "summary.json").read_text())["run"]["workers"] == 2


def test_pool_close_after_release_waits_for_the_processes():
    import os

    from benchmarks.success_map.executors import LocalPool

    pool = LocalPool(2, [])
    pid = pool.submit(os.getpid).result()
    assert pid != os.getpid()
    pool.release()
    pool.release()  # idempotent
    pool.close()
    with pytest.raises(ProcessLookupError):  # exited and reaped
        os.kill(pid, 0)


def test_warm_up_hands_its_terminal_set_to_this_process(monkeypatch):
    import time

    from ballcatch_env import linear_model
    from benchmarks.success_map.executors import LocalPool

    sets_module = workers_module.set_cache()
    cache = workers_module.ControllerCache()
    monkeypatch.setattr(workers_module, "CACHE", cache)
    mpc, config = parse_spec("mpc").resolve(), BallCatchConfig()
    pool = LocalPool(2, [(mpc, "linear", config)])
    try:
        deadline = time.monotonic() + 120
        while not cache.pending_sets and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        pool.close()
    assert cache.pending_sets
    sets_module.clear_admissible_sets()
    model = linear_model(config)
    shared = cache.get(mpc, "linear", config, model)._shortcut_set  # adopts the handed-over sets first
    adopted = set(sets_module.cached_admissible_sets())
    assert adopted and not cache.pending_sets
    sets_module.clear_admissible_sets()
    from controllers import MPCController

    fresh = MPCController(model)._shortcut_set
    assert set(sets_module.cached_admissible_sets()) == adopted  # the same set was computed here now
    np.testing.assert_array_equal(shared.H, fresh.H)
    np.testing.assert_array_equal(shared.h, fresh.h)


def test_heatmaps_drawn_here_when_the_pool_broke(tmp_path, monkeypatch):
    from concurrent.futures.process import BrokenProcessPool

    from benchmarks.success_map.executors import LocalPool

    def broken(self, fn, *args):
        raise BrokenProcessPool("a worker died")

    monkeypatch.setattr(LocalPool, "submit", broken)
    res = run(tmp_path / "b", workers=2, controllers=["lqr", "bench_policies:make_lqr"], chunk_cells=1)
    assert res.files["map_linear"].is_file() and res.files["diff_linear"].is_file()


def test_cli_entry_point_relays_the_status_and_freezes_the_heap(monkeypatch, capsys):
    import gc

    from benchmarks.success_map import cli

    monkeypatch.setattr("sys.argv", ["ballcatch-benchmark", "--grid", "p_z0=1:0:2"])
    try:
        assert cli() == 2
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    assert "grid" in capsys.readouterr().err


def test_interrupt_with_worker_processes_keeps_finished_chunks(tmp_path):
    out = tmp_path / "int2"
    with pytest.raises(KeyboardInterrupt):
        run(out, grid=SMALL, chunk_cells=2, workers=2, on_chunk_done=interrupt_after(2))
    assert len(list((out / "cells").glob("*.csv"))) == 2
    assert run(out, grid=SMALL, chunk_cells=2, workers=2).chunks_run == 9 - 2


def test_ray_executor_on_local_ray(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        res = run(tmp_path / "ray", grid=TINY, controllers=["lqr", "bench_policies:make_lqr"],
                  chunk_cells=2, executor="ray")
        assert ray.is_initialized()  # an existing Ray is left running
    finally:
        ray.shutdown()
    inline = run(tmp_path / "inline", grid=TINY, controllers=["lqr", "bench_policies:make_lqr"],
                 chunk_cells=2)
    assert res.chunks_run == 4
    assert untimed(res.rows) == untimed(inline.rows)
    assert res.summary["run"]["executor"] == "ray"


# ------------------------------------------------------------------ CLI
def test_cli_runs_and_reports(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["--grid", TINY, "--controllers", "lqr", "--policy", "bench_policies:make_lqr",
                 "--dynamics", "linear,nonlinear", "--episodes-per-cell", "2", "--out", str(out),
                 "--workers", "1", "--no-progress", "--env-kwargs", "p_y0_range=(-0.1,0.1)"])
    assert code == 0
    text = capsys.readouterr().out
    assert "lqr" in text and "nonlinear" in text and "bench_policies:make_lqr" in text
    rows = read_csv(out / "episodes.csv")
    assert len(rows) == 2 * 2 * 4 * 2
    assert all(abs(float(r["p_y0"])) <= 0.1 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_kwargs"] == {"p_y0_range": [-0.1, 0.1]}
    assert main(["--grid", TINY, "--controllers", "lqr", "--out", str(out), "--workers", "1",
                 "--no-progress", "--dynamics", "linear,nonlinear", "--episodes-per-cell", "2",
                 "--policy", "bench_policies:make_lqr", "--env-kwargs", "p_y0_range=(-0.1,0.1)"]) == 0
    out_text = capsys.readouterr().out
    # 2 controllers x 2 plants x 4 cells x 2 episodes, all 4 grid cells complete
    assert "0 chunk(s) run; reused 32 of 32 episode(s), 4 of 4 cell(s) complete" in out_text


def test_cli_default_controllers_leave_out_unavailable_ones(tmp_path, capsys):
    assert main(["--grid", TINY, "--out", str(tmp_path / "d"), "--workers", "1", "--no-progress",
                 "--no-plots"]) == 0
    captured = capsys.readouterr()
    ran = {r["controller"] for r in read_csv(tmp_path / "d" / "episodes.csv")}
    assert "lqr" in ran
    for spec in ("mpc", "ppo"):
        try:
            check_available(spec)
            assert spec in ran
        except ImportError:
            assert spec not in ran and f"leaving out {spec}" in captured.err


def test_cli_chunk_failure_exits_1(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(bench_policies.CRASH_ENV, "1.0")
    assert main(["--grid", TINY, "--controllers", "bench_policies:crashing", "--chunk-cells", "1",
                 "--out", str(tmp_path / "f"), "--workers", "1", "--no-progress"]) == 1
    assert "rerun resumes" in capsys.readouterr().err
    assert len(list((tmp_path / "f" / "cells").glob("*.csv"))) == 2  # the p_x0 = 0 cells


@pytest.mark.parametrize("argv", [["--grid", "p_z0=1:0:2"], ["--controllers", "pid"],
                                  ["--env-kwargs", "dt"], ["--controllers", ""]])
def test_cli_bad_input_exits_2(tmp_path, capsys, argv):
    assert main([*argv, "--out", str(tmp_path / "bad"), "--no-progress", "--workers", "1"]) == 2
    assert "error" in capsys.readouterr().err


def test_columns_are_complete():
    assert set(REQUIRED) <= set(COLUMNS) and "cell_key" not in CSV_COLUMNS
