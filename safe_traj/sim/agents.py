"""The people in the simulated cell: one :class:`HumanAgent` per ``[[human]]``, holding one
ground-truth :class:`~safe_traj.sim.motion.base.MotionSource`, and the true body it occupies."""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import (
    BODY_PART_POINT_INDICES, BODY_PARTS, N_DOF, TABLE2_RADII, HumanDimensions, HumanModel, inverse_kinematics,
)
from safe_traj.sim.motion.adversaries import make_adversary
from safe_traj.sim.motion.bounded import AdversaryParams
from safe_traj.sim.motion.base import ClosedLoopMotion, JointMotionSource, JointState, MotionSource
from safe_traj.sim.motion.keyframe import scripted_motion
from safe_traj.sim.motion.replay import replay_motion
from safe_traj.sim.motion.throw import throw_motion
from safe_traj.sim.scenario import HumanConfig


def body_volumes(points: np.ndarray, human_id: int = 0) -> list[SweptVolume]:
    """The true body from skeleton points: Table 2 radii on the parts of ``BODY_PART_POINT_INDICES``."""
    return [SweptVolume(points[list(BODY_PART_POINT_INDICES[p])], TABLE2_RADII[p], part=p, model="body",
                        group=None)
            for p in BODY_PARTS]


def adversary_motion(cfg: HumanConfig, limits: HumanLimits, dt: float, rng: np.random.Generator) -> MotionSource:
    """``behaviour = "adversarial"``: the adversary ``cfg.adversary`` (:mod:`safe_traj.sim.motion.adversaries`)."""
    extra: dict[str, float] = {}
    if cfg.adversary == "cautious":
        extra["standoff_m"] = cfg.standoff_m
    elif cfg.adversary == "hider":
        extra["trigger_m"] = cfg.trigger_m
    params = AdversaryParams(start=cfg.start, heading=math.radians(cfg.heading_deg), speed=cfg.speed_mps,
                             t_start=cfg.t_start_s, stature=cfg.stature_m)
    return make_adversary(cfg.adversary, params, limits, dt, rng, **extra)


#: ``[[human]].behaviour`` -> the motion source it builds: ``(config, limits, where, dt, rng) -> MotionSource``.
BEHAVIOUR_MOTIONS = {
    "scripted": lambda cfg, limits, where, dt, rng: scripted_motion(cfg, limits, where),
    "adversarial": lambda cfg, limits, where, dt, rng: adversary_motion(cfg, limits, dt, rng),
    "replay": lambda cfg, limits, where, dt, rng: replay_motion(cfg, where),
    # issue 14: a reach toward the robot at 3x the Table 1 joint rates (leaves the bounds on purpose)
    "throw": lambda cfg, limits, where, dt, rng: throw_motion(cfg, limits, where),
}


class HumanSnapshot(NamedTuple):
    """One person at one tick: points (9, 3) m, the joint state (p, p', p'', dims) or None when it
    is unknown (a degenerate recorded frame), the model, and the joint positions/velocities for
    the CSV (NaN when unknown). ``dims`` is None for a model-driven source and the IK's
    dimensions for a replay."""

    points: np.ndarray
    joint: tuple[np.ndarray, np.ndarray, np.ndarray, HumanDimensions | None] | None
    model: HumanModel
    p: np.ndarray
    pdot: np.ndarray


class HumanAgent:
    """One person's ground truth: points at t, the joint state when the source has one."""

    def __init__(self, cfg: HumanConfig, index: int, limits: HumanLimits, dt: float = 0.004,
                 rng: np.random.Generator | None = None) -> None:
        self.cfg = cfg
        self.index = index
        self.limits = limits
        where = f"[human.{index}]"
        make = BEHAVIOUR_MOTIONS.get(cfg.behaviour)
        if make is None:
            raise ConfigurationError(f"{where}.behaviour: {cfg.behaviour!r} has no motion")
        self.motion: MotionSource = make(cfg, limits, where, dt, rng if rng is not None else np.random.default_rng(index))
        # the protocol checks once (a runtime_checkable isinstance costs ~25 µs, and it was asked 4x a tick)
        self._joint = isinstance(self.motion, JointMotionSource)
        self._closed = isinstance(self.motion, ClosedLoopMotion)
        self._model = self.motion.model if self._joint else HumanModel(HumanDimensions.from_stature(cfg.stature_m))
        self._last = None
        self._hist: deque[tuple[float, np.ndarray]] = deque(maxlen=3)

    @property
    def has_joint_state(self) -> bool:
        return self._joint

    def state(self, t: float) -> JointState | None:
        return self.motion.state(t) if self._joint else None

    def points(self, t: float) -> np.ndarray:
        if self.has_joint_state:
            pts = self.motion.points(t)
        else:
            pts = np.array(self.motion.points(t), dtype=float)
            bad = ~np.all(np.isfinite(pts), axis=1)
            if bad.any():  # a recording gap: hold the last finite position of that point
                if self._last is None:
                    pts[bad] = np.nanmean(pts[~bad], axis=0) if (~bad).any() else 0.0
                else:
                    pts[bad] = self._last[bad]
        self._last = pts
        return pts

    def model(self) -> HumanModel:
        return self._model

    def snapshot(self, t: float, pts: np.ndarray, dt: float) -> tuple[HumanSnapshot, bool]:
        """This person's joint state at t for the estimator and the CSV, and whether it is out of
        the model's bounds (closed-loop sources report it themselves; a replay is checked)."""
        js = self.state(t)
        if js is None:
            r = self.replay_joint_state(t, pts, dt)
            if r is None:
                nan = np.full(N_DOF, np.nan)
                return HumanSnapshot(pts, None, self.model(), nan, nan.copy()), False
            return HumanSnapshot(pts, r, self.model(), r[0], r[1]), self.out_of_bounds(r[0], r[1], r[2])
        # a closed-loop source's own report, and the independent check of its state
        oob = bool(self._closed and (self.motion.out_of_bounds or self.out_of_bounds(*js)))
        return HumanSnapshot(pts, (js[0], js[1], js[2], None), self.model(), js[0], js[1]), oob

    def react(self, t: float, dt: float, seg_a: np.ndarray, seg_b: np.ndarray, gap: float,
              radii: np.ndarray | None = None, tcp: np.ndarray | None = None) -> None:
        """After the robot moved: a closed-loop source takes its next step seeing the robot's link
        axes ``seg_a``-``seg_b`` (radii ``radii``, tool point ``tcp``) and the true gap ``gap`` (m).
        (The cautious adversary brakes below half its standoff itself; nobody is frozen.)"""
        if self._closed:
            self.motion.advance(t, dt, seg_a, seg_b, gap, radii, tcp)

    def replay_joint_state(self, t: float, pts: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, HumanDimensions] | None:
        """IK of the recorded points and finite-difference rates (replay only); None for a
        degenerate recorded frame (the IK's InputError, or dimensions out of the model's range)."""
        try:
            p, dims = inverse_kinematics(pts)
        except (InputError, ConfigurationError):
            return None
        if self._hist:
            t0, p0 = self._hist[-1]
            d = p - p0
            d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
            v = d / max(t - t0, dt)
        else:
            v = np.zeros(N_DOF)
        a = np.zeros(N_DOF)
        if len(self._hist) >= 2:
            (ta, pa), (tb, pb) = self._hist[-2], self._hist[-1]
            db = pb - pa
            db[2] = (db[2] + np.pi) % (2 * np.pi) - np.pi
            vb = db / max(tb - ta, dt)
            a = (v - vb) / max(t - tb, dt)
        self._hist.append((t, p))
        return p, v, a, dims

    def out_of_bounds(self, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> bool:
        arr = self.limits.arrays()
        if not self.limits.is_admissible(p, tol=1e-3):
            return True
        c, s = math.cos(p[2]), math.sin(p[2])
        for X, lo, hi in ((v, arr["vel_min"], arr["vel_max"]), (a, arr["acc_min"], arr["acc_max"])):
            Y = np.concatenate([[c * X[0] + s * X[1], -s * X[0] + c * X[1]], X[2:]])
            if np.any(Y < lo - 1e-6) or np.any(Y > hi + 1e-6):
                return True
        return False
