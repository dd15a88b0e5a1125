"""``python -m benchmarks.success_map``: the same as ``ballcatch-benchmark``."""

import sys

from .cli import cli

sys.exit(cli())
