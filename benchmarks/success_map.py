"""The success-rate benchmark: catch success over a (p_z0, p_x0, v_bz) grid (paper Fig. 13).

::

    ballcatch-benchmark                                   # default grid, mpc+lqr+ppo, linear plant
    ballcatch-benchmark --controllers mpc,ppo --dynamics nonlinear --episodes-per-cell 8 --out results/nl
    ballcatch-benchmark --grid paper                      # the paper authors' grid
    ballcatch-benchmark --policy mypkg.agents:my_policy   # any object with predict, or an SB3 zip

Every cell runs ``episodes_per_cell`` seeded episodes of ``BallCatch-v0`` started at rest
from the cell's (p_z0, p_x0, v_bz); p_y0 (and observation noise, if configured) come
from the seed. Episode ``e`` of cell ``c`` (grid order, see :mod:`benchmarks.grid`) has
seed ``seed * 1_000_000 + c * episodes_per_cell + e``, the same for every controller
and plant, so maps are paired. Success is the env's ``info["is_success"]``.

Outputs in ``--out``: ``episodes.csv`` (one row per episode), ``summary.json``, ``summary.txt``,
``success_map_<plant>.png``, ``success_diff_<plant>.png`` and ``cells/`` (the resume
store: rerunning the same command skips finished cells; any change of controller code,
plant, env config, grid cell or seeds gives new keys and reruns them).
"""

from __future__ import annotations

import argparse
import ast
import csv
import gc
import hashlib
import json
import logging
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from functools import partial
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ballcatch_env import DYNAMICS, BallCatchConfig

from .episodes import COLUMNS, Chunk
from .executors import EXECUTORS, ChunkFailures, LocalPool, ResultStore, check_executor, run_chunks
from .grid import Grid, parse_grid
from .plots import plot_difference_maps, plot_success_maps, rate_maps
from .policies import check_available, controller_label, fingerprint, validate_spec

__all__ = ["BenchmarkResult", "format_table", "main", "parse_env_kwargs", "run_benchmark", "seed_of",
           "SEED_STRIDE"]

logger = logging.getLogger(__name__)

SEED_STRIDE = 1_000_000
FORMAT_VERSION = 1
DEFAULT_CONTROLLERS = ("mpc", "lqr", "ppo")
CSV_COLUMNS = [c for c in COLUMNS if c != "cell_key"]
_VERSION_PACKAGES = ("ballcatch", "numpy", "scipy", "gymnasium", "clarabel", "daqp", "torch",
                     "stable-baselines3", "ray")


def seed_of(seed: int, cell: int, episode: int, episodes_per_cell: int) -> int:
    """Seed of episode ``episode`` of cell number ``cell`` under base seed ``seed``."""
    return seed * SEED_STRIDE + cell * episodes_per_cell + episode


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` produced.

    Attributes
    ----------
    rows : list of dict
        Episode rows in CSV order (``COLUMNS`` without ``cell_key``).
    summary : dict
        The content of ``summary.json``.
    files : dict
        Output name -> path (``episodes``, ``summary``, ``table``, ``map_<plant>``, ``diff_<plant>``).
    chunks_run : int
        Chunks executed in this call (the rest was reused from the store).
    cells_reused : int
        (controller, plant, cell) results taken from the store.
    """

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)
    chunks_run: int = 0
    cells_reused: int = 0


# ---------------------------------------------------------------- input parsing
def _split_top_level(text: str) -> list[str]:
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    if depth != 0:
        raise ValueError(f"unbalanced brackets in {text!r}")
    parts.append("".join(cur))
    return [p for p in (q.strip() for q in parts) if p]


def parse_env_kwargs(text: str | None) -> dict[str, Any]:
    """Parse ``key=value,key=value`` into env keyword arguments.

    Values are Python literals where they parse (``0.02``, ``(-1, 1)``), else strings
    (``constraints=paper``). Commas inside brackets belong to the value.

    Raises
    ------
    ValueError
        On a malformed item or a repeated key.
    """
    if text is None or not text.strip():
        return {}
    out: dict[str, Any] = {}
    for item in _split_top_level(text):
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key.isidentifier() or not value:
            raise ValueError(f"malformed env kwarg {item!r}; expected key=value")
        if key in out:
            raise ValueError(f"env kwarg {key!r} given twice")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def _normalized(value: Any) -> Any:
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (tuple, list)):
        return [_normalized(v) for v in value]
    return value


def _check_inputs(grid: Grid, controllers: Sequence[str], dynamics: Sequence[str], episodes_per_cell: int,
                  seed: int, env_kwargs: dict[str, Any]) -> dict[str, BallCatchConfig]:
    if isinstance(controllers, str):
        raise TypeError("controllers must be a sequence of specs, not a string")
    if not controllers:
        raise ValueError("no controllers to benchmark")
    for spec in controllers:
        validate_spec(spec)
    labels = [controller_label(s) for s in controllers]
    if len(set(labels)) != len(labels):
        raise ValueError(f"controller labels must be unique, got {labels}")
    if isinstance(dynamics, str):
        raise TypeError("dynamics must be a sequence of plant names, not a string")
    if not dynamics or any(d not in DYNAMICS for d in dynamics) or len(set(dynamics)) != len(dynamics):
        raise ValueError(f"dynamics must be distinct values from {DYNAMICS}, got {list(dynamics)}")
    for name, value, low in (("episodes_per_cell", episodes_per_cell, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if grid.n_cells * episodes_per_cell > SEED_STRIDE:
        raise ValueError(f"at most {SEED_STRIDE} episodes per map, got {grid.n_cells * episodes_per_cell}")
    if not isinstance(env_kwargs, dict):
        raise TypeError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    if "dynamics" in env_kwargs:
        raise ValueError("give the plant with dynamics=..., not in env_kwargs")
    configs = {d: BallCatchConfig(**env_kwargs, dynamics=d) for d in dynamics}
    c = configs[dynamics[0]]
    for axis, limit in ((grid.p_z0, c.position_limit), (grid.p_x0, c.position_limit),
                        (grid.v_bz, c.velocity_limit)):
        if max(abs(axis.start), abs(axis.stop)) > limit:
            raise ValueError(f"grid axis {axis.name} {axis.start}:{axis.stop} reaches past the "
                             f"failure bound +-{limit}")
    return configs


# ---------------------------------------------------------------- planning
def _config_key(spec: str, fp: str, config: BallCatchConfig) -> bytes:
    """What every cell of one (controller, plant) shares: spec, code fingerprint, env config."""
    payload = {"format": FORMAT_VERSION, "controller": spec, "code": fp,
               "config": {k: _normalized(v) for k, v in sorted(config.to_dict().items())}}
    return json.dumps(payload, sort_keys=True).encode()


def _cell_key(base: bytes, cell: tuple[float, float, float], seeds: Sequence[int]) -> str:
    """Key of one cell's result in the store: hash of ``base``, the cell and its seeds."""
    h = hashlib.sha256(base)
    h.update(json.dumps({"cell": [float(v) for v in cell], "seeds": list(seeds)}).encode())
    return h.hexdigest()[:24]


def _default_chunk_cells(episodes_per_cell: int) -> int:
    # About 64 episodes per chunk: big enough batches, small enough tasks to balance
    # and to lose little on an interruption. Fixed (not tied to workers) so results
    # never depend on the number of workers.
    return max(1, 64 // episodes_per_cell)


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in _VERSION_PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


# ---------------------------------------------------------------- summary
def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def summarize(rows: list[dict[str, Any]], grid: Grid, controllers: Sequence[str],
              dynamics: Sequence[str]) -> list[dict[str, Any]]:
    """Per (controller, plant): cells, episodes, successes, rates, catch and compute statistics."""
    out = []
    for d in dynamics:
        for c in controllers:
            rs = [r for r in rows if r["controller"] == c and r["dynamics"] == d]
            if not rs:
                continue
            caught = [r for r in rs if r["success"]]
            # A catch that kept the paper's state constraints (eq. 15) the whole episode: the
            # env counts violations but does not prevent them, and learned policies use that.
            clean = [r for r in caught if r["constraint_violations"] == 0]
            by_v = {}
            for v in grid.v_bz.values.tolist():
                sel = [r["success"] for r in rs if r["v_bz"] == v]
                by_v[f"{v:g}"] = float(np.mean(sel)) if sel else None
            per_cell: dict[int, list[int]] = {}
            for r in rs:
                per_cell.setdefault(r["cell"], []).append(r["success"])
            out.append({
                "controller": c, "dynamics": d, "cells": len(per_cell), "episodes": len(rs),
                "successes": len(caught), "success_rate": len(caught) / len(rs),
                "clean_successes": len(clean), "clean_success_rate": len(clean) / len(rs),
                "cells_all_caught": sum(all(v) for v in per_cell.values()),
                "cells_any_caught": sum(any(v) for v in per_cell.values()),
                "mean_catch_time": _mean([r["catch_time"] for r in caught]),
                "mean_catch_speed": _mean([r["catch_speed"] for r in caught]),
                "episodes_with_violations": sum(r["constraint_violations"] > 0 for r in rs),
                "compute_ms_mean": _mean([r["compute_ms_mean"] for r in rs]),
                "compute_ms_max": max(r["compute_ms_max"] for r in rs),
                "fallbacks": sum(r["fallbacks"] for r in rs),
                "success_rate_by_v_bz": by_v,
            })
    return out


def format_table(results: list[dict[str, Any]]) -> str:
    """Fixed-width text table of :func:`summarize`'s records.

    ``in eq.15`` is the rate of catches in episodes that never broke the paper's state
    constraints (tilt, horizontal speed).
    """
    head = ("controller", "plant", "cells", "episodes", "success", "rate", "in eq.15", "t_catch[s]",
            "v_catch[m/s]", "ms/step", "ms max", "fallbacks")
    lines = []
    for r in results:
        def f(v: float | None, p: int) -> str:
            return "-" if v is None else f"{v:.{p}f}"

        lines.append((r["controller"], r["dynamics"], str(r["cells"]), str(r["episodes"]),
                      str(r["successes"]), f"{100 * r['success_rate']:.1f}%",
                      f"{100 * r['clean_success_rate']:.1f}%", f(r["mean_catch_time"], 3),
                      f(r["mean_catch_speed"], 2), f(r["compute_ms_mean"], 3), f(r["compute_ms_max"], 2),
                      str(r["fallbacks"])))
    widths = [max(len(h), *(len(x[i]) for x in lines)) if lines else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))]
                     + [fmt.format(*x) for x in lines])


# ---------------------------------------------------------------- the run
def run_benchmark(
    out: str | Path,
    grid: str | Grid = "default",
    controllers: Sequence[str] = DEFAULT_CONTROLLERS,
    dynamics: Sequence[str] = ("linear",),
    episodes_per_cell: int = 1,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    executor: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    chunk_cells: int | None = None,
    progress: bool = True,
    plots: bool = True,
    on_chunk_done: Callable[[Chunk, list[dict[str, Any]]], None] | None = None,
) -> BenchmarkResult:
    """Run (or resume) the success-rate map and write its outputs to ``out``.

    Parameters
    ----------
    out : str or Path
        Output directory (created).
    grid : str or Grid
        Preset name or explicit spec (:func:`benchmarks.grid.parse_grid`), or a Grid.
    controllers : sequence of str
        Controller specs (:mod:`benchmarks.policies`).
    dynamics : sequence of {"linear", "nonlinear"}
        Plants; every controller runs on each.
    episodes_per_cell : int
        Seeded episodes per cell.
    seed : int
        Base seed (>= 0); see :func:`seed_of`.
    env_kwargs : dict, optional
        Other :class:`ballcatch_env.BallCatchConfig` fields.
    executor : {"local", "ray"}
    workers : int, optional
        Local worker processes (default: all cores).
    ray_address : str, optional
        Ray cluster for ``executor="ray"``; default a local Ray.
    chunk_cells : int, optional
        Cells per chunk (default about 64 episodes' worth).
    progress : bool
        Show a progress bar.
    plots : bool
        Write the PNG heatmaps.
    on_chunk_done : callable, optional
        Called with (chunk, rows) after each chunk is stored.

    Returns
    -------
    BenchmarkResult

    Raises
    ------
    ValueError, TypeError
        On bad input, before anything runs.
    ImportError
        If a controller is not available (e.g. ``mpc`` before ``controllers.MPCController``).
    benchmarks.executors.ChunkFailures
        If chunks raised; the finished ones are stored and a rerun resumes.
    """
    t_start = time.perf_counter()
    grid = parse_grid(grid) if isinstance(grid, str) else grid
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a spec string or a Grid, got {type(grid).__name__}")
    for name, value in (("controllers", controllers), ("dynamics", dynamics)):
        if isinstance(value, str):
            raise TypeError(f"{name} must be a sequence of names, not the string {value!r}")
    controllers, dynamics = list(controllers), list(dynamics)
    env_kwargs = dict(env_kwargs or {})
    configs = _check_inputs(grid, controllers, dynamics, episodes_per_cell, seed, env_kwargs)
    if chunk_cells is None:
        chunk_cells = _default_chunk_cells(episodes_per_cell)
    if isinstance(chunk_cells, bool) or not isinstance(chunk_cells, int) or chunk_cells < 1:
        raise ValueError(f"chunk_cells must be a positive integer, got {chunk_cells!r}")
    workers = check_executor(executor, workers)
    env_json = json.dumps(env_kwargs, sort_keys=True)
    # Start the worker processes now: they import and build the first controller (they
    # take chunks from the front of the list) while this process checks and plans.
    n_chunks_max = -(-grid.n_cells // chunk_cells) * len(controllers) * len(dynamics)
    pool = (LocalPool(workers, [(controllers[0], dynamics[0], env_json)], plots=plots)
            if executor == "local" and workers > 1 and n_chunks_max > 1 else None)
    try:
        return _run(out, grid, controllers, dynamics, E=episodes_per_cell, seed=seed, env_kwargs=env_kwargs,
                    env_json=env_json, configs=configs, executor=executor, workers=workers,
                    ray_address=ray_address, chunk_cells=chunk_cells, progress=progress, plots=plots,
                    on_chunk_done=on_chunk_done, pool=pool, t_start=t_start)
    finally:
        if pool is not None:
            pool.close()


def _run(out: str | Path, grid: Grid, controllers: list[str], dynamics: list[str], *, E: int, seed: int,
         env_kwargs: dict[str, Any], env_json: str, configs: dict[str, BallCatchConfig], executor: str,
         workers: int, ray_address: str | None, chunk_cells: int, progress: bool, plots: bool,
         on_chunk_done: Callable | None, pool: LocalPool | None, t_start: float) -> BenchmarkResult:
    """The body of :func:`run_benchmark`, on validated input."""
    for spec in controllers:
        check_available(spec, tuple(dynamics))
    fps = {spec: fingerprint(spec) for spec in controllers}

    cells = grid.cells
    seeds = [tuple(seed_of(seed, i, e, E) for e in range(E)) for i in range(len(cells))]
    store = ResultStore(out)
    stored = store.load()
    chunks: list[Chunk] = []
    wanted: list[tuple[str, list[str]]] = []  # (label, keys) per (controller, plant), in order
    reused = 0
    for d in dynamics:
        for spec in controllers:
            base = _config_key(spec, fps[spec], configs[d])
            keys = [_cell_key(base, cell, s) for cell, s in zip(cells, seeds)]
            wanted.append((controller_label(spec), keys))
            for begin in range(0, len(cells), chunk_cells):
                todo = [i for i in range(begin, min(begin + chunk_cells, len(cells)))
                        if len({r["episode"] for r in stored.get(keys[i], [])}) < E]
                reused += min(begin + chunk_cells, len(cells)) - begin - len(todo)
                if todo:
                    chunks.append(Chunk(spec, d, env_json, tuple((i, *cells[i]) for i in todo),
                                        tuple(seeds[i] for i in todo), tuple(keys[i] for i in todo)))
    logger.info("%d cell result(s) reused from %s, %d chunk(s) to run", reused, store.dir, len(chunks))
    t_exec = time.perf_counter()
    n_run = run_chunks(chunks, store, executor=executor, workers=workers, ray_address=ray_address,
                       progress=progress, on_chunk_done=on_chunk_done, pool=pool)
    t_exec = time.perf_counter() - t_exec

    stored = store.load()
    rows: list[dict[str, Any]] = []
    for label, keys in wanted:
        for key in keys:
            by_episode = {r["episode"]: r for r in stored[key]}
            for e in range(E):
                row = {c: by_episode[e][c] for c in CSV_COLUMNS}
                row["controller"] = label
                rows.append(row)

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {"episodes": out / "episodes.csv", "summary": out / "summary.json",
                              "table": out / "summary.txt"}
    labels = [controller_label(s) for s in controllers]
    # The heatmaps are drawn in the (warm, otherwise idle) worker processes, if any,
    # while this process writes the tables.
    figures = _start_figures(rows, grid, labels, dynamics, out, pool) if plots else []
    _write_csv(files["episodes"], rows)
    results = summarize(rows, grid, labels, dynamics)
    _write_text(files["table"], format_table(results) + "\n")
    summary = {
        "benchmark": "ballcatch success map",
        "grid": grid.to_dict(),
        "episodes_per_cell": E,
        "seed": seed,
        "seed_rule": f"seed * {SEED_STRIDE} + cell * episodes_per_cell + episode (column 'seed')",
        "seeds": {"first": seeds[0][0], "last": seeds[-1][-1]},
        "controllers": [{"label": controller_label(s), "spec": s, "code_fingerprint": fps[s]}
                        for s in controllers],
        "dynamics": dynamics,
        "env_kwargs": env_kwargs,
        "env_config": {d: configs[d].to_dict() for d in dynamics},
        "results": results,
        "run": {"executor": executor, "workers": workers, "chunk_cells": chunk_cells,
                "chunks_run": n_run, "cells_reused": reused, "execute_s": round(t_exec, 3),
                "wall_time_s": round(time.perf_counter() - t_start, 3)},
        "versions": _versions(),
    }
    files.update(_finish_figures(figures))
    if pool is not None:
        pool.release()  # the processes wind down while the summary is written
    summary["run"]["wall_time_s"] = round(time.perf_counter() - t_start, 3)
    _write_text(files["summary"], json.dumps(summary, indent=2, default=_json_default) + "\n")
    logger.info("success map written to %s in %.1f s", out, time.perf_counter() - t_start)
    return BenchmarkResult(rows, summary, files, n_run, reused)


def _start_figures(rows: list[dict[str, Any]], grid: Grid, labels: list[str], dynamics: list[str], out: Path,
                   pool: LocalPool | None) -> list[tuple[str, Callable[[], Path | None], Future | None]]:
    """The heatmaps per plant, as (name, draw here, future of the pool drawing it or None)."""
    maps = rate_maps(rows, grid)
    jobs = []
    for d in dynamics:
        for name, fn, path in ((f"map_{d}", plot_success_maps, out / f"success_map_{d}.png"),
                               (f"diff_{d}", plot_difference_maps, out / f"success_diff_{d}.png")):
            future = None
            if pool is not None:
                try:
                    future = pool.submit(fn, maps, grid, labels, d, path)
                except (BrokenProcessPool, RuntimeError):  # a crashed or closed pool: draw here
                    pass
            jobs.append((name, partial(fn, maps, grid, labels, d, path), future))
    return jobs


def _finish_figures(jobs: list[tuple[str, Callable[[], Path | None], Future | None]]) -> dict[str, Path]:
    files = {}
    for name, draw, future in jobs:
        try:
            path = draw() if future is None else future.result()
        except BrokenProcessPool:
            path = draw()
        if path is not None:
            files[name] = path
    return files


def _json_default(obj: Any) -> Any:
    if isinstance(obj, (np.integer, np.floating)):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    import io

    from .episodes import format_value

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow([format_value(r[c]) for c in CSV_COLUMNS])
    _write_text(path, buf.getvalue())


# ---------------------------------------------------------------- CLI
def _csv_list(text: str) -> list[str]:
    return [p.strip() for p in text.split(",") if p.strip()]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ballcatch-benchmark",
        description="Success-rate map of ball-catching controllers over (p_z0, p_x0, v_bz) "
                    "(the paper's Fig. 13), resumable, parallel over processes or Ray.")
    p.add_argument("--grid", default="default",
                   help="preset (default, paper) or 'p_z0=START:STOP:NUM,p_x0=...,v_bz=...' "
                        "(NUM evenly spaced values, ends included)")
    p.add_argument("--controllers", default=None,
                   help="comma list of mpc, lqr, ppo (also module:attr or .zip); '' for none "
                        f"(default: {','.join(DEFAULT_CONTROLLERS)}, leaving out, with a warning, any "
                        "that is not available)")
    p.add_argument("--policy", action="append", default=[], metavar="MODULE:ATTR|PATH.zip",
                   help="extra controller: an object with predict, a zero-arg callable returning one, "
                        "a callable taking the env's model, or an SB3 PPO zip (repeatable)")
    p.add_argument("--dynamics", default="linear", help="plant(s): linear, nonlinear or linear,nonlinear")
    p.add_argument("--episodes-per-cell", type=int, default=1, help="seeded episodes per cell (default 1)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--env-kwargs", default=None, metavar="K=V,...",
                   help="other env config fields, e.g. 'obs_noise_std=0.01,constraints=paper'")
    p.add_argument("--out", default="results/success_map", help="output directory (default %(default)s)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--executor", choices=EXECUTORS, default="local")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (default: start a local Ray)")
    p.add_argument("--chunk-cells", type=int, default=None, help="cells per task (default ~64 episodes)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG heatmaps")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug information")
    return p


def _available_defaults(dynamics: list[str]) -> list[str]:
    """The default controllers that can be built; warns about the others."""
    out = []
    for spec in DEFAULT_CONTROLLERS:
        try:
            check_available(spec, tuple(d for d in dynamics if d in DYNAMICS) or ("linear",))
            out.append(spec)
        except ImportError as exc:
            print(f"ballcatch-benchmark: warning: leaving out {spec}: {exc}", file=sys.stderr)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ballcatch-benchmark``; returns the exit status."""
    args = build_parser().parse_args(argv)
    if os.getcwd() not in sys.path:  # `--policy mymodule:attr` from the working directory
        sys.path.append(os.getcwd())
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.controllers is None:
            controllers = _available_defaults(_csv_list(args.dynamics))
        else:
            controllers = _csv_list(args.controllers)
        controllers += list(args.policy)
        result = run_benchmark(
            args.out, grid=args.grid, controllers=controllers, dynamics=_csv_list(args.dynamics),
            episodes_per_cell=args.episodes_per_cell, seed=args.seed,
            env_kwargs=parse_env_kwargs(args.env_kwargs), executor=args.executor, workers=args.workers,
            ray_address=args.ray_address, chunk_cells=args.chunk_cells, progress=not args.no_progress,
            plots=not args.no_plots)
    except (ValueError, TypeError, ImportError, FileNotFoundError) as exc:
        print(f"ballcatch-benchmark: error: {exc}", file=sys.stderr)
        return 2
    except ChunkFailures as exc:
        print(f"ballcatch-benchmark: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"ballcatch-benchmark: interrupted; finished chunks are kept in {Path(args.out) / 'cells'}, "
              "rerun the same command to resume", file=sys.stderr)
        return 130
    s = result.summary
    print(f"grid {s['grid']['name']} ({s['grid']['spec']}), {result.summary['episodes_per_cell']} "
          f"episode(s)/cell, seed {s['seed']}; {result.chunks_run} chunk(s) run, "
          f"{result.cells_reused} cell(s) reused, {s['run']['wall_time_s']:.1f} s")
    print(format_table(s["results"]))
    print(f"outputs in {Path(args.out).resolve()}: " + ", ".join(p.name for p in result.files.values()))
    return 0


def cli() -> int:
    """Console entry point of ``ballcatch-benchmark``: :func:`main`, then a quick exit.

    Everything still alive is moved out of the garbage collector's reach, so the
    interpreter's shutdown does not walk the objects torch, matplotlib and the
    controllers left behind (about 0.5 s after a PPO run). Kept out of :func:`main`,
    which tests and scripts call in a process that goes on.
    """
    status = main()
    gc.freeze()
    return status


if __name__ == "__main__":
    sys.exit(cli())
