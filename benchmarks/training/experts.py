"""The experts that label states for imitation learning, and their parallel labelling.

An expert maps states (n, 8) and the steps left in each one's episode (n,) to normalized
actions (n, 3) in [-1, 1]. ``"intercept"``: :meth:`controllers.InterceptMPC.label` (each
state planned afresh over exactly its steps left); ``"mpc"``: the paper's
:class:`controllers.MPCController` (memoryless; it has no use for the time left).

``margin`` tightens eq. 15 for the expert: it plans with ``v_max`` and ``tilt_max`` scaled
by ``1 - margin`` (the env keeps the true bounds), so a learner that imitates it with a
small error still keeps eq. 15, where an expert that rides the bounds leaves none.
``selection`` is the linear InterceptMPC's choice among feasible catch steps; DAgger uses
``"earliest"``: on the training run's evaluation set it catches as many as ``"cheapest"``
(154 of 200 each), a third of an episode sooner (mean length 18.3 steps against 29.4), which
leaves a learner time to correct its errors, and plans 4x faster.
"""

from __future__ import annotations

import logging
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from ballcatch_env import BallCatchConfig, linear_model
from ballcatch_env.checks import is_integer, is_real

__all__ = ["Expert", "ExpertSpec", "Labeller"]

logger = logging.getLogger(__name__)

#: States per task sent to a labelling worker.
CHUNK = 64


class Expert(str, Enum):
    """The planners an imitation run can learn from."""

    INTERCEPT = "intercept"
    MPC = "mpc"


@dataclass(frozen=True)
class ExpertSpec:
    """Which expert, on which plant config, with which eq. 15 margin and (linear InterceptMPC)
    catch-step selection; it pickles to the labelling workers."""

    expert: Expert
    config: BallCatchConfig
    margin: float = 0.0
    selection: str = "earliest"

    def __post_init__(self) -> None:
        object.__setattr__(self, "expert", Expert(self.expert))
        if not is_real(self.margin, numpy_scalars=False) \
                or not 0.0 <= self.margin < 0.5:
            raise ValueError(f"margin must be a number in [0, 0.5), got {self.margin!r}")

    def build(self) -> Any:
        """The expert controller, planning with the nominal model of the tightened config."""
        from controllers import InterceptMPC, MPCController

        c = self.config
        tight = c.replace(v_max=c.v_max * (1.0 - self.margin), tilt_max=c.tilt_max * (1.0 - self.margin))
        model = linear_model(tight)
        if self.expert is Expert.MPC:
            return MPCController(model)
        if c.dynamics == "linear":
            return InterceptMPC(model, selection=self.selection)
        return InterceptMPC(model)


def _label(controller: Any, states: np.ndarray, steps_left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalized labels (n, 3) and which of them are the expert's fallback (n,), not a plan."""
    if hasattr(controller, "label"):
        u = controller.label(states, steps_left)
    else:
        u = controller.control_batch(states)
    failed = np.array([bool(getattr(r, "fallback", False)) for r in controller.last_info], dtype=bool)
    return np.clip(controller.model.to_normalized(u), -1.0, 1.0), failed


_WORKER_EXPERT: Any = None


def _init_worker(spec: ExpertSpec) -> None:
    import torch

    global _WORKER_EXPERT
    torch.set_num_threads(1)
    _WORKER_EXPERT = spec.build()


def _label_in_worker(states: np.ndarray, steps_left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _label(_WORKER_EXPERT, states, steps_left)


class Labeller:
    """Labels batches of states with the expert, in ``workers`` processes (1: in this one).

    Labels do not depend on the worker count: each state is planned on its own. Use as a
    context manager (the pool is shut down on exit).

    Attributes
    ----------
    fallbacks : int
        Labels whose solver failed (the expert's fallback input was used), so far.
    failed : ndarray of bool
        Which labels of the last call failed so.
    """

    def __init__(self, spec: ExpertSpec, workers: int = 1) -> None:
        if not is_integer(workers, numpy_scalars=False) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.spec = spec
        self.workers = workers
        self.fallbacks = 0
        self.failed = np.zeros(0, dtype=bool)
        self._pool: ProcessPoolExecutor | None = None
        self._local = spec.build() if workers == 1 else None
        if workers > 1:
            self._pool = ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(spec,))

    def __call__(self, states: np.ndarray, steps_left: np.ndarray) -> np.ndarray:
        """Normalized expert actions (n, 3) for states (n, 8) with ``steps_left`` (n,) ints >= 1.

        :attr:`failed` marks the labels whose plan failed (the expert's fallback input).
        """
        states = np.asarray(states, dtype=np.float64)
        steps_left = np.asarray(steps_left, dtype=np.int64)
        if len(states) == 0:
            self.failed = np.zeros(0, dtype=bool)
            return np.zeros((0, 3))
        if self._pool is None:
            out, failed = _label(self._local, states, steps_left)
        else:
            futures = [self._pool.submit(_label_in_worker, states[i:i + CHUNK], steps_left[i:i + CHUNK])
                       for i in range(0, len(states), CHUNK)]
            parts = [f.result() for f in futures]
            out = np.concatenate([p[0] for p in parts])
            failed = np.concatenate([p[1] for p in parts])
        self.failed = failed
        self.fallbacks += int(failed.sum())
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> Labeller:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
