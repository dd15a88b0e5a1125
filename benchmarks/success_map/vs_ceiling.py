"""The success map against its ceiling (:mod:`benchmarks.ceiling`): shares, impossible catches, gaps.

``ballcatch-benchmark --ceiling`` computes the ceiling of the run's grid, plants, seed and env
config for the rule sets ``eq15`` and ``free`` (``OUT/ceiling.csv``, resumable in
``OUT/ceiling_cells/``) and joins it with the episodes on the cell:

- *within eq. 15 / catchable under eq15*: cells with a catch in an episode that kept eq. 15,
  over the cells the ``eq15`` ceiling calls catchable;
- *all catches / catchable under free*: cells with any catch, over the ``free`` ceiling's;
- *caught where the ceiling says impossible*: cells caught within eq. 15 that the ``eq15``
  ceiling calls uncatchable, plus cells caught at all that the ``free`` ceiling calls
  uncatchable. The ceiling is exact on the linear plant and an upper bound on the nonlinear
  one, so this must be 0; anything else is a bug in the ceiling or the env, logged as an error.

The ceiling (:mod:`.ceiling_job`, every rule set of :data:`controllers.catch.RULE_SETS`) is
computed for the start of each cell's first episode (its seeded p_y0); the
impossible count looks only at episodes that start there (all of them with
``p_y0_range=(0, 0)``), the shares count a cell as caught if any of its episodes is.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .grid import Grid
from .plan import Plan

__all__ = ["attach_ceiling", "ceiling_masks", "ceiling_summary", "clean_catch_maps",
           "compute_plan_ceiling", "gap_cells"]

logger = logging.getLogger(__name__)

_P_Y0_TOL = 1e-9
Rows = list[dict[str, Any]]


def compute_plan_ceiling(plan: Plan, out: Path, workers: int | None, progress: bool, executor: str = "local",
                         ray_address: str | None = None) -> Rows:
    """The ceiling of ``plan``'s grid, plants (its configs, as they are), seed and episodes per
    cell, into ``out`` (resumable)."""
    # Here, not at the top: importing benchmarks.success_map imports no controller.
    from controllers.catch import RULE_SETS

    from .ceiling_job import ceiling_of

    return ceiling_of(out, plan.grid, plan.configs, RULE_SETS, plan.seed, plan.episodes_per_cell,
                      workers=workers, progress=progress, executor=executor, ray_address=ray_address)


def _by_cell(ceiling: Rows) -> dict[tuple[str, str], dict[int, dict[str, Any]]]:
    out: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for r in ceiling:
        out.setdefault((r["dynamics"], r["rules"]), {})[int(r["cell"])] = r
    return out


def ceiling_masks(ceiling: Rows, grid: Grid) -> dict[tuple[str, str], np.ndarray]:
    """(plant, rule set) -> boolean array of ``grid.shape``: the ceiling's catchable cells."""
    masks: dict[tuple[str, str], np.ndarray] = {}
    for key, cells in _by_cell(ceiling).items():
        m = np.zeros(grid.shape, dtype=bool)
        for c, r in cells.items():
            m[grid.index(c)] = bool(r["catchable"])
        masks[key] = m
    return masks


def _is_clean(r: dict[str, Any]) -> bool:
    return bool(r["success"]) and r["constraint_violations"] == 0


def clean_catch_maps(rows: Rows, grid: Grid) -> dict[tuple[str, str], np.ndarray]:
    """(controller, plant) -> boolean array of ``grid.shape``: cells caught within eq. 15."""
    maps: dict[tuple[str, str], np.ndarray] = {}
    for r in rows:
        m = maps.setdefault((r["controller"], r["dynamics"]), np.zeros(grid.shape, dtype=bool))
        if _is_clean(r):
            m[grid.index(int(r["cell"]))] = True
    return maps


def gap_cells(catchable: np.ndarray, clean_maps: dict[tuple[str, str], np.ndarray],
              controllers: Sequence[str], dynamics: str) -> np.ndarray:
    """Cells the ``eq15`` ceiling calls catchable that no controller caught within eq. 15."""
    caught = np.zeros(catchable.shape, dtype=bool)
    for c in controllers:
        if (c, dynamics) in clean_maps:
            caught |= clean_maps[(c, dynamics)]
    return catchable & ~caught


def _versus(rs: Rows, cells: dict[int, dict[str, Any]], caught: Any) -> tuple[int, int, int]:
    """(cells caught, cells catchable, cells caught where impossible) under one rule set."""
    hit = {int(r["cell"]) for r in rs if caught(r)}
    impossible = {int(r["cell"]) for r in rs if caught(r) and not cells[int(r["cell"])]["catchable"]
                  and abs(r["p_y0"] - cells[int(r["cell"])]["p_y0"]) <= _P_Y0_TOL}
    return len(hit), sum(bool(r["catchable"]) for r in cells.values()), len(impossible)


def _share(n: int, m: int) -> float | None:
    return n / m if m else None


def attach_ceiling(results: list[dict[str, Any]], rows: Rows, ceiling: Rows) -> list[dict[str, Any]]:
    """Add a ``ceiling`` record to each (controller, plant) summary record; logs impossible catches.

    Each record gets ``ceiling = {"bound", "eq15": {"caught", "catchable", "share"}, "free": {...},
    "caught_where_impossible"}`` (see the module docstring).
    """
    table = _by_cell(ceiling)
    out = []
    for rec in results:
        c, d = rec["controller"], rec["dynamics"]
        rs = [r for r in rows if r["controller"] == c and r["dynamics"] == d]
        eq15, free = table[(d, "eq15")], table[(d, "free")]
        n_clean, m_eq15, bad_eq15 = _versus(rs, eq15, _is_clean)
        n_all, m_free, bad_free = _versus(rs, free, lambda r: bool(r["success"]))
        bounds = sorted({r["bound"] for r in (*eq15.values(), *free.values())})
        info = {"bound": "/".join(bounds),
                "eq15": {"caught": n_clean, "catchable": m_eq15, "share": _share(n_clean, m_eq15)},
                "free": {"caught": n_all, "catchable": m_free, "share": _share(n_all, m_free)},
                "caught_where_impossible": bad_eq15 + bad_free}
        if bad_eq15 + bad_free:
            logger.error("%s on the %s plant caught %d cell(s) within eq. 15 and %d cell(s) in all that "
                         "the %s ceiling calls uncatchable: a bug in the ceiling or the env",
                         c, d, bad_eq15, bad_free, info["bound"])
        out.append({**rec, "ceiling": info})
    return out


def ceiling_summary(ceiling: Rows, masks: dict[tuple[str, str], np.ndarray],
                    gaps: dict[str, np.ndarray]) -> dict[str, Any]:
    """The run-level part of ``summary.json``: per plant, catchable cells per rule set and the gap."""
    out: dict[str, Any] = {}
    for (d, rule), m in masks.items():
        bound = next(r["bound"] for r in ceiling if r["dynamics"] == d and r["rules"] == rule)
        out.setdefault(d, {})[rule] = {"catchable": int(m.sum()), "bound": bound}
    for d, gap in gaps.items():
        out.setdefault(d, {})["eq15_uncaught_by_any"] = int(gap.sum())
    return out
