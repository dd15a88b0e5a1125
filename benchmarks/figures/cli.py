"""``ballcatch-figures`` (``python -m benchmarks.figures``): regenerate Fig. 2-12 (the paper's), 14 as PNGs.

Examples
--------
::

    ballcatch-figures --out figures/               # every figure, both constraint presets
    ballcatch-figures --only 2,4,7 --out /tmp/f    # a selection
    ballcatch-figures --only 8 --constraints paper # one preset for the trajectory figures

Fig. 2-4 are set computations on the ``"paper"`` preset (Fig. 2 and 3 also show the
``"physical"`` preset's flat X_f); Fig. 5-12 are closed-loop episodes of the env from the
paper's default case (p_z0 = -0.5, p_x0 = 0.3, v_bz = 3, p_y0 = 0) unless the figure says
otherwise, one column per preset. Fig. 13 (success maps) is ``ballcatch-benchmark``'s.
Fig. 14 is not the paper's: the paper's MPC against InterceptMPC, one column per plant,
from a start where the MPC misses (physical preset).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from tqdm.auto import tqdm

from ..cli_help import plain
from ..files import output_dir
from ..interrupts import closed_stdout, interrupt_status, interrupts_raise, std_streams_open
from . import intercept as fig_intercept
from . import sets as fig_sets
from . import trajectories as fig_trajectories
from .common import PRESETS

__all__ = ["FIGURES", "parse_only", "make_figures", "main"]

logger = logging.getLogger(__name__)

#: Figure number -> what it shows.
FIGURES: dict[int, str] = {
    2: "X_f and X_1 projected onto (px, pz)",
    3: "X_f projected onto (pz, vz)",
    4: "Lyapunov decrease (eq. 20) along the LQR loop",
    5: "3D snapshots of an MPC episode",
    6: "MPC vs LQR inside X_f",
    7: "MPC vs LQR outside X_f",
    8: "horizon N sweep",
    9: "state weight Q sweep",
    10: "input weight R sweep, states",
    11: "input weight R sweep, thrust",
    12: "terminal weight P variants",
    14: "MPC vs InterceptMPC, both plants",
}


def parse_only(text: str | None) -> list[int]:
    """Parse ``--only``: comma-separated figure numbers, in the order given, duplicates dropped.

    Parameters
    ----------
    text : str or None
        E.g. ``"2,3,7"``; None selects every figure.

    Returns
    -------
    list of int

    Raises
    ------
    ValueError
        For an empty selection, a token that is not an integer, or an unknown figure.
    """
    if text is None:
        return sorted(FIGURES)
    tokens = [tok.strip() for tok in str(text).split(",")]
    if not any(tokens):
        raise ValueError(f"--only must list figure numbers, got {text!r}")
    out: list[int] = []
    for tok in tokens:
        if not tok:
            raise ValueError(f"--only has an empty entry: {text!r}")
        try:
            n = int(tok)
        except ValueError:
            raise ValueError(f"--only entries must be integers, got {tok!r}") from None
        if n not in FIGURES:
            raise ValueError(f"no figure {n}; available: {sorted(FIGURES)}")
        if n not in out:
            out.append(n)
    return out


def _run(n: int, out_dir: Path, presets: tuple[str, ...] | None, cache: dict) -> Path:
    if n in (2, 3, 4):
        if "sets" not in cache:
            cache["sets"] = fig_sets.terminal_sets()
        func = {2: fig_sets.fig_2, 3: fig_sets.fig_3, 4: fig_sets.fig_4}[n]
        return func(out_dir, sets=cache["sets"])
    module = fig_intercept if n == 14 else fig_trajectories
    func = getattr(module, f"fig_{n}")
    return func(out_dir, constraints=presets)


def make_figures(out_dir: str | Path = "figures", only: Sequence[int] | None = None,
                 constraints: str | None = None, progress: bool = True) -> list[Path]:
    """Write the selected figures and return their paths.

    Parameters
    ----------
    out_dir : str or Path
        Created if missing.
    only : sequence of int, optional
        Figure numbers (keys of :data:`FIGURES`); all by default.
    constraints : {"physical", "paper"}, optional
        Preset of the episode figures (5-12, 14); both side by side by default (Fig. 5
        and 14: the first preset given, physical by default). Fig. 2-4
        always use the paper preset (with the physical one beside it in Fig. 2, 3).
    progress : bool
        Show a tqdm bar over the figures.

    Returns
    -------
    list of Path
    """
    numbers = sorted(FIGURES) if only is None else list(only)
    for n in numbers:
        if n not in FIGURES:
            raise ValueError(f"no figure {n}; available: {sorted(FIGURES)}")
    if constraints is not None and constraints not in PRESETS:
        raise ValueError(f"constraints must be one of {PRESETS}, got {constraints!r}")
    presets = None if constraints is None else (constraints,)
    out = Path(out_dir)
    cache: dict = {}
    paths = []
    for n in tqdm(numbers, desc="figures", unit="fig", disable=not progress):
        logger.info("Fig. %d: %s", n, FIGURES[n])
        paths.append(_run(n, out, presets, cache))
    return paths


def build_parser() -> argparse.ArgumentParser:
    """The CLI's argument parser."""
    p = argparse.ArgumentParser(prog="ballcatch-figures", description=plain(__doc__.split("\n")[0]),
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(f"  Fig. {n:2d}: {d}" for n, d in FIGURES.items()))
    p.add_argument("--out", default="figures", type=Path, help="output directory (default: figures/)")
    p.add_argument("--only", default=None, help="comma-separated figure numbers, e.g. 2,3,7 (default: all)")
    p.add_argument("--constraints", choices=PRESETS, default=None,
                   help="preset of the episode figures 5-12 and 14 (default: both, side by side)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ballcatch-figures``: writes the figures, prints their paths.

    Returns 0; 2 after a one-line error on stderr for bad input (e.g. ``--only 99``, an
    ``--out`` that is a file); 130 / 143 when interrupted by SIGINT / SIGTERM (the figures
    written so far are kept); 141 when stdout's reader left (``| head``).
    """
    std_streams_open()
    try:
        with interrupts_raise():
            run(argv)
    except ValueError as exc:
        print(f"ballcatch-figures: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print("ballcatch-figures: interrupted; the figures written so far are kept", file=sys.stderr)
        return interrupt_status(exc)
    except BrokenPipeError:
        return closed_stdout()
    return 0


def run(argv: Sequence[str] | None = None) -> list[Path]:
    """Parse ``argv`` like the CLI, write the selected figures, print and return their paths."""
    args = build_parser().parse_args(argv)
    only = parse_only(args.only)
    output_dir(args.out)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    paths = make_figures(args.out, only, args.constraints, progress=not args.no_progress)
    for path in paths:
        print(path)
    sys.stdout.flush()
    return paths


