"""Metrics and bound helpers of issue 12: the zonotope norm bound used by the sound error bound,
the per-tick occupancy growth, the error/bound ratios, sensor presets and the warm-up."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fusion_sim_helpers import make_tracker
from safe_traj.errors import ConfigurationError
from safe_traj.sim.motion import arm_waving
from safe_traj.sim.scenario import SENSOR_RIGS
from safe_traj.sim.sensors import RIG_PRESETS, SENSOR_PRESETS, HeldAtStart, SensorRig, looking_at, rig_device_fields, warm_up
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.fusion.bounds import zonotope_norm_bound
from safe_traj.human.fusion.quality import BoundRatioLog, bound_ratios
from safe_traj.human.model import HumanModel
from safe_traj.human.occupancy.growth import occupancy_growth, volume_growth
from safe_traj.human.state import HumanEstimate


@pytest.mark.parametrize("seed", range(6))
def test_zonotope_norm_bound_against_vertex_enumeration(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 11))
    G = rng.normal(size=(n, 3)) * rng.uniform(0.01, 1.0, (n, 1))
    if seed == 0:
        G[:] = G[0]  # all aligned: the triangle sum is exact
    true = max(np.linalg.norm(np.array(s) @ G) for s in itertools.product((-1.0, 1.0), repeat=n))
    b = float(zonotope_norm_bound(G[None])[0])
    assert b >= true - 1e-12
    assert b <= true / math.cos(math.sqrt(2) / 8) + 1e-12


def test_volume_growth_against_sampling():
    rng = np.random.default_rng(1)
    for _ in range(20):
        old = SweptVolume(rng.normal(size=(6, 3)) * 0.2, float(rng.uniform(0.05, 0.2)), part="p", model="m", group="g")
        new = SweptVolume(old.vertices + rng.normal(size=3) * 0.05 + rng.normal(size=(6, 3)) * 0.02,
                          float(old.radius + rng.normal() * 0.02), part="p", model="m", group="g")
        g = volume_growth(new, old)
        # sample points of the new volume (vertex + ball direction) and measure how far outside the old one
        from safe_traj.geometry.distance import point_hull_distance

        d = rng.normal(size=(4000, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        pts = new.vertices[rng.integers(0, 6, 4000)] + new.radius * d
        outside = np.maximum(point_hull_distance(pts, old.vertices) - old.radius, 0.0)
        assert outside.max() <= g + 1e-9
        assert outside.max() >= g - 0.01  # nearly attained (sampled)
    assert occupancy_growth([new], [SweptVolume(new.vertices, new.radius, part="p", model="m", group="other")]) == 0.0
    assert occupancy_growth([new], [new]) == 0.0


def test_bound_ratios_and_log():
    hm = HumanModel()
    e = HumanEstimate.from_joint_state(hm, np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0], np.zeros(12),
                                       position_error_bound=0.1, velocity_error_bound=0.2)
    tp = e.points + np.array([0.05, 0.0, 0.0])
    tv = e.point_velocities + np.array([0.0, 0.3, 0.0])
    rp, rv = bound_ratios(e, tp, tv)
    np.testing.assert_allclose(rp, 0.5)
    np.testing.assert_allclose(rv, 1.5)
    log = BoundRatioLog()
    log.add(rp, rv)
    log.add(*bound_ratios(e, e.points, None))
    s = log.summary()
    assert s["position_max_ratio"] == pytest.approx(0.5) and s["velocity_max_ratio"] == pytest.approx(1.5)
    assert s["position_inside_fraction"] == 1.0 and s["velocity_inside_fraction"] == 0.0


def test_presets_documented_and_selectable():
    assert set(SENSOR_RIGS) == set(RIG_PRESETS) | {"custom"}
    paper = rig_device_fields("paper_rig", 3)
    assert [p["range_max"] for p in paper] == [4.0, 3.5, 4.0]  # Kinect v1, Xtion, Kinect v1
    assert all(p["rate_hz"] == 30.0 for p in paper)
    assert SENSOR_PRESETS["mocap"]["rate_hz"] >= 100 and SENSOR_PRESETS["mocap"]["noise_m"] <= 0.001
    with pytest.raises(ConfigurationError):
        rig_device_fields("kinect_v9", 2)


def test_warm_up_converges_before_the_cycle_and_the_person_is_held():
    motion = arm_waving()
    held = HeldAtStart(motion)
    np.testing.assert_array_equal(held.points(-1.0), motion.points(0.0))
    specs = [looking_at((3.9, -1.3, 2.0), (1.5, 0.0, 1.2), phase_s=0.0, **rig_device_fields("paper_rig", 2)[0]),
             looking_at((1.5, 3.0, 2.0), (1.5, 0.0, 1.2), phase_s=0.017, **rig_device_fields("paper_rig", 2)[1])]
    rig = SensorRig(specs, seed=2, start_s=-3.0)
    tracker = make_tracker(2)
    assert not tracker.converged()
    w = warm_up(tracker, rig, [motion], -3.0, 0.004)
    assert w is not None and 0.0 < w < 3.0
    assert tracker.converged()


def test_person_entering_late_is_enclosed_by_the_positions_only_alternative():
    """A track that starts while the robot works has an uncertain velocity for a while; the
    occupancy then offers the positions-only sweep (radius = Table 2 + position bound) instead of
    a ball of velocity-bound x t_b: the new person does not blow the cell's occupancy up."""
    from safe_traj.sim.sensors import default_two_sensor_rig
    from safe_traj.human.occupancy.ragaglia import RagagliaPredictor

    inner = arm_waving()

    class Late:
        def points(self, t):
            return inner.points(t) if t >= 1.0 else np.full((9, 3), np.nan)

    rig = default_two_sensor_rig(4)
    tracker = make_tracker(2)
    pred = RagagliaPredictor()
    worst_pos_only, worst_vel = 0.0, 0.0
    for k in range(int(2.0 / 0.004)):
        t = k * 0.004
        for fr in rig.poll(t, Late()):
            tracker.push(fr)
        ests = tracker.step(t)
        if ests and k % 25 == 0:
            vols = pred.predict(ests[0], 0.0, 0.397)
            pos_only = [v.radius for v in vols if v.model == "ragaglia_pos"]
            vel = [v.radius for v in vols if v.model == "ragaglia"]
            if float(np.max(ests[0].velocity_error())) * 0.397 > 0.5:
                assert pos_only, "a very uncertain velocity must come with the positions-only alternative"
            if pos_only:
                worst_pos_only = max(worst_pos_only, max(pos_only))
            worst_vel = max(worst_vel, max(vel))
    assert tracker.tracks and worst_vel > 0.8  # the velocity variant alone would be a huge ball
    # 0.70 m at the first estimate (one frame's IK noise, counted once since issue 12: the start
    # frame no longer enters the filter a second time) against 2.4 m for the velocity ball
    assert worst_pos_only < 0.75 and worst_pos_only < worst_vel / 3.0
