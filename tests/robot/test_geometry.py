"""Obstacle type and distance claims: SweptVolume validates its input; coal distances to a
volume equal the exact sphere-swept distance (convex hull included, degenerate sets too);
the exact numpy geometry used for verification agrees with brute-force sampling."""

from __future__ import annotations

import coal
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from safe_traj.errors import InputError
from safe_traj.geometry.distance import (
    LinkShapes,
    VolumeShape,
    capsule_volume_distance,
    point_hull_distance,
    segment_segment_distance,
    segment_transform,
)
from safe_traj.geometry.volume import SweptVolume

coords = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


def test_volume_validation():
    with pytest.raises(InputError, match="shape"):
        SweptVolume(np.zeros((3, 2)), 0.1)
    with pytest.raises(InputError, match="empty"):
        SweptVolume(np.zeros((0, 3)), 0.1)
    with pytest.raises(InputError, match="non-finite"):
        SweptVolume(np.array([[0, 0, np.nan]]), 0.1)
    with pytest.raises(InputError, match="radius"):
        SweptVolume(np.zeros((1, 3)), -1.0)
    with pytest.raises(InputError, match="radius"):
        SweptVolume(np.zeros((1, 3)), np.inf)
    v = SweptVolume(np.zeros((4, 3)), 0.0, part="p", model="m")  # coincident vertices merge
    assert v.n_vertices == 1 and v.label == "m/p"
    assert not v.vertices.flags.writeable


def _brute_distance(link_a, link_b, r_link, verts, r_vol, n=60):
    """Separation of capsule and sphere-swept hull by dense sampling of the link axis."""
    s = np.linspace(0, 1, n)
    pts = link_a + s[:, None] * (link_b - link_a)
    return point_hull_distance(pts, verts).min() - r_link - r_vol


@settings(max_examples=60, deadline=None)
@given(k=st.integers(1, 40), seed=st.integers(0, 2**31 - 1), r_vol=st.floats(0.0, 0.3), r_link=st.floats(0.0, 0.2),
       flat=st.sampled_from(["full", "planar", "line"]))
def test_coal_distance_equals_exact_distance(k, seed, r_vol, r_link, flat):
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(k, 3)) * 0.3
    if flat == "planar":
        V[:, 2] = 0.1
    elif flat == "line":
        V = np.outer(rng.normal(size=k), [0.3, 0.2, 0.1])
    vol = SweptVolume(V, r_vol)
    shape = VolumeShape(vol)
    a = rng.normal(size=3) * 1.5
    b = a + rng.normal(size=3) * 0.4
    _, L = segment_transform(a, b)
    links = LinkShapes(np.array([r_link]), np.array([L]))
    tf, _ = segment_transform(a, b)
    d = capsule_volume_distance(links, 0, tf, shape)
    exact = _brute_distance(a, b, r_link, vol.vertices, r_vol, n=400)
    if exact > 1e-3:  # separated: coal is exact up to GJK tolerance; sampling overestimates slightly
        assert d <= exact + 1e-6
        assert d >= exact - 5e-3
    else:
        assert d <= 1e-3


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(3, 30))
def test_point_hull_distance_matches_sampling(seed, k):
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(k, 3))
    P = rng.normal(size=(20, 3)) * 2
    d = point_hull_distance(P, V)
    # random convex combinations are inside (distance 0) and never closer than the exact distance
    lam = rng.dirichlet(np.ones(k), size=500)
    inner = lam @ V
    np.testing.assert_allclose(point_hull_distance(inner, V), 0.0, atol=1e-9)
    from scipy.spatial.distance import cdist

    assert np.all(d <= cdist(P, inner).min(axis=1) + 1e-9)
    # and the exact distance is attained by some point of the hull: compare with coal
    shape = VolumeShape(SweptVolume(V, 0.0))
    for p, dp in zip(P, d):
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        dc = coal.distance(coal.Sphere(0.0), coal.Transform3s(np.eye(3), p), shape.geometry, shape.transform, req, res)
        assert abs(max(dc, 0.0) - dp) < 1e-6


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, (4, 3), elements=coords))
def test_segment_segment_distance_matches_sampling(P):
    p1, q1, p2, q2 = P
    d = float(segment_segment_distance(p1, q1, p2, q2))
    s = np.linspace(0, 1, 401)
    A = p1 + s[:, None] * (q1 - p1)
    B = p2 + s[:, None] * (q2 - p2)
    from scipy.spatial.distance import cdist

    brute = cdist(A, B).min()
    assert d <= brute + 1e-9
    assert brute - d <= 0.02 * (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) + 1e-9


def test_volume_contains_is_exact_on_simple_shapes():
    ball = SweptVolume.ball([0, 0, 0], 0.5)
    assert ball.contains(np.array([[0.5, 0, 0]]))[0] and not ball.contains(np.array([[0.51, 0, 0]]))[0]
    cap = SweptVolume.capsule([0, 0, 0], [1, 0, 0], 0.1)
    assert cap.contains(np.array([[0.5, 0.1, 0]]))[0] and not cap.contains(np.array([[1.11, 0, 0]]))[0]
    cube = SweptVolume(np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float), 0.2)
    inside = cube.contains(np.array([[0.5, 0.5, 0.5], [1.2, 0.5, 0.5], [1.0 + 0.2 / np.sqrt(2) - 1e-6, 1.0 + 0.2 / np.sqrt(2) - 1e-6, 0.5]]))
    assert inside.tolist() == [True, True, True]
    assert not cube.contains(np.array([[1.21, 0.5, 0.5]]))[0]


def test_hull_with_more_than_32_extreme_vertices(rng):
    """Above 32 points coal needs hull faces (neighbours); the faces path must stay exact."""
    P = rng.normal(size=(100, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)  # every point is a hull vertex
    vol = SweptVolume(P * 0.3 + [1.0, 0.0, 0.0], 0.05)
    shape = VolumeShape(vol)
    for _ in range(30):
        a = rng.normal(size=3) * 1.5
        b = a + rng.normal(size=3) * 0.3
        tf, L = segment_transform(a, b)
        links = LinkShapes(np.array([0.04]), np.array([L]))
        d = capsule_volume_distance(links, 0, tf, shape)
        exact = _brute_distance(a, b, 0.04, vol.vertices, 0.05, n=800)
        if exact > 1e-3:
            assert exact - 2e-3 <= d <= exact + 1e-6
