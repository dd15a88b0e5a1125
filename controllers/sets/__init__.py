"""Set and polytope maths of the paper's MPC: H-polytopes, X_f, X_N, eq. 18 and 20.

:mod:`.polytope` holds the H-polytopes and their LP operations, :mod:`.mpc_sets` the sets
of the MPC (with Gilbert and Tan's iteration in :mod:`.gilbert_tan` and its cache in
:mod:`.set_cache`), :mod:`.xf_shortcuts` the cheap answers about X_f the MPC asks first.
"""

from .mpc_sets import (
    MaximalAdmissibleSetError,
    TerminalSet,
    admissible_constraints,
    controllability_rank,
    feasible_set_lifted,
    feasible_set_samples,
    lyapunov_decrease,
    maximal_admissible_set,
    terminal_set,
)
from .polytope import Polytope, convex_hull_2d

__all__ = [
    "MaximalAdmissibleSetError", "Polytope", "TerminalSet", "admissible_constraints", "controllability_rank",
    "convex_hull_2d", "feasible_set_lifted", "feasible_set_samples", "lyapunov_decrease",
    "maximal_admissible_set", "terminal_set",
]
