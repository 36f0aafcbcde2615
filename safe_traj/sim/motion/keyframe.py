"""Scripted workers: joint-space keyframes joined by cosine blends, checked against Table 1.

Scripted behaviours are joint-space keyframes joined by cosine blends (exact derivatives) and
are checked against the Table 1 limits at construction: a script outside the model's bounds is a
configuration error, not a silent unsafe test. Walking uses only forward (body x) and lateral
(body y) steps because Table 1 forbids walking backward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel
from safe_traj.sim.scenario import HumanConfig


def _cos_blend(tau: np.ndarray | float) -> tuple[Any, Any, Any]:
    """s(tau) = (1 - cos(pi tau)) / 2 on [0, 1] and its first two derivatives in tau."""
    s = 0.5 * (1.0 - np.cos(np.pi * tau))
    ds = 0.5 * np.pi * np.sin(np.pi * tau)
    dds = 0.5 * np.pi**2 * np.cos(np.pi * tau)
    return s, ds, dds


@dataclass(frozen=True, eq=False)
class KeyframeMotion:
    """Joint-space keyframes ``poses[i]`` at ``times[i]`` (s), joined by cosine blends.

    Every DOF moves from pose i to pose i+1 with ``s = (1 - cos(pi tau)) / 2``: zero velocity
    at each keyframe, exact derivatives, peak velocity ``pi |Δ| / (2T)`` and acceleration
    ``pi² |Δ| / (2T²)``. Before the first / after the last keyframe the pose is held.
    """

    times: np.ndarray
    poses: np.ndarray
    model: HumanModel = field(default_factory=HumanModel)

    def __post_init__(self) -> None:
        t = np.asarray(self.times, float)
        P = np.asarray(self.poses, float)
        if t.ndim != 1 or P.shape != (t.size, N_DOF) or t.size < 1 or np.any(np.diff(t) <= 0):
            raise ConfigurationError("KeyframeMotion needs increasing times (K,) and poses (K, 12)")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "poses", P)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts, P = self.times, self.poses
        z = np.zeros(N_DOF)
        if t <= ts[0]:
            return P[0].copy(), z, z.copy()
        if t >= ts[-1]:
            return P[-1].copy(), z, z.copy()
        k = int(np.searchsorted(ts, t, side="right")) - 1
        T = ts[k + 1] - ts[k]
        s, ds, dds = _cos_blend((t - ts[k]) / T)
        d = P[k + 1] - P[k]
        return P[k] + s * d, d * ds / T, d * dds / T**2

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.model.points(self.state(t)[0]))


def check_joint_motion(state: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]], limits: HumanLimits,
                       t0: float, t1: float, where: str, n: int = 1500) -> None:
    """Raise ConfigurationError if a joint motion leaves ``limits`` on a grid of ``n`` times:
    positions incl. eq. (34), velocities and accelerations (walking in the body frame, eq. 33)."""
    a = limits.arrays()
    for t in np.linspace(t0, t1, n):
        p, v, acc = state(float(t))
        if not limits.is_admissible(p, tol=1e-6):
            raise ConfigurationError(f"{where}: the scripted posture at t = {t:.2f} s violates the joint position limits")
        c, s = math.cos(p[2]), math.sin(p[2])
        for X, lo, hi, what in ((v, a["vel_min"], a["vel_max"], "velocity"), (acc, a["acc_min"], a["acc_max"], "acceleration")):
            body = np.array([c * X[0] + s * X[1], -s * X[0] + c * X[1]])
            Y = np.concatenate([body, X[2:]])
            bad = (Y < lo - 1e-9) | (Y > hi + 1e-9)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise ConfigurationError(f"{where}: the script exceeds the Table 1 {what} bound of DOF {j} at t = {t:.2f} s "
                                         f"({Y[j]:.3f} not in [{lo[j]:.3f}, {hi[j]:.3f}])")


def neutral_pose(x: float, y: float, heading: float) -> np.ndarray:
    """Standing, arms relaxed (slightly abducted, flexed, bent; away from the IK singularities)."""
    p = np.zeros(N_DOF)
    p[0], p[1], p[2], p[3] = x, y, heading, 0.05
    p[4:8] = (0.25, 0.25, 0.2, 2.2)
    p[8:12] = (0.25, 0.25, 0.2, 2.2)
    return p


def _blend_time(delta: float, acc: float, vel: float, margin: float = 1.15) -> float:
    """Shortest cosine-blend duration (s) moving ``delta`` within ``acc`` and ``vel``, times a margin."""
    d = abs(delta)
    if d == 0:
        return 0.0
    return margin * max(math.sqrt(math.pi**2 * d / (2 * acc)), math.pi * d / (2 * vel))



def step_time(d: np.ndarray, fwd: np.ndarray, lat: np.ndarray, arrays: dict, margin: float) -> float:
    """Duration (s, >= 0.05) of one cosine-blended keyframe step by ``d`` (12 joint increments)
    that keeps every DOF within its Table 1 velocity and acceleration bounds (``arrays`` =
    ``HumanLimits.arrays()``), the walking step measured in the body frame (``fwd``, ``lat``)
    as eq. (33) bounds it; ``margin`` > 1 stretches the blend (see :func:`_blend_time`)."""
    body = (float(fwd @ d[:2]), float(lat @ d[:2]))
    T = max(_blend_time(body[0], arrays["acc_max"][0], arrays["vel_max"][0], margin),
            _blend_time(body[1], arrays["acc_max"][1], arrays["vel_max"][1], margin),
            max((_blend_time(d[j], arrays["acc_max"][j], arrays["vel_max"][j], margin) for j in range(2, N_DOF)),
                default=0.0))
    return max(T, 0.05)


#: ``reach_in``: hip this far (m) from the table's worker-side edge at the reach (the leaning
#: thorax, r = 0.15 m from the hip at ~0.93 m, passes above the 0.72 m table top), torso flexion
#: (rad) and right arm (abduction, flexion, rotation, elbow; rad) of the reach posture (wrist
#: ~0.45 m from the robot base for a 1.75 m worker), and the hold there (s, times ``hold_scale``)
REACH_IN_STAND_M = 0.12
REACH_IN_TORSO_RAD = 0.8
REACH_IN_ARM_RAD = (0.1, 1.5, 0.1, 3.0)
REACH_IN_HOLD_S = 2.0


def scripted_motion(h: HumanConfig, limits: HumanLimits, where: str, table_front_x: float = 1.1) -> KeyframeMotion:
    """Scripted worker: walks in (forward), reaches into the shared area, retracts, leaves sideways.

    Variants: ``reach`` (right arm over the table), ``reach_both`` (both arms), ``lean`` (torso
    flexion plus right-arm reach), ``walk_by`` (walks sideways past the cell without stopping,
    arm swinging), ``reach_in`` (the default scene: walks up to the table's far edge while leaning
    over it and reaches into the robot's path, :data:`REACH_IN_TORSO_RAD` / :data:`REACH_IN_ARM_RAD`,
    holds :data:`REACH_IN_HOLD_S`, straightens up, leaves sideways; one blend for the walk and the
    lean, so the reach is complete ~5.6 s after the start). Keyframe spacing comes from the Table 1
    velocity/acceleration bounds (cosine
    blends with a 15 % margin, times ``h.pace >= 1``); holds are scaled by ``h.hold_scale`` and the
    reach posture's arm angles offset by ``h.reach_offset_rad`` (the seed's jitter, :meth:`HumanConfig.jittered`);
    :func:`check_joint_motion` verifies the whole script.
    """
    model = HumanModel(HumanDimensions.from_stature(h.stature_m))
    a = limits.arrays()
    th = math.radians(h.heading_deg)
    x0, y0 = h.start
    fwd = np.array([math.cos(th), math.sin(th)])
    lat = np.array([-math.sin(th), math.cos(th)])
    # stand point: 0.25 m in front of the table front edge along the heading, clipped to not walk back
    dist_in = max(0.0, (x0 - (table_front_x + 0.25)) / max(abs(fwd[0]), 1e-6)) if fwd[0] < 0 else 0.0
    poses: list[np.ndarray] = []
    times: list[float] = []
    t = h.t_start_s
    cur = neutral_pose(x0, y0, th)
    poses.append(cur.copy())
    times.append(t)

    def go(target: np.ndarray, hold: float = 0.0) -> None:
        nonlocal t, cur
        d = target - cur
        t += step_time(d, fwd, lat, a, 1.15 * max(h.pace, 1.0))
        cur = target.copy()
        poses.append(cur.copy())
        times.append(t)
        if hold > 0:
            t += hold * h.hold_scale
            poses.append(cur.copy())
            times.append(t)

    if h.variant == "walk_by":
        # sideways walk of 1.6 m across the cell front while swinging the right arm forward
        mid = cur.copy()
        mid[:2] = cur[:2] + 0.8 * lat
        mid[4:8] = (0.35, 0.9, 0.2, 1.9)
        go(mid)
        end = cur.copy()
        end[:2] = cur[:2] + 0.8 * lat
        end[4:8] = neutral_pose(0, 0, 0)[4:8]
        go(end)
    elif h.variant == "reach_in":
        # walk up to the table edge while leaning over it, reach into the robot's path, hold, retract
        d_in = max(0.0, (x0 - (table_front_x + REACH_IN_STAND_M)) / max(abs(fwd[0]), 1e-6)) if fwd[0] < 0 else 0.0
        reach = cur.copy()
        reach[:2] = cur[:2] + d_in * fwd
        reach[3] = REACH_IN_TORSO_RAD
        reach[4:8] = np.asarray(REACH_IN_ARM_RAD) + h.reach_offset_rad
        go(reach, hold=REACH_IN_HOLD_S)
        back = cur.copy()
        back[3:12] = neutral_pose(0, 0, 0)[3:12]
        go(back, hold=0.3)
        out = cur.copy()
        out[:2] = cur[:2] + 1.0 * lat
        go(out)
    else:
        stand = cur.copy()
        stand[:2] = cur[:2] + dist_in * fwd
        go(stand, hold=0.3)
        reach = cur.copy()
        reach[3] = 0.3  # slight torso flexion
        reach[4:8] = (0.1, 1.0, 0.1, 2.8)  # right arm forward and down over the table, elbow open
        if h.variant == "reach_both":
            reach[8:12] = (0.1, 1.0, 0.1, 2.8)
        if h.variant == "lean":
            reach[3] = 0.6  # deep torso flexion
            reach[4:8] = (0.1, 0.8, 0.1, 2.9)
        reach[4:8] += h.reach_offset_rad
        if h.variant == "reach_both":
            reach[8:12] += h.reach_offset_rad
        go(reach, hold=1.5)
        back = cur.copy()
        back[3:12] = neutral_pose(0, 0, 0)[3:12]
        go(back, hold=0.3)
        out = cur.copy()
        out[:2] = cur[:2] + 1.0 * lat
        go(out)
    motion = KeyframeMotion(np.array(times), np.array(poses), model)
    check_joint_motion(motion.state, limits, times[0], times[-1], where)
    return motion


