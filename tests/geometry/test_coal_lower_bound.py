"""coal's GJK distance minus COAL_DISTANCE_SLACK_M is a lower bound of the exact distance, for the
shapes the controller queries: link capsules against hulls (the rows) and swept robot chunks
(4-8 points + radius) against occupancy hulls (the stop verification). The exact distance between
two disjoint convex hulls is the minimum over all vertex-triangle and edge-edge pairs (every
triangle of vertices lies in its hull, and the closest features are among them): numpy, no coal."""

from __future__ import annotations

import itertools

import coal
import numpy as np
from hypothesis import given, settings, strategies as st

from safe_traj.geometry.distance import COAL_DISTANCE_SLACK_M, VolumeShape
from safe_traj.geometry.exact import point_triangle_distance, segment_segment_distance
from safe_traj.geometry.volume import SweptVolume


def _exact_hull_distance(A: np.ndarray, B: np.ndarray) -> float:
    ta = np.array(list(itertools.combinations(range(len(A)), 3)))
    tb = np.array(list(itertools.combinations(range(len(B)), 3)))
    ea = np.array(list(itertools.combinations(range(len(A)), 2)))
    eb = np.array(list(itertools.combinations(range(len(B)), 2)))
    d1 = point_triangle_distance(A, B[tb[:, 0]], B[tb[:, 1]], B[tb[:, 2]]).min()
    d2 = point_triangle_distance(B, A[ta[:, 0]], A[ta[:, 1]], A[ta[:, 2]]).min()
    P1, Q1 = A[ea[:, 0]][:, None], A[ea[:, 1]][:, None]
    P2, Q2 = B[eb[:, 0]][None], B[eb[:, 1]][None]
    d3 = segment_segment_distance(P1, Q1, P2, Q2).min()
    return float(min(d1, d2, d3))


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), na=st.integers(4, 8), nb=st.integers(4, 10),
       size_a=st.floats(0.05, 0.6), size_b=st.floats(0.1, 1.5), gap=st.floats(1e-4, 0.3))
def test_coal_distance_minus_slack_is_a_lower_bound(seed, na, nb, size_a, size_b, gap):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(na, 3)) * size_a
    B = rng.normal(size=(nb, 3)) * size_b
    # separate along a random direction by the support functions plus the gap
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    B += u * ((A @ u).max() - (B @ u).min() + gap)
    ra, rb = float(rng.uniform(0.0, 0.1)), float(rng.uniform(0.0, 0.2))
    exact = _exact_hull_distance(A, B) - ra - rb
    sa, sb = VolumeShape(SweptVolume(A, ra)), VolumeShape(SweptVolume(B, rb))
    d = float(coal.distance(sa.geometry, sa.transform, sb.geometry, sb.transform, coal.DistanceRequest(), coal.DistanceResult()))
    assert d - COAL_DISTANCE_SLACK_M <= exact, (d, exact)
    assert d - exact <= COAL_DISTANCE_SLACK_M / 8, (d, exact)  # the slack covers coal's error with room
    assert abs(d - exact) <= 1e-3 * max(exact, 1e-3) + 1e-5  # and coal is that distance (not a loose bound)
