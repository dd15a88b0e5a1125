"""``python -m benchmarks.figures``: the same as ``ballcatch-figures``."""

import sys

from .cli import main

sys.exit(main())
