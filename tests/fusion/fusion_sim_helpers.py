"""Shared simulation loop for the fusion tests (not a test module)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safe_traj.sim.sensors import SensorRig
from safe_traj.human.fusion.kalman import FusionModel, FusionParams
from safe_traj.human.fusion.tracker import HumanTracker
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel

DT = 0.004


@dataclass
class RunLog:
    t: np.ndarray  # (K,)
    est_points: np.ndarray  # (K, 9, 3)
    est_vel: np.ndarray
    true_points: np.ndarray
    true_vel: np.ndarray
    est_p: np.ndarray  # (K, 12)
    est_pdot: np.ndarray
    true_p: np.ndarray
    true_pdot: np.ndarray
    pos_bound: np.ndarray  # (K, 9)
    vel_bound: np.ndarray
    tracker: HumanTracker

    def pos_err(self) -> np.ndarray:
        return np.linalg.norm(self.est_points - self.true_points, axis=-1)

    def vel_err(self) -> np.ndarray:
        return np.linalg.norm(self.est_vel - self.true_vel, axis=-1)

    def after(self, t0: float) -> np.ndarray:
        return self.t >= t0


def make_tracker(n_sensors: int = 2, params: FusionParams | None = None, limits: HumanLimits | None = None,
                 model: HumanModel | None = None, **kw) -> HumanTracker:
    fm = FusionModel(model or HumanModel(), limits or HumanLimits.ragaglia2018(), params or FusionParams(), n_sensors=n_sensors)
    return HumanTracker(fm, **kw)


def run(tracker: HumanTracker, rig: SensorRig, motion, duration: float, dt: float = DT,
        occluders=None, frame_hook=None) -> RunLog:
    """Closed loop at the control rate: poll sensors, push frames, step; log estimate vs truth."""
    hm = tracker.model.human_model
    rows = []
    n = int(round(duration / dt))
    for k in range(n + 1):
        t = k * dt
        for fr in rig.poll(t, motion, occluders):
            if frame_hook is not None:
                fr = frame_hook(fr)
                if fr is None:
                    continue
            tracker.push(fr)
        ests = tracker.step(t)
        if not ests:
            continue
        e = ests[0]
        if hasattr(motion, "state"):
            p, v, a = motion.state(t)
            P, V, _ = hm.point_kinematics(p, v, a)
        else:
            p = v = np.full(12, np.nan)
            P = motion.points(t)
            V = np.full((9, 3), np.nan)
        rows.append((t, e.points, e.point_velocities, P, V, e.p, e.pdot, p, v,
                     np.broadcast_to(e.position_error_bound, (9,)), np.broadcast_to(e.velocity_error_bound, (9,))))
    cols = list(zip(*rows))
    arr = [np.array(c) for c in cols]
    return RunLog(*arr, tracker=tracker)
