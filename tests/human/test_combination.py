"""Intersection of models: the max over alternatives' distances lower-bounds the true distance."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import point_hull_distance, segment_point_distance, segment_segment_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.model import POINTS
from safe_traj.human.occupancy.cartesian import (
    CARTESIAN_PART_POINT_NAMES, PARTS, THORAX_POINTS, CartesianParameters, CartesianPredictor,
    PointLimits,
)
from safe_traj.human.occupancy.combination import (
    CombinedPredictor, alternatives, segment_volume_distance, tightest_distances,
)
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from tests.human.occupancy_helpers import in_ball, make_estimate, nominal_points, simulate, volume_excess

IDX = {p: i for i, p in enumerate(POINTS)}


def _random_volume(rng: np.random.Generator, k: int) -> SweptVolume:
    return SweptVolume(rng.normal(scale=0.3, size=(k, 3)), float(rng.uniform(0.05, 0.5)))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 4))
def test_points_in_all_alternatives_are_at_least_the_max_distance_away(seed, k1, k2):
    """Generic form: any point inside V1 ∩ V2 is at least max(d(S, V1), d(S, V2)) from a
    segment S (so a body inside every alternative is too)."""
    rng = np.random.default_rng(seed)
    v1, v2 = _random_volume(rng, k1), _random_volume(rng, k2)
    c, r = v1.bounding_sphere()
    pts = c + in_ball(rng, (4000,), r)
    inside = v1.contains(pts) & v2.contains(pts)
    pts = pts[inside]
    for _ in range(5):
        a, b = rng.normal(scale=1.0, size=(2, 3))
        bound = max(segment_volume_distance(a, b, v1), segment_volume_distance(a, b, v2))
        if len(pts):
            assert segment_point_distance(a, b, pts).min() >= bound - 1e-9


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_true_body_is_farther_than_every_models_distance(seed):
    """The product claim: true body inside each model (admissible motion) => distance from any
    robot segment to each true body part >= max over models of the distance to that model's
    volume for the part, which is what ``tightest_distances`` returns."""
    rng = np.random.default_rng(seed)
    lims = {p: PointLimits(float(rng.uniform(1.0, 3.0)), float(rng.uniform(5.0, 40.0))) for p in POINTS}
    params = CartesianParameters(**lims)
    y0 = nominal_points() + rng.normal(scale=0.05, size=(9, 3))
    v0 = in_ball(rng, (9,), params.v_max_array())
    t_a, t_b = 0.0, float(rng.uniform(0.02, 0.15))
    est = make_estimate(y0, v0)
    # acc and vel: the simulated points move independently with bounded acceleration and speed,
    # which is their premise (pos additionally assumes rigid arm lengths, tested elsewhere)
    vols = CombinedPredictor([CartesianPredictor(params, models=("acc",)),
                              CartesianPredictor(params, models=("vel",))]).predict(est, t_a, t_b)
    _, traj = simulate(rng, y0, v0, params.a_max_array(), params.v_max_array(), t_b, steps=60)
    true = traj[-1]
    links = rng.normal(scale=0.6, size=(6, 2, 3)) + y0.mean(axis=0)
    best = tightest_distances(vols, links, 0.05)
    assert set(best) == {f"h0/{p}" for p in PARTS}
    for part in PARTS:
        names = THORAX_POINTS if part == "thorax" else CARTESIAN_PART_POINT_NAMES[part]
        body = true[[IDX[n] for n in names]]
        thick = {"head": params.head_radius, "thorax": params.thorax_radius}.get(
            part, params.hand_radius if part.endswith("hand") else params.arm_radius)
        members = [v for v in vols if v.group == f"h0/{part}"]
        assert len(members) >= 2  # alternatives from several models
        for m in members:  # the premise: the true part is inside every alternative
            assert volume_excess(m, body, thick) <= 1e-9
        dist, chosen = best[f"h0/{part}"]
        for li, (a, b) in enumerate(links):
            if len(body) == 2:
                true_d = float(segment_segment_distance(a, b, body[0], body[1])) - thick - 0.05
            else:
                true_d = segment_volume_distance(a, b, SweptVolume(body, thick)) - 0.05
            assert max(true_d, 0.0) >= dist[li] - 1e-9
            per_model = [max(segment_volume_distance(a, b, m) - 0.05, 0.0) for m in members]
            assert np.isclose(dist[li], max(per_model))
            assert chosen[li] in members


def test_max_is_tighter_than_any_single_model_somewhere():
    """The combination is useful: for some link the farthest alternative is not always the
    same model (acc wins near, pos far, ...)."""
    est = make_estimate(nominal_points(), np.full((9, 3), 1.5))
    vols = CombinedPredictor([CartesianPredictor(), Iso13855Predictor()]).predict(est, 0.0, 0.3)
    rng = np.random.default_rng(5)
    links = rng.normal(scale=1.5, size=(40, 2, 3)) + nominal_points().mean(axis=0)
    winners = {m.model for _, (d, ch) in tightest_distances(vols, links).items() for m in ch}
    assert len(winners) >= 2


def test_segment_volume_distance_matches_closed_forms():
    rng = np.random.default_rng(2)
    for _ in range(20):
        v = rng.normal(size=(4, 3))
        a, b = rng.normal(scale=3, size=(2, 3))
        vol = SweptVolume(v, 0.1)
        d = segment_volume_distance(a, b, vol)
        s = np.linspace(0, 1, 2001)
        brute = point_hull_distance(a + s[:, None] * (b - a), v).min() - 0.1
        assert d <= max(brute, 0.0) + 1e-9 and d >= max(brute, 0.0) - 1e-5
    cap = SweptVolume.capsule(np.zeros(3), np.array([1.0, 0, 0]), 0.2)
    assert np.isclose(segment_volume_distance(np.array([0.5, 1, -1]), np.array([0.5, 1, 1]), cap), 0.8)


def test_alternatives_grouping_and_bad_input():
    v = [SweptVolume.ball(np.zeros(3), 0.1, group="h0/head"), SweptVolume.ball(np.ones(3), 0.1, group="h0/head"),
         SweptVolume.ball(np.ones(3), 0.1)]
    g = alternatives(v)
    assert len(g["h0/head"]) == 2 and any(k.startswith("#") for k in g)
    with pytest.raises(ConfigurationError):
        CombinedPredictor([])
    with pytest.raises(ConfigurationError):
        CombinedPredictor([object()])
