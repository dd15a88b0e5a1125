"""Old name of :mod:`benchmarks.training.ship`: ``python -m benchmarks.ppo_ship`` still ships."""

import sys

from .training.ship import benchmark, main, ship  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
