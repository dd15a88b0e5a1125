"""Wall time of the terminal-set computation (Gilbert-Tan, Algorithm 1) per constraint preset.

    python -m benchmarks.speed.sets_speed [--repeats 3] [--horizon 1]

Prints, for the "paper" and "physical" presets, the best wall time of
``terminal_set(model, K)`` over the repeats (cache cleared before each) and of one
cached call, k*, the number of inequalities after
pruning, whether X_f has an interior and its (px, pz) extent; then the size of the
lifted N-step feasible set (the paper reports 299 inequalities for X_1).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ballcatch_env import BallCatchConfig, linear_model
from controllers.lqr import LQRController
from controllers.sets import feasible_set_lifted, terminal_set
from controllers.sets.set_cache import clear_admissible_sets


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per preset (best is shown)")
    parser.add_argument("--horizon", type=int, default=1, help="N of the lifted feasible set")
    args = parser.parse_args(argv)
    for preset in ("paper", "physical"):
        model = linear_model(BallCatchConfig(constraints=preset))
        K = LQRController(model).K
        best, xf = np.inf, None
        for _ in range(max(1, args.repeats)):
            clear_admissible_sets()  # time the computation, not the cache
            t0 = time.perf_counter()
            xf = terminal_set(model, K)
            best = min(best, time.perf_counter() - t0)
        t0 = time.perf_counter()
        terminal_set(model, K)
        cached = time.perf_counter() - t0
        lo, hi = (np.round(b, 3) + 0.0 for b in xf.bounding_box())  # no '-0.000'
        lifted = feasible_set_lifted(model, xf, args.horizon)
        pruned = lifted.remove_redundant()
        print(f"{preset:>8}: terminal_set {best * 1e3:7.1f} ms (again, cached: {cached * 1e3:.1f} ms)  "
              f"k* = {xf.k_star:2d}  "
              f"inequalities = {xf.n_constraints:3d}  interior = {xf.has_interior()}  "
              f"px in [{lo[0]:.3f}, {hi[0]:.3f}]  pz in [{lo[2]:.3f}, {hi[2]:.3f}]  "
              f"vz in [{lo[5]:.3f}, {hi[5]:.3f}]")
        print(f"{'':>8}  X_{args.horizon} lifted (dim {lifted.dim}): {lifted.n_constraints} inequalities, "
              f"{pruned.n_constraints} after pruning")


if __name__ == "__main__":
    main()
