"""``python -m benchmarks.training``: the same as ``ballcatch-train``."""

import sys

from .cli import main

sys.exit(main())
