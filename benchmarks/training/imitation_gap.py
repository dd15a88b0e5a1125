"""Where a learned agent loses its expert's catches, from two success-map runs of the same grid.

::

    ballcatch-benchmark --grid paper --env-kwargs "p_y0_range=(0,0)" --controllers intercept \\
        --dynamics linear --no-plots --out results/int_lin
    ballcatch-benchmark --grid paper --env-kwargs "p_y0_range=(0,0)" --controllers distilled \\
        --dynamics linear --no-plots --out results/distilled_lin
    python -m benchmarks.training.imitation_gap results/int_lin intercept results/distilled_lin distilled

Reads both runs' ``episodes.csv`` (one episode per cell, same seed and grid) and splits the
cells the expert catches within eq. 15 that the agent does not into *broke eq. 15* (the agent
caught, but left eq. 15 on the way) and *missed* (no catch; the closest approach, the
``min_distance`` column, says by how much), and counts both by the start's distance
max(|p_z0|, |p_x0|) and by v_bz.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Gap", "imitation_gap", "main"]

#: Start-distance bands max(|p_z0|, |p_x0|) in m: [lo, hi).
BANDS = ((0.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, np.inf))


@dataclass(frozen=True)
class Gap:
    """The expert's catches within eq. 15 that the agent loses, by kind and by start.

    Attributes
    ----------
    expert, agent : int
        Cells caught within eq. 15 by each.
    broke_eq15, missed : int
        Expert cells the agent caught only by breaking eq. 15 / did not catch.
    missed_distance : tuple of float
        10th, 25th, 50th, 75th and 90th percentile of the agent's closest approach (m) on the missed.
    expert_catch_time : tuple of float
        Median expert catch time (s) on the lost cells and on the kept ones.
    bands : list of (str, int, int)
        Start-distance band, expert and agent catches within eq. 15 there.
    by_v_bz : list of (float, int, int)
        v_bz, expert and agent catches within eq. 15.
    """

    expert: int
    agent: int
    broke_eq15: int
    missed: int
    missed_distance: tuple[float, ...]
    expert_catch_time: tuple[float, float]
    bands: list[tuple[str, int, int]]
    by_v_bz: list[tuple[float, int, int]]


def _episodes(run: Path, controller: str) -> dict[int, dict[str, str]]:
    with open(run / "episodes.csv", newline="", encoding="utf-8") as fh:
        rows = {int(r["cell"]): r for r in csv.DictReader(fh) if r["controller"] == controller}
    if not rows:
        raise ValueError(f"{run / 'episodes.csv'} has no episodes of {controller!r}")
    return rows


def imitation_gap(expert_run: Path, expert: str, agent_run: Path, agent: str) -> Gap:
    """The gap between ``expert`` in ``expert_run`` and ``agent`` in ``agent_run`` (same cells).

    Raises
    ------
    ValueError
        If a run lacks the controller, or the two runs' cells or starts differ.
    """
    e, a = _episodes(Path(expert_run), expert), _episodes(Path(agent_run), agent)
    if set(e) != set(a):
        raise ValueError("the two runs cover different cells: run both on the same grid")
    cells = sorted(e)
    start = np.array([[float(e[c][k]) for k in ("p_z0", "p_x0", "v_bz")] for c in cells])
    if not np.allclose(start, [[float(a[c][k]) for k in ("p_z0", "p_x0", "v_bz")] for c in cells]):
        raise ValueError("the two runs' cells have different starts: run both on the same grid")

    def flags(rows: dict[int, dict[str, str]]) -> tuple[np.ndarray, np.ndarray]:
        caught = np.array([rows[c]["success"] in ("1", "True") for c in cells])
        clean = caught & np.array([int(rows[c]["constraint_violations"]) == 0 for c in cells])
        return caught, clean

    _, e_clean = flags(e)
    a_caught, a_clean = flags(a)
    lost = e_clean & ~a_clean
    missed = lost & ~a_caught
    dist = np.array([float(a[c]["min_distance"]) for c in cells])
    t_catch = np.array([float(e[c]["catch_time"]) for c in cells])
    q = tuple(float(v) for v in np.percentile(dist[missed], [10, 25, 50, 75, 90])) if missed.any() else ()
    reach = np.abs(start[:, :2]).max(axis=1)
    bands = [(f"[{lo:g}, {hi:g})", int((e_clean & (reach >= lo) & (reach < hi)).sum()),
              int((a_clean & (reach >= lo) & (reach < hi)).sum())) for lo, hi in BANDS]
    by_v = [(float(v), int((e_clean & (start[:, 2] == v)).sum()), int((a_clean & (start[:, 2] == v)).sum()))
            for v in np.unique(start[:, 2])]
    kept = e_clean & a_clean
    times = (float(np.median(t_catch[lost])) if lost.any() else float("nan"),
             float(np.median(t_catch[kept])) if kept.any() else float("nan"))
    return Gap(int(e_clean.sum()), int(a_clean.sum()), int((lost & a_caught).sum()), int(missed.sum()), q,
               times, bands, by_v)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.training.imitation_gap",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("expert_run", type=Path)
    p.add_argument("expert")
    p.add_argument("agent_run", type=Path)
    p.add_argument("agent")
    args = p.parse_args(argv)
    try:
        g = imitation_gap(args.expert_run, args.expert, args.agent_run, args.agent)
    except (OSError, ValueError, KeyError) as exc:
        print(f"imitation_gap: error: {exc}", file=sys.stderr)
        return 2
    print(f"within eq. 15: {args.expert} {g.expert}, {args.agent} {g.agent}; lost {g.broke_eq15 + g.missed} "
          f"({g.broke_eq15} caught but broke eq. 15, {g.missed} missed)")
    if g.missed_distance:
        print("closest approach on the missed (m), 10/25/50/75/90 %: "
              + ", ".join(f"{d:.3f}" for d in g.missed_distance))
    lost_t, kept_t = g.expert_catch_time
    print(f"median expert catch time: lost {lost_t:.3f} s, kept {kept_t:.3f} s")
    for band, ne, na in g.bands:
        print(f"max(|p_z0|, |p_x0|) in {band} m: {args.expert} {ne}, {args.agent} {na}")
    for v, ne, na in g.by_v_bz:
        print(f"v_bz = {v:g} m/s: {args.expert} {ne}, {args.agent} {na}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
