"""Shared pieces of the paper-figure scripts: the default case, the rollout helper, plotting.

Everything here is deterministic: episodes are reset with a fixed seed and fully pinned
initial conditions, and the controllers are deterministic.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

import ballcatch_env  # noqa: F401  (registers BallCatch-v0)
from ballcatch_env import ENV_ID

from ..episodes import SingleEnvBatch, run_episodes

__all__ = ["DEFAULT_CASE", "PRESETS", "SEED", "DPI", "Rollout", "make_env", "rollout", "new_figure",
           "save_figure", "plot_until_catch", "label_axes", "case_label", "catch_label", "presets_arg"]

logger = logging.getLogger(__name__)

#: The paper's test environment (section IV): quadrotor 0.5 m below and 0.3 m beside the
#: ball, the ball thrown up at 3 m/s.
DEFAULT_CASE: dict[str, float] = {"p_z0": -0.5, "p_x0": 0.3, "v_bz": 3.0, "p_y0": 0.0}
#: Constraint presets of the env, in the order the figures show them.
PRESETS: tuple[str, ...] = ("physical", "paper")
SEED = 0
DPI = 100


@dataclass(frozen=True)
class Rollout:
    """One closed-loop episode.

    Attributes
    ----------
    t : ndarray (T + 1,)
        Sample times k dt in s.
    states : ndarray (T + 1, 8)
        Observed states x_0 .. x_T (the true states: no observation noise).
    inputs : ndarray (T, 3)
        Physical inputs u_0 .. u_{T-1} = [f, w_theta, w_phi] applied by the env.
    success : bool
        The episode ended with a catch.
    catch_time : float or None
        ``info["catch_time"]`` of the catching step (s since reset), None without catch.
    catch_state : ndarray (8,) or None
        The state at ``catch_time``, interpolated within the catching step (the
        relative position moves on a straight segment within an Euler step).
    frames : list of ndarray or None
        ``env.render()`` after the reset and after every step, when asked for.
    constraint_violations : int
        The env's count of steps that broke the state constraints (eq. 15), at the end.
    """

    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    success: bool
    catch_time: float | None
    catch_state: np.ndarray | None
    frames: list[np.ndarray] | None = None
    constraint_violations: int = 0

    def until_catch(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and states up to the catch, the catch point last; the whole episode otherwise.

        Returns
        -------
        t : ndarray (k,)
        states : ndarray (k, 8)
        """
        if not self.success or self.catch_state is None or self.catch_time is None:
            return self.t, self.states
        keep = self.t < self.catch_time - 1e-12
        return (np.append(self.t[keep], self.catch_time),
                np.vstack([self.states[keep], self.catch_state]))


def make_env(constraints: str = "physical", render_mode: str | None = None, **config: Any) -> gym.Env:
    """``gym.make("BallCatch-v0", constraints=..., ...)``; see :class:`ballcatch_env.BallCatchEnv`."""
    return gym.make(ENV_ID, constraints=constraints, render_mode=render_mode, **config)


def rollout(env: gym.Env, controller: Any, options: Mapping[str, float] | None = None,
            seed: int = SEED, render: bool = False) -> Rollout:
    """Run one episode of ``controller`` on ``env`` from a pinned initial condition.

    The controller sees observations only: ``action = controller.predict(obs)[0]``.

    Parameters
    ----------
    env : gymnasium.Env
        A BallCatch-v0 env (``render_mode="rgb_array"`` when ``render``).
    controller : object with ``predict``
        E.g. :class:`controllers.MPCController` or :class:`controllers.LQRController`.
    options : mapping, optional
        Reset options ``p_z0, p_x0, v_bz, p_y0``; the paper's default case by default.
    seed : int
        Reset seed (only matters for options left unpinned).
    render : bool
        Collect ``env.render()`` frames.

    Returns
    -------
    Rollout
    """
    opts = dict(DEFAULT_CASE if options is None else options)
    if hasattr(controller, "reset"):
        controller.reset()
    frames: list[np.ndarray] | None = [] if render else None
    res = run_episodes(SingleEnvBatch(env), controller, seed=seed, options=opts, record=True,
                       on_step=(lambda: frames.append(env.render())) if render else None)
    n = int(res.steps[0])
    x = res.states[0, :n + 1]
    inputs = env.unwrapped.model.to_physical(np.clip(res.actions[0, :n], -1.0, 1.0))
    dt = float(env.unwrapped.config.dt)
    t = dt * np.arange(len(x))
    success = bool(res.success[0])
    catch_time = float(res.catch_time[0]) if success else None
    catch_state = None
    if success:
        s = float(np.clip((catch_time - t[-2]) / dt, 0.0, 1.0))
        catch_state = x[-2] + s * (x[-1] - x[-2])
    logger.debug("rollout %s from %s: %d steps, success=%s, catch_time=%s",
                 type(controller).__name__, opts, n, success, catch_time)
    return Rollout(t=t, states=x, inputs=inputs.reshape(-1, 3), success=success,
                   catch_time=catch_time, catch_state=catch_state, frames=frames,
                   constraint_violations=int(res.constraint_violations[0]))


def new_figure(nrows: int, ncols: int, width: float, height: float, **kw: Any) -> tuple[Figure, np.ndarray]:
    """A pyplot-free Agg figure with a (nrows, ncols) array of axes (constrained layout)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def save_figure(fig: Figure, out_dir: str | Path, name: str, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``out_dir/name`` (PNG) and return the path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    fig.savefig(path, dpi=dpi)
    logger.info("wrote %s", path)
    return path


def plot_until_catch(ax: Axes, ro: Rollout, index: int | Callable[[np.ndarray], np.ndarray], label: str,
                     **style: Any) -> None:
    """Plot state ``index`` of a rollout against time, with a dot at the catch.

    ``index`` may instead be a function of the states (k, 8) that returns (k,) values
    (the distance |p|, say).
    """
    t, x = ro.until_catch()
    y = index(x) if callable(index) else x[:, index]
    (line,) = ax.plot(t, y, label=label, **style)
    if ro.success:
        ax.plot(t[-1], y[-1], "o", color=line.get_color(), ms=7, zorder=5,
                markeredgecolor="k", markeredgewidth=0.6)


def label_axes(axes: np.ndarray, rows: Sequence[str]) -> None:
    """Y labels of a time-series grid (one per row), grids, a zero line, t on the bottom row."""
    for i, ylabel in enumerate(rows):
        axes[i, 0].set_ylabel(ylabel)
        for ax in axes[i]:
            ax.grid(alpha=0.3)
            ax.axhline(0.0, color="0.4", lw=0.7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")


def case_label(options: Mapping[str, float]) -> str:
    """Short text for an initial condition."""
    return (f"p_z0={options['p_z0']:g}, p_x0={options['p_x0']:g}, "
            f"v_bz={options['v_bz']:g}" + (f", p_y0={options['p_y0']:g}" if options.get("p_y0") else ""))


def catch_label(ro: Rollout) -> str:
    """``"caught 0.61 s"`` or ``"no catch"``."""
    return f"caught {ro.catch_time:.2f} s" if ro.success else "no catch"


def presets_arg(constraints: str | Sequence[str] | None) -> tuple[str, ...]:
    """Normalize a ``constraints`` argument: None means both presets."""
    if constraints is None:
        return PRESETS
    names = (constraints,) if isinstance(constraints, str) else tuple(constraints)
    for name in names:
        if name not in PRESETS:
            raise ValueError(f"constraints must be one of {PRESETS}, got {name!r}")
    if not names:
        raise ValueError("constraints must name at least one preset")
    return names
