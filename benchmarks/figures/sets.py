"""The paper's set figures: X_f and X_1 (Fig. 2, 3) and the Lyapunov decrease (Fig. 4).

X_f is the Gilbert-Tan maximal admissible set of the LQR closed loop
(:func:`controllers.terminal_set`), X_1 the projection of the 1-step feasible set
(:func:`controllers.feasible_set_lifted`). Both are computed for the ``"paper"`` preset,
where X_f has an interior; the ``"physical"`` preset's flat X_f is shown beside it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Polygon as PolygonPatch

from ballcatch_env import BallCatchConfig, linear_model, start_state
from controllers import (
    LQRController,
    Polytope,
    TerminalSet,
    feasible_set_lifted,
    lyapunov_decrease,
    terminal_set,
)

from .common import DEFAULT_CASE, new_figure, save_figure

__all__ = ["fig_2", "fig_3", "fig_4", "FIG4_STATE", "terminal_sets", "slice_2d"]

logger = logging.getLogger(__name__)

#: Initial state of the paper's Fig. 4: px = -0.01, py = 0.01, pz = 0.01, vz = -0.1.
FIG4_STATE = start_state(p_z0=0.01, p_x0=-0.01, v_bz=0.1, p_y0=0.01)

_XF_COLOR = "tab:blue"
_X1_COLOR = "cyan"


def terminal_sets() -> dict[str, tuple[LQRController, TerminalSet]]:
    """LQR controller (paper Q, R) and X_f for each constraint preset.

    Returns
    -------
    dict
        ``{"paper": (lqr, X_f), "physical": (lqr, X_f)}``.
    """
    out = {}
    for preset in ("paper", "physical"):
        model = linear_model(BallCatchConfig(constraints=preset))
        lqr = LQRController(model)
        xf = terminal_set(model, lqr.K)
        logger.info("X_f (%s): %d inequalities, k* = %d, interior = %s (%.2f s)",
                    preset, xf.n_constraints, xf.k_star, xf.interior, xf.seconds)
        out[preset] = (lqr, xf)
    return out


def slice_2d(poly: Polytope, dims: tuple[int, int], base: np.ndarray) -> np.ndarray | None:
    """Vertices of the slice {(x_i, x_j) : x in poly, x_k = base_k for k not in dims}.

    Returns None when the slice is empty.
    """
    rest = np.ones(poly.dim, dtype=bool)
    rest[list(dims)] = False
    sliced = Polytope(poly.H[:, list(dims)], poly.h - poly.H[:, rest] @ np.asarray(base)[rest])
    if sliced.is_empty():
        return None
    return sliced.project((0, 1))


def _draw(ax: Axes, vertices: np.ndarray, color: str, label: str, fill: bool = True,
          **style: float | str) -> None:
    """Draw a projected set: a polygon, or a segment/point when it is flat."""
    if len(vertices) >= 3:
        patch = PolygonPatch(vertices, closed=True, facecolor=color if fill else "none",
                             edgecolor=color if not fill else "k", label=label,
                             alpha=0.85 if fill else 1.0, lw=1.0 if fill else 1.8, **style)
        ax.add_patch(patch)
    elif len(vertices) == 2:
        ax.plot(vertices[:, 0], vertices[:, 1], color=color, lw=4, label=label, solid_capstyle="butt")
    else:
        ax.plot(vertices[:, 0], vertices[:, 1], "o", color=color, ms=9, label=label)


def _default_state() -> np.ndarray:
    return start_state(**DEFAULT_CASE)


def _two_panels(sets: Mapping[str, tuple[LQRController, TerminalSet]] | None) -> tuple:
    """The sets (computed if None), a figure with a panel per preset, and the default state."""
    fig, axes = new_figure(1, 2, 11, 4.8)
    return (terminal_sets() if sets is None else sets), fig, axes, _default_state()


def fig_2(out_dir: str | Path, sets: Mapping[str, tuple[LQRController, TerminalSet]] | None = None) -> Path:
    """Fig. 2: X_f (blue) and X_1 (cyan) projected onto (px, pz).

    Left: the ``"paper"`` preset, with the slice of X_f through the default case's
    velocity (dashed) and the default case itself. Right: the ``"physical"`` preset,
    where X_f degenerates to the segment pz = 0 (and vz = 0).

    ``sets``: the output of :func:`terminal_sets` (computed when omitted). Returns the
    path of ``fig2_terminal_set_px_pz.png``.
    """
    sets, fig, axes, x0 = _two_panels(sets)
    for ax, preset in zip(axes[0], ("paper", "physical")):
        lqr, xf = sets[preset]
        x1 = feasible_set_lifted(lqr.model, xf, N=1)
        v_x1 = x1.project((0, 2))
        v_xf = xf.project((0, 2))
        _draw(ax, v_x1, _X1_COLOR, f"$\\mathcal{{X}}_1$ projection ({x1.n_constraints} rows)")
        _draw(ax, v_xf, _XF_COLOR, f"$\\mathbb{{X}}_f$ projection ({xf.n_constraints} rows, k*={xf.k_star})")
        cut = slice_2d(xf, (0, 2), x0)
        if cut is not None:
            _draw(ax, cut, "tab:red", "$\\mathbb{X}_f$ slice at $v_z=-3$ m/s, rest 0", fill=False, ls="--")
        ax.plot(x0[0], x0[2], "x", color="tab:red", ms=10, mew=2.5,
                label=f"default case (in $\\mathbb{{X}}_f$: {'yes' if xf.contains(x0) else 'no'})")
        ax.set_xlabel("$p_x$ [m]")
        ax.set_ylabel("$p_z$ [m]")
        ax.grid(alpha=0.3)
        ax.autoscale_view()
        if preset == "paper":
            ax.set_title("paper preset ($-2f_{max} \\leq f \\leq f_{max}$)")
        else:
            lo, hi = v_x1.min(axis=0), v_x1.max(axis=0)
            pad = 0.15 * (hi - lo) + 0.05
            ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
            ax.set_ylim(min(lo[1], x0[2]) - pad[1], hi[1] + pad[1])
            ax.set_title("physical preset ($0 \\leq f$): $\\mathbb{X}_f$ flat, $p_z = v_z = 0$")
        ax.legend(loc="lower right" if preset == "paper" else "center", fontsize=8, framealpha=0.9)
    fig.suptitle("Fig. 2: terminal set $\\mathbb{X}_f$ and 1-step feasible set $\\mathcal{X}_1$ "
                 "projected onto ($p_x$, $p_z$)")
    return save_figure(fig, out_dir, "fig2_terminal_set_px_pz.png")


def fig_3(out_dir: str | Path, sets: Mapping[str, tuple[LQRController, TerminalSet]] | None = None) -> Path:
    """Fig. 3: X_f (blue) projected onto (pz, vz); the physical preset's X_f is a point.

    Arguments as :func:`fig_2`. Returns the path of ``fig3_terminal_set_pz_vz.png``.
    """
    sets, fig, axes, x0 = _two_panels(sets)
    for ax, preset in zip(axes[0], ("paper", "physical")):
        _, xf = sets[preset]
        v_xf = xf.project((2, 5))
        _draw(ax, v_xf, _XF_COLOR, "$\\mathbb{X}_f$ projection")
        cut = slice_2d(xf, (2, 5), np.zeros(8))
        if cut is not None:
            _draw(ax, cut, "tab:red", "$\\mathbb{X}_f$ slice, other states 0", fill=False, ls="--")
        ax.plot(x0[2], x0[5], "x", color="tab:red", ms=10, mew=2.5, label="default case")
        ax.axhline(0, color="0.5", lw=0.6)
        ax.axvline(0, color="0.5", lw=0.6)
        ax.set_xlabel("$p_z$ [m]")
        ax.set_ylabel("$v_z$ [m/s]")
        ax.grid(alpha=0.3)
        ax.autoscale_view()
        if preset == "paper":
            lo, hi = v_xf.min(axis=0), v_xf.max(axis=0)
            ax.set_title(f"paper preset: $p_z \\in$ [{lo[0]:.2f}, {hi[0]:.2f}] m "
                         f"(larger below the ball)")
        else:
            ax.set_xlim(-1.0, 1.0)
            ax.set_ylim(-3.5, 1.0)
            ax.set_title("physical preset: $\\mathbb{X}_f$ projects to the point (0, 0)")
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    fig.suptitle("Fig. 3: terminal set $\\mathbb{X}_f$ projected onto ($p_z$, $v_z$)")
    return save_figure(fig, out_dir, "fig3_terminal_set_pz_vz.png")


def fig_4(out_dir: str | Path, steps: int = 40,
          sets: Mapping[str, tuple[LQRController, TerminalSet]] | None = None) -> Path:
    """Fig. 4: Lyapunov decrease (eq. 20) along the LQR closed loop x+ = (A + BK) x.

    From the paper's state px = -0.01, py = 0.01, pz = 0.01, vz = -0.1 (paper preset),
    V_f(x) = x'Px / 2 with P from the DARE and l(x, u) = (x'Qx + u'Ru) / 2.

    Parameters
    ----------
    out_dir : str or Path
    steps : int
        Closed-loop steps.
    sets : mapping, optional
        Output of :func:`terminal_sets`; only the paper preset's X_f is used.

    Returns
    -------
    Path of ``fig4_lyapunov_decrease.png``.
    """
    if sets is None:
        model = linear_model(BallCatchConfig(constraints="paper"))
        lqr = LQRController(model)
        xf = terminal_set(model, lqr.K)
    else:
        lqr, xf = sets["paper"]
    A_K, K, P, Q, R = lqr.A_K, lqr.K, lqr.P, lqr.Q, lqr.R
    xs = [FIG4_STATE.copy()]
    for _ in range(steps):
        xs.append(A_K @ xs[-1])
    X = np.array(xs)
    V = 0.5 * np.einsum("ki,ij,kj->k", X, P, X)
    U = X[:-1] @ K.T
    stage = 0.5 * (np.einsum("ki,ij,kj->k", X[:-1], Q, X[:-1]) + np.einsum("ki,ij,kj->k", U, R, U))
    dV = V[1:] - V[:-1]
    margin = lyapunov_decrease(X[:-1], A_K, K, P, Q, R)
    inside = bool(np.all(xf.contains(X)))
    k = np.arange(steps + 1)
    fig, axes = new_figure(1, 3, 14, 4.2)
    ax = axes[0, 0]
    ax.semilogy(k, V, "o-", ms=3)
    ax.set_xlabel("step k")
    ax.set_ylabel("$V_f(x_k)$")
    ax.set_title("terminal cost along the LQR loop")
    ax = axes[0, 1]
    ax.plot(k[:-1], -stage, "-", lw=2.5, color="tab:orange", label="$-\\ell(x_k, K x_k)$")
    ax.plot(k[:-1], dV, "o", ms=4, color="tab:blue", label="$V_f(x_{k+1}) - V_f(x_k)$")
    ax.set_xlabel("step k")
    ax.set_title("eq. 20: $\\Delta V_f \\leq -\\ell$")
    ax.legend()
    ax = axes[0, 2]
    ax.plot(k[:-1], margin, "o-", ms=3, color="tab:green")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("step k")
    ax.set_title(f"margin $\\Delta V_f + \\ell$ (max {margin.max():.1e})")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    for a in axes[0]:
        a.grid(alpha=0.3)
    fig.suptitle("Fig. 4: Lyapunov decrease from $p_x=-0.01, p_y=0.01, p_z=0.01, v_z=-0.1$ "
                 f"(paper preset; all $x_k \\in \\mathbb{{X}}_f$: {'yes' if inside else 'no'})")
    logger.info("fig 4: max margin %.3g, all states in X_f: %s", margin.max(), inside)
    return save_figure(fig, out_dir, "fig4_lyapunov_decrease.png")
