"""Robustness of the fusion (issue 4): sensor failure, frozen frames, a late sensor, dropouts,
injected outliers, occlusion by robot capsules, several people, and bad input at the boundary."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fusion_sim_helpers import make_tracker, run
from safe_traj.errors import InputError
from safe_traj.sim.motion import arm_waving, reach_and_turn
from safe_traj.sim.sensors import SensorRig, default_two_sensor_rig
from safe_traj.human.fusion.measurement import SkeletonFrame
from safe_traj.human.model import HumanModel, PointIndex

#: stated: after convergence (3 s) the truth stays inside the stated bounds on >= 99.5 % of
#: point-ticks and the error never exceeds this
MAX_POS_ERR_M = 0.15


def _rig(seed: int, mods: list[dict]) -> SensorRig:
    base = default_two_sensor_rig(seed)
    return SensorRig([dataclasses.replace(s, **m) for s, m in zip(base.specs, mods)], seed=seed)


def _check_within_bounds(log, t0: float = 3.0) -> None:
    m = log.after(t0)
    assert m.sum() > 1000
    assert np.all(np.isfinite(log.est_points)) and np.all(np.isfinite(log.est_vel))
    assert np.all(np.isfinite(log.pos_bound)) and np.all(np.isfinite(log.vel_bound))
    pe, ve = log.pos_err()[m], log.vel_err()[m]
    assert (pe <= log.pos_bound[m]).mean() >= 0.995
    assert (ve <= log.vel_bound[m]).mean() >= 0.995
    assert pe.max() < MAX_POS_ERR_M


SCENARIOS = {
    "sensor_stops_mid_run": [dict(failure="stop", failure_at_s=5.0), {}],
    "sensor_freezes_mid_run": [dict(failure="freeze", failure_at_s=5.0), {}],
    "sensor_20ms_late": [{}, dict(latency_s=0.020)],
    "ten_percent_dropouts": [dict(dropout_prob=0.1), dict(dropout_prob=0.1)],
    "injected_outliers": [dict(outlier_prob=0.1), dict(outlier_prob=0.1)],
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_estimate_stays_within_bounds(name):
    rig = _rig(3, SCENARIOS[name])
    tracker = make_tracker(2)
    log = run(tracker, rig, arm_waving(), 10.0)
    _check_within_bounds(log)
    dg = tracker.diagnostics
    if name == "sensor_freezes_mid_run":
        assert dg.frozen_frames > 100  # ~150 frozen frames in 5 s at 30 Hz, all ignored
    if name == "injected_outliers":
        injected = sum(s.n_outliers for s in rig.sensors)
        assert injected > 20
        # every injected glitch is caught (the gate may also catch a few genuine points)
        assert dg.glitch_frames >= injected
        assert dg.gated_points <= injected + 0.01 * dg.frames_received * 9


def test_all_sensors_fail_covariance_grows_and_track_is_dropped():
    """No valid measurement: the a-priori estimate (eqs. 48-51) with growing bounds, no NaN,
    the truth stays inside the (growing) bounds; the track is dropped after track_timeout_s."""
    rig = _rig(4, [dict(failure="stop", failure_at_s=5.0), dict(failure="stop", failure_at_s=5.0)])
    tracker = make_tracker(2, track_timeout_s=2.0)
    log = run(tracker, rig, arm_waving(), 9.0)
    assert np.all(np.isfinite(log.est_points))
    m = log.after(3.0)
    assert (log.pos_err()[m] <= log.pos_bound[m]).mean() >= 0.995
    before = log.pos_bound[(log.t > 4.5) & (log.t < 5.0)].mean()
    during = log.pos_bound[(log.t > 6.5) & (log.t < 7.0)].mean()
    assert during > 2 * before
    assert log.t.max() < 7.2  # no estimate after the 2 s timeout
    assert tracker.diagnostics.tracks_dropped == 1
    assert tracker.step(9.5) == []


def test_occlusion_by_robot_capsules():
    """A capsule (e.g. a robot link) hiding the right arm from sensor 0: its confidences drop,
    the other sensor carries the estimate, which stays within bounds."""
    motion = arm_waving()
    rig = default_two_sensor_rig(seed=6)
    origin = np.array(rig.specs[0].position)
    wrist = motion.points(0.0)[PointIndex.R_WRIST]
    mid = origin + 0.6 * (wrist - origin)
    occluders = (np.array([[mid - [0, 0, 0.6], mid + [0, 0, 0.6]]]), np.array([0.35]))
    seen = []

    def hook(fr: SkeletonFrame):
        if fr.sensor_id == 0:
            seen.append(fr.confidences[PointIndex.R_WRIST])
        return fr

    tracker = make_tracker(2)
    log = run(tracker, rig, motion, 10.0, occluders=occluders, frame_hook=hook)
    assert np.mean(np.array(seen) < 0.1) > 0.5  # the wrist really is occluded most of the time
    _check_within_bounds(log)


def test_two_people_two_tracks_nearest_association():
    """Two people 1.5 m apart seen by both sensors: two tracks, each following its person."""
    a = arm_waving(x0=1.5, y0=-0.8)
    b = reach_and_turn(x0=1.6, y0=0.8)
    rig = default_two_sensor_rig(seed=7)
    tracker = make_tracker(2, max_tracks=3)
    hm = HumanModel()
    errs = {0: [], 1: []}
    for k in range(int(6.0 / 0.004)):
        t = k * 0.004
        for fr in rig.poll(t, [a, b]):
            tracker.push(fr)
        ests = tracker.step(t)
        if t > 3.0:
            assert len(ests) == 2
            for e in ests:
                truth = [hm.points(m.state(t)[0]) for m in (a, b)]
                d = [np.linalg.norm(e.points - x, axis=1).mean() for x in truth]
                errs[e.human_id].append(min(d))
                # the nearest person is always the same one for a given track
                assert np.argmin(d) == e.human_id
    assert tracker.diagnostics.tracks_created == 2
    assert np.mean(errs[0]) < 0.05 and np.mean(errs[1]) < 0.05


# ----------------------------------------------------------------------------- bad input
def _ok_points() -> np.ndarray:
    return HumanModel().points(reach_and_turn().state(0.0)[0])


def test_bad_frames_raise_input_error():
    pts = _ok_points()
    conf = np.full(9, 0.9)
    with pytest.raises(InputError, match="shape"):
        SkeletonFrame(0, 0.0, pts[:8], conf)
    with pytest.raises(InputError, match="shape"):
        SkeletonFrame(0, 0.0, pts, conf[:5])
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        SkeletonFrame(0, 0.0, pts, np.r_[conf[:8], -0.1])
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        SkeletonFrame(0, 0.0, pts, np.r_[conf[:8], 1.5])
    with pytest.raises(InputError, match="finite"):
        SkeletonFrame(0, 0.0, pts, np.r_[conf[:8], np.nan])
    with pytest.raises(InputError, match="timestamp"):
        SkeletonFrame(0, math.nan, pts, conf)
    with pytest.raises(InputError, match="sensor_id"):
        SkeletonFrame(-1, 0.0, pts, conf)
    with pytest.raises(InputError, match="numeric"):
        SkeletonFrame(0, 0.0, [["a"] * 3] * 9, conf)


def test_nan_points_are_marked_invalid_not_raised():
    pts = _ok_points().copy()
    pts[PointIndex.L_WRIST] = np.nan
    fr = SkeletonFrame(0, 0.0, pts, np.full(9, 0.9))
    assert fr.n_nonfinite == 1
    assert fr.confidences[PointIndex.L_WRIST] == 0.0
    assert np.all(np.isfinite(fr.points))
    assert not fr.points.flags.writeable


def test_tracker_boundary_behaviour():
    motion = reach_and_turn()
    hm = HumanModel()
    tracker = make_tracker(2)
    conf = np.full(9, 0.9)
    with pytest.raises(InputError, match="sensor_id"):
        tracker.push(SkeletonFrame(5, 0.0, hm.points(motion.state(0.0)[0]), conf))
    with pytest.raises(InputError):
        tracker.push("not a frame")  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    for k in range(30):
        t = k / 30
        tracker.push(SkeletonFrame(0, t, hm.points(motion.state(t)[0]) + rng.normal(0, 0.01, (9, 3)), conf))
        tracker.step(t)
    # a frame older than the previous frame of the same sensor is ignored and counted
    n_used = tracker.diagnostics.frames_used
    tracker.push(SkeletonFrame(0, 0.5, hm.points(motion.state(0.5)[0]), conf))
    assert tracker.diagnostics.out_of_order == 1
    assert tracker.diagnostics.frames_used == n_used
    # NaN points in a frame: counted, the frame still used for the channels that do not need them
    pts = hm.points(motion.state(1.0)[0]).copy()
    pts[PointIndex.R_ELBOW] = np.nan
    tracker.push(SkeletonFrame(0, 1.0, pts, conf))
    assert tracker.diagnostics.nonfinite_points == 1
    assert tracker.diagnostics.frames_used == n_used + 1
    est = tracker.step(1.0)[0]
    assert np.all(np.isfinite(est.points))
    with pytest.raises(InputError, match="backwards"):
        tracker.step(0.9)


def test_ik_errors_are_counted_but_bugs_propagate(monkeypatch):
    """A skeleton the IK cannot invert (its InputError/ConfigurationError) is an ``ik_failures``
    count; any other exception out of the IK is a bug and reaches the caller (no broad catch)."""
    from safe_traj.human.fusion import tracker as tracker_module

    hm = HumanModel()
    conf = np.full(9, 0.9)
    pts = hm.points(reach_and_turn().state(0.0)[0])
    degenerate = pts.copy()
    degenerate[PointIndex.NECK] = degenerate[PointIndex.HIP]  # hip = neck: the IK's InputError
    tr = make_tracker(1)
    tr.push(SkeletonFrame(0, 0.0, degenerate, conf))
    assert tr.diagnostics.ik_failures == 1
    assert not tr.tracks[0].data.initialised

    def broken_ik(model, points):
        raise ZeroDivisionError("a bug inside the IK")

    monkeypatch.setattr(tracker_module, "run_ik", broken_ik)
    with pytest.raises(ZeroDivisionError, match="a bug"):
        make_tracker(1).push(SkeletonFrame(0, 0.0, pts, conf))
