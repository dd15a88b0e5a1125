"""Controller step times against bare solver calls, measured in the same run.

    python -m benchmarks.speed.controller_speed [--states 300] [--horizons 8,20] [--constraints physical]
                                                [--markdown FILE]

For each horizon N it prints median and p95 microseconds per step of: LQR; the MPC
with Clarabel; the MPC with DAQP; and the references, a bare Clarabel solve and a
bare warm-started DAQP solve of the same QP set up once (q and b precomputed, only
``update`` + ``solve`` timed). Ratios: Clarabel MPC / bare Clarabel (goal <= 1.1),
DAQP MPC / bare DAQP (goal <= 2). It also times the terminal set X_f (goal <= 1 s).
The LQR shortcut is off here so that every MPC step solves the QP the reference solves.
``--markdown FILE`` also writes the tables as markdown, with the command and the machine.

``--learned distilled`` (agent names, ``<plant>-`` prefixed per plant) adds, per plant and
in the same run as InterceptMPC's closed loops: the agent's network per env step batched
over ``--batch`` (1024) observations and for one observation, the ``SafetyFilter``'s own
cost per observation, and the ratios to InterceptMPC's median step (goals: batched <= 1/50,
one observation <= 1/5).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ballcatch_env import BallCatchConfig, linear_model
from controllers import LQRController, MPCController, terminal_set
from controllers.qp.backends import ClarabelQP, DaqpQP

from ..cli_help import plain
from ..markdown import command_line, table, write_fragment


def state_set(n: int, seed: int = 0) -> np.ndarray:
    """A fixed seeded set of states like the env's: positions within 3 m, moving, slightly tilted."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 8))
    x[:, 0:3] = rng.uniform(-3, 3, (n, 3))
    x[:, 3:5] = rng.uniform(-1, 1, (n, 2))
    x[:, 5] = rng.uniform(-6, 2, n)
    x[:, 6:8] = rng.uniform(-0.2, 0.2, (n, 2))
    return x


def time_calls(fn, args: list, repeats: int = 3) -> np.ndarray:
    """Per-call seconds of ``fn(*a)`` for each ``a`` in ``args``, the best of ``repeats`` passes."""
    best = np.full(len(args), np.inf)
    for _ in range(repeats):
        for i, a in enumerate(args):
            t0 = time.perf_counter()
            fn(*a)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def stats(t: np.ndarray) -> tuple[float, float]:
    return float(np.median(t) * 1e6), float(np.percentile(t, 95) * 1e6)


def intercept_rows(every: int, md: list) -> None:
    """InterceptMPC per control step beside the bare Clarabel solves inside the same steps;
    appends (row name, median ms, p95 ms, note) to ``md``."""
    from .intercept_speed import run

    for dynamics in ("linear", "nonlinear"):
        r = run("paper", every, "cheapest", dynamics)
        print(f"\nInterceptMPC, {dynamics} plant, closed loops from every {every}th paper-grid cell "
              f"({len(r['predict'])} steps)")
        print(f"  {'':34s} {'median ms':>10s} {'p95 ms':>10s}")
        ratio = np.median(r["predict"]) / np.median(r["solve"])
        for name, t in (("bare Clarabel solves in the step", r["solve"]),
                        ("InterceptMPC predict", r["predict"])):
            print(f"  {name:34s} {1e3 * np.median(t):10.2f} {1e3 * np.percentile(t, 95):10.2f}")
            note = (f"{ratio:.2f} x bare; goal median <= 3 ms, p95 <= 10 ms" if "predict" in name
                    else "reference")
            md.append([f"InterceptMPC, {dynamics} plant: {name}", f"{1e3 * np.median(t):.2f} ms",
                       f"{1e3 * np.percentile(t, 95):.2f} ms", note])
        print(f"  goal: median <= 3 ms, p95 <= 10 ms; ratio predict / bare (median) {ratio:.2f}")


def learned_rows(names: list[str], every: int, batch: int) -> None:
    """The learned agents' network (batched and single) and SafetyFilter against InterceptMPC."""
    import gymnasium as gym

    from controllers import PPOPolicy, SafetyFilter

    from .intercept_speed import run

    for dynamics in ("linear", "nonlinear"):
        ref = float(np.median(run("paper", every, "cheapest", dynamics)["predict"]))
        print(f"\nlearned agents, {dynamics} plant: InterceptMPC median step {1e3 * ref:.3f} ms "
              f"(closed loops from every {every}th paper-grid cell)")
        for name in names:
            policy = PPOPolicy.load(f"{dynamics}-{name}")
            env = gym.make("BallCatch-v0", dynamics=dynamics, observe_time=policy.observe_time)
            obs = np.stack([env.reset(seed=i)[0] for i in range(batch)])
            batched = time_calls(policy.predict, [(obs,)] * 5).min() / batch
            single = float(np.median(time_calls(policy.predict, [(o,) for o in obs[:200]])))
            filt = SafetyFilter(policy, env.unwrapped.model)
            filtered = float(np.median(time_calls(filt.predict, [(o,) for o in obs[:100]], repeats=1)))
            print(f"  {name}: network per env step, batched over {batch}: {1e6 * batched:8.2f} us "
                  f"(1/{ref / batched:.0f} of InterceptMPC; goal <= 1/50)")
            print(f"  {name}: network, one observation:     {1e6 * single:8.1f} us "
                  f"(1/{ref / single:.1f} of InterceptMPC; goal <= 1/5)")
            print(f"  {name}: SafetyFilter's own cost, one observation: {1e6 * (filtered - single):8.1f} us "
                  f"(filter + network 1/{ref / filtered:.1f} of InterceptMPC)")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", type=int, default=300)
    ap.add_argument("--horizons", default="8,20")
    ap.add_argument("--constraints", default="physical", choices=["physical", "paper"])
    ap.add_argument("--intercept-every", type=int, default=5,
                    help="InterceptMPC closed loops from every k-th paper-grid cell (0: skip; k "
                         "coprime to 9 and 7, or the sample keeps one p_x0 or v_bz)")
    ap.add_argument("--learned", default="",
                    help="comma-separated agent kinds (e.g. distilled,lagrangian): time <plant>-<kind>")
    ap.add_argument("--batch", type=int, default=1024, help="observations per batched network call")
    ap.add_argument("--learned-only", action="store_true", help="only the --learned rows")
    ap.add_argument("--markdown", default=None, metavar="FILE", help="also write the tables as markdown")
    args = ap.parse_args(argv)
    md: list[list[str]] = []
    if args.learned:
        learned_rows([n for n in args.learned.split(",") if n], max(args.intercept_every, 1), args.batch)
        if args.learned_only:
            return
    model = linear_model(BallCatchConfig(constraints=args.constraints))
    lqr = LQRController(model)
    xs_all = state_set(args.states)
    for N in [int(v) for v in args.horizons.split(",")]:
        mpc_c = MPCController(model, horizon=N, lqr_shortcut=False)
        mpc_d = MPCController(model, horizon=N, solver="daqp", lqr_shortcut=False)
        qp = mpc_c._qp
        # Keep the states whose hard QP is feasible, so MPC and reference solve the same problem.
        feasible = []
        for x in xs_all:
            mpc_c.control(x)
            if not (mpc_c.last_info[0].softened or mpc_c.last_info[0].fallback):
                feasible.append(x)
        xs = np.array(feasible)
        vectors = [(qp.q(x), qp.b(x)) for x in xs]
        states = [(x,) for x in xs]
        bare_c, bare_d = ClarabelQP(qp), DaqpQP(qp)
        rows = [
            ("LQR (clipped K x)", time_calls(lqr.control, states)),
            ("bare Clarabel solve (reference)", time_calls(bare_c.solve_vectors, vectors)),
            ("MPC, Clarabel", time_calls(mpc_c.control, states)),
            ("bare DAQP warm solve (reference)", time_calls(bare_d.solve_vectors, vectors)),
            ("MPC, DAQP", time_calls(mpc_d.control, states)),
        ]
        print(f"\nN = {N}: {len(xs)} states (hard QP feasible) of {len(xs_all)}, {args.constraints} "
              f"constraints, {qp.n_var} variables, {qp.G.shape[0]} state/terminal rows")
        print(f"  {'':34s} {'median us':>10s} {'p95 us':>10s}")
        for name, t in rows:
            med, p95 = stats(t)
            print(f"  {name:34s} {med:10.1f} {p95:10.1f}")
        med = {name: stats(t)[0] for name, t in rows}
        r_c = med["MPC, Clarabel"] / med["bare Clarabel solve (reference)"]
        r_d = med["MPC, DAQP"] / med["bare DAQP warm solve (reference)"]
        notes = {"MPC, Clarabel": f"{r_c:.2f} x bare; goal <= 1.1",
                 "MPC, DAQP": f"{r_d:.2f} x bare; goal <= 2"}
        for name, t in rows:
            med_us, p95_us = stats(t)
            md.append([f"N = {N}: {name}", f"{med_us:.1f} us", f"{p95_us:.1f} us", notes.get(name, "")])
        print(f"  ratio MPC Clarabel / bare Clarabel  {r_c:.2f}  (goal <= 1.1)")
        print(f"  ratio MPC DAQP / bare DAQP          {r_d:.2f}  (goal <= 2)")
        print(f"  speed-up DAQP MPC over Clarabel MPC {med['MPC, Clarabel'] / med['MPC, DAQP']:.1f}x")
    if args.intercept_every > 0:
        intercept_rows(args.intercept_every, md)
    print("\nterminal set X_f (Gilbert-Tan, t from 0)")
    for preset in ("physical", "paper"):
        m = linear_model(BallCatchConfig(constraints=preset))
        K = LQRController(m).K
        t0 = time.perf_counter()
        xf = terminal_set(m, K)
        dt = time.perf_counter() - t0
        print(f"  {preset:9s} {dt:6.3f} s  (goal <= 1 s)  {xf!r}")
        md.append([f"terminal set X_f, {preset} preset", f"{dt:.3f} s", "-", "goal <= 1 s"])
    if args.markdown:
        write_fragment(args.markdown, command_line(), table(["", "median", "p95", ""], md),
                       f"{args.states} seeded states, {args.constraints} constraints, LQR shortcut off; "
                       "the bare solves are the references timed in the same run.")


if __name__ == "__main__":
    main()
