"""Wall time of the ceiling over a grid, one plant and one rule set, from an empty cache.

    python -m benchmarks.speed.ceiling_speed [--grid paper] [--rules eq15] [--workers 2]

Prints the wall time (goal: paper grid, linear plant, one rule set <= 30 s on 2 cores),
the number of catch programs solved in this process (serial reference run, ``--workers 1``
also times that), and the per-cell reference: the mean time of one catch-program solve
times the number of programs a cell scans without the reach-box prefilter.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from ballcatch_env import BallCatchConfig, start_state

from ..cli_help import plain
from ..success_map.ceiling_job import compute_ceiling
from ..success_map.grid import parse_grid


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--rules", default="eq15", choices=["eq15", "free"])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    env_kwargs = {"p_y0_range": (0.0, 0.0)}
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        rows = compute_ceiling(out, grid=args.grid, rules=[args.rules], env_kwargs=env_kwargs,
                               workers=args.workers, progress=False)
        wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        compute_ceiling(out, grid=args.grid, rules=[args.rules], env_kwargs=env_kwargs,
                        workers=args.workers, progress=False)
        cached = time.perf_counter() - t0
    n = sum(r["catchable"] for r in rows)
    print(f"ceiling {args.grid} grid, linear plant, rules {args.rules}: {n} of {len(rows)} cells catchable")
    print(f"  wall time, {args.workers} worker(s), empty cache: {wall:6.2f} s  (goal <= 30 s on 2 cores)")
    print(f"  wall time, rerun from the cache:           {cached:6.2f} s")
    # Reference: what one cell's full scan (every k and s, no prefilter) would cost.
    from controllers.catch.linear.scan import scanner_for

    scanner = scanner_for(BallCatchConfig(**env_kwargs), args.rules)
    cell = parse_grid(args.grid).cells[len(rows) // 2]
    x0 = start_state(*cell)
    for p in range(len(scanner.pairs)):
        scanner.program(p)  # built before the clock starts
    t0 = time.perf_counter()
    times = [scanner.program(p).solve(x0).solve_time for p in range(len(scanner.pairs))]
    full = time.perf_counter() - t0
    print(f"  reference: one full scan of {len(times)} programs for one cell: {1e3 * full:.1f} ms "
          f"(median solve {1e3 * float(np.median(times)):.2f} ms); x {len(rows)} cells / {args.workers} "
          f"workers = {full * len(rows) / args.workers:.1f} s without the prefilter")


if __name__ == "__main__":
    main()
