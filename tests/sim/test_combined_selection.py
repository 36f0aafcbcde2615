"""`combined` (issue 13): the Cartesian hands merge into the forearm alternatives, and the stop
verification gets one member per group (human/occupancy/combination.py, sim/occupancy.py)."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel
from safe_traj.human.occupancy.combination import one_per_group
from safe_traj.human.state import HumanEstimate
from safe_traj.sim.occupancy import OccupancyStage, human_limits, make_predictors

MODEL = HumanModel(HumanDimensions.default())


def _estimate(rng: np.random.Generator) -> HumanEstimate:
    p = np.zeros(N_DOF)
    p[0], p[1], p[2], p[3] = 1.3, 0.0, np.pi, 0.3
    p[4:12] = (0.2, 1.0, 0.1, 2.6, 0.25, 0.25, 0.2, 2.2)
    v = rng.uniform(-0.2, 0.2, N_DOF)
    pts, vel, _ = MODEL.point_kinematics(p, v, np.zeros(N_DOF))
    return HumanEstimate(0.0, 0, p, v, np.zeros(N_DOF), HumanDimensions.default(), pts, vel, np.zeros_like(pts), 0.03, 0.1)


def _inside(points: np.ndarray, vol: SweptVolume) -> bool:
    return bool(np.all(point_hull_distance(points, vol.vertices) <= vol.radius + 1e-9))


def _surface_samples(vol: SweptVolume, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Points of conv(V) ⊕ B(r) on its boundary side: vertex + r * unit direction."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return vol.vertices[rng.integers(0, len(vol.vertices), n)] + vol.radius * u


@pytest.mark.parametrize("seed", range(3))
def test_combined_has_no_mandatory_hand_and_each_forearm_alternative_encloses_its_hand(seed: int) -> None:
    rng = np.random.default_rng(seed)
    est = _estimate(rng)
    (comb,) = make_predictors("combined", human_limits())
    vols = comb.predict(est, 0.0, 0.4)
    groups = {v.group for v in vols}
    assert "h0/r_hand" not in groups and "h0/l_hand" not in groups
    # every group has a member of each model family (ragaglia, the three Cartesian models, js)
    for g in groups:
        assert {v.model for v in vols if v.group == g} >= {"ragaglia", "js"}, g
    # the merged Cartesian forearm of each model encloses that model's own hand ball and forearm
    (cart,) = make_predictors("cartesian", human_limits())
    own = cart.predict(est, 0.0, 0.4)
    for side in ("r", "l"):
        for m in {v.model for v in own}:
            merged = [v for v in vols if v.model == m and v.group == f"h0/{side}_forearm"]
            assert len(merged) == 1
            for part in ("forearm", "hand"):
                for orig in (v for v in own if v.model == m and v.part == f"{side}_{part}"):
                    assert _inside(_surface_samples(orig, rng), merged[0]), (m, part)


def test_one_per_group_keeps_the_smallest_member_and_every_mandatory_volume() -> None:
    big = SweptVolume.ball(np.zeros(3), 0.5, group="h0/head")
    small = SweptVolume.ball(np.ones(3), 0.1, group="h0/head")
    cap = SweptVolume.capsule(np.zeros(3), np.array([1.0, 0, 0]), 0.05, group="h0/thorax")
    free = SweptVolume.ball(np.full(3, 2.0), 0.9)
    out = one_per_group([big, cap, small, free])
    assert out == [cap, small, free]


def test_the_stage_gives_the_controller_one_model_per_group_in_the_union_and_every_slice() -> None:
    rng = np.random.default_rng(4)
    est = _estimate(rng)
    stage = OccupancyStage(make_predictors("combined", human_limits()), horizon=0.4, period=0.02, has_humans=True)
    occ, _ = stage.step(0.0, [est])
    (comb,) = make_predictors("combined", human_limits())
    every = comb.predict(est, 0.0, 0.4)
    assert len(every) > len(occ.volumes)  # the alternatives were there ...
    union = {v.group: v.model for v in occ.volumes}
    assert len(union) == len(occ.volumes) == len({v.group for v in every})  # ... one member per group is left
    for g, m in union.items():  # the smallest bounding box of the group (independent computation)
        box = {v.model: float(np.prod(np.ptp(v.vertices, axis=0) + 2 * v.radius)) for v in every if v.group == g}
        assert box[m] == min(box.values())
    for s in occ.slices:  # the same model per part in every slice: the QP rows and the stop check agree
        assert {v.group: v.model for v in s} == union and len(s) == len(union)


def test_ragaglia_alone_is_unchanged_by_the_selection() -> None:
    rng = np.random.default_rng(5)
    est = _estimate(rng)
    (rag,) = make_predictors("ragaglia", human_limits())
    stage = OccupancyStage([rag], horizon=0.4, period=0.02, has_humans=True)
    occ, _ = stage.step(0.0, [est])
    direct = rag.predict(est, 0.0, 0.4)
    assert [(v.group, v.radius) for v in occ.volumes] == [(v.group, v.radius) for v in direct]
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(occ.volumes, direct))
