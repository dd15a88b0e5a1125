"""Fixtures shared by the tests of every job."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def assert_png():
    """``assert_png(path, min_colours=50)``: a PNG with real content (not a blank canvas)."""
    from matplotlib.image import imread

    def check(path: Path, min_colours: int = 50) -> None:
        assert Path(path).read_bytes()[:8] == PNG_MAGIC
        img = imread(path)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
        assert img[..., :3].std() > 0.05
        assert len(np.unique(img[..., :3].reshape(-1, 3), axis=0)) > min_colours

    return check


@pytest.fixture
def subprocess_env(request):
    """Environment for a ``python -m ...`` subprocess: this checkout, then the test's own directory."""
    here = str(Path(request.fspath).parent)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), here, *filter(None, [env.get("PYTHONPATH")])])
    env.pop("PYTEST_CURRENT_TEST", None)
    return env


@pytest.fixture
def python():
    """The interpreter running the tests."""
    return sys.executable
