"""Union volume by Monte Carlo: known volumes within the stated (Hoeffding) bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safe_traj.errors import InputError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.occupancy.measure import exact_volume, union_volume, union_volume_arrays


def _ball(c, r):
    return SweptVolume.ball(np.asarray(c, float), r)


def test_exact_ball_and_capsule():
    assert math.isclose(exact_volume(_ball([0, 0, 0], 0.5)), 4 / 3 * math.pi * 0.125)
    cap = SweptVolume.capsule(np.zeros(3), np.array([0, 0, 2.0]), 0.1)
    assert math.isclose(exact_volume(cap), math.pi * 0.01 * 2 + 4 / 3 * math.pi * 0.001)
    assert union_volume([cap]).half_width == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_known_unions_within_the_stated_bound(seed):
    r = 0.3
    ball = 4 / 3 * math.pi * r**3
    cap = SweptVolume.capsule(np.zeros(3), np.array([1.0, 0, 0]), r)
    cases = [
        ([_ball([0, 0, 0], r), _ball([5, 0, 0], r)], 2 * ball),  # disjoint
        ([_ball([0, 0, 0], r), _ball([0, 0, 0], r)], ball),  # identical
        ([cap, _ball([0.5, 0, 0], 0.1)], exact_volume(cap)),  # one inside the other
        # two balls overlapping by a lens: 2 V - lens(d), d = r
        ([_ball([0, 0, 0], r), _ball([r, 0, 0], r)], 2 * ball - math.pi * (4 * r + r) * (2 * r - r) ** 2 / 12),
    ]
    for vols, truth in cases:
        est = union_volume(vols, n_samples=60_000, confidence=0.99, rng=seed)
        lo, hi = est.interval
        assert lo <= truth <= hi, (est, truth)
        assert est.half_width < 0.1 * est.box_volume


def test_four_vertex_hull():
    # a unit cube's vertices with radius 0 has volume 1; radius r adds faces, edges and corners
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    r = 0.1
    truth = 1 + 6 * r + 3 * math.pi * r**2 + 4 / 3 * math.pi * r**3  # Steiner formula for a cube
    est = union_volume([SweptVolume(v, r)], n_samples=40_000, rng=1)
    lo, hi = est.interval
    assert lo <= truth <= hi


def test_coverage_of_the_bound():
    """Over repeated runs the interval contains the truth at least at the stated rate."""
    vols = [_ball([0, 0, 0], 0.3), _ball([0.4, 0, 0], 0.2)]
    ref = union_volume(vols, n_samples=400_000, rng=123).volume
    hits = 0
    for s in range(40):
        lo, hi = union_volume(vols, n_samples=5_000, confidence=0.9, rng=s).interval
        hits += lo <= ref <= hi
    assert hits >= 34  # 90 % nominal; Hoeffding is conservative


def test_arrays_form_and_bad_input():
    V = np.zeros((2, 4, 3))
    V[1] += 3.0
    est = union_volume_arrays(V, np.array([0.2, 0.2]), n_samples=50_000, rng=0)
    truth = 2 * 4 / 3 * math.pi * 0.008
    assert est.interval[0] <= truth <= est.interval[1]
    with pytest.raises(InputError):
        union_volume_arrays(V, np.array([0.2]))
    with pytest.raises(InputError):
        union_volume_arrays(V, np.array([0.2, -1.0]))


def test_fast_point_in_volume_equals_exact_distance():
    from safe_traj.geometry.distance import point_hull_distance
    from safe_traj.human.occupancy.measure import points_in_volume

    rng = np.random.default_rng(4)
    for k in (1, 2, 3, 5, 12):
        v = rng.normal(scale=0.3, size=(k, 3))
        r = float(rng.uniform(0.0, 0.3))
        pts = rng.normal(scale=0.6, size=(3000, 3))
        np.testing.assert_array_equal(points_in_volume(pts, v, r), point_hull_distance(pts, v) <= r)


def test_subset_volume_from_the_same_samples():
    V = np.zeros((2, 1, 3))
    V[1] += 3.0
    full, sub = union_volume_arrays(V, np.array([0.2, 0.3]), n_samples=50_000, rng=0, subset=[1])
    assert full.interval[0] <= 4 / 3 * math.pi * (0.008 + 0.027) <= full.interval[1]
    assert sub.interval[0] <= 4 / 3 * math.pi * 0.027 <= sub.interval[1]
