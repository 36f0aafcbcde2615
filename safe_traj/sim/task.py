"""The pick-and-place bookkeeping of a run: which pieces were picked and placed, where the TCP is
with respect to the nominal path, whether the robot is stopped where the task wants motion."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safe_traj.geometry.exact import segments_points_distance
from safe_traj.sim.metrics import STOP_TCP_SPEED
from safe_traj.sim.path import PickAndPlacePath
from safe_traj.sim.scenario import Scenario


def polyline_distance(path: PickAndPlacePath, x: np.ndarray) -> float:
    """Distance (m) from a point to the nominal TCP path (its straight segments), exact: the
    reference of :class:`_Polyline`, which the tracker uses per tick (tests hold them equal)."""
    w = path.waypoints
    d = segments_points_distance(w[:-1], w[1:], np.broadcast_to(x, (len(w) - 1, 3)))
    return float(d.min())


class _Polyline:
    """:func:`polyline_distance` with the segments' constant terms computed once (same operations,
    same result to the bit: ``geometry.exact.points_segments_distance``)."""

    def __init__(self, path: PickAndPlacePath) -> None:
        w = path.waypoints
        self.a = np.ascontiguousarray(w[:-1], dtype=float)
        self.ab = w[1:] - self.a
        L2 = np.einsum("...i,...i->...", self.ab, self.ab)
        self.pos = L2 > 0
        self.L2 = np.where(self.pos, L2, 1.0)

    def distance(self, x: np.ndarray) -> float:
        ap = np.broadcast_to(x, self.a.shape) - self.a
        t = np.where(self.pos, np.einsum("...i,...i->...", ap, self.ab) / self.L2, 0.0)
        t = np.clip(t, 0.0, 1.0)
        return float(np.linalg.norm(ap - t[..., None] * self.ab, axis=-1).min())


@dataclass(frozen=True, slots=True)
class TaskState:
    """The task at one tick: dwelling at the pose (the timing law dwells and the TCP is within the
    reach tolerance of its pose), path deviation (m), stopped (TCP at rest while the task wants
    motion: the timing law moves, or the TCP is away from the pose the clock waits at), done."""

    in_dwell: bool
    deviation: float
    stopped: bool
    done: bool


class PickPlaceTracker:
    """A piece counts as picked when the TCP comes within ``reach_tolerance`` of it during its pick
    segments, and as placed when it then comes within tolerance of its box slot during its place
    segments."""

    def __init__(self, scenario: Scenario, path: PickAndPlacePath) -> None:
        self.path = path
        self.picks = [np.asarray(p, float) for p in scenario.cell.pieces]
        self.slots = scenario.box_slots()
        self.seg_idx = scenario.pick_place_indices()
        self.picked = [False] * len(self.picks)
        self.placed = [False] * len(self.picks)
        self.tol = scenario.task.reach_tolerance
        self._polyline = _Polyline(path)

    @property
    def pieces_total(self) -> int:
        return len(self.picks)

    @property
    def pieces_placed(self) -> int:
        return int(sum(self.placed))

    @property
    def all_placed(self) -> bool:
        return all(self.placed)

    def update(self, path_time: float, tcp: np.ndarray, tcp_speed: float) -> TaskState:
        """Book this tick's TCP position ``tcp`` (m) and speed (m/s) at path time ``path_time`` (s)."""
        path = self.path
        si = path.segment_index(path_time)
        in_dwell = si >= len(path.segments) or path_time < path.segments[si].t0
        for i in range(len(self.picks)):
            ps, pl = self.seg_idx[i]
            if not self.picked[i] and si in (ps, ps + 1) and np.linalg.norm(tcp - self.picks[i]) <= self.tol:
                self.picked[i] = True
            if self.picked[i] and not self.placed[i] and si in (pl, pl + 1) and np.linalg.norm(tcp - self.slots[i]) <= self.tol:
                self.placed[i] = True
        dev = self._polyline.distance(tcp)
        # the task wants motion when the timing law moves, or when the TCP is away from where the
        # timing law says it should be (the progress clock waits at a pose for the TCP to arrive:
        # a robot held still there by the occupancy is stopped, not dwelling)
        x_nom, v_nom = path.position_velocity(path_time)
        away = float(np.linalg.norm(tcp - x_nom)) > self.tol
        stopped = tcp_speed < STOP_TCP_SPEED and (float(np.linalg.norm(v_nom)) >= STOP_TCP_SPEED or away)
        return TaskState(in_dwell and not away, dev, stopped, path_time >= path.duration)
