"""InterceptMPC step times along closed loops, beside the bare solves of the same problems.

    python -m benchmarks.speed.intercept_speed [--grid paper] [--every 3] [--selection cheapest]

Runs one episode per grid cell (every ``--every``-th cell, p_y0 = 0, linear plant) and
prints the median and p95 per step of: ``predict`` (what the env loop pays), the bare
Clarabel solves inside it (``last_info[0].solve_time``, the sum of the solves the step
needed); then the same split by step kind (catch or closest approach, first step or not),
and the catches and their mean speed. Goal: predict median <= 3 ms, p95 <= 10 ms.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from ballcatch_env import BallCatchEnv
from controllers import InterceptMPC

from ..cli_help import plain
from ..episodes import SingleEnvBatch, run_episodes
from ..success_map.grid import parse_grid


class _Timed:
    """``predict`` of an InterceptMPC, timed, with each step's kind and bare solve time recorded."""

    def __init__(self, ctrl: InterceptMPC, rec: dict[str, list]) -> None:
        self.ctrl, self.rec = ctrl, rec
        self.last_info: list = []

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        t0 = time.perf_counter()
        out = self.ctrl.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        self.rec["predict"].append(time.perf_counter() - t0)
        self.last_info = self.ctrl.last_info
        step = self.last_info[0]
        self.rec["solve"].append(step.solve_time)
        self.rec["kind"].append(step.status if step.episode_step else f"{step.status} (first step)")
        return out


def run(grid: str, every: int, selection: str, dynamics: str = "linear") -> dict[str, np.ndarray]:
    """Closed loops of InterceptMPC from every ``every``-th cell, on the episode runner
    (:func:`benchmarks.episodes.run_episodes`): per-step predict and bare solve times."""
    env = BallCatchEnv(p_y0_range=(0.0, 0.0), dynamics=dynamics)
    ctrl = InterceptMPC(env.model, **({"selection": selection} if dynamics == "linear" else {}))
    rec: dict[str, list] = {"predict": [], "solve": [], "kind": [], "caught": [], "speed": []}
    policy, batch = _Timed(ctrl, rec), SingleEnvBatch(env)
    for z, x, v in parse_grid(grid).cells[::every]:
        ctrl.reset()
        res = run_episodes(batch, policy, seed=0, options={"p_z0": z, "p_x0": x, "v_bz": v})
        rec["caught"].append(bool(res.success[0]) and res.constraint_violations[0] == 0)
        if res.success[0]:
            rec["speed"].append(float(res.catch_speed[0]))
    return {k: np.array(v) for k, v in rec.items()}


def _line(name: str, t: np.ndarray) -> str:
    return (f"  {name:34s} {len(t):6d} {1e3 * np.median(t):10.3f} {1e3 * np.percentile(t, 95):10.3f} "
            f"{1e3 * t.max():10.2f}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--selection", default="cheapest", choices=["earliest", "cheapest"])
    args = ap.parse_args(argv)
    r = run(args.grid, args.every, args.selection)
    print(f"InterceptMPC ({args.selection}), {args.grid} grid every {args.every}th cell: "
          f"{len(r['caught'])} episodes, {int(r['caught'].sum())} caught within eq. 15, mean catch speed "
          f"{r['speed'].mean():.2f} m/s")
    print(f"  {'':34s} {'steps':>6s} {'median ms':>10s} {'p95 ms':>10s} {'max ms':>10s}")
    print(_line("predict (all steps)", r["predict"]))
    print(_line("bare solves inside (all steps)", r["solve"]))
    for kind in sorted(set(r["kind"])):
        sel = r["kind"] == kind
        print(_line(f"predict, {kind}", r["predict"][sel]))
        print(_line(f"  bare solves, {kind}", r["solve"][sel]))
    print(f"  ratio predict / bare solves (median) {np.median(r['predict']) / np.median(r['solve']):.2f}")


if __name__ == "__main__":
    main()
