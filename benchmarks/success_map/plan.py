"""The run plan of a success map: one frozen, validated object built once, from the CLI or Python.

::

    plan = Plan.build(grid="default", controllers=("mpc", "lqr"), dynamics=("linear",), seed=0)
    plan.config("linear")          # the BallCatchConfig of that plant
    plan.chunks(stored)            # the work a store still lacks

Episode ``e`` of cell ``c`` (grid order, :mod:`.grid`) has seed
``seed * SEED_STRIDE + c * episodes_per_cell + e``, the same for every controller and
plant, so maps are paired.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ballcatch_env import DYNAMICS, BallCatchConfig

from .chunks import Chunk
from .grid import (
    FORMAT_VERSION,
    SEED_STRIDE,
    Grid,
    as_grid,
    cell_keys,
    check_int,
    check_names,
    csv_list,
    parse_env_kwargs,
    plant_configs,
    seed_of,
)
from .specs import DEFAULT_CONTROLLERS, ControllerSpec, parse_spec, resolve_specs

# The shared inputs (:mod:`.grid`) are named here too, where users of the plan import them.
__all__ = ["FORMAT_VERSION", "SEED_STRIDE", "Plan", "cell_keys", "csv_list", "parse_env_kwargs", "seed_of"]

# ---------------------------------------------------------------- the plan
@dataclass(frozen=True)
class Plan:
    """What a success map computes: grid, controllers, plants, seeds, one env config per plant.

    Build it with :meth:`build`, which validates everything and resolves the controllers
    (availability and code fingerprints) before any work starts.

    Attributes
    ----------
    grid : Grid
    controllers : tuple of ControllerSpec
        Resolved specs, labels unique.
    dynamics : tuple of str
        Plants, distinct values of ``ballcatch_env.DYNAMICS``.
    configs : tuple of BallCatchConfig
        One per plant, in the order of ``dynamics``.
    episodes_per_cell : int
    seed : int
    chunk_cells : int
        Cells per unit of work (about 64 episodes' worth by default; never tied to the
        worker count, so results do not depend on it).
    env_kwargs : dict
        The config fields the caller gave (recorded in the summary).
    """

    grid: Grid
    controllers: tuple[ControllerSpec, ...]
    dynamics: tuple[str, ...]
    configs: tuple[BallCatchConfig, ...]
    episodes_per_cell: int = 1
    seed: int = 0
    chunk_cells: int = 64
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def build(cls, grid: str | Grid = "default", controllers: Sequence[Any] = DEFAULT_CONTROLLERS,
              dynamics: Sequence[str] = ("linear",), episodes_per_cell: int = 1, seed: int = 0,
              env_kwargs: Mapping[str, Any] | None = None, chunk_cells: int | None = None,
              normalize: bool = True,
              on_unavailable: Callable[[str, ImportError], None] | None = None) -> Plan:
        """Validate the inputs, parse and resolve the controller specs; raises before any work.

        Each spec is parsed and resolved once here (the project's files hashed once for all,
        :func:`.specs.resolve_specs`); a spec resolved before keeps its fingerprint.

        Parameters
        ----------
        grid : str or Grid
            Preset name or explicit spec (:func:`.grid.parse_grid`), or a Grid.
        controllers : sequence of str or ControllerSpec
            Controller specs (:mod:`.specs`).
        dynamics : sequence of {"linear", "nonlinear"}
        episodes_per_cell, seed : int
        env_kwargs : mapping, optional
            Other :class:`ballcatch_env.BallCatchConfig` fields.
        chunk_cells : int, optional
        normalize : bool
            Refuse agent zips without VecNormalize statistics (False: raw observations).
        on_unavailable : callable, optional
            ``on_unavailable(spec_text, error)`` for a controller that cannot be built
            (ImportError), which is then left out; default: raise.

        Raises
        ------
        ValueError, TypeError
            On bad input.
        ImportError, FileNotFoundError
            If a controller cannot be built.
        """
        grid = as_grid(grid)
        dynamics = check_names("dynamics", dynamics, DYNAMICS)
        if isinstance(controllers, str):
            raise TypeError(f"controllers must be a sequence of names, not the string {controllers!r}")
        specs = tuple(parse_spec(s, normalize) for s in controllers)
        if not specs:
            raise ValueError("no controllers to benchmark")
        labels = [s.label for s in specs]
        if len(set(labels)) != len(labels):
            raise ValueError(f"controller labels must be unique, got {labels}")
        check_int("episodes_per_cell", episodes_per_cell, 1)
        check_int("seed", seed, 0)
        if grid.n_cells * episodes_per_cell > SEED_STRIDE:
            raise ValueError(f"at most {SEED_STRIDE} episodes per map, "
                             f"got {grid.n_cells * episodes_per_cell}")
        chunk_cells = max(1, 64 // episodes_per_cell) if chunk_cells is None else chunk_cells
        if isinstance(chunk_cells, bool) or not isinstance(chunk_cells, int) or chunk_cells < 1:
            raise ValueError(f"chunk_cells must be a positive integer, got {chunk_cells!r}")
        configs = plant_configs(dynamics, env_kwargs)
        _check_bounds(grid, configs[0])
        specs = resolve_specs(specs, configs, on_unavailable)
        if not specs:
            raise ValueError("no controllers to benchmark: none of them is available")
        return cls(grid, specs, dynamics, configs, episodes_per_cell, seed, chunk_cells,
                   dict(env_kwargs or {}))

    def config(self, dynamics: str) -> BallCatchConfig:
        """The env config of plant ``dynamics``."""
        return self.configs[self.dynamics.index(dynamics)]

    @property
    def labels(self) -> list[str]:
        return [s.label for s in self.controllers]

    @property
    def seeds(self) -> list[tuple[int, ...]]:
        """Per cell, its episodes' seeds (see :func:`seed_of`)."""
        E = self.episodes_per_cell
        return [tuple(seed_of(self.seed, i, e, E) for e in range(E)) for i in range(self.grid.n_cells)]

    @property
    def n_chunks_max(self) -> int:
        """Chunks of a run from scratch."""
        return -(-self.grid.n_cells // self.chunk_cells) * len(self.controllers) * len(self.dynamics)

    def cell_keys(self, spec: ControllerSpec, dynamics: str) -> list[str]:
        """Store key per cell of one (controller, plant): a hash of what its result depends on."""
        return cell_keys({"controller": spec.text, "code": spec.fingerprint}, self.config(dynamics),
                         self.grid.cells, self.seeds)

    @property
    def n_episodes(self) -> int:
        """Episodes of the whole map: cells x episodes per cell x controllers x plants."""
        return self.grid.n_cells * self.episodes_per_cell * len(self.controllers) * len(self.dynamics)

    def chunks(self, complete: set[str]) -> list[Chunk]:
        """The chunks of the cells whose keys are not in ``complete``, grouped by (plant, controller)."""
        cells, seeds = self.grid.cells, self.seeds
        chunks: list[Chunk] = []
        for d in self.dynamics:
            for spec in self.controllers:
                keys = self.cell_keys(spec, d)
                for begin in range(0, len(cells), self.chunk_cells):
                    todo = [i for i in range(begin, min(begin + self.chunk_cells, len(cells)))
                            if keys[i] not in complete]
                    if todo:
                        chunks.append(Chunk(self.config(d), tuple((i, *cells[i]) for i in todo),
                                            tuple(seeds[i] for i in todo), tuple(keys[i] for i in todo),
                                            controller=spec))
        return chunks

    def to_dict(self) -> dict[str, Any]:
        """The plan's part of ``summary.json``."""
        seeds = self.seeds
        return {
            "grid": self.grid.to_dict(), "episodes_per_cell": self.episodes_per_cell, "seed": self.seed,
            "seed_rule": f"seed * {SEED_STRIDE} + cell * episodes_per_cell + episode (column 'seed')",
            "seeds": {"first": seeds[0][0], "last": seeds[-1][-1]},
            "controllers": [{"label": s.label, "spec": s.text, "code_fingerprint": s.fingerprint}
                            for s in self.controllers],
            "dynamics": list(self.dynamics), "env_kwargs": dict(self.env_kwargs),
            "env_config": {d: c.to_dict() for d, c in zip(self.dynamics, self.configs)},
        }


def _check_bounds(grid: Grid, config: BallCatchConfig) -> None:
    """A grid axis past the env's failure bound would start episodes that end at once."""
    for axis, limit in ((grid.p_z0, config.position_limit), (grid.p_x0, config.position_limit),
                        (grid.v_bz, config.velocity_limit)):
        if max(abs(axis.start), abs(axis.stop)) > limit:
            raise ValueError(f"grid axis {axis.name} {axis.start}:{axis.stop} reaches past the "
                             f"failure bound +-{limit}")
