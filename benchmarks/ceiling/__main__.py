"""``ballcatch-ceiling``: the ceiling of the success map, alone.

::

    ballcatch-ceiling --grid paper --dynamics linear,nonlinear --rules eq15,free \\
                      --env-kwargs "p_y0_range=(0,0)" --out results/ceiling --seed 0

Same ``--grid``, ``--env-kwargs``, ``--seed`` and ``--episodes-per-cell`` as
``ballcatch-benchmark``, so each cell sees the start its benchmark episode does. Writes
``OUT/ceiling.csv`` and the resume store ``OUT/ceiling_cells/`` (the success map's
self-checking store: a rerun resumes after a kill, a damaged chunk file is moved aside and
recomputed; exit 1 if chunks failed, the others are stored).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence

from ..cli_help import plain
from ..interrupts import job_status, printed, std_streams_open
from ..success_map.ceiling_job import STORE_NAME, compute_ceiling
from ..success_map.executors import JOB_INPUT_ERRORS, ChunkFailures
from ..success_map.grid import csv_list, parse_env_kwargs

__all__ = ["build_parser", "cli", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ballcatch-ceiling", description=plain(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid", default="paper", help="preset (default, paper) or 'p_z0=A:B:N,...'")
    p.add_argument("--dynamics", default="linear", help="plant(s): linear, nonlinear or linear,nonlinear")
    p.add_argument("--rules", default="eq15,free", help="rule set(s): eq15, free or eq15,free")
    p.add_argument("--seed", type=int, default=0, help="base seed, as the benchmark's (default 0)")
    p.add_argument("--episodes-per-cell", type=int, default=1,
                   help="the benchmark's episodes per cell (fixes the seed of each cell's first episode)")
    p.add_argument("--env-kwargs", default=None, metavar="K=V,...", help="other env config fields")
    p.add_argument("--out", default="results/ceiling", help="output directory (default %(default)s)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: up to 2 cores; at most the cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug information")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 on bad input)."""
    std_streams_open()
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    t0 = time.perf_counter()
    status, rows = job_status(
        "ballcatch-ceiling",
        lambda: compute_ceiling(args.out, grid=args.grid, dynamics=csv_list(args.dynamics),
                                rules=csv_list(args.rules), seed=args.seed,
                                env_kwargs=parse_env_kwargs(args.env_kwargs),
                                episodes_per_cell=args.episodes_per_cell, workers=args.workers,
                                progress=not args.no_progress),
        lambda: f"{args.out}/{STORE_NAME}", JOB_INPUT_ERRORS, (ChunkFailures,))
    if rows is None:
        return status
    groups: dict[tuple[str, str, str], list[bool]] = {}
    for r in rows:
        groups.setdefault((r["dynamics"], r["rules"], r["bound"]), []).append(bool(r["catchable"]))

    def report() -> None:
        for (d, rule, bound), flags in groups.items():
            print(f"{d:9s} {rule:5s} {bound:5s} catchable {sum(flags)} of {len(flags)} cells")
        print(f"written {args.out}/ceiling.csv in {time.perf_counter() - t0:.1f} s")

    return printed(report)


def cli() -> int:
    """Console entry point of ``ballcatch-ceiling``."""
    return main()


if __name__ == "__main__":
    sys.exit(cli())
