"""Closed-loop evaluation of the nonlinear catch planner over a grid, one episode per cell.

Runs :class:`controllers.catch.nonlinear.planner.NonlinearCatchPlanner` on
``BallCatchVectorEnv(dynamics="nonlinear", p_y0_range=(0, 0))`` from the grid's starts and
counts catches (``info["is_success"]``) and catches within eq. 15 (episodes whose
``constraint_violations`` stay 0), on the episode runner (:mod:`benchmarks.episodes`).
Prints the per-step compute (median, p95; wall and process CPU time of ``plan()``) beside
the bare Clarabel solve time of the same steps, and writes one CSV row per cell.

    python -m benchmarks.speed.intercept_eval --grid paper --workers 2 --out results/intercept_nl.csv
"""

from __future__ import annotations

import argparse
import csv
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from tqdm import tqdm

from ballcatch_env import BallCatchVectorEnv
from benchmarks.success_map.grid import parse_grid

from ..episodes import run_episodes

__all__ = ["run_cells", "main"]

FIELDS = ("p_z0", "p_x0", "v_bz", "success", "in_eq15", "violations", "steps", "catch_time",
          "catch_speed", "min_distance", "fallbacks")


class _Planners:
    """One planner per episode behind one ``predict``, timing each ``plan()`` call.

    The episode runner calls ``predict`` once per step with the observations of the episodes
    still running; the per-row state it hands back is each row's episode number, so every
    observation goes to its own episode's planner.
    """

    def __init__(self, planners: list, model: Any, steps_max: int) -> None:
        self.planners, self.model, self.steps_max = planners, model, steps_max
        self.step = 0
        self.wall: list[float] = []
        self.cpu: list[float] = []
        self.bare: list[float] = []
        self.last_info: list = []

    def predict(self, obs: np.ndarray, state: np.ndarray | None = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, np.ndarray]:
        if np.ndim(obs) != 2:
            raise ValueError("the planners take the batch of running episodes, not one observation")
        rows = np.arange(len(obs)) if state is None else state
        self.step = 0 if state is None else self.step + 1
        actions = np.zeros((len(obs), 3), dtype=np.float32)
        self.last_info = []
        for j, i in enumerate(rows):
            t0, c0 = time.perf_counter(), time.process_time()
            plan = self.planners[i].plan(obs[j].astype(np.float64), self.steps_max - self.step)
            self.wall.append(time.perf_counter() - t0)
            self.cpu.append(time.process_time() - c0)
            self.bare.append(plan.solve_time)
            self.last_info.append(SimpleNamespace(fallback=plan.status == "fallback"))
            actions[j] = np.clip(self.model.to_normalized(plan.u0), -1.0, 1.0)
        return actions, rows


def run_cells(cells: np.ndarray, env_kwargs: dict | None = None, planner_kwargs: dict | None = None
              ) -> tuple[list[dict], np.ndarray, np.ndarray, np.ndarray]:
    """Run one episode per cell (rows p_z0, p_x0, v_bz) in one vector env, on the episode runner.

    Returns the per-cell rows, and per planning call its wall time, its process CPU time
    and the bare solve time (s). On a shared machine the CPU time is the steadier measure.
    """
    from controllers.catch.nonlinear.planner import NonlinearCatchPlanner

    kwargs = {"dynamics": "nonlinear", "p_y0_range": (0.0, 0.0), **(env_kwargs or {})}
    n = len(cells)
    env = BallCatchVectorEnv(num_envs=n, **kwargs)
    policy = _Planners([NonlinearCatchPlanner(env.model, **(planner_kwargs or {})) for _ in range(n)],
                       env.model, env.max_episode_steps)
    res = run_episodes(env, policy, seed=0,
                       options={"p_z0": cells[:, 0], "p_x0": cells[:, 1], "v_bz": cells[:, 2]})
    env.close()
    rows = []
    for i, c in enumerate(cells):
        success = bool(res.success[i])
        violations = int(res.constraint_violations[i])
        rows.append({**dict(zip(FIELDS[:3], map(float, c))), "success": success,
                     "in_eq15": success and violations == 0, "violations": violations,
                     "steps": int(res.steps[i]), "catch_time": float(res.catch_time[i]),
                     "catch_speed": float(res.catch_speed[i]), "min_distance": float(res.min_distance[i]),
                     "fallbacks": int(res.fallbacks[i])})
    return rows, np.array(policy.wall), np.array(policy.cpu), np.array(policy.bare)


def _chunk(args):
    return run_cells(*args)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--limit", type=int, default=None, help="first N cells only (quick checks)")
    ap.add_argument("--max-solves", type=int, default=None, help="planner: SOCPs on a first step")
    ap.add_argument("--replan-solves", type=int, default=None, help="planner: SOCPs on later steps")
    ap.add_argument("--accept", type=float, default=None, help="planner: catch acceptance / radius")
    args = ap.parse_args(argv)
    planner_kwargs = {k: v for k, v in (("max_solves", args.max_solves),
                                        ("replan_solves", args.replan_solves),
                                        ("accept", args.accept)) if v is not None}
    cells = np.array(parse_grid(args.grid).cells, dtype=float)
    if args.limit:
        cells = cells[: args.limit]
    chunks = [(cells[i:i + args.chunk], None, planner_kwargs)
              for i in range(0, len(cells), args.chunk)]
    rows, walls, cpus, bares = [], [], [], []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for r, w, c, b in tqdm(pool.map(_chunk, chunks), total=len(chunks), desc="chunks"):
            rows += r
            walls.append(w)
            cpus.append(c)
            bares.append(b)
    wall, cpu, bare = (np.concatenate(v) * 1e3 for v in (walls, cpus, bares))
    summary = {
        "cells": len(rows), "catches": sum(r["success"] for r in rows),
        "catches_eq15": sum(r["in_eq15"] for r in rows),
        "fallbacks": sum(r["fallbacks"] for r in rows),
        "step_ms_median": float(np.median(wall)), "step_ms_p95": float(np.percentile(wall, 95)),
        "step_cpu_ms_median": float(np.median(cpu)), "step_cpu_ms_p95": float(np.percentile(cpu, 95)),
        "solve_ms_median": float(np.median(bare)), "solve_ms_p95": float(np.percentile(bare, 95)),
        "mean_catch_speed": float(np.nanmean([r["catch_speed"] for r in rows if r["in_eq15"]] or [np.nan])),
    }
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FIELDS)
            w.writeheader()
            w.writerows(rows)
    print(" ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items()))
    return summary


if __name__ == "__main__":
    main()
