"""The vector env's batch loops: the chunked nonlinear loop, its trigonometry and catch test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballcatch_env import BallCatchConfig, dynamics, kernels, rules
from ballcatch_env.kernels import BOOL_ROWS, FLOAT_ROWS

needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed")


def test_reduced_sine_and_cosine_are_within_an_ulp_of_libm():
    rng = np.random.default_rng(0)
    xs = np.concatenate([np.linspace(-7.0, 7.0, 4001), rng.uniform(-dynamics.TRIG_REDUCED_MAX,
                                                                   dynamics.TRIG_REDUCED_MAX, 4000),
                         [0.0, math.pi / 4, -math.pi / 4, math.pi / 2, math.pi, 3 * math.pi / 2]])
    for x in xs.tolist():
        s, c = dynamics.sin_cos_reduced(x)
        assert abs(s - math.sin(x)) <= 1.2e-16 and abs(c - math.cos(x)) <= 1.2e-16, x
    assert dynamics.sin_cos_reduced(0.0) == (0.0, 1.0)


@pytest.mark.parametrize("x", [2e5, -1e9, math.nan])
def test_sin_cos_falls_back_to_libm_beyond_the_reduction(x):
    s, c = dynamics.sin_cos(x)
    np.testing.assert_equal([s, c], [math.sin(x), math.cos(x)])


@pytest.mark.parametrize("radius", [0.1, 0.25, 1e-3, 0.3, 1.0 / 3.0, 0.0])
def test_contact_bound_is_the_root_free_catch_test(radius):
    bound = rules.contact_bound(radius)
    assert math.sqrt(bound) <= radius < math.sqrt(math.nextafter(bound, math.inf)) or radius == 0.0
    r2 = radius * radius
    for d2 in [r2, bound, *(math.nextafter(r2, d) for d in (-1.0, 1.0)), r2 * (1 + 1e-15), r2 * (1 - 1e-15)]:
        assert d2 < 0.0 or (d2 <= bound) == (math.sqrt(d2) <= radius), d2
    with pytest.raises(ValueError, match="radius"):
        rules.contact_bound(-0.1)


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Sub-env states of every kind: near the ball (contacts), far, tilted, with huge angles."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(-0.6, 0.6, (n, 3)), rng.uniform(-6, 6, (n, 3)),
                        rng.uniform(-1.4, 1.4, (n, 2))], axis=1)
    x[::7, :3] *= 10.0
    x[5::11, 6] = 3e5      # beyond the reduction: the libm fix-up
    x[9::13, 7] = -2e6
    x[3::17, :3] = 0.0     # inside the ball at the start
    a = rng.uniform(-1.3, 1.3, (n, 3))  # some beyond [-1, 1]: clipped
    return x, a


def _run(loop, p, x, a, live):
    n = x.shape[0]
    steps = np.arange(n, dtype=np.int64)
    viol = np.zeros(n, dtype=np.int64)
    x_new, obs = np.full((n, 8), -7.0), np.full((n, 8), -7.0, dtype=np.float32)
    fo, bo = np.full((len(FLOAT_ROWS), n), -7.0), np.zeros((len(BOOL_ROWS), n), dtype=bool)
    assert loop(p, x, a, live, steps, viol, 40, x_new, obs, fo, bo) == -1
    return x_new, obs, fo, bo, steps, viol


@pytest.mark.parametrize("compiled", [pytest.param(True, marks=needs_numba), False])
@pytest.mark.parametrize("n", [1, 127, 300])
def test_chunked_nonlinear_loop_is_the_transition_to_the_bit(compiled, n):
    """Every live sub-env's outputs are :func:`transition`'s exactly; the others untouched."""
    p = rules.rule_params(BallCatchConfig(dynamics="nonlinear", constraint_mode="penalize",
                                          catch_speed_max=4.0, angle_limit=1.0))
    x, a = _states(n, seed=n)
    live = np.random.default_rng(1).random(n) < 0.8
    x_new, obs, fo, bo, steps, viol = _run(kernels.loops(compiled).step, p, x, a, live)
    fo, bo = fo.T, bo.T
    contacts = 0
    for i in range(n):
        if not live[i]:
            assert np.all(x_new[i] == -7.0) and steps[i] == i and not bo[i].any()
            continue
        r = dynamics.transition(p, *x[i].tolist(), *a[i].tolist())
        assert x_new[i].tolist() == list(r[:8])
        np.testing.assert_array_equal(obs[i], np.float32(r[:8]))
        assert (fo[i, 0], bo[i, 0], fo[i, 2], bo[i, 1], bo[i, 2]) == (r[8], r[9], r[11], r[12], r[13])
        assert (bo[i, 3], fo[i, 4], bo[i, 4], fo[i, 5], bo[i, 5]) == (r[14], r[15], r[16], r[18],
                                                                     r[12] or r[17])
        if r[12]:
            assert fo[i, 1] == i * p.dt + r[10] and fo[i, 3] == r[11]
        assert steps[i] == i + 1 and viol[i] == int(r[14]) and bo[i, 6] == (i + 1 >= 40)
        contacts += bool(r[9])
    assert contacts > 0 or n == 1


@needs_numba
def test_compiled_loops_compile_without_numba_warnings(recwarn):
    """The loops compile silently (numba's IR inliner warns on some shapes of code)."""
    import numba
    from numba.core.errors import NumbaWarning

    p = rules.rule_params(BallCatchConfig(dynamics="nonlinear"))
    x, a = _states(5, seed=0)
    kernels.loops(True)  # registers the rule functions with numba
    fresh = numba.njit(cache=False)(kernels.step_batch)  # compiled here, not loaded from the cache
    _run(fresh, p, x, a, np.ones(5, dtype=bool))
    assert not [w for w in recwarn if issubclass(w.category, NumbaWarning)]
