"""The path clock waits at a grasp / place pose until the TCP is there (sim/path.py ProgressClock)."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.sim.path import PickAndPlacePath, ProgressClock
from safe_traj.sim.scenario import default_scenario

PATH = PickAndPlacePath(np.array([[0.4, -0.3, 0.4], [0.4, -0.3, 0.25], [0.4, -0.3, 0.4], [0.4, 0.3, 0.4]]), dwell=0.2)
DT = 0.004


def _run(clock: ProgressClock, tcp_of_t, until: float) -> list[float]:
    ts = []
    for _ in range(int(until / DT)):
        ts.append(clock.t)
        clock.reference(DT, tcp_of_t(clock.t))
    return ts


def test_clock_holds_at_a_gated_pose_while_the_tcp_is_away_and_leaves_once_it_is_there() -> None:
    grasp = PATH.waypoints[1]
    leave = PATH.segments[1].t0  # end of the dwell after segment 0 (the grasp), independent of the clock
    away = grasp + np.array([0.0, 0.05, 0.0])  # 5 cm aside: within lag_free, so the rate stays 1
    clock = ProgressClock(PATH, lag_free=0.10, lag_stop=0.30, hold_at=(0,), hold_tolerance=0.03)
    ts = _run(clock, lambda t: away if t >= PATH.segments[0].t0 + PATH.segments[0].duration - 1e-9
              else PATH.position_velocity(t)[0], 3.0 * leave)
    assert max(ts) == pytest.approx(leave, abs=1e-12)  # held exactly at the dwell's end, never beyond
    # the TCP arrives: the clock goes on
    _run(clock, lambda t: grasp, 0.1)
    assert clock.t > leave + 0.05


def test_ungated_clock_runs_through_the_pose_with_the_tcp_aside() -> None:
    """The behaviour the gate prevents: within lag_free the clock skips the grasp."""
    away = PATH.waypoints[1] + np.array([0.0, 0.05, 0.0])
    clock = ProgressClock(PATH, lag_free=0.10, lag_stop=0.30)
    _run(clock, lambda t: away, 3.0 * PATH.segments[1].t0)
    assert clock.t > PATH.segments[1].t0 + 0.1


def test_gate_indices_are_validated() -> None:
    with pytest.raises(ConfigurationError, match="hold_at"):
        ProgressClock(PATH, hold_at=(len(PATH.segments) - 1,))


def test_default_scenario_gates_every_pick_and_place() -> None:
    from safe_traj.sim.controllers import _clock

    sc = default_scenario()
    path = sc.task_path()
    clock = _clock(path, sc)
    poses = {tuple(np.round(p, 9)) for _, p in clock._gates}
    expected = {tuple(np.round(np.asarray(p, float), 9)) for p in sc.cell.pieces} | {tuple(np.round(s, 9)) for s in sc.box_slots()}
    assert poses == expected
