"""The figures: the paper's Fig. 2-12 and Fig. 14 (MPC vs InterceptMPC); ``ballcatch-figures``.

Modules: :mod:`.cli` (selection and entry point), :mod:`.common` (the default case, the
rollout on the shared episode runner, plotting helpers), :mod:`.sets` (Fig. 2-4, set
computations), :mod:`.trajectories` (Fig. 5-12, closed-loop episodes), :mod:`.intercept`
(Fig. 14).
"""

from .cli import FIGURES, build_parser, main, make_figures, parse_only, run

__all__ = ["FIGURES", "build_parser", "main", "make_figures", "parse_only", "run"]
