"""The compiled CE/BE operators (src/human/balls.hpp) against the numpy reference of
safe_traj.human.occupancy.balls: equal results (within 1e-12, NaN where the reference has NaN)
on random ball pairs with broadcasting, equal centres, equal radii and nested balls."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError
from safe_traj.human.occupancy import balls
from safe_traj.human.occupancy.cartesian import COMPILED_AVAILABLE

pytestmark = pytest.mark.skipif(not COMPILED_AVAILABLE, reason="safe_traj._core is not built")


def _pairs(rng: np.random.Generator, n: int):
    p1 = rng.normal(size=(n, 3))
    p2 = p1 + rng.normal(size=(n, 3)) * rng.choice([0.0, 1e-9, 0.1, 1.0], size=(n, 1))
    r1 = rng.uniform(0, 1, n)
    r2 = np.where(rng.random(n) < 0.2, r1, rng.uniform(0, 1, n))
    return p1, r1, p2, r2


def _same(a, b):
    for x, y in zip(a, b):
        assert x.shape == y.shape
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)  # NaNs compare equal here


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30))
def test_terms_equal_reference(seed, n):
    rng = np.random.default_rng(seed)
    p1, r1, p2, r2 = _pairs(rng, n)
    if rng.random() < 0.2:
        p1[0, 1] = np.nan
    if rng.random() < 0.2:
        r2[-1] = np.nan
    _same(balls.ce_be_terms(p1, r1, p2, r2, backend="compiled"), balls.ce_be_terms(p1, r1, p2, r2, backend="reference"))
    _same(balls.capsule_enclose(p1, r1, p2, r2, backend="compiled"),
          balls.capsule_enclose(p1, r1, p2, r2, backend="reference"))
    _same(balls.ball_enclose(p1, r1, p2, r2, backend="compiled"), balls.ball_enclose(p1, r1, p2, r2, backend="reference"))


def test_broadcasting_equals_reference():
    rng = np.random.default_rng(2)
    p1, r1 = rng.normal(size=(4, 1, 3)), rng.uniform(0, 1, (1, 5))
    p2, r2 = rng.normal(size=(5, 3)), 0.3
    _same(balls.ce_be_terms(p1, r1, p2, r2, backend="compiled"), balls.ce_be_terms(p1, r1, p2, r2, backend="reference"))
    # scalars in, 0-d out
    _same(balls.ball_enclose(np.zeros(3), 1.0, np.ones(3), 0.5, backend="compiled"),
          balls.ball_enclose(np.zeros(3), 1.0, np.ones(3), 0.5, backend="reference"))


def test_unknown_backend():
    with pytest.raises(ConfigurationError):
        balls.ce_be_terms(np.zeros(3), 1.0, np.ones(3), 1.0, backend="gpu")
