"""Headless 3D view of quadrotor, ball, their trails and the catch radius (the paper's Fig. 5).

The static part of a frame (matplotlib's 3D axes: panes, grid, ticks, labels) is drawn
by matplotlib once per view box and kept as a uint8 image together with the axes'
projection (``Axes3D.M`` and ``transData``). Each frame copies that image and draws
the moving content on it with the numpy rasterizer of :mod:`._raster`, projected with
the very transform matplotlib would use, so a frame costs a few milliseconds instead
of a full matplotlib draw (~100 ms).

The view box is a cube around the trails so far and the ball's flight over the next
``LOOKAHEAD`` s, with fixed margins, snapped to a 0.25 m grid. It is refitted only when
the ball or the quadrotor leaves it, and a kept view (8 per renderer) that holds the new
content and is at most ``REUSE_SPAN`` times wider is reused, so most episodes cost one
or two matplotlib draws. Frames therefore depend on the renderer's history of views,
not on the state alone (but the same calls give the same frames). The title (time and
|p|) is drawn per frame with matplotlib's font, without matplotlib's layout.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _raster
from .checks import is_integer
from .config import BallCatchConfig

__all__ = ["Renderer", "rotation"]

logger = logging.getLogger(__name__)

DPI = 80.0
_PT = DPI / 72.0  # pixels per point
BALL_RGB = np.array([255.0, 127.0, 14.0])  # matplotlib's tab:orange
QUAD_RGB = np.array([31.0, 119.0, 180.0])  # tab:blue
CATCH_RGB = np.array([200.0, 90.0, 0.0])
ARM_RGB = np.zeros(3)
ARM_LENGTH = 0.25  # m, half the rotor-to-rotor distance
ROTOR_RADIUS = 0.08  # m
TITLE_PT = 12.0
_GRID = 0.25  # m: view boxes are snapped to this grid, so episodes share backgrounds
_VIEWS_KEPT = 8
REUSE_SPAN = 1.5  # a kept view up to this much wider than the fitted one is reused
LOOKAHEAD = 0.5  # s of the ball's flight ahead that a refitted view box covers
_ARM_DIRECTIONS = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])  # body frame, arm tips
_ROTOR_CIRCLE = np.stack([np.cos(np.linspace(0, 2 * np.pi, 17)),
                          np.sin(np.linspace(0, 2 * np.pi, 17)), np.zeros(17)], axis=1)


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


@dataclass(frozen=True)
class View:
    """The static background of one view box and the projection of its 3D axes.

    Attributes
    ----------
    center : tuple of float
        Centre of the cubic box (m).
    span : float
        Half the box's side (m).
    background : ndarray (H, W, 3) uint8
        The empty axes as matplotlib draws them (read-only).
    proj : ndarray (4, 4)
        ``Axes3D.M``: world to projected axes coordinates (homogeneous).
    affine : ndarray (3, 3)
        ``transData``: projected axes coordinates to display pixels.
    title_xy : tuple of float
        Centre column and top row of the title.
    """

    center: tuple[float, float, float]
    span: float
    background: np.ndarray
    proj: np.ndarray
    affine: np.ndarray
    title_xy: tuple[float, float]

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (k, 3) -> pixel coordinates (k, 2) as (column, row); NaN behind the eye."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        hom = p @ self.proj[:, :3].T + self.proj[:, 3]
        w = hom[:, 3:4]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.where(w > 1e-12, hom[:, :2] / w, np.nan)
        disp = xy @ self.affine[:2, :2].T + self.affine[:2, 2]
        return np.column_stack([disp[:, 0], self.background.shape[0] - disp[:, 1]])

    def holds(self, points: np.ndarray, margin: float = 0.0) -> bool:
        """Whether all points lie inside the box, at least ``margin`` from its faces."""
        c = np.asarray(self.center)
        return bool(np.all(np.abs(np.asarray(points) - c) <= self.span - margin))


class Backdrop:
    """One matplotlib figure with empty 3D axes, redrawn for each view box (Agg, headless)."""

    def __init__(self, size: tuple[int, int]) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(size[0] / DPI, size[1] / DPI), dpi=DPI)
        FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")
        self.ax.set_xlabel("x [m]")
        self.ax.set_ylabel("y [m]")
        self.ax.set_zlabel("z [m]")
        self.title = self.ax.set_title("t = 0.00 s   |p| = 0.00 m")

    def view(self, center: tuple[float, float, float], span: float) -> View:
        """Draw the empty axes of the cube ``center +- span``; its image and projection."""
        ax = self.ax
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
            setter(c - span, c + span)
        self.fig.canvas.draw()
        box = self.title.get_window_extent(self.fig.canvas.get_renderer())
        image = np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()
        height = image.shape[0]
        # The title is drawn per frame: blank the sample (it sits on the figure's white).
        image[max(int(height - box.y1) - 1, 0):int(math.ceil(height - box.y0)) + 1,
              max(int(box.x0) - 1, 0):int(math.ceil(box.x1)) + 1] = 255
        image.setflags(write=False)
        return View(tuple(float(c) for c in center), float(span), image, np.array(ax.M, dtype=np.float64),
                    np.array(ax.transData.get_affine().get_matrix(), dtype=np.float64),
                    (0.5 * (box.x0 + box.x1), height - box.y1))


class Renderer:
    """Keeps the trail of one episode and draws it in world coordinates.

    The ball starts at the origin and moves as z = v_bz t - g t^2 / 2; the quadrotor
    is drawn at ball + p, as two arms tilted by (theta, phi) with a rotor circle at
    each end. ``human=True`` shows the frames in a window where there is a display,
    and does nothing (with one log message) where there is none.

    Each instance holds its own trail, views and font: one renderer per env (or per
    sub-env of a vector env), nothing shared between them.

    Parameters
    ----------
    config : BallCatchConfig
        Gravity, catch radius and episode duration of the env.
    human : bool
        Show the frames in a window instead of returning them.
    size : (int, int)
        Width and height of a frame in pixels.

    Attributes
    ----------
    xs, ts : list
        States and times of the episode so far.
    views_drawn : int
        Backgrounds drawn by matplotlib so far (a new view box that is not cached).
    """

    def __init__(self, config: BallCatchConfig, human: bool = False,
                 size: tuple[int, int] = (480, 480)) -> None:
        if len(size) != 2 or any(not is_integer(s) or s < 64
                                 for s in size):
            raise ValueError(f"size must be two ints >= 64 (width, height), got {size!r}")
        self.config = config
        self.human = human
        self.size = (int(size[0]), int(size[1]))
        self.xs: list[np.ndarray] = []
        self.ts: list[float] = []
        self._views: OrderedDict[tuple[float, ...], View] = OrderedDict()
        self._view: View | None = None
        self.views_drawn = 0
        self._backdrop: Backdrop | None = None
        self._font: Any = None
        self._window: Any = None
        self._image: Any = None
        if human:
            if _has_display():
                import matplotlib.pyplot as plt

                plt.ion()
                self._window = plt.figure(figsize=(self.size[0] / DPI, self.size[1] / DPI), dpi=DPI)
            else:
                logger.warning("render_mode='human' needs a display; none found, not rendering")

    def reset(self, x0: list[float]) -> None:
        """Start a new episode at state ``x0`` (t = 0); the view box is refitted at the next frame."""
        self.xs = [np.asarray(x0, dtype=float)]
        self.ts = [0.0]
        self._view = None

    def append(self, x: list[float], t: float) -> None:
        """Add the state ``x`` at time ``t`` (s) to the trail."""
        self.xs.append(np.asarray(x, dtype=float))
        self.ts.append(t)

    def _world(self, v_bz: float) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.ts)
        ball = np.zeros((len(t), 3))
        ball[:, 2] = v_bz * t - 0.5 * self.config.gravity * t**2
        quad = ball + np.asarray(self.xs)[:, 0:3]
        return ball, quad

    # ------------------------------------------------------------ view box
    def _ball_flight(self, v_bz: float) -> np.ndarray:
        """The ball's lowest and highest points over the next ``LOOKAHEAD`` s of the episode."""
        g = self.config.gravity
        now = self.ts[-1] if self.ts else 0.0
        t_end = min(now + LOOKAHEAD, self.config.episode_duration)
        t = np.array([now, max(now, t_end)])
        if g > 0 and t[0] < v_bz / g < t_end:
            t = np.append(t, v_bz / g)
        ball = np.zeros((len(t), 3))
        ball[:, 2] = v_bz * t - 0.5 * g * t**2
        return ball

    def _fit_view(self, points: np.ndarray) -> View:
        points = points[np.all(np.isfinite(points), axis=1)]
        if len(points) == 0:
            points = np.zeros((1, 3))
        lo, hi = points.min(axis=0), points.max(axis=0)
        span = max(1.0, 0.6 * float(np.max(hi - lo)) + ARM_LENGTH)
        span = _GRID * math.ceil(span / _GRID - 1e-9)
        center = tuple(float(_GRID * round(c / _GRID)) for c in 0.5 * (lo + hi))
        key = (*center, span)
        if key not in self._views:
            # A kept view that holds the content without zooming out much saves a draw.
            fits = [v for v in self._views.values()
                    if v.span <= REUSE_SPAN * span and v.holds(points, margin=ARM_LENGTH)]
            if fits:
                return min(fits, key=lambda v: v.span)
            if self._backdrop is None:
                self._backdrop = Backdrop(self.size)
            self.views_drawn += 1
            self._views[key] = self._backdrop.view(center, span)
            while len(self._views) > _VIEWS_KEPT:
                self._views.popitem(last=False)
        self._views.move_to_end(key)
        return self._views[key]

    # ------------------------------------------------------------ drawing
    def render(self, initial: dict[str, float], t: float) -> np.ndarray | None:
        """The current frame (H, W, 3) uint8; None in human mode (shown in the window)."""
        if self.human and self._window is None:
            return None
        frame = self._draw(initial.get("v_bz", 0.0), t)
        if self._window is not None:
            self._show(frame)
            return None
        return frame

    def _draw(self, v_bz: float, t: float) -> np.ndarray:
        if not self.xs:
            view = self._view or self._fit_view(np.zeros((1, 3)))
            self._view = view
            return view.background.copy()
        ball, quad = self._world(v_bz)
        x = self.xs[-1]
        rot = rotation(x[6], x[7])
        tips = quad[-1] + ARM_LENGTH * _ARM_DIRECTIONS @ rot.T
        if self._view is None or not self._view.holds(np.vstack([ball[-1], tips])):
            self._view = self._fit_view(np.vstack([ball, quad, self._ball_flight(v_bz)]))
        view = self._view
        img = view.background.copy()
        _raster.polyline(img, view.project(ball), 1.0 * _PT, BALL_RGB, 0.7)
        _raster.polyline(img, view.project(quad), 1.0 * _PT, QUAD_RGB, 0.7)
        self._draw_ball(img, view, ball[-1])
        self._draw_quad(img, view, quad[-1], rot, tips)
        dist = float(np.linalg.norm(x[0:3]))
        self._draw_title(img, view, f"t = {t:.2f} s   |p| = {dist:.2f} m")
        return img

    def _draw_ball(self, img: np.ndarray, view: View, ball: np.ndarray) -> None:
        r = self.config.catch_radius
        pts = view.project(np.vstack([ball, ball + r * np.eye(3)]))
        radius = float(np.nanmax(np.hypot(*(pts[1:] - pts[0]).T))) if np.isfinite(pts).all() else 0.0
        _raster.disc(img, pts[0], radius, BALL_RGB, 0.2)  # the catch radius
        _raster.disc(img, pts[0], 0.5 * math.sqrt(80.0) * _PT, BALL_RGB)  # scatter s=80
        _raster.ring(img, pts[0], radius, 1.0, CATCH_RGB, 0.9)

    def _draw_quad(self, img: np.ndarray, view: View, quad: np.ndarray, rot: np.ndarray,
                   tips: np.ndarray) -> None:
        ends = view.project(tips)
        for i in (0, 2):
            _raster.polyline(img, ends[i:i + 2], 2.0 * _PT, ARM_RGB)
        circle = ROTOR_RADIUS * _ROTOR_CIRCLE @ rot.T
        for tip in tips:
            _raster.polyline(img, view.project(tip + circle), 1.0 * _PT, ARM_RGB, 0.8)
        _raster.disc(img, view.project(quad)[0], 0.5 * math.sqrt(20.0) * _PT, QUAD_RGB)  # scatter s=20

    def _draw_title(self, img: np.ndarray, view: View, text: str) -> None:
        if self._font is None:
            from matplotlib import font_manager, ft2font

            self._font = ft2font.FT2Font(font_manager.findfont(font_manager.FontProperties()))
        mask = _raster.text_mask(self._font, text, TITLE_PT, DPI)
        cx, top = view.title_xy
        _raster.blend_mask(img, mask, int(round(top)), int(round(cx - mask.shape[1] / 2)), ARM_RGB)

    def _show(self, frame: np.ndarray) -> None:
        if self._image is None:
            ax = self._window.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        self._window.canvas.draw_idle()
        self._window.canvas.flush_events()

    def close(self) -> None:
        """Close the window (human mode); the renderer can still draw frames afterwards."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None
            self._image = None
