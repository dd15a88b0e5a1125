"""Fixtures shared by the tests of every job."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="session", autouse=True)
def compiled_env_loops():
    """Compile the env's numba loops once, before any test, so that their disk cache exists
    when tests start subprocesses (which would otherwise each compile them, slowly, on a
    fresh clone, and race to write the cache)."""
    from ballcatch_env import BallCatchEnv, BallCatchVectorEnv, kernels

    if not kernels.AVAILABLE:
        return
    for dynamics in ("linear", "nonlinear"):
        env = BallCatchEnv(dynamics=dynamics)
        env.reset(seed=0)
        env.step(np.zeros(3, np.float32))
        vec = BallCatchVectorEnv(num_envs=2, dynamics=dynamics)
        vec.reset(seed=0)
        for dtype in (np.float32, np.float64):
            vec.step(np.zeros((2, 3), dtype))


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
