"""Sweep machinery: sweepLin / sweepRot enclosures, degenerate hulls, segment enclosure."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import InputError
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.sweep import (
    SweptSet, arc_subdivision, hull_vertices, rotation_levels, segment_enclosure, sweep_lin, sweep_rot,
    sweep_rot_enclosure, sweep_rot_labeled,
)


# Spans are 0 or >= 1 mrad: for sub-microradian arcs the enclosing triangles are slivers of
# machine-precision thickness and the distance oracle (Qhull-based) itself fails on them.


def _rot(axis: np.ndarray, phi: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(phi) * K + (1 - np.cos(phi)) * K @ K


def _random_convex_samples(rng, P, n):
    w = rng.dirichlet(np.ones(len(P)), size=n)
    return np.vstack([P, w @ P])


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.just(0.0) | st.floats(1e-3, 2 * np.pi), st.floats(-np.pi, np.pi),
       st.sampled_from([np.pi / 8, np.pi / 4, np.pi / 2, 3.0]), st.sampled_from([0.0, 1e-3, 1e-2]))
def test_sweep_rot_encloses_rotated_convex_set(seed: int, span: float, lo: float, max_arc: float, sag: float) -> None:
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(int(rng.integers(1, 6)), 3))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    origin = rng.normal(size=3)
    V, extra = sweep_rot_enclosure(P, axis, origin, lo, lo + span, max_arc, sag)
    assert extra <= sag + 1e-15
    samples = _random_convex_samples(rng, P, 30)
    for phi in np.linspace(lo, lo + span, 41):
        Q = origin + (samples - origin) @ _rot(axis, phi).T
        assert np.all(point_hull_distance(Q, V) <= extra + 1e-9)


def test_triangle_is_the_tangent_construction() -> None:
    # one unit-radius point about z by [0, pi/2]: arc end points and apex at (1, 1) (tangent intersection)
    V = sweep_rot(np.array([[1.0, 0, 0]]), np.array([0, 0, 1.0]), np.zeros(3), 0.0, np.pi / 2, max_arc=3.0)
    assert np.allclose(sorted(map(tuple, np.round(V, 12))), sorted([(1, 0, 0), (0, 1, 0), (1, 1, 0)]))
    assert arc_subdivision(np.pi, np.pi / 4) == 4
    assert arc_subdivision(0.0) == 1
    with pytest.raises(InputError):
        arc_subdivision(1.0, np.pi)  # the triangle of an arc >= pi does not enclose it
    with pytest.raises(InputError):
        sweep_rot(np.zeros((1, 3)), np.array([0, 0, 1.0]), np.zeros(3), 1.0, 0.0)


def test_sweep_lin_exact() -> None:
    P = np.array([[0.0, 0, 0], [1, 0, 0]])
    V = sweep_lin(P, np.array([0, 1.0, 0]), -1.0, 2.0)
    assert np.allclose(point_hull_distance(np.array([[0.5, 2.0, 0], [0.5, -1.0, 0], [0.5, 0.5, 0]]), V), 0)
    assert point_hull_distance(np.array([[0.5, 2.1, 0]]), V)[0] == pytest.approx(0.1)


@pytest.mark.parametrize("jitter", [False, True])
@pytest.mark.parametrize("kind", ["point", "repeated", "collinear", "coplanar", "thin", "full", "arcs"])
def test_hull_vertices_degenerate_sets(kind: str, jitter: bool) -> None:
    rng = np.random.default_rng(1)
    if kind == "point":
        P = np.tile([[1.0, 2, 3]], (7, 1))
    elif kind == "repeated":
        P = np.repeat(rng.normal(size=(3, 3)), 4, axis=0)
    elif kind == "collinear":
        P = np.outer(rng.uniform(-1, 1, 20), [1.0, 2, 3])
    elif kind == "coplanar":
        P = np.column_stack([rng.normal(size=(30, 2)), np.zeros(30)]) @ _rot(np.array([1.0, 1, 0]), 0.7).T
    elif kind == "thin":
        P = np.column_stack([rng.normal(size=(30, 2)), 1e-12 * rng.normal(size=30)])
    elif kind == "arcs":  # co-circular, structured: what the sweeps produce
        P = sweep_rot(rng.normal(size=(3, 3)), np.array([0, 0, 1.0]), np.zeros(3), 0.0, 2.0, np.pi / 8)
        P = sweep_rot(P, np.array([1.0, 0, 0]), np.ones(3), -0.3, 0.4, np.pi / 8)
    else:
        P = rng.normal(size=(40, 3))
    V, slack = hull_vertices(P, jitter=jitter)
    assert len(V) <= len(P) and slack < 1e-9
    assert np.all(point_hull_distance(P, V) <= slack + 1e-12)
    # vertices are input points
    assert all(np.any(np.all(np.isclose(P, v), axis=1)) for v in V)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_segment_enclosure(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P = np.column_stack([rng.normal(size=(12, 2)) * [1.0, 0.1], np.zeros(12)])
    a, b, r = segment_enclosure(P)
    assert np.all(point_hull_distance(P, np.stack([a, b])) <= r + 1e-12)


def test_swept_set_accumulates_slack_and_hulls() -> None:
    s = SweptSet(np.array([[1.0, 0, 0], [2.0, 0, 0.5]]), hull_threshold=8)
    s.rot(np.array([0, 0, 1.0]), np.zeros(3), 0.0, 0.01, sagitta_tol=1e-3)
    assert 0 < s.slack <= 1e-3
    s.translate_enclosed(np.array([[0, 0, 0], [0.1, 0.001, 0], [0.2, 0, 0]]), max_radius=0.01)
    V, slack = s.finish()
    assert slack == pytest.approx(s.slack) and len(V) <= 8


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.just(0.0) | st.floats(1e-3, 2.0), st.sampled_from([0.0, 5e-3]))
def test_labeled_sweep_encloses_each_set(seed: int, span: float, sag: float) -> None:
    from safe_traj.geometry.sweep import sweep_rot_labeled

    rng = np.random.default_rng(seed)
    sets = [rng.normal(size=(int(rng.integers(1, 5)), 3)) for _ in range(3)]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    origin = sets[0][0] if rng.uniform() < 0.3 else rng.normal(size=3)  # sometimes a point on the axis
    lo = rng.uniform(-1, 1)
    P = np.vstack(sets)
    lab = np.repeat(np.arange(3), [len(s) for s in sets])
    V, vl, extra = sweep_rot_labeled(P, lab, 3, axis, origin, lo, lo + span, np.pi / 4, sag)
    for k, S in enumerate(sets):
        samples = _random_convex_samples(rng, S, 20)
        for phi in np.linspace(lo, lo + span, 21):
            Q = origin + (samples - origin) @ _rot(axis, phi).T
            assert np.all(point_hull_distance(Q, V[vl == k]) <= extra[k] + 1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.just(0.0) | st.floats(1e-3, 2 * np.pi), st.floats(-np.pi, np.pi),
       st.sampled_from([np.pi / 8, np.pi / 4, 3.0]), st.sampled_from([0.0, 1e-3, 5e-3, 5e-2]))
def test_rotation_levels_enclose_and_match_the_labeled_sweep(seed: int, span: float, lo: float, max_arc: float,
                                                              sag: float) -> None:
    """The level maps of a rotational sweep: applied to the points they give the same points as
    :func:`sweep_rot_labeled`, and their hull plus ``r_perp * f`` encloses every rotated point
    of the convex hull."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(int(rng.integers(1, 6)), 3))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    origin = rng.normal(size=3)
    r = P - origin
    perp = r - np.outer(r @ axis, axis)
    r_max = float(np.sqrt((perp**2).sum(axis=1).max()))
    A, f = rotation_levels(axis, lo, lo + span, r_max, max_arc, sag)
    assert 0.0 <= f and r_max * f <= sag + 1e-15
    V = (origin + np.einsum("lij,nj->nli", A, r)).reshape(-1, 3)
    W, _, extra = sweep_rot_labeled(P, np.zeros(len(P), dtype=int), 1, axis, origin, lo, lo + span, max_arc, sag)
    if not (span == 0.0 and lo == 0.0):  # the labeled sweep skips the identity
        assert V.shape == W.shape and np.allclose(np.sort(V, axis=0), np.sort(W, axis=0))
        assert extra[0] == pytest.approx(r_max * f, abs=1e-15)
    samples = _random_convex_samples(rng, P, 30)
    for phi in np.linspace(lo, lo + span, 41):
        Q = origin + (samples - origin) @ _rot(axis, phi).T
        assert np.all(point_hull_distance(Q, V) <= r_max * f + 1e-9)
