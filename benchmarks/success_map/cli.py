"""``ballcatch-benchmark``: the command line of the success map.

Exit status: 0 done; 1 some chunks failed or results could not be written (finished
chunks are kept; rerun to resume); 2 bad input, nothing ran; 130 interrupted by Ctrl-C
(SIGINT), 143 by SIGTERM (rerun to resume); 141 stdout closed by its reader (``| head``).
Every error is one line on stderr, not a traceback.
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..interrupts import job_status, printed, std_streams_open
from ..markdown import command_line
from .executors import CHUNK_THREAD, EXECUTORS, JOB_INPUT_ERRORS, PROGRESS, ChunkFailures
from .plan import Plan, csv_list, parse_env_kwargs
from .run import BenchmarkResult, Execution, run_benchmark
from .specs import DEFAULT_CONTROLLERS
from .summary import format_table
from .zoo_runs import merge_run_env, policy_out_dir, run_env_kwargs

__all__ = ["PRESETS", "build_parser", "cli", "main", "parse_args"]

PROG = "ballcatch-benchmark"
#: The main job's output directory (a run with --policy writes elsewhere by default).
MAIN_OUT = "results/success_map"

#: The learned agents beyond the penalty curriculum that ``--preset compare`` runs, alone and in
#: ``controllers.SafetyFilter``: each is left out with a warning where an agent of one plant is not
#: shipped. The filter solves a QP per state (milliseconds per step, the preset's largest cost).
LEARNED_COMPARE = "distilled,distilled+filter,lagrangian,lagrangian+filter"
#: ``--preset`` name -> the flags it stands for (explicit flags override each one).
PRESETS: dict[str, dict[str, Any]] = {
    "compare": {"grid": "paper", "controllers": "intercept,mpc,lqr,ppo-eq15,ppo-free," + LEARNED_COMPARE,
                "dynamics": "linear,nonlinear", "env_kwargs": "p_y0_range=(0,0)", "ceiling": True},
    "compare-gentle": {"grid": "paper", "controllers": "intercept,mpc,lqr,ppo-eq15,ppo-free",
                       "dynamics": "linear,nonlinear", "env_kwargs": "p_y0_range=(0,0),catch_speed_max=2.0",
                       "ceiling": True},
}
_PRESET_HELP = (
    "a bundle of flags; explicit flags override each of them. 'compare': every controller "
    "(intercept, mpc, lqr, ppo-eq15, ppo-free, distilled, lagrangian, the last two also inside the "
    "safety filter: distilled+filter, lagrangian+filter) on both plants with the ceiling, on the paper "
    "grid with "
    "p_y0 = 0 (--grid paper --dynamics linear,nonlinear --env-kwargs 'p_y0_range=(0,0)' --ceiling), "
    "physical preset, constraint_mode='count': every controller runs in the same env, so both PPO agents "
    "run on their own terms and 'in eq.15' (catches in episodes that never broke eq. 15) is exactly "
    "what constraint_mode='terminate' would count as catches, while 'success' shows what breaking "
    "eq. 15 buys. A learned agent (ppo-eq15, distilled, lagrangian) is left out with a warning where "
    "one of its two agents is not shipped "
    "(an error under an explicit --controllers ppo-eq15). 'compare-gentle': intercept, mpc, lqr, ppo-eq15, "
    "ppo-free under the gentle "
    "catch rule (catch_speed_max=2.0); 'python -m benchmarks.success_map.rules_table COMPARE_DIR "
    "GENTLE_DIR' puts both rules side by side with their ceilings and draws the contact-speed CDF")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Success-rate map of ball-catching controllers over (p_z0, p_x0, v_bz) "
                    "(the paper's Fig. 13), resumable, parallel over processes or Ray.")
    p.add_argument("--grid", default="default",
                   help="preset (default, paper) or 'p_z0=START:STOP:NUM,p_x0=...,v_bz=...' "
                        "(NUM evenly spaced values, ends included)")
    p.add_argument("--controllers", default=None,
                   help="comma list of mpc, lqr, intercept, ppo, ppo-free, ppo-eq15 (also module:attr, "
                        ".zip or an rl-zoo run "
                        f"directory); '' for none (default: {','.join(DEFAULT_CONTROLLERS)}, leaving out, "
                        "with a warning, any that is not available)")
    p.add_argument("--policy", action="append", default=[], metavar="MODULE:ATTR|PATH.zip|RUN_DIR",
                   help="extra controller: an object with predict, a zero-arg callable returning one, "
                        "a callable taking the env's model, an SB3 PPO zip or a run directory (its "
                        "BallCatch-v0.zip, model.zip or best_model.zip, with the VecNormalize pickle found "
                        "beside it; an rl-zoo run's saved env kwargs are used; loading a zip or a pickle "
                        "runs the code in it: only files you trust; the paths loaded are logged with -v) "
                        "(repeatable)")
    p.add_argument("--no-normalize", action="store_true",
                   help="run --policy agents without VecNormalize statistics on raw observations "
                        "(default: refuse such an agent)")
    p.add_argument("--dynamics", default="linear", help="plant(s): linear, nonlinear or linear,nonlinear")
    p.add_argument("--episodes-per-cell", type=int, default=1, help="seeded episodes per cell (default 1)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--env-kwargs", default=None, metavar="K=V,...",
                   help="other env config fields, e.g. 'obs_noise_std=0.01,constraints=paper'")
    p.add_argument("--world", default=None, metavar="NAME",
                   help="a named world of the env (e.g. ideal, mocap, onboard): the env kwarg world=NAME; "
                        "explicit --env-kwargs fields override the preset's")
    p.add_argument("--sweep", default=None, metavar="FIELD=A:B:N",
                   help="instead of a map: run the grid at N evenly spaced levels of one env config field "
                        "(ends included), or at listed levels FIELD=V1,V2,... (e.g. world=mocap,onboard), "
                        "and "
                        "in the ideal world (no world fields); writes OUT/robustness.csv and "
                        "OUT/robustness_<plant>.png (share of the ideal-world catches within eq. 15)")
    p.add_argument("--out", default=None,
                   help=f"output directory (default {MAIN_OUT}; with --policy results/success_map_<name>); "
                        "a second run into it refuses while one runs")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default and maximum: all cores)")
    p.add_argument("--executor", choices=EXECUTORS, default="local")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster address, e.g. auto for one started with 'ray start --head' "
                        "(default: start a local Ray for the run)")
    p.add_argument("--chunk-cells", type=int, default=None, help="cells per task (default ~64 episodes)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG heatmaps")
    p.add_argument("--ceiling", action="store_true", default=None,
                   help="also compute the ceiling (rule sets eq15 and free; ceiling.csv, resumable) and "
                        "report per controller caught/catchable and catches the ceiling calls impossible")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None, help=_PRESET_HELP)
    p.add_argument("-v", "--verbose", action="store_true", help="log debug information")
    return p


def _leave_out(implicit: Sequence[str]) -> Callable[[str, ImportError], None]:
    """:meth:`Plan.build`'s ``on_unavailable``: a controller of ``implicit`` (the default or
    preset set) that cannot be built is left out with a warning; any other raises."""
    def leave_out(name: str, exc: ImportError) -> None:
        if name not in implicit:
            raise exc
        print(f"{PROG}: warning: leaving out {name}: {exc}", file=sys.stderr)

    return leave_out


@contextmanager
def _progress_lines(enabled: bool) -> Iterator[None]:
    """Show :data:`.executors.PROGRESS` lines (the compile notice) on stderr while enabled."""
    if not enabled:
        yield
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{PROG}: %(message)s"))
    level, propagate = PROGRESS.level, PROGRESS.propagate
    PROGRESS.addHandler(handler)
    PROGRESS.setLevel(logging.INFO)
    PROGRESS.propagate = False
    try:
        yield
    finally:
        PROGRESS.removeHandler(handler)
        PROGRESS.setLevel(level)
        PROGRESS.propagate = propagate


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line with ``--preset``'s flags filled in where not given explicitly.

    A preset's controllers are, like the default set, filtered by availability
    (``args.implicit_controllers``); explicit ``--controllers`` are not.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    preset = PRESETS.get(args.preset, {})
    explicit_controllers = args.controllers is not None
    for key, value in preset.items():
        if getattr(args, key) == parser.get_default(key) and not _given(argv, key):
            setattr(args, key, value)
    args.implicit_controllers = None
    if not explicit_controllers:
        args.implicit_controllers = csv_list(preset.get("controllers", ",".join(DEFAULT_CONTROLLERS)))
    args.ceiling = bool(args.ceiling)
    if args.out is None and not args.policy:
        args.out = MAIN_OUT
    return args


def _given(argv: Sequence[str] | None, key: str) -> bool:
    """Whether the flag of attribute ``key`` is on the command line (an explicit default counts)."""
    flag = "--" + key.replace("_", "-")
    return any(a == flag or a.startswith(flag + "=") for a in (sys.argv[1:] if argv is None else argv))


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``--env-kwargs`` with ``--world`` added (refused when both name the world)."""
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    if args.world is not None:
        if "world" in env_kwargs:
            raise ValueError("give the world with --world or in --env-kwargs, not both")
        env_kwargs = {"world": args.world, **env_kwargs}
    return env_kwargs


def _plan_args(args: argparse.Namespace, argv: Sequence[str] | None) -> dict[str, Any]:
    """The arguments of :meth:`Plan.build` from the command line (an rl-zoo run's saved env
    kwargs merged in)."""
    dynamics = csv_list(args.dynamics)
    env_kwargs = _env_kwargs(args)
    runs = {p: kw for p in args.policy
            if (run := _run_dir(p)) is not None and (kw := run_env_kwargs(run)) is not None}
    if runs:
        dynamics, env_kwargs = merge_run_env(runs, dynamics, _given(argv, "dynamics"), env_kwargs,
                                             args.env_kwargs is not None or args.world is not None)
    implicit = args.implicit_controllers
    controllers = implicit if implicit is not None else csv_list(args.controllers)
    return {"grid": args.grid, "controllers": controllers + list(args.policy), "dynamics": dynamics,
            "episodes_per_cell": args.episodes_per_cell, "seed": args.seed, "env_kwargs": env_kwargs,
            "chunk_cells": args.chunk_cells, "normalize": not args.no_normalize,
            "on_unavailable": None if implicit is None else _leave_out(implicit)}


def _default_out(args: argparse.Namespace, plan: Plan) -> None:
    """A --policy run left ``--out`` to its default: results under the policies' own name."""
    if args.out is None:
        first = len(plan.controllers) - len(args.policy)
        args.out = policy_out_dir([s.label for s in plan.controllers[first:]])


def _plan(args: argparse.Namespace, argv: Sequence[str] | None) -> Plan:
    """The run's plan; sets ``args.out`` where a --policy run left it to its default."""
    plan = Plan.build(**_plan_args(args, argv))
    _default_out(args, plan)
    return plan


def _run_dir(policy: str) -> Path | None:
    """The directory that would hold an rl-zoo run's files for a --policy value (a run
    directory, or the directory of an agent zip); None for a plug-in."""
    path = Path(policy)
    if path.is_dir():
        return path
    return path.parent if policy.lower().endswith(".zip") else None


def _run_sweep(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    """``--sweep``: the robustness sweep (:mod:`.robustness`) instead of a map."""
    from .robustness import format_robustness, parse_sweep, run_sweep, sweep_plans

    if args.ceiling:
        raise ValueError("--ceiling belongs to a map; a sweep compares each level with the ideal world")
    sweep = parse_sweep(args.sweep)
    plan_args = _plan_args(args, argv)
    ideal, levels = sweep_plans(sweep, plan_args.pop("env_kwargs"), **plan_args)
    _default_out(args, ideal)
    execution = Execution(args.executor, args.workers, args.ray_address)
    result = run_sweep(sweep, ideal, levels, args.out, execution,
                       progress=not args.no_progress, plots=not args.no_plots)
    print(f"sweep {sweep.field} over {len(sweep.levels)} level(s), grid {ideal.grid.name}, "
          f"{ideal.episodes_per_cell} episode(s)/cell, seed {ideal.seed}; {result.chunks_run} chunk(s) run; "
          f"{result.wall_time_s:.1f} s")
    print(format_robustness(result.rows))
    print(f"outputs in {Path(args.out).resolve()}: " + ", ".join(p.name for p in result.files.values()))
    return 0


def _report(result: BenchmarkResult, out: str, plan: Plan) -> None:
    s = result.summary
    print(f"grid {s['grid']['name']} ({s['grid']['spec']}), {s['episodes_per_cell']} episode(s)/cell, "
          f"seed {s['seed']}; {result.chunks_run} chunk(s) run; reused {result.episodes_reused} of "
          f"{plan.n_episodes} episode(s), {result.cells_reused} of {plan.grid.n_cells} cell(s) complete for "
          f"every controller and plant; {s['run']['wall_time_s']:.1f} s")
    print(format_table(s["results"]))
    print(f"outputs in {Path(out).resolve()}: " + ", ".join(p.name for p in result.files.values()))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ballcatch-benchmark``; returns the exit status (module docstring)."""
    std_streams_open()
    args = parse_args(argv)
    if os.getcwd() not in sys.path:  # `--policy mymodule:attr` from the working directory
        sys.path.append(os.getcwd())
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    def job() -> tuple[Plan, BenchmarkResult] | None:
        with _progress_lines(not args.no_progress):
            if args.sweep is not None:
                _run_sweep(args, argv)
                return None
            plan = _plan(args, argv)
            execution = Execution(args.executor, args.workers, args.ray_address)
            return plan, run_benchmark(plan, args.out, execution, progress=not args.no_progress,
                                       plots=not args.no_plots, ceiling=args.ceiling,
                                       command=command_line(PROG, argv))

    status, done = job_status(PROG, job, lambda: Path(args.out or MAIN_OUT) / "cells",
                              (*JOB_INPUT_ERRORS, ImportError, FileNotFoundError), (ChunkFailures,))
    if done is None:
        return status
    plan, result = done
    return printed(lambda: _report(result, args.out, plan))


def cli() -> int:
    """Console entry point of ``ballcatch-benchmark``: :func:`main`, then a quick exit.

    Everything still alive is moved out of the garbage collector's reach, so the
    interpreter's shutdown does not walk the objects torch, matplotlib and the
    controllers left behind (about 0.5 s after a PPO run). Kept out of :func:`main`,
    which tests and scripts call in a process that goes on.

    After an interrupt, an in-process chunk that did not stop within
    ``executors.INLINE_STOP_S`` (a plug-in hung inside ``predict``) would still be running in
    its daemon thread; the interpreter's shutdown would end that thread wherever it is, which
    aborts the process (SIGABRT) when that is compiled solver code. The process then ends
    with ``os._exit`` after flushing its output, with the same status.
    """
    status = main()
    gc.freeze()
    if any(t.name == CHUNK_THREAD and t.is_alive() for t in threading.enumerate()):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    return status
