"""Robustness sweeps: one config field over levels, every controller, against the ideal world.

``ballcatch-benchmark --sweep FIELD=A:B:N`` (N evenly spaced levels, ends included) or
``--sweep FIELD=V1,V2,...`` (the levels as listed, numbers or names: ``world=mocap,onboard``)
runs the success map's grid once per level, with ``FIELD=level`` on top of the run's env
kwargs, and once in the ideal world: the run's env kwargs without any world field
(:data:`WORLD_FIELDS`). Every level is a :class:`.plan.Plan`; their chunks run together
through the success map's executors and resume store (cells already stored, a level equal
to the ideal world included, are not run again), so the same seed gives the same numbers
whatever the executor or worker count.

Outputs in ``out``: ``robustness.csv`` (one row per controller, plant and level, columns
:data:`ROBUSTNESS_COLUMNS`), ``robustness.json`` (the plans and the rows),
``robustness_<plant>.png`` (share of the ideal-world catches against the level, one line
per controller) and ``cells/`` (the store).

Columns: ``caught`` the catches; ``caught_eq15`` the catches in episodes that never broke
eq. 15; ``ideal_caught_eq15`` the same controller's ``caught_eq15`` in the ideal world;
``share_of_ideal`` their ratio (None where the ideal world has none); ``mean_catch_speed``
over the catches (m/s); ``max_eq15_excess`` the largest normalized eq. 15 excess of any
step (``info["cost"]``, 0 when no step broke eq. 15).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ballcatch_env.world import WORLD_FIELDS as ENV_WORLD_FIELDS

from ..files import atomic_write, csv_text
from .chunks import Rows
from .executors import LocalPool, check_executor, run_chunks
from .plan import Plan, parse_env_kwargs
from .run import Execution, _collect_rows
from .store import OutputLock, ResultStore, check_out, clear_stale, mark_stale
from .summary import json_default, versions

__all__ = ["ROBUSTNESS_COLUMNS", "WORLD_FIELDS", "Sweep", "SweepResult", "format_robustness", "parse_sweep",
           "robustness_rows", "run_sweep", "sweep_plans"]

logger = logging.getLogger(__name__)

#: Config fields that describe the world rather than the task: the ideal-world reference
#: drops them from the env kwargs (``ballcatch_env.world.WORLD_FIELDS``, the preset name and
#: the all-channel noise).
WORLD_FIELDS = ("world", "obs_noise_std", *ENV_WORLD_FIELDS)
ROBUSTNESS_COLUMNS = ("controller", "dynamics", "field", "level", "episodes", "caught", "caught_eq15",
                      "ideal_caught_eq15", "share_of_ideal", "mean_catch_speed", "max_eq15_excess")
#: Most levels one sweep takes.
MAX_LEVELS = 100


@dataclass(frozen=True)
class Sweep:
    """One field and its levels (numbers, or names such as world presets)."""

    field: str
    levels: tuple[Any, ...]

    def label(self, level: Any) -> str:
        return f"{level:g}" if isinstance(level, float) else str(level)


def parse_sweep(text: str) -> Sweep:
    """``FIELD=A:B:N`` or ``FIELD=V1,V2,...`` as a :class:`Sweep`.

    Raises
    ------
    ValueError
        On a malformed spec, a non-number A or B, N < 1 or N > ``MAX_LEVELS``, A > B, a
        repeated level, or a field named ``dynamics`` (the plants are ``--dynamics``).
    """
    if not isinstance(text, str):
        raise TypeError(f"sweep must be a string 'FIELD=A:B:N', got {type(text).__name__}")
    field, sep, spec = text.partition("=")
    field, spec = field.strip(), spec.strip()
    if not sep or not field.isidentifier() or not spec:
        raise ValueError(f"malformed sweep {text!r}; expected FIELD=A:B:N or FIELD=V1,V2,...")
    if field == "dynamics":
        raise ValueError("sweep the plants with --dynamics, not --sweep dynamics=...")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ValueError(f"sweep {text!r}: expected A:B:N, got {len(parts)} part(s)")
        try:
            a, b = float(parts[0]), float(parts[1])
            n = int(parts[2])
        except ValueError:
            raise ValueError(f"sweep {text!r}: A and B must be numbers and N an integer") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"sweep {text!r}: A and B must be finite")
        if not 1 <= n <= MAX_LEVELS:
            raise ValueError(f"sweep {text!r}: N must be in 1..{MAX_LEVELS}, got {n}")
        if a > b or (n > 1) != (a < b):  # N = 1 with A < B would sweep A alone, B dropped
            raise ValueError(f"sweep {text!r}: need A < B (or N = 1 and A = B), got A={a:g}, B={b:g}")
        levels: tuple[Any, ...] = tuple(float(v) for v in np.linspace(a, b, n)) if n > 1 else (a,)
    else:
        levels = tuple(parse_env_kwargs(f"{field}={v.strip()}")[field] for v in spec.split(",") if v.strip())
        levels = tuple(float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in levels)
        if not 1 <= len(levels) <= MAX_LEVELS:
            raise ValueError(f"sweep {text!r}: give 1..{MAX_LEVELS} levels")
    if len(set(map(repr, levels))) != len(levels):
        raise ValueError(f"sweep {text!r}: a level is repeated")
    return Sweep(field, levels)


def sweep_plans(sweep: Sweep, env_kwargs: Mapping[str, Any] | None = None, **plan_args: Any,
                ) -> tuple[Plan, list[Plan]]:
    """The ideal-world plan and one plan per level (``plan_args`` go to :meth:`Plan.build`).

    Raises
    ------
    ValueError, TypeError
        On a bad level for the field (the config's own error) or the field given in
        ``env_kwargs`` too.
    """
    base = dict(env_kwargs or {})
    if sweep.field in base:
        raise ValueError(f"{sweep.field!r} is swept; do not give it in the env kwargs too")
    ideal = Plan.build(env_kwargs={k: v for k, v in base.items() if k not in WORLD_FIELDS}, **plan_args)
    # The ideal plan's specs, resolved once: each level checks them again without hashing.
    plan_args = {**plan_args, "controllers": ideal.controllers, "on_unavailable": None}
    levels = []
    for level in sweep.levels:
        try:
            levels.append(Plan.build(env_kwargs={**base, sweep.field: level}, **plan_args))
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"sweep level {sweep.field}={sweep.label(level)}: {exc}") from None
    return ideal, levels


def _stats(rows: Rows) -> dict[str, Any]:
    caught = [r for r in rows if r["success"]]
    clean = [r for r in caught if r["constraint_violations"] == 0]
    return {"episodes": len(rows), "caught": len(caught), "caught_eq15": len(clean),
            "mean_catch_speed": float(np.mean([r["catch_speed"] for r in caught])) if caught else None,
            "max_eq15_excess": max((float(r["max_cost"]) for r in rows), default=0.0)}


def robustness_rows(sweep: Sweep, ideal: Rows, levels: Sequence[Rows], labels: Sequence[str],
                    dynamics: Sequence[str]) -> list[dict[str, Any]]:
    """The table of :data:`ROBUSTNESS_COLUMNS` from each plan's episode rows."""
    out = []
    for d in dynamics:
        for c in labels:
            ref = _stats([r for r in ideal if r["controller"] == c and r["dynamics"] == d])
            for level, rows in zip(sweep.levels, levels):
                s = _stats([r for r in rows if r["controller"] == c and r["dynamics"] == d])
                share = s["caught_eq15"] / ref["caught_eq15"] if ref["caught_eq15"] else None
                out.append({"controller": c, "dynamics": d, "field": sweep.field, "level": level,
                            **s, "ideal_caught_eq15": ref["caught_eq15"], "share_of_ideal": share})
    return [{k: r[k] for k in ROBUSTNESS_COLUMNS} for r in out]


@dataclass
class SweepResult:
    """What :func:`run_sweep` produced: the table, the files, the chunks run and the time."""

    rows: list[dict[str, Any]]
    files: dict[str, Path]
    chunks_run: int
    wall_time_s: float


def _unique_chunks(plans: Sequence[Plan], complete: set[str]) -> list:
    seen, chunks = set(), []
    for plan in plans:
        for chunk in plan.chunks(complete):
            if chunk.keys not in seen:  # a level equal to another (or to the ideal world) runs once
                seen.add(chunk.keys)
                chunks.append(chunk)
    return chunks


def run_sweep(sweep: Sweep, ideal: Plan, levels: Sequence[Plan], out: str | Path,
              execution: Execution | None = None, *, progress: bool = True, plots: bool = True,
              ) -> SweepResult:
    """Run (or resume) a sweep's plans and write its outputs (module docstring) to ``out``.

    Raises
    ------
    ValueError
        If ``out`` is not a writable directory, or the plans do not match the sweep.
    benchmarks.success_map.store.OutputBusy
        If another run holds ``out``.
    benchmarks.success_map.executors.ChunkFailures
        If chunks raised; the finished ones are stored and a rerun resumes.
    """
    t0 = time.perf_counter()
    if len(levels) != len(sweep.levels):
        raise ValueError(f"{len(levels)} plans for {len(sweep.levels)} levels")
    execution = execution or Execution()
    workers = check_executor(execution.executor, execution.workers)
    out = check_out(out)
    plans = [ideal, *levels]
    with OutputLock(out):
        store = ResultStore(out)
        store.remove_temporaries()
        mark_stale(out)
        episodes = set(range(ideal.episodes_per_cell))
        complete = {k for k, rows in store.load().items() if {r["episode"] for r in rows} >= episodes}
        chunks = _unique_chunks(plans, complete)
        pool = None
        if execution.executor == "local" and workers > 1 and len(chunks) > 1:
            pool = LocalPool(workers, [(chunks[0].controller, chunks[0].config)])
        try:
            n_run = run_chunks(chunks, store, execution.executor, workers, execution.ray_address, progress,
                               pool=pool)
        finally:
            if pool is not None:
                pool.close()
        stored = store.load()
        per_plan = [_collect_rows(p, stored) for p in plans]
        table = robustness_rows(sweep, per_plan[0], per_plan[1:], ideal.labels, ideal.dynamics)
        files = {"csv": out / "robustness.csv", "json": out / "robustness.json"}
        atomic_write(files["csv"], csv_text(list(ROBUSTNESS_COLUMNS), table))
        if plots:
            from .plots import plot_robustness

            for d in ideal.dynamics:
                files[f"plot_{d}"] = plot_robustness(table, sweep, d, out / f"robustness_{d}.png")
        wall = round(time.perf_counter() - t0, 3)
        summary = {"benchmark": "ballcatch robustness sweep", "field": sweep.field,
                   "levels": list(sweep.levels),
                   "ideal": ideal.to_dict(), "plans": [p.to_dict()["env_kwargs"] for p in levels],
                   "results": table,
                   "run": {"executor": execution.executor, "workers": workers, "chunks_run": n_run,
                           "wall_time_s": wall},
                   "versions": versions()}
        atomic_write(files["json"], json.dumps(summary, indent=2, default=json_default) + "\n")
        clear_stale(out)
    return SweepResult(table, files, n_run, wall)


def format_robustness(rows: Sequence[dict[str, Any]]) -> str:
    """A fixed-width text table of :func:`robustness_rows`' records."""
    head = ("controller", "plant", "level", "episodes", "caught", "in eq.15", "ideal eq.15", "share",
            "v_catch", "max excess")
    lines = []
    for r in rows:
        share = "-" if r["share_of_ideal"] is None else f"{100 * r['share_of_ideal']:.1f}%"
        speed = "-" if r["mean_catch_speed"] is None else f"{r['mean_catch_speed']:.2f}"
        level = f"{r['level']:g}" if isinstance(r["level"], float) else str(r["level"])
        lines.append((r["controller"], r["dynamics"], f"{r['field']}={level}", str(r["episodes"]),
                      str(r["caught"]), str(r["caught_eq15"]), str(r["ideal_caught_eq15"]), share, speed,
                      f"{r['max_eq15_excess']:.4f}"))
    widths = [max(len(h), *(len(x[i]) for x in lines)) if lines else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 3 else f"{{:>{w}}}" for i, w in enumerate(widths))
    rule = fmt.format(*("-" * w for w in widths))
    return "\n".join([fmt.format(*head), rule] + [fmt.format(*x) for x in lines])

