"""Frames/s of the env's ``rgb_array`` renderer against a full matplotlib 3D figure, same run.

    python -m benchmarks.speed.render_speed [--episodes 20] [--reference-frames 60] [--size 480]

Records seeded episodes of the default env under clipped LQR (random starts, the
benchmark's kind of episode), then replays their states through
``ballcatch_env.rendering.Renderer`` (reset, append, render per frame, the calls the env
makes; view refits and background draws included) and through the reference, a
matplotlib figure that draws every frame in full (``MatplotlibFigure`` below). Prints
frames/s of both and their ratio (goal: >= 60 frames/s at
480x480), and the env's own ``step`` + ``render`` rate through ``gym.make``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import ballcatch_env  # noqa: F401
from ballcatch_env import BallCatchConfig
from ballcatch_env.rendering import Renderer, rotation
from controllers import LQRController

from ..cli_help import plain
from ..episodes import SingleEnvBatch, run_episodes

ENV_ID = "BallCatch-v0"


@dataclass(frozen=True)
class Episode:
    """Observations (= states, no noise) at t = 0, dt, ... and the ball's initial speed."""

    states: np.ndarray
    v_bz: float
    dt: float


class MatplotlibFigure:
    """The reference: the renderer as it was, one full matplotlib 3D draw per frame."""

    def __init__(self, config: BallCatchConfig, size: tuple[int, int] = (480, 480)) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.config = config
        self.fig = Figure(figsize=(size[0] / 80, size[1] / 80), dpi=80)
        FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")

    def frame(self, xs: np.ndarray, ts: np.ndarray, v_bz: float) -> np.ndarray:
        ax = self.ax
        ax.cla()
        ball = np.zeros((len(ts), 3))
        ball[:, 2] = v_bz * ts - 0.5 * self.config.gravity * ts**2
        quad = ball + xs[:, 0:3]
        x = xs[-1]
        ax.plot(*ball.T, color="tab:orange", lw=1, alpha=0.7)
        ax.plot(*quad.T, color="tab:blue", lw=1, alpha=0.7)
        ax.scatter(*ball[-1], s=80, color="tab:orange", label="ball")
        rot = rotation(x[6], x[7])
        for axis in (np.array([0.25, 0, 0]), np.array([0, 0.25, 0])):
            ends = np.stack([quad[-1] - rot @ axis, quad[-1] + rot @ axis])
            ax.plot(*ends.T, color="k", lw=2)
        ax.scatter(*quad[-1], s=20, color="tab:blue", label="quadrotor")
        centre = 0.5 * (ball[-1] + quad[-1])
        span = max(1.0, 0.6 * float(np.max(np.ptp(np.vstack([ball, quad]), axis=0))))
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setter(c - span, c + span)
        ax.set_title(f"t = {ts[-1]:.2f} s   |p| = {float(np.linalg.norm(x[0:3])):.2f} m")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()


def record_episodes(n: int, seed: int) -> list[Episode]:
    env = gym.make(ENV_ID)
    policy = LQRController(env.unwrapped.model)
    episodes, batch = [], SingleEnvBatch(env)
    for i in range(n):
        res = run_episodes(batch, policy, seed=seed + i, record=True)
        states = res.states[0, :res.steps[0] + 1]
        episodes.append(Episode(states, float(-states[0][5]), env.unwrapped.config.dt))
    env.close()
    return episodes


def renderer_fps(episodes: list[Episode], config: BallCatchConfig,
                 size: tuple[int, int]) -> tuple[float, int]:
    renderer = Renderer(config, size=size)
    frames, t0 = 0, time.perf_counter()
    for ep in tqdm(episodes, desc="rasterizer", leave=False):
        renderer.reset(ep.states[0])
        renderer.render({"v_bz": ep.v_bz}, 0.0)
        for k in range(1, len(ep.states)):
            renderer.append(ep.states[k], k * ep.dt)
            renderer.render({"v_bz": ep.v_bz}, k * ep.dt)
        frames += len(ep.states)
    renderer.close()
    return frames / (time.perf_counter() - t0), frames


def reference_fps(episodes: list[Episode], config: BallCatchConfig, size: tuple[int, int],
                  max_frames: int) -> tuple[float, int]:
    figure = MatplotlibFigure(config, size)
    frames, t0 = 0, time.perf_counter()
    with tqdm(total=max_frames, desc="matplotlib", leave=False) as bar:
        for ep in episodes:
            ts = np.arange(len(ep.states)) * ep.dt
            for k in range(len(ep.states)):
                figure.frame(ep.states[:k + 1], ts[:k + 1], ep.v_bz)
                frames += 1
                bar.update()
                if frames >= max_frames:
                    return frames / (time.perf_counter() - t0), frames
    return frames / (time.perf_counter() - t0), frames


def env_fps(episodes: int, seed: int) -> tuple[float, int]:
    """step + render through gym.make (wrappers, the env's own renderer) under clipped LQR."""
    env = gym.make(ENV_ID, render_mode="rgb_array")
    policy = LQRController(env.unwrapped.model)
    frames, batch = 0, SingleEnvBatch(env)

    def render() -> None:  # a frame after the reset and after every step
        nonlocal frames
        env.render()
        frames += 1

    t0 = time.perf_counter()
    for i in range(episodes):
        run_episodes(batch, policy, seed=seed + i, on_step=render)
    env.close()
    return frames / (time.perf_counter() - t0), frames


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes replayed by the rasterizer")
    ap.add_argument("--reference-frames", type=int, default=60, help="frames drawn by matplotlib")
    ap.add_argument("--size", type=int, default=480, help="frame width and height in pixels")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.reference_frames < 1:
        ap.error("--episodes and --reference-frames must be >= 1")
    size = (args.size, args.size)
    config = BallCatchConfig()
    episodes = record_episodes(args.episodes, args.seed)
    new, n_new = renderer_fps(episodes, config, size)
    old, n_old = reference_fps(episodes, config, size, args.reference_frames)
    via_env, n_env = env_fps(args.episodes, args.seed)
    print(f"{args.size}x{args.size}, {len(episodes)} LQR episodes of the default env (seed {args.seed})")
    print(f"{'':34s} {'frames/s':>9s} {'frames':>7s}")
    print(f"{'matplotlib figure (reference)':34s} {old:9.1f} {n_old:7d}")
    print(f"{'rasterizer (Renderer)':34s} {new:9.1f} {n_new:7d}   {new / old:.1f} x reference; "
          f"goal >= 60 frames/s: {'met' if new >= 60 else 'MISSED'}")
    print(f"{'env step + render (gym.make)':34s} {via_env:9.1f} {n_env:7d}")


if __name__ == "__main__":
    main()
