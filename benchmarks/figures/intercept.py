"""Fig. 14: the paper's MPC against the catch-planning InterceptMPC, on both plants.

One start (:data:`INTERCEPT_CASE`, the paper's default case with the quadrotor 1 m beside
the ball instead of 0.3 m) from which, under the physical preset, the paper's MPC misses
on both plants and :class:`controllers.InterceptMPC` catches on both within eq. 15. It was
picked from a coarse grid (p_z0 in [-2, 1] m, p_x0 in [0, 3] m, v_bz in {0, 3, 6} m/s,
p_y0 = 0) on which the same start works for both plants in 35 of 147 cells. One column per
plant: ``gym.make("BallCatch-v0", dynamics="linear" | "nonlinear")``; both controllers are
built from that env's ``env.unwrapped.model``, so InterceptMPC plans with the plant's own
model (the thrust-direction planner on the nonlinear plant).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from controllers import InterceptMPC, MPCController

from .common import (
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

__all__ = ["INTERCEPT_CASE", "PLANTS", "intercept_rollouts", "fig_14"]

logger = logging.getLogger(__name__)

#: A start where, under the physical preset, the MPC misses and InterceptMPC catches
#: within eq. 15 on both plants.
INTERCEPT_CASE: dict[str, float] = {"p_z0": -0.5, "p_x0": 1.0, "v_bz": 3.0, "p_y0": 0.0}
#: The env's plants (``dynamics=``), one column each.
PLANTS: tuple[str, ...] = ("linear", "nonlinear")

_PLANT_TITLE = {"linear": "linear plant (eq. 7)",
                "nonlinear": "nonlinear plant (thrust $f\\,R(\\theta, \\phi)\\,e_3$, RK4)"}
_CONTROLLERS = (("MPC", MPCController, {"color": "tab:blue", "lw": 1.6, "ls": "--"}),
                ("InterceptMPC", InterceptMPC, {"color": "tab:green", "lw": 2.2}))


def _distance(states: np.ndarray) -> np.ndarray:
    return np.linalg.norm(states[:, :3], axis=1)


_ROWS = ((2, "$p_z$ [m]"), (0, "$p_x$ [m]"), (_distance, "$|p|$ [m]"), (6, "tilt $\\theta$ [rad]"))


def intercept_rollouts(preset: str = "physical", options: dict[str, float] | None = None,
                       plants: Sequence[str] = PLANTS) -> dict[str, dict[str, Rollout]]:
    """The MPC's and InterceptMPC's episodes from one start, per plant.

    Parameters
    ----------
    preset : {"physical", "paper"}
        Constraint preset of the envs.
    options : dict, optional
        Reset options; :data:`INTERCEPT_CASE` by default.
    plants : sequence of {"linear", "nonlinear"}

    Returns
    -------
    dict
        ``runs[plant][name]`` for name ``"MPC"`` and ``"InterceptMPC"``.
    """
    opts = dict(INTERCEPT_CASE if options is None else options)
    runs: dict[str, dict[str, Rollout]] = {}
    for plant in plants:
        env = make_env(presets_arg(preset)[0], dynamics=plant)
        try:
            model = env.unwrapped.model
            runs[plant] = {name: rollout(env, cls(model), opts) for name, cls, _ in _CONTROLLERS}
        finally:
            env.close()
        for name, ro in runs[plant].items():
            logger.info("%s plant / %s: %s, %d eq. 15 violations", plant, name, catch_label(ro),
                        ro.constraint_violations)
    return runs


def _legend_label(name: str, ro: Rollout) -> str:
    rules = "eq. 15 kept" if ro.constraint_violations == 0 else f"eq. 15 broken {ro.constraint_violations}x"
    return f"{name} ({catch_label(ro)}; {rules})"


def fig_14(out_dir: str | Path, constraints: str | Sequence[str] | None = None) -> Path:
    """Fig. 14: MPC (dashed) vs InterceptMPC (solid) from :data:`INTERCEPT_CASE`, both plants.

    Rows: pz, px, the distance |p| with the catch radius, the pitch theta with the tilt
    bound (eq. 15); catches are dots.

    Parameters
    ----------
    out_dir : str or Path
    constraints : str or sequence of str, optional
        Preset of the episodes (the first one given; ``"physical"`` by default, the preset
        the start was chosen for).

    Returns
    -------
    Path of ``fig14_intercept_vs_mpc.png``.
    """
    preset = presets_arg(constraints)[0]
    runs = intercept_rollouts(preset)
    env = make_env(preset)
    config = env.unwrapped.config  # catch radius and tilt bound: the same for both plants
    env.close()
    fig, axes = new_figure(len(_ROWS), len(PLANTS), 10.0, 10.0, sharex="col")
    for j, plant in enumerate(PLANTS):
        for name, _, style in _CONTROLLERS:
            ro = runs[plant][name]
            for i, (index, _) in enumerate(_ROWS):
                plot_until_catch(axes[i, j], ro, index, _legend_label(name, ro), **style)
        radius = axes[2, j].axhline(config.catch_radius, color="k", lw=0.9, ls=":",
                                    label=f"catch radius {config.catch_radius:g} m")
        bound = [axes[3, j].axhline(sign * config.tilt_max, color="tab:red", lw=0.9, ls=":",
                                    label=f"tilt bound $\\pm${config.tilt_max:.3g} rad (eq. 15)")
                 for sign in (1.0, -1.0)]
        axes[0, j].set_title(f"{_PLANT_TITLE[plant]}\n{preset} preset; {case_label(INTERCEPT_CASE)}",
                             fontsize=9)
        axes[0, j].legend(fontsize=8)
        axes[2, j].legend(handles=[radius], fontsize=8)
        axes[3, j].legend(handles=bound[:1], fontsize=8)
    label_axes(axes, [r for _, r in _ROWS])
    fig.suptitle("Fig. 14: paper MPC vs InterceptMPC (plans the catch over the episode), both plants "
                 "(catch = dot)")
    return save_figure(fig, out_dir, "fig14_intercept_vs_mpc.png")
