"""The success-rate benchmark: catch success over a (p_z0, p_x0, v_bz) grid (paper Fig. 13).

::

    ballcatch-benchmark                                   # default grid, mpc+lqr+ppo, linear plant
    ballcatch-benchmark --controllers mpc,ppo --dynamics nonlinear --episodes-per-cell 8 --out results/nl
    ballcatch-benchmark --grid paper                      # the paper authors' grid
    ballcatch-benchmark --policy mypkg.agents:my_policy   # any object with predict, an SB3 zip, an rl-zoo run

From Python::

    from benchmarks.success_map import Execution, Plan, run_benchmark
    plan = Plan.build(grid="paper", controllers=("mpc", "lqr"), dynamics=("linear", "nonlinear"))
    result = run_benchmark(plan, "results/paper", Execution(workers=2))

Every cell runs ``episodes_per_cell`` seeded episodes of ``BallCatch-v0`` started at rest
from the cell's (p_z0, p_x0, v_bz); p_y0 (and observation noise, if configured) come
from the seed (:func:`.plan.seed_of`), the same for every controller and plant, so maps
are paired. Success is the env's ``info["is_success"]``.

Modules: :mod:`.plan` (the run plan), :mod:`.grid` (the grid and the other inputs both grid
jobs share), :mod:`.specs` (controller specs), :mod:`.chunks` (what any grid job's unit of
work is; the map's chunk and how it runs), :mod:`.workers` (per-process state),
:mod:`.executors`, :mod:`.store` (resume store, lock, outputs), :mod:`.summary` (the
tables), :mod:`.plots`, :mod:`.run`, :mod:`.cli`; :mod:`.ceiling_job` (the ceiling as a
second job kind on the same pipeline) and :mod:`.vs_ceiling` (the map against its ceiling).
"""

from .chunks import COLUMNS, CSV_COLUMNS, TIMING_COLUMNS, Chunk
from .cli import build_parser, cli, main
from .executors import ChunkFailures, ExecutorUnavailable
from .grid import PRESETS, Grid, parse_grid
from .plan import SEED_STRIDE, Plan, parse_env_kwargs, seed_of
from .run import BenchmarkResult, Execution, run_benchmark
from .specs import BUILTINS, DEFAULT_CONTROLLERS, ControllerSpec, parse_spec
from .store import OutputBusy, ResultStore
from .summary import format_table, summarize

__all__ = ["BUILTINS", "COLUMNS", "CSV_COLUMNS", "DEFAULT_CONTROLLERS", "PRESETS", "SEED_STRIDE",
           "TIMING_COLUMNS", "BenchmarkResult", "Chunk", "ChunkFailures", "ControllerSpec", "Execution",
           "ExecutorUnavailable", "Grid", "OutputBusy", "Plan", "ResultStore", "build_parser", "cli",
           "format_table", "main", "parse_env_kwargs", "parse_grid", "parse_spec", "run_benchmark",
           "seed_of", "summarize"]
