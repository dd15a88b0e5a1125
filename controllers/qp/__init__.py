"""The MPC's condensed quadratic program (:mod:`.condensed`) and its solver backends (:mod:`.backends`)."""

from .backends import BACKENDS, Backend, ClarabelQP, DaqpQP, QPResult, make_backend
from .condensed import CondensedQP, build_condensed_qp, prediction_matrices, soften

__all__ = ["BACKENDS", "Backend", "ClarabelQP", "CondensedQP", "DaqpQP", "QPResult", "build_condensed_qp",
           "make_backend", "prediction_matrices", "soften"]
