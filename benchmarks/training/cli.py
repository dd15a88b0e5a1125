"""``ballcatch-train`` (``python -m benchmarks.training``): train a PPO agent on ``BallCatch-v0``.

::

    ballcatch-train --dynamics linear --seed 0          # n_timesteps from ppo.yml (6e6; nonlinear 2.5e6)
    ballcatch-train --dynamics linear --timesteps 2000000 --seed 0
    ballcatch-train --algo ppo-lagrangian --cost-limit 0.05 --dynamics nonlinear
    ballcatch-train --algo dagger --expert intercept --dynamics nonlinear --out runs/distill_nl
    python -m benchmarks.training --dynamics nonlinear --set learning_rate=1e-4 --out runs/x

Hyperparameters: :mod:`.hyperparams` (``ppo.yml`` beside this file, or ``--hyperparams``).
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from ballcatch_env import DYNAMICS

from ..interrupts import closed_stdout, interrupt_status, interrupts_raise, std_streams_open
from .experts import Expert
from .train import Algo, train

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ballcatch-train",
                                description="Train a stable-baselines3 PPO agent on BallCatch-v0.")
    p.add_argument("--dynamics", choices=DYNAMICS, default="linear", help="plant (default: linear)")
    p.add_argument("--timesteps", type=int, default=None,
                   help="environment steps (default: the hyperparameters' n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default: runs/ppo_<dynamics>_seed<S>)")
    p.add_argument("--hyperparams", type=Path, default=None,
                   help="hyperparameter YAML (default: the committed benchmarks/training/ppo.yml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter (repeatable; value parsed as YAML)")
    p.add_argument("--init", type=Path, default=None,
                   help="start from a trained agent (run directory or model zip): a curriculum stage")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--overwrite", action="store_true",
                   help="train into an --out that holds an earlier run: its run files are deleted first")
    p.add_argument("--algo", choices=[a.value for a in Algo], default="ppo",
                   help="ppo (default), ppo-lagrangian (needs --cost-limit) or dagger (imitates --expert)")
    p.add_argument("--cost-limit", type=float, default=None,
                   help="ppo-lagrangian: limit on the mean episode cost (sum of info['cost'])")
    p.add_argument("--lambda-lr", type=float, default=0.05,
                   help="ppo-lagrangian: dual ascent step size (default 0.05)")
    p.add_argument("--lambda-init", type=float, default=0.0,
                   help="ppo-lagrangian: initial lambda (default 0)")
    p.add_argument("--expert", choices=[e.value for e in Expert], default="intercept",
                   help="dagger: the planner that labels the states (default intercept)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point ``ballcatch-train``; returns the exit status."""
    std_streams_open()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    cmd_args = sys.argv[1:] if argv is None else list(argv)
    command = "ballcatch-train " + shlex.join(cmd_args)
    try:
        with interrupts_raise():
            out = train(args.dynamics, args.timesteps, args.seed, args.out, args.overrides,
                        args.hyperparams, progress_bar=not args.no_progress, command=command,
                        init=args.init, algo=args.algo, cost_limit=args.cost_limit,
                        lambda_lr=args.lambda_lr, lambda_init=args.lambda_init, expert=args.expert,
                        overwrite=args.overwrite)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt as exc:
        print("ballcatch-train: interrupted; the run directory holds this run's files so far (best_model.zip "
              "if an evaluation improved, no model.zip, no run.json); rerun with --overwrite to train again",
              file=sys.stderr)
        return interrupt_status(exc)
    with open(out / "run.json", encoding="utf-8") as fh:
        run = json.load(fh)
    try:
        print(f"run directory: {out}")
        print(f"steps: {run['timesteps']}, wall time: {run['wall_time_s']} s")
        print(f"final eval success rate: {run['final_eval']['success_rate']:.3f} "
              f"(best {run['best_eval']['success_rate']:.3f} at step {run['best_eval']['timesteps']})")
        sys.stdout.flush()
    except BrokenPipeError:
        return closed_stdout()
    return 0
