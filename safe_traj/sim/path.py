"""Pre-programmed pick-and-place TCP paths with a smooth timing law.

A path is a chain of straight TCP segments between waypoints, each traversed with a quintic
(minimum-jerk) timing law s(τ) = 10τ³ - 15τ⁴ + 6τ⁵, so velocity and acceleration are zero at
every waypoint (the robot pauses at pick and place poses), with a constant downward tool
orientation (TCP z axis = -world z). Segment durations follow from the peak-velocity and
peak-acceleration limits of the quintic: v_peak = 15/8 L/T, a_peak = 10/√3 L/T².
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.robot.controller.reference import TaskReference
from safe_traj.validation import check_positive

#: TCP pointing down: z axis along -world z, x axis along world x.
DOWNWARD = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class PathSegment:
    start: np.ndarray
    end: np.ndarray
    t0: float
    duration: float
    label: str = ""


@dataclass(frozen=True)
class PickAndPlacePath:
    """Waypoints (m) joined by quintic straight segments; ``dwell`` s pause at each waypoint."""

    waypoints: np.ndarray
    max_speed: float = 0.8
    max_accel: float = 3.0
    dwell: float = 0.2
    rotation: np.ndarray = field(default_factory=lambda: DOWNWARD.copy())
    labels: tuple[str, ...] = ()
    segments: tuple[PathSegment, ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2 or not np.all(np.isfinite(w)):
            raise ConfigurationError(f"path waypoints must be a finite (k>=2, 3) array, got shape {w.shape}")
        check_positive("PickAndPlacePath", "max_speed", self.max_speed, unit="m/s")
        check_positive("PickAndPlacePath", "max_accel", self.max_accel, unit="m/s²")
        check_positive("PickAndPlacePath", "dwell", self.dwell, allow_zero=True, unit="s")
        object.__setattr__(self, "waypoints", w)
        rot = np.array(self.rotation, dtype=float)
        rot.setflags(write=False)  # shared by every sampled reference
        object.__setattr__(self, "rotation", rot)
        segs = []
        t = self.dwell
        for i in range(len(w) - 1):
            L = float(np.linalg.norm(w[i + 1] - w[i]))
            T = max(15.0 / 8.0 * L / self.max_speed, np.sqrt(10.0 / np.sqrt(3.0) * L / self.max_accel), 1e-3)
            label = self.labels[i] if i < len(self.labels) else f"segment {i}"
            segs.append(PathSegment(w[i], w[i + 1], t, T, label))
            t += T + self.dwell
        object.__setattr__(self, "segments", tuple(segs))

    @property
    def duration(self) -> float:
        last = self.segments[-1]
        return last.t0 + last.duration + self.dwell

    def sample(self, t: float) -> TaskReference:
        """Reference at time ``t`` (s); before the start / after the end it holds the end pose."""
        pos, vel = self.position_velocity(t)
        return TaskReference(pos, vel, self.rotation, np.zeros(3))

    def position_velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        for seg in self.segments:
            if t < seg.t0:
                return seg.start.copy(), np.zeros(3)
            if t <= seg.t0 + seg.duration:
                tau = (t - seg.t0) / seg.duration
                s = tau**3 * (10 - 15 * tau + 6 * tau**2)
                ds = 30 * tau**2 * (1 - tau) ** 2 / seg.duration
                d = seg.end - seg.start
                return seg.start + s * d, ds * d
        return self.segments[-1].end.copy(), np.zeros(3)

    def segment_index(self, t: float) -> int:
        """Index of the segment active (or about to start) at ``t``; len(segments) when done."""
        for i, seg in enumerate(self.segments):
            if t <= seg.t0 + seg.duration:
                return i
        return len(self.segments)


def irb140_demo_path(cycles: int = 1) -> PickAndPlacePath:
    """Rack -> box pick-and-place in front of the IRB 140 (within reach, tool down)."""
    rack = np.array([0.45, -0.35, 0.30])
    box = np.array([0.45, 0.35, 0.25])
    up = np.array([0.0, 0.0, 0.18])
    pts: list[np.ndarray] = []
    labels: list[str] = []
    for c in range(cycles):
        pick = rack + np.array([0.0, 0.06 * c, 0.0])
        pts += [pick + up, pick, pick + up, box + up, box, box + up]
        labels += ["approach pick", "lift", "transfer", "approach place", "retract", "return"]
    pts.append(rack + up)
    return PickAndPlacePath(np.array(pts), labels=tuple(labels[: len(pts) - 1]))


class ProgressClock:
    """Path time that advances only as fast as the robot keeps up (time scaling of the path).

    A pre-programmed path tracked by wall time runs away from a robot that had to slow down or
    stop, and the QP then cuts corners to catch up. Instead the path time advances at rate
    ``k = clip((lag_stop - lag) / (lag_stop - lag_free), 0, 1)`` of real time, where ``lag`` is
    the TCP's distance from the reference (m); the reference velocity is scaled by the same
    ``k`` so position and velocity references stay consistent (k = 0 means: hold still).

    ``hold_at``: indices of segments whose end (a grasp or place pose) must be reached: the clock
    does not leave the dwell after such a segment while the TCP is farther than ``hold_tolerance``
    (m) from its end point, so a TCP pushed aside by the safety rows (within ``lag_free``, where
    the clock runs at full rate) waits at the pose instead of skipping the grasp or the release.
    """

    def __init__(self, path: PickAndPlacePath, lag_free: float = 0.01, lag_stop: float = 0.04,
                 hold_at: tuple[int, ...] = (), hold_tolerance: float = 0.03) -> None:
        if not 0 <= lag_free < lag_stop:
            raise ConfigurationError(f"ProgressClock needs 0 <= lag_free < lag_stop, got {lag_free}, {lag_stop}")
        n = len(path.segments)
        if any(not 0 <= i < n - 1 for i in hold_at):
            raise ConfigurationError(f"ProgressClock.hold_at: segment indices must be within [0, {n - 2}], got {list(hold_at)}")
        check_positive("ProgressClock", "hold_tolerance", hold_tolerance, unit="m")
        self.path = path
        self.lag_free = lag_free
        self.lag_stop = lag_stop
        self.t = 0.0
        self.rate = 1.0
        # (time the dwell ends = next segment's start, the pose to reach) per gated segment
        self._gates = tuple((path.segments[i + 1].t0, path.segments[i].end) for i in sorted(set(hold_at)))
        self.hold_tolerance = float(hold_tolerance)

    @property
    def done(self) -> bool:
        return self.t >= self.path.duration

    def reference(self, dt: float, tcp_position: np.ndarray) -> TaskReference:
        """Advance by one tick of ``dt`` s given the current TCP position (m); the k+1 reference."""
        pos_now, _ = self.path.position_velocity(self.t)
        lag = float(np.linalg.norm(tcp_position - pos_now))
        self.rate = float(np.clip((self.lag_stop - lag) / (self.lag_stop - self.lag_free), 0.0, 1.0))
        t_new = self.t + self.rate * dt
        for leave, pose in self._gates:
            if self.t <= leave < t_new and float(np.linalg.norm(tcp_position - pose)) > self.hold_tolerance:
                t_new = leave  # the grasp / release is not done: wait at the pose
                break
        self.t = t_new
        pos, vel = self.path.position_velocity(self.t)
        return TaskReference(pos, self.rate * vel, self.path.rotation, np.zeros(3))
