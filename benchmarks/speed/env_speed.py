"""Env speed against gymnasium's CartPole, measured in the same run.

    python -m benchmarks.speed.env_speed [--steps 20000] [--num-envs 4096]

Prints the single env's time per step as a ratio to ``CartPole-v1`` (goals: linear <= 1.0,
nonlinear <= 2.0) and the vector env's env-steps/s at ``--num-envs`` (compiled loops, and
the same loops interpreted with ``use_numba=False``) as a ratio to gymnasium's own
vectorized CartPole (goals: linear >= 1.0, nonlinear >= 0.5). Both are created through
``gym.make``/``make_vec``, so the same wrappers are in the loop.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import ballcatch_env  # noqa: F401
from ballcatch_env import kernels


def single_step_seconds(env_id: str, steps: int, actions: list, repeats: int = 3, **kw) -> float:
    env = gym.make(env_id, **kw)
    best = np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, term, trunc, _ = env.step(actions[i % len(actions)])
            if term or trunc:
                env.reset()
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def vector_steps_per_second(env_id: str, num_envs: int, steps: int, repeats: int = 3, **kw) -> float:
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # compile (or load) the numba kernels before timing
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(16)]
    best = 0.0
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for i in range(steps):
            env.step(actions[i % len(actions)])
        best = max(best, steps * num_envs / (time.perf_counter() - t0))
    return best


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--vector-steps", type=int, default=200)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    box = [rng.uniform(-1, 1, 3).astype(np.float32) for _ in range(64)]
    cart = [int(a) for a in rng.integers(0, 2, 64)]
    t_cart = single_step_seconds("CartPole-v1", args.steps, cart)
    print(f"single env, us/step (best of 3, {args.steps} steps, gym.make wrappers included)")
    print(f"  CartPole-v1 (reference)   {t_cart * 1e6:8.2f}")
    for dyn, goal in (("linear", "<= 1.0"), ("nonlinear", "<= 2.0")):
        t = single_step_seconds("BallCatch-v0", args.steps, box, dynamics=dyn)
        print(f"  BallCatch-v0 {dyn:<9}    {t * 1e6:8.2f}   ratio to CartPole {t / t_cart:5.2f}"
              f"   (goal {goal})")
    v_cart = vector_steps_per_second("CartPole-v1", args.num_envs, args.vector_steps)
    print(f"vector env, env-steps/s at {args.num_envs} envs (best of 3)")
    print(f"  CartPole-v1 vector (reference) {v_cart:12.3e}")
    goals = {"linear": "   (goal >= 1.0)", "nonlinear": "   (goal >= 0.5)"}
    variants = [(dyn, numba) for numba in (kernels.AVAILABLE, False) for dyn in ("linear", "nonlinear")]
    for dyn, numba in variants:
        steps = args.vector_steps if numba else max(2, args.vector_steps // 50)
        v = vector_steps_per_second("BallCatch-v0", args.num_envs, steps, dynamics=dyn,
                                    use_numba=numba)
        name = f"{dyn}, {'compiled' if numba else 'interpreted'}"
        print(f"  BallCatch-v0 {name:<22}   {v:12.3e}   ratio to CartPole {v / v_cart:5.2f}"
              + (goals[dyn] if numba else ""))


if __name__ == "__main__":
    main()
