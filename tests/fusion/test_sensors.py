"""Simulated depth sensors and ground-truth motion sources (safe_traj.sim.sensors/motion)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.sim.motion import (
    FunctionMotion,
    ReplayMotion,
    arm_waving,
    reach_and_turn,
    replay_from_recording,
    walk_past,
)
from safe_traj.sim.sensors import (
    DepthSensorSpec,
    SensorRig,
    default_two_sensor_rig,
    looking_at,
    segment_point_occlusion,
)
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel, PointIndex

MOTION = reach_and_turn()


def _frames(spec: DepthSensorSpec, t_end: float, seed: int = 0, motion=MOTION, occluders=None):
    rig = SensorRig([spec], seed=seed)
    return rig.poll(t_end, motion, occluders)


def _spec(**kw) -> DepthSensorSpec:
    return looking_at((4.0, 0.0, 1.5), (1.5, 0.0, 1.1), **kw)


def test_deterministic_for_a_seed_and_different_across_seeds():
    a = default_two_sensor_rig(seed=3).poll(2.0, MOTION)
    b = default_two_sensor_rig(seed=3).poll(2.0, MOTION)
    c = default_two_sensor_rig(seed=4).poll(2.0, MOTION)
    assert len(a) == len(b)
    for fa, fb in zip(a, b):
        assert fa.sensor_id == fb.sensor_id and fa.timestamp == fb.timestamp
        np.testing.assert_array_equal(fa.points, fb.points)
        np.testing.assert_array_equal(fa.confidences, fb.confidences)
    assert any(not np.array_equal(fa.points, fc.points) for fa, fc in zip(a, c))


def test_rate_phase_latency():
    spec = _spec(rate_hz=30.0, phase_s=0.01, latency_s=0.05)
    rig = SensorRig([spec], seed=0)
    assert rig.poll(0.059, MOTION) == []  # first capture at 0.01, arrives at 0.06
    first = rig.poll(0.0601, MOTION)
    assert len(first) == 1 and math.isclose(first[0].timestamp, 0.01)
    later = rig.poll(1.06, MOTION)
    ts = np.array([f.timestamp for f in first + later])
    np.testing.assert_allclose(np.diff(ts), 1 / 30, atol=1e-12)
    assert ts[-1] <= 1.06 - 0.05 + 1e-12


def test_noise_statistics_match_spec():
    spec = _spec(noise_m=0.02)
    frames = _frames(spec, 10.0)
    err = np.concatenate([(f.points - MOTION.points(f.timestamp)).ravel() for f in frames])
    assert abs(err.std() - 0.02) < 0.002
    assert abs(err.mean()) < 0.002
    conf = np.concatenate([f.confidences for f in frames])
    assert conf.min() > 0.5  # everything visible from there


def test_points_outside_fov_or_range_get_low_confidence():
    # sensor looking away from the person
    away = looking_at((4.0, 0.0, 1.5), (8.0, 0.0, 1.5))
    assert all(np.all(f.confidences < 0.1) for f in _frames(away, 1.0))
    # too far
    far = looking_at((12.0, 0.0, 1.5), (1.5, 0.0, 1.1))
    assert all(np.all(f.confidences < 0.1) for f in _frames(far, 1.0))
    # narrow vertical FOV aimed at the hip: the head is out of view, the hip in view
    narrow = looking_at((4.0, 0.0, 0.9), (1.5, 0.0, 0.93), fov_v=math.radians(6.0))
    for f in _frames(narrow, 1.0):
        assert f.confidences[PointIndex.HEAD] < 0.1
        assert f.confidences[PointIndex.HIP] > 0.5


def test_occluder_capsule_hides_points_behind_it():
    spec = _spec()
    head = MOTION.points(0.0)[PointIndex.HEAD]
    origin = np.array(spec.position)
    mid = origin + 0.5 * (head - origin)
    occ = (np.array([[mid - [0, 0.3, 0], mid + [0, 0.3, 0]]]), np.array([0.1]))
    frames = _frames(spec, 0.2, occluders=occ)
    assert all(f.confidences[PointIndex.HEAD] < 0.1 for f in frames)
    assert all(f.confidences[PointIndex.HIP] > 0.5 for f in frames)


@settings(max_examples=60, deadline=None)
@given(
    seg=st.lists(st.floats(-2, 2), min_size=6, max_size=6),
    tgt=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    r=st.floats(0.01, 0.5),
)
def test_occlusion_test_matches_dense_sampling(seg, tgt, r):
    """segment_point_occlusion == min distance between the sight line and the capsule axis < r
    (brute force on 2000 x 2000 samples, away from the tangent case)."""
    origin = np.zeros(3)
    target = np.array(tgt)
    s = np.array(seg).reshape(2, 3)
    got = segment_point_occlusion(origin, target[None], s[None], np.array([r]))[0]
    u = np.linspace(0, 1, 2000)
    A = origin + u[:, None] * (target - origin)
    B = s[0] + u[:, None] * (s[1] - s[0])
    from scipy.spatial import cKDTree

    d = cKDTree(B).query(A)[0].min()
    step = (np.linalg.norm(target) + np.linalg.norm(s[1] - s[0])) / 2000
    if abs(d - r) > step:
        assert got == (d < r)


def test_dropouts_and_outliers_rates():
    spec = _spec(dropout_prob=0.1, outlier_prob=0.05, outlier_magnitude_m=0.4)
    rig = SensorRig([spec], seed=1)
    frames = rig.poll(60.0, MOTION)
    s = rig.sensors[0]
    n_cap = 60 * 30 + 1
    assert abs(len(frames) / n_cap - 0.9) < 0.02
    assert s.n_dropouts + len(frames) == n_cap
    assert abs(s.n_outliers / len(frames) - 0.05) < 0.015
    # an outlier frame has one point far away with full confidence
    by_t = {f.timestamp: f for f in frames}
    for tc in s.outlier_times[:20]:
        f = by_t[tc]
        dev = np.linalg.norm(f.points - MOTION.points(tc), axis=1)
        j = int(np.argmax(dev))
        assert 0.15 < dev[j] < 0.7
        assert f.confidences[j] > 0.5


def test_failure_stop_and_freeze():
    stop = _frames(_spec(failure="stop", failure_at_s=1.0), 3.0)
    assert max(f.timestamp for f in stop) < 1.0
    freeze = _frames(_spec(failure="freeze", failure_at_s=1.0), 3.0)
    after = [f for f in freeze if f.timestamp >= 1.0]
    assert len(after) > 50
    for f in after[1:]:
        np.testing.assert_array_equal(f.points, after[0].points)
    assert len({f.timestamp for f in after}) == len(after)  # fresh timestamps


def test_spec_validation():
    with pytest.raises(ConfigurationError, match="rate_hz"):
        DepthSensorSpec(rate_hz=0.0)
    with pytest.raises(ConfigurationError, match="failure"):
        DepthSensorSpec(failure="explode")
    with pytest.raises(ConfigurationError, match="dropout_prob"):
        DepthSensorSpec(dropout_prob=1.5)
    with pytest.raises(ConfigurationError, match="fov_h"):
        DepthSensorSpec(fov_h=4.0)
    with pytest.raises(ConfigurationError, match="range_min"):
        DepthSensorSpec(range_min=5.0, range_max=4.0)
    with pytest.raises(ConfigurationError):
        SensorRig([])
    with pytest.raises(InputError, match="radii"):
        segment_point_occlusion(np.zeros(3), np.ones((1, 3)), np.zeros((2, 2, 3)), np.ones(1))


# ----------------------------------------------------------------------------- motion sources
@pytest.mark.parametrize("factory", [reach_and_turn, walk_past, arm_waving])
def test_scripted_motions_respect_table1_limits_and_derivatives(factory):
    m = factory()
    m.check_limits(HumanLimits.ragaglia2018(), duration_s=30.0)
    h = 1e-5
    for t in (0.3, 2.7, 11.1):
        p, v, a = m.state(t)
        pp, vp, _ = m.state(t + h)
        pm, vm, _ = m.state(t - h)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=1e-6)


def test_check_limits_rejects_too_fast_motion():
    m = arm_waving()
    fast = dataclasses.replace(m, omega=m.omega * 4)
    with pytest.raises(ConfigurationError, match="limits"):
        fast.check_limits(HumanLimits.ragaglia2018())


def test_function_motion_finite_differences():
    base = reach_and_turn()
    fm = FunctionMotion(lambda t: base.state(t)[0])
    p, v, a = fm.state(1.3)
    P, V, A = base.state(1.3)
    np.testing.assert_allclose(p, P)
    np.testing.assert_allclose(v, V, atol=1e-6)
    np.testing.assert_allclose(a, A, atol=1e-3)
    np.testing.assert_allclose(fm.points(1.3), HumanModel().points(P))


def test_replay_interpolates_and_keeps_gaps():
    hm = HumanModel()
    ts = np.arange(0, 1.0, 0.01) + 5.0
    pts = np.stack([hm.points(MOTION.state(t)[0]) for t in ts])
    pts[10, PointIndex.L_WRIST] = np.nan
    r = ReplayMotion(ts, pts, offset=np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(r.points(0.0), pts[0] + [1, 0, 0])
    np.testing.assert_allclose(r.points(0.025), 0.5 * (pts[2] + pts[3]) + [1, 0, 0])
    assert np.isnan(r.points(0.105)[PointIndex.L_WRIST]).all()
    assert np.isfinite(r.points(0.105)[PointIndex.HIP]).all()
    rr = replay_from_recording((ts, pts))
    np.testing.assert_allclose(rr.points(0.5), r.points(0.5) - [1, 0, 0])
    with pytest.raises(InputError):
        ReplayMotion(ts[::-1], pts)
    with pytest.raises(InputError):
        replay_from_recording(object())
    # a sensor reports recording gaps as lost points (confidence 0), not as garbage
    frames = SensorRig([_spec()], seed=0).poll(0.2, ReplayMotion(ts, pts))
    f = [f for f in frames if abs(f.timestamp - 0.1) < 1e-9][0]
    assert f.confidences[PointIndex.L_WRIST] == 0.0


def test_replay_hook_accepts_project_recordings():
    from safe_traj.human.recordings import make_recording

    hm = HumanModel()
    ts = np.arange(0, 1.0, 0.01)
    pts = np.stack([hm.points(MOTION.state(t)[0]) for t in ts])
    rec = make_recording(pts, 100.0, "synthetic")
    r = replay_from_recording(rec)
    np.testing.assert_allclose(r.points(0.5), pts[50], atol=1e-12)
