"""The occupancy's time-slice edges: a partition of [0, H] into n strictly increasing slices
(what makes each slice's prediction interval, and so the stop verification, well defined)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from safe_traj.sim.occupancy import FIRST_SLICE_S, slice_edges


@settings(max_examples=200, deadline=None)
@given(horizon=st.floats(0.005, 5.0), n=st.integers(1, 12))
def test_edges_partition_the_horizon(horizon, n):
    e = slice_edges(horizon, n)
    assert e.size == n + 1
    assert e[0] == 0.0 and e[-1] == horizon
    assert np.all(np.diff(e) > 0.0)


def test_default_edges_double_from_the_first_slice():
    e = slice_edges(0.431, 5)
    np.testing.assert_allclose(e, [0.0, FIRST_SLICE_S, 2 * FIRST_SLICE_S, 4 * FIRST_SLICE_S, 8 * FIRST_SLICE_S, 0.431])
