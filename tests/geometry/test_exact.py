"""geometry.exact against brute force: dense sampling of the segments, no shared formula."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.geometry.exact import points_segments_distance, segments_flat_hull_distance, sight_lines_blocked

S = np.linspace(0.0, 1.0, 1201)


def _sampled_segment_distance(p1, q1, p2, q2):
    """min over dense samples of segment 1 of the exact point-to-segment-2 distance (an upper
    bound that converges from above; the step error is <= |q1 - p1| / 1200)."""
    a = p1 + S[:, None] * (q1 - p1)
    ab = q2 - p2
    L2 = ab @ ab
    t = np.clip(((a - p2) @ ab) / L2, 0, 1) if L2 > 0 else np.zeros(len(S))
    return float(np.min(np.linalg.norm(a - (p2 + t[:, None] * ab), axis=1)))


def test_point_segment_distance_broadcasts_and_matches_sampling(rng):
    p = rng.normal(size=(4, 5, 3))
    a = rng.normal(size=(1, 5, 3))
    b = a.copy()
    b[0, 1:] += rng.normal(size=(4, 3))  # segment 0 has zero length
    d = points_segments_distance(p, a, b)
    assert d.shape == (4, 5)
    for i in range(4):
        for j in range(5):
            seg = a[0, j] + S[:, None] * (b[0, j] - a[0, j])
            assert d[i, j] == pytest.approx(np.min(np.linalg.norm(seg - p[i, j], axis=1)), abs=2e-3)
            assert d[i, j] <= np.min(np.linalg.norm(seg - p[i, j], axis=1)) + 1e-12


def test_sight_lines_include_zero_length_capsules_and_degenerate_lines(rng):
    """The case the sensors' former copy got wrong: a ball (zero-length capsule) on the line."""
    origin = np.zeros(3)
    targets = np.array([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    ball = np.array([[[1.0, 0.05, 0.0], [1.0, 0.05, 0.0]]])
    got = sight_lines_blocked(origin, targets, ball, np.array([0.1]))
    assert got.tolist() == [True, False, False]
    for _ in range(200):
        o = rng.normal(size=3)
        T = rng.normal(size=(4, 3))
        seg = rng.normal(size=(3, 2, 3))
        seg[0, 1] = seg[0, 0]  # a ball
        r = rng.uniform(0.1, 1.0, size=3)
        got = sight_lines_blocked(o, T, seg, r)
        for k in range(4):
            d = [_sampled_segment_distance(o, T[k], seg[j, 0], seg[j, 1]) for j in range(3)]
            margin = min(abs(dj - rj) for dj, rj in zip(d, r))
            if margin > 5e-3:  # away from the boundary, the sampled answer is decisive
                assert got[k] == any(dj < rj for dj, rj in zip(d, r))


def test_segments_to_flat_hulls_match_sampling(rng):
    for k in (1, 2, 3, 4):
        V = rng.normal(size=(k, 3))
        if k == 4:  # coplanar convex quad
            ang = np.sort(rng.uniform(0, 2 * np.pi, 4))
            V = np.stack([np.cos(ang), np.sin(ang), np.zeros(4)], axis=1) * 0.5
        p, q = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
        d = segments_flat_hull_distance(p, q, V)
        # sample the hull (barycentric combinations of the vertices) and the segments
        w = rng.dirichlet(np.ones(k), size=4000) if k > 1 else np.ones((1, 1))
        H = w @ V
        for i in range(6):
            seg = p[i] + S[::10, None] * (q[i] - p[i])
            ref = np.min(np.linalg.norm(seg[:, None, :] - H[None], axis=2))
            assert d[i] <= ref + 1e-9  # exact distance never exceeds a sampled pair
            assert d[i] == pytest.approx(ref, abs=0.08)
