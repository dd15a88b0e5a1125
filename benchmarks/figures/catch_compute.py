"""Catches within eq. 15 against compute per step, one point per controller, one panel per plant.

Drawn from a success-map run's own ``summary.json`` (``ballcatch-benchmark``, e.g.
``--preset compare``), nothing re-run; several runs of the same grid give one figure (their
compute per step then comes from different runs, each at its own machine load)::

    python -m benchmarks.figures.catch_compute results/compare   # results/compare/catch_vs_compute.png
    python -m benchmarks.figures.catch_compute results/compare --out figures/catch_vs_compute.png
    python -m benchmarks.figures.catch_compute results/int_lin results/distilled_lin --out f.png

x: the controller's mean compute per env step in that run (``compute_ms_mean``, log scale; it
depends on the machine and its load, the run's ``summary.json`` names both); y: cells caught
within eq. 15 (``clean_successes``). Where the run carries the ceiling (``--ceiling``), a
dashed line marks the cells any controller could catch within eq. 15 (exact on the linear
plant, an upper bound on the nonlinear one).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["CatchPoint", "catch_points", "main", "merge_summaries", "plot_catch_vs_compute"]

logger = logging.getLogger(__name__)

#: The figure's file name inside the run directory (the default ``--out``).
FILE_NAME = "catch_vs_compute.png"


@dataclass(frozen=True)
class CatchPoint:
    """One controller on one plant: cells caught within eq. 15 and mean compute per step (ms)."""

    controller: str
    dynamics: str
    clean_successes: int
    compute_ms: float
    cells: int


def _point(record: dict[str, Any]) -> CatchPoint:
    for key in ("controller", "dynamics", "clean_successes", "compute_ms_mean", "cells"):
        if key not in record:
            raise ValueError(f"summary record lacks {key!r}: {sorted(record)}")
    return CatchPoint(str(record["controller"]), str(record["dynamics"]), int(record["clean_successes"]),
                      float(record["compute_ms_mean"]), int(record["cells"]))


def catch_points(summary: dict[str, Any]) -> dict[str, list[CatchPoint]]:
    """Plant -> its controllers' points, in the run's order.

    Raises
    ------
    ValueError
        If ``summary`` has no ``results`` or a record lacks a field the figure needs.
    """
    results = summary.get("results")
    if not isinstance(results, list) or not results:
        raise ValueError("summary.json has no results to plot")
    out: dict[str, list[CatchPoint]] = {}
    for record in results:
        p = _point(record)
        out.setdefault(p.dynamics, []).append(p)
    return out


def _eq15_ceiling(summary: dict[str, Any], dynamics: str) -> int | None:
    for record in summary["results"]:
        c = record.get("ceiling")
        if record.get("dynamics") == dynamics and isinstance(c, dict) and "eq15" in c:
            return int(c["eq15"]["catchable"])
    return None


def plot_catch_vs_compute(summary: dict[str, Any], path: str | Path) -> Path:
    """Draw the figure of a run's ``summary`` into ``path`` (PNG); return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = catch_points(summary)
    fig, axes = plt.subplots(1, len(points), figsize=(6.0 * len(points), 4.6), squeeze=False)
    for ax, (dynamics, pts) in zip(axes[0], points.items()):
        for p in pts:
            learned = p.controller not in ("intercept", "mpc", "lqr")
            ax.scatter([max(p.compute_ms, 1e-4)], [p.clean_successes], s=36,
                       marker="o" if learned else "s", color="tab:orange" if learned else "tab:blue")
            ax.annotate(p.controller, (max(p.compute_ms, 1e-4), p.clean_successes), fontsize=8,
                        xytext=(4, 3), textcoords="offset points")
        ceiling = _eq15_ceiling(summary, dynamics)
        if ceiling is not None:
            ax.axhline(ceiling, color="grey", ls="--", lw=1)
            ax.annotate(f"eq. 15 ceiling {ceiling}", (0.02, ceiling), xycoords=("axes fraction", "data"),
                        fontsize=8, xytext=(0, 3), textcoords="offset points", color="grey")
        ax.set_xscale("log")
        ax.set_xlabel("compute per env step [ms] (mean over the run)")
        ax.set_ylabel(f"cells caught within eq. 15 (of {pts[0].cells})")
        ax.set_title(f"{dynamics} plant")
        ax.grid(True, which="both", alpha=0.3)
    grid = summary.get("grid", {})
    spec = grid.get("spec", grid) if isinstance(grid, dict) else grid
    fig.suptitle(f"catches within eq. 15 against compute per step; grid {spec} (squares: planners, "
                 "circles: learned)", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def merge_summaries(summaries: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One summary holding every run's results, in order; the runs must share their grid.

    Raises
    ------
    ValueError
        If no summary is given or two runs' grids differ.
    """
    if not summaries:
        raise ValueError("no summary to merge")
    grids = {json.dumps(s.get("grid"), sort_keys=True) for s in summaries}
    if len(grids) > 1:
        raise ValueError(f"the runs cover different grids: {sorted(grids)}")
    return {**summaries[0], "results": [r for s in summaries for r in s.get("results", [])]}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.figures.catch_compute",
                                description="Catches within eq. 15 against compute per step, from a "
                                            "success-map run's summary.json.")
    p.add_argument("run_dir", type=Path, nargs="+", help="ballcatch-benchmark output directories (same grid)")
    p.add_argument("--out", type=Path, default=None, help=f"PNG path (default the first RUN_DIR/{FILE_NAME})")
    args = p.parse_args(argv)
    try:
        summary = merge_summaries([json.loads((d / "summary.json").read_text()) for d in args.run_dir])
        out = plot_catch_vs_compute(summary, args.out or args.run_dir[0] / FILE_NAME)
    except (OSError, ValueError) as exc:
        print(f"catch_compute: error: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
