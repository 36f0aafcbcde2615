"""The throw: a person who reaches toward the robot FASTER than Table 1 allows (behaviour ``throw``).

Unlike every other source (checked against the bounds or bounded by construction), this one
leaves the model's bounds on purpose, to test the loop's out-of-bounds path
(:mod:`safe_traj.human.occupancy.monitor` and the fallback occupancy of
:mod:`safe_traj.sim.occupancy`). The person walks in within Table 1 (forward, cosine blends
with a 15 % margin) to ``stand_m`` in front of the table front edge, holds, then throws the
right arm forward over the table toward the robot (shoulder flexion, elbow extension; the torso
leans over the table from the start) with the blend duration chosen so that the fastest DOF peaks at ``factor`` times
its Table 1 velocity bound (accelerations then ``factor²`` beyond theirs or more), holds
the reach, retracts within the bounds, and throws ``throws`` times in all, then leaves sideways.

It is a :class:`~safe_traj.sim.motion.base.ClosedLoopMotion` only so that the loop's ground
truth checks its state every tick (``out_of_bounds``); it does not react to the robot.
"""

from __future__ import annotations

import math

import numpy as np

from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel
from safe_traj.sim.motion.keyframe import KeyframeMotion, neutral_pose, step_time
from safe_traj.sim.scenario import HumanConfig

#: peak joint rate of the throw over its Table 1 bound
THROW_FACTOR = 3.0
#: the reach posture: torso flexion and the right arm forward over the table, elbow open
THROW_REACH = {4: 0.1, 5: 1.35, 6: 0.1, 7: 2.95}
#: torso flexion of the person from the start (the throw itself is the arm)
THROW_LEAN = 0.35


class ThrowMotion:
    """Keyframed throw (module docstring); ``out_of_bounds`` reports the current tick's state."""

    name = "throw"

    def __init__(self, motion: KeyframeMotion, limits: HumanLimits) -> None:
        self._m = motion
        self.model = motion.model
        self.limits = limits
        self.out_of_bounds = False
        self.out_of_bounds_ticks = 0
        self._arr = limits.arrays()

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._m.state(t)

    def points(self, t: float) -> np.ndarray:
        p, v, a = self._m.state(t)
        return self.model.point_kinematics(p, v, a)[0]

    def advance(self, t, dt, seg_a, seg_b, gap, radii=None, tcp=None) -> None:  # type: ignore[no-untyped-def]
        p, v, a = self._m.state(t + dt)
        arr = self._arr
        beyond = bool(np.any(np.abs(v[3:]) > np.maximum(-arr["vel_min"][3:], arr["vel_max"][3:]) + 1e-6)
                      or np.any(np.abs(a[3:]) > np.maximum(-arr["acc_min"][3:], arr["acc_max"][3:]) + 1e-6))
        self.out_of_bounds = beyond
        self.out_of_bounds_ticks += beyond


def throw_motion(h: HumanConfig, limits: HumanLimits, where: str, factor: float | None = None,
                 throws: int = 2, stand_m: float = 0.05, table_front_x: float = 1.1) -> ThrowMotion:
    """The throw of ``h`` (start, heading, start time, stature, pace, holds from the config);
    ``factor`` (default :data:`THROW_FACTOR`): peak joint rate over its Table 1 bound."""
    factor = THROW_FACTOR if factor is None else float(factor)
    model = HumanModel(HumanDimensions.from_stature(h.stature_m))
    a = limits.arrays()
    th = math.radians(h.heading_deg)
    x0, y0 = h.start
    fwd = np.array([math.cos(th), math.sin(th)])
    lat = np.array([-math.sin(th), math.cos(th)])
    dist_in = max(0.0, (x0 - (table_front_x + stand_m)) / max(abs(fwd[0]), 1e-6)) if fwd[0] < 0 else 0.0
    t = h.t_start_s
    cur = neutral_pose(x0, y0, th)
    cur[3] = THROW_LEAN  # standing bent over the table from the start (an admissible pose)
    poses, times = [cur.copy()], [t]
    mg = 1.15 * max(h.pace, 1.0)

    def go(target: np.ndarray, hold: float = 0.0, fast: bool = False) -> None:
        nonlocal t, cur
        d = target - cur
        if fast:  # the fastest DOF peaks at factor x its velocity bound: pi |d| / (2 T) = factor v_max
            T = max(math.pi * abs(d[j]) / (2.0 * factor * a["vel_max"][j]) for j in range(3, N_DOF))
        else:
            T = step_time(d, fwd, lat, a, mg)
        t += max(T, 0.05)
        cur = target.copy()
        poses.append(cur.copy())
        times.append(t)
        if hold > 0:
            t += hold * h.hold_scale
            poses.append(cur.copy())
            times.append(t)

    stand = cur.copy()
    stand[:2] = cur[:2] + dist_in * fwd
    go(stand, hold=0.5)
    rest = stand.copy()
    reach = stand.copy()
    for j, val in THROW_REACH.items():
        reach[j] = val
    reach[4:8] += h.reach_offset_rad
    for _ in range(max(1, int(throws))):
        go(reach, hold=0.8, fast=True)
        go(rest, hold=0.6)
    out = cur.copy()
    out[:2] = cur[:2] + 1.0 * lat
    go(out)
    return ThrowMotion(KeyframeMotion(np.array(times), np.array(poses), model), limits)
