"""The paper's simulation figures (section IV, Fig. 5-12): closed-loop MPC episodes in the env.

Every episode runs ``gym.make("BallCatch-v0", constraints=preset)`` (linear plant, the
paper's eq. 7) with the controller acting on observations only, from pinned initial
conditions. Trajectory figures show pz and px against time, one column per constraint
preset, the catch (``info["is_success"]``, ``info["catch_time"]``) marked with a dot.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps

from ballcatch_env import LinearModel, start_state
from controllers import PAPER_Q, PAPER_R, LQRController, MPCController, terminal_set

from .common import (
    DEFAULT_CASE,
    Rollout,
    case_label,
    catch_label,
    label_axes,
    make_env,
    new_figure,
    plot_until_catch,
    presets_arg,
    rollout,
    save_figure,
)

__all__ = ["fig_5", "fig_6", "fig_7", "fig_8", "fig_9", "fig_10", "fig_11", "fig_12",
           "IN_XF_CASE", "CONTRAST_CASE", "HORIZONS", "Q_POSITION_WEIGHTS", "R_SCALES"]

logger = logging.getLogger(__name__)

#: Initial conditions inside X_f (Fig. 6). The env starts the quadrotor at rest, so
#: x0 = [p_x0, p_y0, p_z0, 0, 0, -v_bz, 0, 0]; at rest X_f allows |px| <= 0.136 m (the
#: LQR pitch rate must stay within 3 rad/s), and under the physical preset X_f is flat
#: (pz = vz = 0), so its in-X_f start has to sit level with the ball.
IN_XF_CASE: dict[str, dict[str, float]] = {
    "physical": {"p_z0": 0.0, "p_x0": 0.13, "v_bz": 0.0, "p_y0": 0.13},
    "paper": {"p_z0": -0.5, "p_x0": 0.12, "v_bz": 0.0, "p_y0": 0.0},
}
#: A second start outside X_f (Fig. 7) where the clipped LQR misses and the MPC catches.
CONTRAST_CASE: dict[str, dict[str, float]] = {
    "physical": {"p_z0": -1.0, "p_x0": 0.6, "v_bz": 3.0, "p_y0": 0.0},
    "paper": {"p_z0": -1.0, "p_x0": 1.2, "v_bz": 6.0, "p_y0": 0.0},
}
HORIZONS: tuple[int, ...] = (2, 4, 8, 12, 20)
#: Weight of the position block of Q (the paper's Q has 100).
Q_POSITION_WEIGHTS: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 10000.0)
#: Multiples of the identity for R (the paper's R is 0.1 I).
R_SCALES: tuple[float, ...] = (0.001, 0.01, 0.1, 1.0, 10.0, 100.0)

_STATE_ROWS = ((2, "$p_z$ [m]"), (0, "$p_x$ [m]"))
_PRESET_TITLE = {"physical": "physical preset ($0 \\leq f \\leq f_{max}$)",
                 "paper": "paper preset ($-2f_{max} \\leq f \\leq f_{max}$)"}

ControllerFactory = Callable[[LinearModel], Any]


def _x0(options: dict[str, float]) -> np.ndarray:
    return start_state(**options)


# ---------------------------------------------------------------------- Fig. 5
def fig_5(out_dir: str | Path, constraints: str | Sequence[str] | None = None, n_frames: int = 4) -> Path:
    """Fig. 5: 3D snapshots (env ``rgb_array`` frames) of an MPC episode in the default case.

    Parameters
    ----------
    out_dir : str or Path
    constraints : str, optional
        Preset of the episode (the first one given; ``"physical"`` by default).
    n_frames : int
        Frames in the strip, evenly spaced from the reset to the catch.

    Returns
    -------
    Path of ``fig5_3d_snapshots.png``.
    """
    preset = presets_arg(constraints)[0]
    env = make_env(preset, render_mode="rgb_array")
    try:
        ro = rollout(env, MPCController(env.unwrapped.model), DEFAULT_CASE, render=True)
    finally:
        env.close()
    frames = ro.frames or []
    idx = np.unique(np.linspace(0, len(frames) - 1, n_frames).round().astype(int))
    crop = _content_box([frames[i] for i in idx])
    fig, axes = new_figure(1, len(idx), 3.3 * len(idx), 3.6)
    for ax, i in zip(axes[0], idx):
        ax.imshow(frames[i][crop])
        ax.set_axis_off()
    fig.suptitle(f"Fig. 5: MPC episode in 3D ({preset} preset, {case_label(DEFAULT_CASE)}; "
                 f"{catch_label(ro)}); ball orange, quadrotor blue with trails")
    return save_figure(fig, out_dir, "fig5_3d_snapshots.png")


def _content_box(frames: Sequence[np.ndarray], margin: int = 4) -> tuple[slice, slice]:
    """Rows and columns of the frames that hold anything but the white background."""
    ink = np.zeros(frames[0].shape[:2], dtype=bool)
    for f in frames:
        ink |= (f < 250).any(axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    if rows.size == 0:
        return slice(None), slice(None)
    return (slice(max(rows[0] - margin, 0), rows[-1] + margin + 1),
            slice(max(cols[0] - margin, 0), cols[-1] + margin + 1))


# ---------------------------------------------------------------------- Fig. 6, 7
def _mpc_vs_lqr(out_dir: str | Path, name: str, title: str,
                columns: Sequence[tuple[str, dict[str, float], str]]) -> Path:
    """MPC (solid) and clipped LQR (dashed) per column (preset, initial condition, heading)."""
    fig, axes = new_figure(2, len(columns), 4.4 * len(columns) + 0.6, 6.2, sharex="col")
    for j, (preset, options, heading) in enumerate(columns):
        env = make_env(preset)
        model = env.unwrapped.model
        mpc = MPCController(model)
        lqr = LQRController(model)
        inside = bool(terminal_set(model, lqr.K).contains(_x0(options)))
        runs = [("MPC", rollout(env, mpc, options), {"color": "tab:blue", "lw": 2.2}),
                ("LQR", rollout(env, lqr, options), {"color": "tab:red", "lw": 1.6, "ls": "--"})]
        env.close()
        for i, (index, _) in enumerate(_STATE_ROWS):
            for label, ro, style in runs:
                plot_until_catch(axes[i, j], ro, index, f"{label} ({catch_label(ro)})", **style)
        axes[0, j].set_title(f"{heading}\n{preset} preset; {case_label(options)}\n"
                             f"$x_0 \\in \\mathbb{{X}}_f$: {'yes' if inside else 'no'}", fontsize=9)
        axes[0, j].legend(fontsize=8)
    label_axes(axes, [r for _, r in _STATE_ROWS])
    fig.suptitle(title)
    return save_figure(fig, out_dir, name)


def fig_6(out_dir: str | Path, constraints: str | Sequence[str] | None = None) -> Path:
    """Fig. 6: MPC vs LQR from an initial state inside X_f (:data:`IN_XF_CASE`).

    Inside X_f the MPC's first input is K x (the LQR's), so the curves coincide.

    Parameters
    ----------
    out_dir : str or Path
    constraints : str or sequence of str, optional
        Presets to show, one column each (both by default).

    Returns
    -------
    Path of ``fig6_mpc_vs_lqr_inside_xf.png``.
    """
    columns = [(p, IN_XF_CASE[p], "start inside $\\mathbb{X}_f$") for p in presets_arg(constraints)]
    return _mpc_vs_lqr(out_dir, "fig6_mpc_vs_lqr_inside_xf.png",
                       "Fig. 6: MPC vs LQR, initial state inside the terminal set (catch = dot)", columns)


def fig_7(out_dir: str | Path, constraints: str | Sequence[str] | None = None) -> Path:
    """Fig. 7: MPC vs LQR from the default case (outside X_f) and from :data:`CONTRAST_CASE`.

    Arguments as :func:`fig_6`, two columns per preset. Returns the path of
    ``fig7_mpc_vs_lqr_outside_xf.png``.
    """
    columns = []
    for p in presets_arg(constraints):
        columns.append((p, DEFAULT_CASE, "paper's default case"))
        columns.append((p, CONTRAST_CASE[p], "a start where LQR misses"))
    return _mpc_vs_lqr(out_dir, "fig7_mpc_vs_lqr_outside_xf.png",
                       "Fig. 7: MPC vs LQR, initial states outside the terminal set (catch = dot)", columns)


# ---------------------------------------------------------------------- Fig. 8-12
def _sweep_rollouts(preset: str,
                    variants: Sequence[tuple[str, ControllerFactory]]) -> list[tuple[str, Rollout]]:
    env = make_env(preset)
    model = env.unwrapped.model
    out = []
    for label, factory in variants:
        ro = rollout(env, factory(model), DEFAULT_CASE)
        logger.info("%s / %s: %s", preset, label, catch_label(ro))
        out.append((label, ro))
    env.close()
    return out


def _plot_sweep(out_dir: str | Path, name: str, title: str,
                runs: dict[str, list[tuple[str, Rollout]]], thrust: bool = False) -> Path:
    """One column per preset; rows pz and px (or the thrust f); colour = variant."""
    presets = list(runs)
    nrows = 1 if thrust else 2
    fig, axes = new_figure(nrows, len(presets), 5.6 * len(presets) + 0.4, 3.4 * nrows + 0.9,
                           sharex=True)
    for j, preset in enumerate(presets):
        n = len(runs[preset])
        cmap = colormaps["viridis"]
        colors = [cmap(v) for v in np.linspace(0.0, 0.9, n)]
        for (label, ro), color in zip(runs[preset], colors):
            text = f"{label} ({catch_label(ro)})"
            if thrust:
                _plot_thrust(axes[0, j], ro, text, color)
            else:
                for i, (index, _) in enumerate(_STATE_ROWS):
                    plot_until_catch(axes[i, j], ro, index, text, color=color, lw=1.8)
        axes[0, j].set_title(f"{_PRESET_TITLE[preset]}; {case_label(DEFAULT_CASE)}", fontsize=9)
        axes[0, j].legend(fontsize=8)
        if _all_coincide([ro for _, ro in runs[preset]]):
            axes[0, j].text(0.03, 0.95, "all variants give the same trajectory", va="top",
                            transform=axes[0, j].transAxes, fontsize=9,
                            bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.6"})
    label_axes(axes, ["thrust f [m/s$^2$]"] if thrust else [r for _, r in _STATE_ROWS])
    fig.suptitle(title)
    return save_figure(fig, out_dir, name)


def _all_coincide(rollouts: Sequence[Rollout], atol: float = 1e-6) -> bool:
    """All rollouts have the same length and states (within atol)."""
    first = rollouts[0].states
    return len(rollouts) > 1 and all(
        ro.states.shape == first.shape and np.allclose(ro.states, first, atol=atol) for ro in rollouts[1:])


def _plot_thrust(ax: Any, ro: Rollout, label: str, color: Any) -> None:
    """Zero-order-hold thrust until the catch, dot at the catch time."""
    n = len(ro.inputs)
    t = ro.t[: n + 1]
    f = ro.inputs[:, 0]
    end = ro.catch_time if ro.success else t[-1]
    ax.step(np.append(t[:n], end), np.append(f, f[-1]), where="post", color=color, lw=1.8, label=label)
    if ro.success:
        ax.plot(end, f[-1], "o", color=color, ms=7, markeredgecolor="k", markeredgewidth=0.6, zorder=5)


def fig_8(out_dir: str | Path, constraints: str | Sequence[str] | None = None,
          horizons: Sequence[int] = HORIZONS) -> Path:
    """Fig. 8: state trajectories of the MPC for prediction horizons N.

    Parameters
    ----------
    out_dir : str or Path
    constraints : str or sequence of str, optional
        Presets to show (both by default).
    horizons : sequence of int

    Returns
    -------
    Path of ``fig8_horizon_sweep.png``.
    """
    variants = [(f"N = {n}", functools.partial(_mpc, horizon=int(n))) for n in horizons]
    runs = {p: _sweep_rollouts(p, variants) for p in presets_arg(constraints)}
    return _plot_sweep(out_dir, "fig8_horizon_sweep.png",
                       "Fig. 8: MPC under different horizons N (catch = dot)", runs)


def fig_9(out_dir: str | Path, constraints: str | Sequence[str] | None = None,
          weights: Sequence[float] = Q_POSITION_WEIGHTS) -> Path:
    """Fig. 9: state trajectories for different position weights of Q (velocity/angle weights 1).

    Parameters
    ----------
    out_dir : str or Path
    constraints : str or sequence of str, optional
    weights : sequence of float
        Q = diag(q, q, q, 1, 1, 1, 1, 1); q = 100 is the paper's Q.

    Returns
    -------
    Path of ``fig9_q_sweep.png``.
    """
    variants = []
    for q in weights:
        Q = PAPER_Q.copy()
        Q[:3, :3] = float(q) * np.eye(3)
        variants.append((f"$Q_{{pos}}$ = {q:g}", functools.partial(_mpc, Q=Q)))
    runs = {p: _sweep_rollouts(p, variants) for p in presets_arg(constraints)}
    return _plot_sweep(out_dir, "fig9_q_sweep.png",
                       "Fig. 9: MPC under different state weights Q = diag($Q_{pos}$ I$_3$, I$_5$) "
                       "(paper: $Q_{pos}$ = 100; catch = dot)", runs)


@functools.lru_cache(maxsize=4)
def _r_sweep(preset: str, scales: tuple[float, ...]) -> list[tuple[str, Rollout]]:
    variants = [(f"R = {r:g} I", functools.partial(_mpc, R=float(r) * np.eye(3))) for r in scales]
    return _sweep_rollouts(preset, variants)


def _r_sweep_figure(out_dir: str | Path, constraints: str | Sequence[str] | None, scales: Sequence[float],
                    name: str, title: str, thrust: bool) -> Path:
    runs = {p: _r_sweep(p, tuple(float(r) for r in scales)) for p in presets_arg(constraints)}
    return _plot_sweep(out_dir, name, title, runs, thrust=thrust)


def fig_10(out_dir: str | Path, constraints: str | Sequence[str] | None = None,
           scales: Sequence[float] = R_SCALES) -> Path:
    """Fig. 10: state trajectories for input weights R = r I (paper: r = 0.1).

    ``constraints``: presets to show (both by default); ``scales``: the values of r.
    Returns the path of ``fig10_r_sweep.png``.
    """
    return _r_sweep_figure(out_dir, constraints, scales, "fig10_r_sweep.png",
                           "Fig. 10: MPC under different input weights R (paper: 0.1 I; catch = dot)", False)


def fig_11(out_dir: str | Path, constraints: str | Sequence[str] | None = None,
           scales: Sequence[float] = R_SCALES) -> Path:
    """Fig. 11: the thrust input f under the R sweep of Fig. 10 (same episodes).

    Arguments as :func:`fig_10`. Returns the path of ``fig11_r_sweep_thrust.png``.
    """
    return _r_sweep_figure(out_dir, constraints, scales, "fig11_r_sweep_thrust.png",
                           "Fig. 11: thrust input under different input weights R (catch = dot)", True)


def fig_12(out_dir: str | Path, constraints: str | Sequence[str] | None = None) -> Path:
    """Fig. 12: state trajectories for terminal weights P: DARE, 0, 10 DARE, 0.1 DARE, I.

    Under the paper preset the terminal constraint x(N) in X_f stays in place for every P.

    Parameters
    ----------
    out_dir : str or Path
    constraints : str or sequence of str, optional

    Returns
    -------
    Path of ``fig12_p_sweep.png``.
    """
    def variants(model: LinearModel) -> list[tuple[str, ControllerFactory]]:
        P = LQRController(model).P
        return [("P = DARE", _mpc),
                ("P = 0", functools.partial(_mpc, P=np.zeros((8, 8)))),
                ("P = 10 DARE", functools.partial(_mpc, P=10.0 * P)),
                ("P = 0.1 DARE", functools.partial(_mpc, P=0.1 * P)),
                ("P = I", functools.partial(_mpc, P=np.eye(8)))]

    runs = {}
    for p in presets_arg(constraints):
        env = make_env(p)
        runs[p] = _sweep_rollouts(p, variants(env.unwrapped.model))
        env.close()
    return _plot_sweep(out_dir, "fig12_p_sweep.png",
                       "Fig. 12: MPC under different terminal weights P (catch = dot)", runs)


def _mpc(model: LinearModel, **kw: Any) -> MPCController:
    """The paper's MPC (N = 8, Q, R of eq. 13, DARE P) with some settings changed."""
    kw.setdefault("Q", PAPER_Q)
    kw.setdefault("R", PAPER_R)
    return MPCController(model, **kw)
