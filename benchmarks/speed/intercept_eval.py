"""Closed-loop evaluation of the nonlinear catch planner over a grid, one episode per cell.

Runs :class:`controllers.catch.nonlinear.planner.NonlinearCatchPlanner` on
``BallCatchVectorEnv(dynamics="nonlinear", p_y0_range=(0, 0))`` from the grid's starts and
counts catches (``info["is_success"]``) and catches within eq. 15 (episodes whose
``constraint_violations`` stay 0). Prints the per-step compute (median, p95; wall and
process CPU time of ``plan()``) beside the bare Clarabel solve time of the same steps, and
writes one CSV row per cell.

    python -m benchmarks.speed.intercept_eval --grid paper --workers 2 --out results/intercept_nl.csv
"""

from __future__ import annotations

import argparse
import csv
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ballcatch_env import BallCatchVectorEnv
from benchmarks.success_map.grid import parse_grid

__all__ = ["run_cells", "main"]

FIELDS = ("p_z0", "p_x0", "v_bz", "success", "in_eq15", "violations", "steps", "catch_time",
          "catch_speed", "min_distance", "fallbacks")


def run_cells(cells: np.ndarray, env_kwargs: dict | None = None, planner_kwargs: dict | None = None
              ) -> tuple[list[dict], np.ndarray, np.ndarray, np.ndarray]:
    """Run one episode per cell (rows p_z0, p_x0, v_bz) in one vector env.

    Returns the per-cell rows, and per planning call its wall time, its process CPU time
    and the bare solve time (s). On a shared machine the CPU time is the steadier measure.
    """
    from controllers.catch.nonlinear.planner import NonlinearCatchPlanner

    kwargs = {"dynamics": "nonlinear", "p_y0_range": (0.0, 0.0), **(env_kwargs or {})}
    n = len(cells)
    env = BallCatchVectorEnv(num_envs=n, **kwargs)
    model = env.model
    planners = [NonlinearCatchPlanner(model, **(planner_kwargs or {})) for _ in range(n)]
    obs, _ = env.reset(seed=0, options={"p_z0": cells[:, 0], "p_x0": cells[:, 1], "v_bz": cells[:, 2]})
    steps_max = env.max_episode_steps
    live = np.ones(n, dtype=bool)
    rows = [dict(zip(FIELDS[:3], map(float, c)), success=False, in_eq15=False, violations=0,
                 steps=steps_max, catch_time=np.nan, catch_speed=np.nan, min_distance=np.inf,
                 fallbacks=0) for c in cells]
    wall, cpu, bare = [], [], []
    for step in range(steps_max):
        actions = np.zeros((n, 3), dtype=np.float32)
        for i in np.flatnonzero(live):
            t0, c0 = time.perf_counter(), time.process_time()
            plan = planners[i].plan(obs[i].astype(np.float64), steps_max - step)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            bare.append(plan.solve_time)
            rows[i]["fallbacks"] += plan.status == "fallback"
            actions[i] = np.clip(model.to_normalized(plan.u0), -1.0, 1.0)
        obs, _, term, trunc, info = env.step(actions)
        for i in np.flatnonzero(live):
            r = rows[i]
            r["min_distance"] = min(r["min_distance"], float(info["distance"][i]))
            r["violations"] = int(info["constraint_violations"][i])
            if term[i] or trunc[i]:
                live[i] = False
                r["steps"] = step + 1
                r["success"] = bool(info["is_success"][i])
                r["in_eq15"] = r["success"] and r["violations"] == 0
                if r["success"]:
                    r["catch_time"] = float(info["catch_time"][i])
                    r["catch_speed"] = float(info["catch_speed"][i])
        if not live.any():
            break
    return rows, np.array(wall), np.array(cpu), np.array(bare)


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
