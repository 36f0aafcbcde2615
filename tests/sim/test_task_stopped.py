"""The productivity bookkeeping (PickPlaceTracker): "stopped" is a TCP at rest while the task
wants motion, including while the progress clock waits at a pose the TCP has not reached (a robot
held back by the occupancy there is stopped, not dwelling). Expected values from the path's
geometry, written out here."""

from __future__ import annotations

import numpy as np

from safe_traj.sim.scenario import default_scenario
from safe_traj.sim.task import PickPlaceTracker


def _tracker():
    sc = default_scenario()
    path = sc.task_path()
    return PickPlaceTracker(sc, path), path


def test_at_rest_at_the_pose_during_a_dwell_is_dwelling_not_stopped():
    tr, path = _tracker()
    seg = path.segments[1]
    t = seg.t0 - 0.5 * path.dwell  # the dwell before segment 1: the clock holds its start pose
    st = tr.update(t, seg.start.copy(), 0.0)
    assert st.in_dwell and not st.stopped


def test_at_rest_away_from_the_pose_the_clock_waits_at_is_stopped():
    tr, path = _tracker()
    seg = path.segments[1]
    for t in (seg.t0 - 0.5 * path.dwell, seg.t0 + seg.duration):  # a dwell, and the end of a segment (v_nom = 0)
        x_nom = path.position_velocity(t)[0]
        away = x_nom + np.array([0.0, 0.0, 2.0 * tr.tol])
        st = tr.update(t, away, 0.0)
        assert st.stopped and not st.in_dwell, t
        near = x_nom + np.array([0.0, 0.0, 0.5 * tr.tol])  # within the reach tolerance: it has arrived
        assert not tr.update(t, near, 0.0).stopped, t


def test_moving_or_timing_law_moving():
    tr, path = _tracker()
    seg = path.segments[1]
    t = seg.t0 + 0.5 * seg.duration  # mid-segment: the timing law moves
    x_nom, v_nom = path.position_velocity(t)
    assert np.linalg.norm(v_nom) > 0.05
    assert tr.update(t, x_nom, 0.0).stopped  # at rest on the path while the law moves
    assert not tr.update(t, x_nom + np.array([0.0, 0.0, 0.2]), 0.2).stopped  # moving, even far away


def test_per_tick_polyline_equals_the_reference_distance():
    from safe_traj.sim.task import _Polyline, polyline_distance

    _, path = _tracker()
    poly = _Polyline(path)
    rng = np.random.default_rng(0)
    for x in rng.uniform(-1.5, 1.5, (200, 3)):
        assert poly.distance(x) == polyline_distance(path, x)
