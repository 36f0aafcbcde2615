"""One skeleton frame from one depth sensor, validated at the API boundary.

A :class:`SkeletonFrame` is what a skeletal tracker (OpenNI/Kinect style, or the
simulated sensor of :mod:`safe_traj.sim.sensors`) delivers: the capture time, the
nine skeleton points of :data:`safe_traj.human.model.POINTS` in the *world* frame (m) and
one confidence per point in [0, 1] (Ragaglia et al. section 4.1.2).

Documented behaviour on bad input (the split is: malformed *structure* is a programming
or driver error and raises; bad *content* of a well-formed frame is normal in the field
and is marked invalid, never raised, so the control loop keeps running):

- wrong shapes (points not (9, 3), confidences not (9,)), non-numeric data, a
  non-finite timestamp, confidences that are NaN, negative or larger than 1, a negative
  sensor id: :class:`~safe_traj.errors.InputError` raised by the constructor;
- NaN / infinite point coordinates: the point is marked invalid (its confidence is set to
  0 in :attr:`SkeletonFrame.confidences` and its coordinates replaced by 0); the rest of
  the frame stays usable. :attr:`SkeletonFrame.n_nonfinite` counts them;
- a timestamp that goes backwards with respect to the previous frame of the same sensor:
  the frame is ignored by the tracker and counted (``TrackerDiagnostics.out_of_order``);
  see :meth:`safe_traj.human.fusion.tracker.HumanTracker.push`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safe_traj.errors import InputError

#: number of skeleton points (Ragaglia et al. Fig. 4 / ``safe_traj.human.model.POINTS``)
N_FRAME_POINTS = 9


@dataclass(frozen=True, eq=False)
class SkeletonFrame:
    """A skeleton observed by one sensor at one capture time.

    Fields:
        sensor_id: index of the sensor (0-based, < ``FusionModel.n_sensors``).
        timestamp: capture time in seconds, on the same clock as the filter.
        points: (9, 3) world positions in m, order of ``safe_traj.human.model.POINTS``.
        confidences: (9,) per-point confidence in [0, 1] (0 = not tracked).
    The arrays are copied and made read-only; non-finite points are zeroed with
    confidence 0 (see module docstring).
    """

    sensor_id: int
    timestamp: float
    points: np.ndarray
    confidences: np.ndarray
    n_nonfinite: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        try:
            sid = int(self.sensor_id)
        except (TypeError, ValueError) as exc:
            raise InputError(f"SkeletonFrame.sensor_id must be an int, got {self.sensor_id!r}") from exc
        if sid != self.sensor_id or sid < 0:
            raise InputError(f"SkeletonFrame.sensor_id must be a non-negative int, got {self.sensor_id!r}")
        try:
            ts = float(self.timestamp)
        except (TypeError, ValueError) as exc:
            raise InputError(f"SkeletonFrame.timestamp must be a number, got {self.timestamp!r}") from exc
        if not np.isfinite(ts):
            raise InputError(f"SkeletonFrame.timestamp must be finite, got {ts}")
        try:
            pts = np.array(self.points, dtype=float, copy=True)
            conf = np.array(self.confidences, dtype=float, copy=True)
        except (TypeError, ValueError) as exc:
            raise InputError(f"SkeletonFrame points/confidences must be numeric arrays: {exc}") from exc
        if pts.shape != (N_FRAME_POINTS, 3):
            raise InputError(f"SkeletonFrame.points must have shape ({N_FRAME_POINTS}, 3), got {pts.shape}")
        if conf.shape != (N_FRAME_POINTS,):
            raise InputError(f"SkeletonFrame.confidences must have shape ({N_FRAME_POINTS},), got {conf.shape}")
        if not np.all(np.isfinite(conf)):
            raise InputError("SkeletonFrame.confidences must be finite")
        if np.any(conf < 0.0) or np.any(conf > 1.0):
            raise InputError(
                f"SkeletonFrame.confidences must lie in [0, 1], got min {conf.min():.3g}, max {conf.max():.3g}"
            )
        bad = ~np.all(np.isfinite(pts), axis=1)
        if np.any(bad):
            pts[bad] = 0.0
            conf[bad] = 0.0
        pts.setflags(write=False)
        conf.setflags(write=False)
        object.__setattr__(self, "sensor_id", sid)
        object.__setattr__(self, "timestamp", ts)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "confidences", conf)
        object.__setattr__(self, "n_nonfinite", int(bad.sum()))
