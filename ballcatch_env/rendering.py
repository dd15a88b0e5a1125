"""Headless 3D view of quadrotor, ball and their trails (the paper's Fig. 5), on matplotlib."""

from __future__ import annotations

import logging
import os
import sys

import numpy as np

from .config import BallCatchConfig

__all__ = ["Renderer", "rotation"]

logger = logging.getLogger(__name__)


def rotation(theta: float, phi: float) -> np.ndarray:
    """Body-to-world rotation R_y(theta) R_x(phi) (yaw 0), as in eq. 2."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    return ry @ rx


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class Renderer:
    """Keeps the trail of one episode and draws it in world coordinates.

    The ball starts at the origin and moves as z = v_bz t - g t^2 / 2; the quadrotor
    is drawn at ball + p. ``human=True`` shows the frames in a window where there is
    a display, and does nothing (with one log message) where there is none.
    """

    def __init__(self, config: BallCatchConfig, human: bool = False,
                 size: tuple[int, int] = (480, 480)) -> None:
        from matplotlib.figure import Figure

        self.config = config
        self.human = human
        self._window = None
        if human:
            if _has_display():
                import matplotlib.pyplot as plt

                self._window = plt.figure(figsize=(size[0] / 80, size[1] / 80), dpi=80)
                plt.ion()
            else:
                logger.warning("render_mode='human' needs a display; none found, not rendering")
        if self._window is not None:
            self.fig = self._window
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.fig = Figure(figsize=(size[0] / 80, size[1] / 80), dpi=80)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")
        self.xs: list[np.ndarray] = []
        self.ts: list[float] = []

    def reset(self, x0: list[float]) -> None:
        self.xs = [np.asarray(x0, dtype=float)]
        self.ts = [0.0]

    def append(self, x: list[float], t: float) -> None:
        self.xs.append(np.asarray(x, dtype=float))
        self.ts.append(t)

    def _world(self, v_bz: float) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.ts)
        ball = np.zeros((len(t), 3))
        ball[:, 2] = v_bz * t - 0.5 * self.config.gravity * t**2
        quad = ball + np.asarray(self.xs)[:, 0:3]
        return ball, quad

    def render(self, initial: dict[str, float], t: float) -> np.ndarray | None:
        if self.human and self._window is None:
            return None
        ax = self.ax
        ax.cla()
        if self.xs:
            ball, quad = self._world(initial.get("v_bz", 0.0))
            x = self.xs[-1]
            ax.plot(*ball.T, color="tab:orange", lw=1, alpha=0.7)
            ax.plot(*quad.T, color="tab:blue", lw=1, alpha=0.7)
            ax.scatter(*ball[-1], s=80, color="tab:orange", label="ball")
            arm = 0.25
            rot = rotation(x[6], x[7])
            for axis in (np.array([arm, 0, 0]), np.array([0, arm, 0])):
                ends = np.stack([quad[-1] - rot @ axis, quad[-1] + rot @ axis])
                ax.plot(*ends.T, color="k", lw=2)
            ax.scatter(*quad[-1], s=20, color="tab:blue", label="quadrotor")
            centre = 0.5 * (ball[-1] + quad[-1])
            span = max(1.0, 0.6 * float(np.max(np.ptp(np.vstack([ball, quad]), axis=0))))
            for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
                setter(c - span, c + span)
            dist = float(np.linalg.norm(x[0:3]))
            ax.set_title(f"t = {t:.2f} s   |p| = {dist:.2f} m")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        if self._window is not None:
            self._window.canvas.draw_idle()
            self._window.canvas.flush_events()
            return None
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None
