"""Success-rate heatmaps in the style of the paper's Fig. 13.

One figure per plant: a row per v_bz slice, a column per controller, p_x0 horizontal and
p_z0 vertical, colour = success rate of the cell's episodes. A second figure per plant
shows differences between the first controller and each other one.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .grid import Grid

__all__ = ["rate_maps", "plot_success_maps", "plot_difference_maps"]

logger = logging.getLogger(__name__)


def rate_maps(rows: Iterable[dict[str, Any]], grid: Grid) -> dict[tuple[str, str], np.ndarray]:
    """Success rate per cell for each (controller, dynamics).

    Parameters
    ----------
    rows : iterable of dict
        Episode rows with ``controller``, ``dynamics``, ``cell`` and ``success``.
    grid : Grid

    Returns
    -------
    dict
        (controller, dynamics) -> array of shape ``grid.shape`` (v_bz, p_z0, p_x0);
        NaN for cells without episodes.
    """
    sums: dict[tuple[str, str], np.ndarray] = {}
    counts: dict[tuple[str, str], np.ndarray] = {}
    for r in rows:
        key = (r["controller"], r["dynamics"])
        if key not in sums:
            sums[key] = np.zeros(grid.shape)
            counts[key] = np.zeros(grid.shape)
        i = grid.index(int(r["cell"]))
        sums[key][i] += r["success"]
        counts[key][i] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return {k: np.where(counts[k] > 0, sums[k] / counts[k], np.nan) for k in sums}


def _extent(grid: Grid) -> list[float]:
    out = []
    for axis in (grid.p_x0, grid.p_z0):
        v = axis.values
        half = 0.5 * (v[1] - v[0]) if len(v) > 1 else 0.5
        out += [v[0] - half, v[-1] + half]
    return out


def _panels(grid: Grid, maps: Sequence[tuple[str, np.ndarray]], path: Path, title: str,
            cmap: str, vmin: float, vmax: float, cbar_label: str) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    n_rows, n_cols = grid.v_bz.num, len(maps)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(0.6 + 2.9 * n_cols, 0.8 + 2.5 * n_rows),
                             squeeze=False, sharex=True, sharey=True, constrained_layout=True)
    image = None
    for j, (name, m) in enumerate(maps):
        for i, v_bz in enumerate(grid.v_bz.values):
            ax = axes[i, j]
            image = ax.imshow(m[i], origin="lower", extent=_extent(grid), aspect="auto",
                              cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
            mean = np.nanmean(m[i]) if np.isfinite(m[i]).any() else float("nan")
            ax.set_title(f"{name}, v_bz = {v_bz:g} m/s ({mean:+.0%})" if vmin < 0
                         else f"{name}, v_bz = {v_bz:g} m/s ({mean:.0%})", fontsize=9)
            if i == n_rows - 1:
                ax.set_xlabel("p_x0 [m]")
            if j == 0:
                ax.set_ylabel("p_z0 [m]")
    fig.colorbar(image, ax=axes, shrink=min(1.0, 3.0 / n_rows), label=cbar_label)
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    logger.info("wrote %s", path)
    return path


def plot_success_maps(maps: dict[tuple[str, str], np.ndarray], grid: Grid, controllers: Sequence[str],
                      dynamics: str, path: str | Path) -> Path:
    """Success-rate panels of ``controllers`` on plant ``dynamics`` side by side.

    Parameters
    ----------
    maps : dict
        Output of :func:`rate_maps`.
    grid : Grid
    controllers : sequence of str
        Controller labels, one column each, in this order.
    dynamics : str
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
    """
    panels = [(c, maps[(c, dynamics)]) for c in controllers if (c, dynamics) in maps]
    if not panels:
        raise ValueError(f"no success maps for plant {dynamics!r} and controllers {list(controllers)}")
    return _panels(grid, panels, Path(path), f"Success rate ({dynamics} plant)", "viridis",
                   0.0, 1.0, "success rate")


def plot_difference_maps(maps: dict[tuple[str, str], np.ndarray], grid: Grid, controllers: Sequence[str],
                         dynamics: str, path: str | Path) -> Path | None:
    """Success-rate differences, first controller minus each other one.

    Returns the PNG path, or None when fewer than two controllers have maps.
    """
    have = [c for c in controllers if (c, dynamics) in maps]
    if len(have) < 2:
        return None
    base = have[0]
    panels = [(f"{base} - {c}", maps[(base, dynamics)] - maps[(c, dynamics)]) for c in have[1:]]
    return _panels(grid, panels, Path(path), f"Success-rate difference ({dynamics} plant)", "RdBu",
                   -1.0, 1.0, "difference in success rate")
