"""The summary of a success map: per (controller, plant) statistics, the text and markdown tables.

:data:`SUMMARY_FIELDS` lists the per-controller statistics in order, each a function of
that controller's episode rows; a new column is one more entry there (and, for the
text table, in :data:`TABLE_COLUMNS`). :func:`format_table` is ``summary.txt``;
:func:`results_markdown` is ``OUT/results.md``, the same records as markdown for the
documentation to include, headed by the command, the machine and the run's date
(:func:`benchmarks.markdown.fragment`).
"""

from __future__ import annotations

import platform
from collections.abc import Callable, Sequence
from importlib import metadata
from typing import Any

import numpy as np

from ..markdown import fragment, table
from .grid import Grid

__all__ = ["CEILING_COLUMNS", "SUMMARY_FIELDS", "TABLE_COLUMNS", "format_table", "json_default",
           "results_markdown", "summarize", "versions"]

Rows = list[dict[str, Any]]
_VERSION_PACKAGES = ("ballcatch", "numpy", "scipy", "gymnasium", "clarabel", "daqp", "torch",
                     "stable-baselines3", "ray")


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _caught(rs: Rows) -> Rows:
    return [r for r in rs if r["success"]]


def _clean(rs: Rows) -> Rows:
    # A catch that kept the paper's state constraints (eq. 15) the whole episode: the
    # env counts violations but does not prevent them, and learned policies use that.
    return [r for r in _caught(rs) if r["constraint_violations"] == 0]


def _per_cell(rs: Rows) -> dict[int, list[int]]:
    cells: dict[int, list[int]] = {}
    for r in rs:
        cells.setdefault(r["cell"], []).append(r["success"])
    return cells


#: Statistic name -> function of one (controller, plant)'s rows, in summary order.
SUMMARY_FIELDS: dict[str, Callable[[Rows], Any]] = {
    "cells": lambda rs: len(_per_cell(rs)),
    "episodes": len,
    "successes": lambda rs: len(_caught(rs)),
    "success_rate": lambda rs: len(_caught(rs)) / len(rs),
    "clean_successes": lambda rs: len(_clean(rs)),
    "clean_success_rate": lambda rs: len(_clean(rs)) / len(rs),
    "cells_all_caught": lambda rs: sum(all(v) for v in _per_cell(rs).values()),
    "cells_any_caught": lambda rs: sum(any(v) for v in _per_cell(rs).values()),
    "mean_catch_time": lambda rs: _mean([r["catch_time"] for r in _caught(rs)]),
    "mean_catch_speed": lambda rs: _mean([r["catch_speed"] for r in _caught(rs)]),
    "median_catch_time": lambda rs: _median([r["catch_time"] for r in _caught(rs)]),
    "median_catch_speed": lambda rs: _median([r["catch_speed"] for r in _caught(rs)]),
    "median_catch_distance": lambda rs: _median([r["catch_distance"] for r in _caught(rs)]),
    "episodes_with_violations": lambda rs: sum(r["constraint_violations"] > 0 for r in rs),
    "compute_ms_mean": lambda rs: _mean([r["compute_ms_mean"] for r in rs]),
    "compute_ms_max": lambda rs: max(r["compute_ms_max"] for r in rs),
    "fallbacks": lambda rs: sum(r["fallbacks"] for r in rs),
}


def summarize(rows: Rows, grid: Grid, controllers: Sequence[str],
              dynamics: Sequence[str]) -> list[dict[str, Any]]:
    """Per (controller, plant): :data:`SUMMARY_FIELDS` and the success rate per v_bz slice."""
    out = []
    for d in dynamics:
        for c in controllers:
            rs = [r for r in rows if r["controller"] == c and r["dynamics"] == d]
            if not rs:
                continue
            by_v = {}
            for v in grid.v_bz.values.tolist():
                sel = [r["success"] for r in rs if r["v_bz"] == v]
                by_v[f"{v:g}"] = float(np.mean(sel)) if sel else None
            out.append({"controller": c, "dynamics": d, **{k: f(rs) for k, f in SUMMARY_FIELDS.items()},
                        "success_rate_by_v_bz": by_v})
    return out


def _fixed(p: int) -> Callable[[Any], str]:
    return lambda v: "-" if v is None else f"{v:.{p}f}"


def _percent(v: float) -> str:
    return f"{100 * v:.1f}%"


#: Text table column: (heading, summary field, formatter).
TABLE_COLUMNS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ("controller", "controller", str), ("plant", "dynamics", str), ("cells", "cells", str),
    ("episodes", "episodes", str), ("success", "successes", str), ("rate", "success_rate", _percent),
    ("in eq.15", "clean_success_rate", _percent), ("t_catch[s]", "median_catch_time", _fixed(3)),
    ("v_catch[m/s]", "median_catch_speed", _fixed(2)), ("d_catch[m]", "median_catch_distance", _fixed(4)),
    ("ms/step", "compute_ms_mean", _fixed(3)),
    ("ms max", "compute_ms_max", _fixed(2)), ("fallbacks", "fallbacks", str),
)


def _versus(rule: str) -> Callable[[Any], str]:
    def fmt(c: dict[str, Any] | None) -> str:
        if c is None:
            return "-"
        v = c[rule]
        share = "" if v["share"] is None else f" ({100 * v['share']:.1f}%)"
        return f"{v['caught']}/{v['catchable']}{share}"
    return fmt


#: Columns added to the text table when the records carry the ceiling (``--ceiling``).
CEILING_COLUMNS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ("eq.15/ceiling", "ceiling", _versus("eq15")), ("all/free ceiling", "ceiling", _versus("free")),
    ("impossible", "ceiling", lambda c: "-" if c is None else str(c["caught_where_impossible"])),
)


def format_table(results: list[dict[str, Any]]) -> str:
    """Fixed-width text table of :func:`summarize`'s records.

    ``in eq.15`` is the rate of catches in episodes that never broke the paper's state
    constraints (tilt, horizontal speed). Records with a ``ceiling`` (:mod:`.vs_ceiling`)
    add :data:`CEILING_COLUMNS`: cells caught within eq. 15 / catchable under eq15, cells
    caught at all / catchable under free, and cells caught where the ceiling says impossible.
    """
    columns = TABLE_COLUMNS + (CEILING_COLUMNS if any("ceiling" in r for r in results) else ())
    head = [h for h, _, _ in columns]
    lines = [[fmt(r.get(key)) for _, key, fmt in columns] for r in results]
    widths = [max(len(h), *(len(x[i]) for x in lines)) if lines else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))]
                     + [fmt.format(*x) for x in lines])


def versions() -> dict[str, str]:
    """Python's version and those of the packages a map depends on (installed ones)."""
    out = {"python": platform.python_version()}
    for pkg in _VERSION_PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def json_default(obj: Any) -> Any:
    """``json.dumps`` default for numpy scalars and tuples."""
    if isinstance(obj, (np.integer, np.floating)):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def results_markdown(summary: dict[str, Any], command: str) -> str:
    """The markdown fragment of a run's ``summary.json`` content.

    The columns of ``summary.txt`` (:data:`TABLE_COLUMNS`, and with the ceiling
    :data:`CEILING_COLUMNS`), one row per (controller, plant).
    """
    results = summary["results"]
    with_ceiling = any("ceiling" in r for r in results)
    columns = TABLE_COLUMNS + (CEILING_COLUMNS if with_ceiling else ())
    rows = [[fmt(r.get(key)) for _, key, fmt in columns] for r in results]
    body = table([h for h, _, _ in columns], rows)
    grid = summary["grid"]
    run = summary.get("run", {})
    note = (f"Grid `{grid['name']}` ({grid['spec']}), {summary['episodes_per_cell']} episode(s) per cell, "
            f"seed {summary['seed']}; {run.get('workers', '?')} worker(s), {run.get('executor', 'local')} "
            f"executor; {run.get('wall_time_s', 0):.0f} s end to end"
            + (f", {run['compile_s']:.0f} s of it compiling the env loops (a first run)"
               if run.get("compile_s", 0) >= 1 else "") + ".")
    if with_ceiling:
        ceiling = summary.get("ceiling", {})
        bounds = ", ".join(f"{d} {c['eq15']['bound']}" for d, c in ceiling.items() if "eq15" in c)
        note += (" The ceiling counts cells catchable at all under the rule sets eq15 and free "
                 f"({bounds}); 'impossible' counts catches where it says none can be.")
    return fragment(command, body, note, machine_line=run.get("machine"))
