"""Old name of :mod:`benchmarks.training`: ``python -m benchmarks.train_ppo`` still trains."""

import sys

from .training import *  # noqa: F403
from .training import __all__, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
