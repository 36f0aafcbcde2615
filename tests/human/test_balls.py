"""CE and BE (Pereira & Althoff III-B.1): enclosure, minimality, degenerate cases, batching."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.geometry.distance import segment_point_distance
from safe_traj.human.occupancy.balls import ball_enclose, capsule_enclose, ce_be_terms, minkowski_sum_balls

TOL = 1e-9
coord = st.floats(-2.0, 2.0, allow_nan=False)
radius = st.floats(0.0, 1.5, allow_nan=False)
vec = st.tuples(coord, coord, coord).map(np.array)


def _seg_dist(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    return float(segment_point_distance(a, b, p[None])[0])


@settings(max_examples=300, deadline=None)
@given(vec, radius, vec, radius)
def test_be_encloses_both_balls_and_is_smallest(p1, r1, p2, r2):
    c, r = ball_enclose(p1, r1, p2, r2)
    # B(p, q) ⊆ B(c, r)  <=>  |c - p| + q <= r
    assert np.linalg.norm(c - p1) + r1 <= r + TOL
    assert np.linalg.norm(c - p2) + r2 <= r + TOL
    # any ball containing both contains the two farthest-apart points of their union (distance
    # |p1 - p2| + r1 + r2 apart) and each ball, so its radius is >= this lower bound
    lower = max(r1, r2, 0.5 * (np.linalg.norm(p1 - p2) + r1 + r2))
    assert r <= lower + TOL


@settings(max_examples=300, deadline=None)
@given(vec, radius, vec, radius)
def test_ce_encloses_both_balls(p1, r1, p2, r2):
    a, b, r = capsule_enclose(p1, r1, p2, r2)
    assert r == max(r1, r2)
    # B(p, q) ⊆ segment(a, b) ⊕ B(r)  <=>  dist(p, segment) + q <= r
    assert _seg_dist(a, b, p1) + r1 <= r + TOL
    assert _seg_dist(a, b, p2) + r2 <= r + TOL


@settings(max_examples=100, deadline=None)
@given(vec, radius, vec, radius, st.integers(0, 2**31 - 1))
def test_sampled_points_of_both_balls_are_inside(p1, r1, p2, r2, seed):
    rng = np.random.default_rng(seed)
    c, rb = ball_enclose(p1, r1, p2, r2)
    a, b, rc = capsule_enclose(p1, r1, p2, r2)
    for p, q in ((p1, r1), (p2, r2)):
        d = rng.normal(size=(50, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        pts = p + d * q * rng.random((50, 1)) ** (1 / 3)
        assert np.all(np.linalg.norm(pts - c, axis=1) <= rb + TOL)
        assert np.all(segment_point_distance(a, b, pts) <= rc + TOL)
    # the segment between any point of ball 1 and any point of ball 2 (convex hull) is inside CE
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    x1, x2 = p1 + u * r1, p2 - u * r2
    seg = x1 + np.linspace(0, 1, 11)[:, None] * (x2 - x1)
    assert np.all(segment_point_distance(a, b, seg) <= rc + TOL)


def test_equal_centres_give_the_larger_ball():
    p = np.array([0.3, -0.2, 1.0])
    c, r = ball_enclose(p, 0.2, p, 0.5)
    assert np.allclose(c, p) and r == 0.5
    a, b, rc = capsule_enclose(p, 0.2, p, 0.5)
    assert np.allclose(a, p) and np.allclose(b, p) and rc == 0.5
    c, r = ball_enclose(p, 0.0, p, 0.0)  # two points that coincide
    assert np.allclose(c, p) and r == 0.0


def test_ball_inside_the_other_gives_the_larger_ball():
    big, small = np.zeros(3), np.array([0.1, 0.0, 0.0])
    for args in ((big, 1.0, small, 0.3), (small, 0.3, big, 1.0)):
        c, r = ball_enclose(*args)
        assert np.allclose(c, big) and np.isclose(r, 1.0)
        a, b, rc = capsule_enclose(*args)
        assert np.allclose(a, big) and np.allclose(b, big) and rc == 1.0


def test_disjoint_equal_balls():
    p1, p2 = np.zeros(3), np.array([2.0, 0.0, 0.0])
    c, r = ball_enclose(p1, 0.5, p2, 0.5)
    assert np.allclose(c, [1.0, 0, 0]) and np.isclose(r, 1.5)
    a, b, rc = capsule_enclose(p1, 0.5, p2, 0.5)
    assert {tuple(a), tuple(b)} == {tuple(p1), tuple(p2)} and rc == 0.5


def test_ce_pulls_the_small_end_in_by_the_radius_difference():
    # Pereira: p_k = p_j + x/|x| * (r_i - r_j)
    p_i, p_k, r_i, r_j, alpha = ce_be_terms(np.zeros(3), 1.0, np.array([3.0, 0, 0]), 0.25)
    assert np.allclose(p_i, 0) and np.allclose(p_k, [2.25, 0, 0]) and r_i == 1.0 and r_j == 0.25
    assert alpha == 3.0


def test_vectorised_equals_elementwise():
    rng = np.random.default_rng(3)
    p1, p2 = rng.normal(size=(7, 5, 3)), rng.normal(size=(7, 5, 3))
    r1, r2 = rng.random((7, 5)), rng.random((7, 5))
    r2[0, 0] = r1[0, 0]  # a tie
    p2[1, 1] = p1[1, 1]  # equal centres
    c, r = ball_enclose(p1, r1, p2, r2)
    a, b, rc = capsule_enclose(p1, r1, p2, r2)
    for i in range(7):
        for j in range(5):
            ci, ri = ball_enclose(p1[i, j], r1[i, j], p2[i, j], r2[i, j])
            ai, bi, rci = capsule_enclose(p1[i, j], r1[i, j], p2[i, j], r2[i, j])
            assert np.allclose(c[i, j], ci) and np.isclose(r[i, j], ri)
            assert np.allclose(a[i, j], ai) and np.allclose(b[i, j], bi) and np.isclose(rc[i, j], rci)


def test_minkowski_sum_of_balls():
    c, r = minkowski_sum_balls(np.ones(3), 0.1, np.array([1.0, 0, 0]), 0.2)
    assert np.allclose(c, [2, 1, 1]) and np.isclose(r, 0.3)
