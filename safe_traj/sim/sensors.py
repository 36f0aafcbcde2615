"""Simulated depth sensors (Kinect-like skeletal trackers) observing a ground-truth motion.

A :class:`DepthSensorSpec` places a sensor in the cell (position, yaw/pitch of the optical
axis, field of view, range) and describes its timing (rate, phase, latency) and its
imperfections: Gaussian noise on the skeleton points, per-point confidence, occlusion (a point
outside the field of view or range, or whose line of sight is blocked by an occluder capsule,
gets a confidence near zero and a wrong position, as real trackers guess occluded joints), random
whole-frame dropouts, single-frame outliers like the glitches in the real Vicon data (one point
jumping by tens of centimetres with full confidence), and whole-sensor failures (``"stop"``:
no more frames after ``failure_at_s``; ``"freeze"``: the last frame is delivered again and again
with new timestamps).

:class:`SensorRig` polls several sensors: ``rig.poll(t, occluders)`` returns the
:class:`~safe_traj.human.fusion.measurement.SkeletonFrame` s whose *arrival* time (capture +
latency) lies in the previous poll's (t_prev, t]. Frames are stamped with their capture time.
Occluders (e.g. the robot's link capsules) are passed per call as ``(segments (m, 2, 3) m,
radii (m,) m)``; their pose at poll time is used for every frame of that poll (a <= 4 ms
approximation). This module never imports ``safe_traj.robot``.

Determinism: every sensor draws from its own ``numpy.random.Generator`` spawned from the rig's
seed; the same seed, specs, motion and poll times give bit-identical frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.exact import sight_lines_blocked as segment_point_occlusion
from safe_traj.sim.motion.base import MotionSource
from safe_traj.human.fusion.measurement import SkeletonFrame
from safe_traj.human.model import N_POINTS

_FAILURES = ("none", "stop", "freeze")


def _finite_pos(name: str, v: float, allow_zero: bool = False) -> float:
    v = float(v)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ConfigurationError(f"DepthSensorSpec.{name} must be {'>= 0' if allow_zero else '> 0'}, got {v!r}")
    return v


@dataclass(frozen=True)
class DepthSensorSpec:
    """One simulated depth sensor (SI units: m, rad, s, Hz).

    position: (3,) optical centre in the world; yaw, pitch: optical axis direction (yaw about
    world z from +x, pitch down positive); fov_h, fov_v: full horizontal / vertical field of view;
    range_min, range_max: depth range; rate_hz, phase_s (first capture time), latency_s (capture
    -> arrival); noise_m: std of each coordinate of each point; confidence: nominal confidence of a
    visible point (a little noise is added, clipped to [0, 1]); occluded_confidence: confidence of
    an invisible point; occluded_error_m: std of the position error of an invisible point;
    dropout_prob: probability that a frame is not delivered; outlier_prob: probability that a
    frame carries one glitched point displaced by outlier_magnitude_m (uniform in [0.5, 1.5] x,
    random direction) with full confidence; failure: ``"none"``, ``"stop"`` or ``"freeze"`` from
    failure_at_s on.
    """

    position: tuple[float, float, float] = (0.0, 0.0, 1.5)
    yaw: float = 0.0
    pitch: float = 0.2
    fov_h: float = math.radians(70.0)
    fov_v: float = math.radians(60.0)
    range_min: float = 0.5
    range_max: float = 4.5
    rate_hz: float = 30.0
    phase_s: float = 0.0
    latency_s: float = 0.0
    noise_m: float = 0.02
    confidence: float = 0.9
    occluded_confidence: float = 0.02
    occluded_error_m: float = 0.1
    dropout_prob: float = 0.0
    outlier_prob: float = 0.0
    outlier_magnitude_m: float = 0.4
    failure: str = "none"
    failure_at_s: float = math.inf

    def __post_init__(self) -> None:
        pos = tuple(float(x) for x in self.position)
        if len(pos) != 3 or not all(math.isfinite(x) for x in pos):
            raise ConfigurationError(f"DepthSensorSpec.position must be 3 finite numbers, got {self.position!r}")
        object.__setattr__(self, "position", pos)
        for name in ("yaw", "pitch"):
            if not math.isfinite(float(getattr(self, name))):
                raise ConfigurationError(f"DepthSensorSpec.{name} must be finite")
        for name in ("fov_h", "fov_v"):
            v = _finite_pos(name, getattr(self, name))
            if v >= math.pi:
                raise ConfigurationError(f"DepthSensorSpec.{name} must be < pi rad, got {v!r}")
        _finite_pos("range_max", self.range_max)
        if not (0 <= self.range_min < self.range_max):
            raise ConfigurationError(f"DepthSensorSpec.range_min must be in [0, range_max), got {self.range_min!r}")
        _finite_pos("rate_hz", self.rate_hz)
        _finite_pos("phase_s", self.phase_s, allow_zero=True)
        _finite_pos("latency_s", self.latency_s, allow_zero=True)
        _finite_pos("noise_m", self.noise_m, allow_zero=True)
        _finite_pos("occluded_error_m", self.occluded_error_m, allow_zero=True)
        _finite_pos("outlier_magnitude_m", self.outlier_magnitude_m, allow_zero=True)
        for name in ("confidence", "occluded_confidence", "dropout_prob", "outlier_prob"):
            v = float(getattr(self, name))
            if not (0.0 <= v <= 1.0):
                raise ConfigurationError(f"DepthSensorSpec.{name} must be in [0, 1], got {v!r}")
        if self.failure not in _FAILURES:
            raise ConfigurationError(f"DepthSensorSpec.failure must be one of {_FAILURES}, got {self.failure!r}")
        if math.isnan(float(self.failure_at_s)):
            raise ConfigurationError("DepthSensorSpec.failure_at_s must not be NaN")

    def rotation(self) -> np.ndarray:
        """World -> sensor rotation rows: (optical axis, left, up) of the sensor."""
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        fwd = np.array([cy * cp, sy * cp, -sp])
        left = np.array([-sy, cy, 0.0])
        up = np.cross(fwd, left)
        return np.stack([fwd, left, up])


def looking_at(position: Sequence[float], target: Sequence[float], **kw: float) -> DepthSensorSpec:
    """A spec at ``position`` whose optical axis points at ``target`` (other fields by keyword)."""
    pos = np.asarray(position, dtype=float)
    d = np.asarray(target, dtype=float) - pos
    yaw = math.atan2(d[1], d[0])
    pitch = -math.atan2(d[2], math.hypot(d[0], d[1]))
    return DepthSensorSpec(position=tuple(pos), yaw=yaw, pitch=pitch, **kw)


class SimulatedDepthSensor:
    """One sensor's state: next capture index, its generator, the last frame (for freezing)."""

    def __init__(self, spec: DepthSensorSpec, sensor_id: int, rng: np.random.Generator) -> None:
        self.spec = spec
        self.sensor_id = int(sensor_id)
        self.rng = rng
        self._k = 0  # index of the next capture
        self._R = spec.rotation()
        self._origin = np.asarray(spec.position, dtype=float)
        self._last: SkeletonFrame | None = None
        self.n_outliers = 0  # outlier frames generated (ground truth for tests)
        self.n_dropouts = 0
        self.outlier_times: list[float] = []

    def capture_time(self, k: int) -> float:
        return self.spec.phase_s + k / self.spec.rate_hz

    def visibility(self, pts: np.ndarray, occluders: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """(9,) bool: in the field of view, in range and not behind an occluder."""
        rel = (pts - self._origin) @ self._R.T  # (9, 3): depth, left, up
        depth = rel[:, 0]
        dist = np.linalg.norm(rel, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            az = np.abs(np.arctan2(rel[:, 1], depth))
            el = np.abs(np.arctan2(rel[:, 2], depth))
        vis = (depth > 0) & (az <= self.spec.fov_h / 2) & (el <= self.spec.fov_v / 2)
        vis &= (dist >= self.spec.range_min) & (dist <= self.spec.range_max)
        if occluders is not None:
            segs, radii = occluders
            vis &= ~segment_point_occlusion(self._origin, pts, segs, radii)
        return vis

    def _frame(self, tc: float, truth: np.ndarray, occluders: tuple[np.ndarray, np.ndarray] | None) -> SkeletonFrame | None:
        sp, rng = self.spec, self.rng
        truth = np.asarray(truth, dtype=float)
        # always draw the same number of variates so that the stream does not depend on the path taken
        noise = rng.normal(0.0, 1.0, (N_POINTS, 3))
        cnoise = rng.normal(0.0, 0.03, N_POINTS)
        u_drop, u_out = rng.random(2)
        j_out = int(rng.integers(N_POINTS))
        dir_out = rng.normal(size=3)
        mag = sp.outlier_magnitude_m * (0.5 + rng.random())
        if u_drop < sp.dropout_prob:
            self.n_dropouts += 1
            return None
        lost = ~np.all(np.isfinite(truth), axis=1)
        t_safe = np.where(lost[:, None], 0.0, truth)
        vis = self.visibility(t_safe, occluders) & ~lost
        pts = t_safe + sp.noise_m * noise
        # invisible points: the tracker guesses (large error), with a near-zero confidence
        pts[~vis] = t_safe[~vis] + sp.occluded_error_m * noise[~vis]
        pts[lost] = np.nan  # truth unknown (recording gap): the tracker reports nothing
        conf = np.where(vis, np.clip(sp.confidence + cnoise, 0.0, 1.0), sp.occluded_confidence)
        conf = np.where(lost, 0.0, conf)
        if u_out < sp.outlier_prob and vis[j_out]:
            pts[j_out] += mag * dir_out / max(np.linalg.norm(dir_out), 1e-12)
            self.n_outliers += 1
            self.outlier_times.append(tc)
        return SkeletonFrame(self.sensor_id, tc, pts, conf)

    def frames_until(self, t: float, motion: MotionSource, occluders: tuple[np.ndarray, np.ndarray] | None) -> list[SkeletonFrame]:
        """Frames whose arrival time (capture + latency) is <= t and that were not returned yet."""
        out: list[SkeletonFrame] = []
        sp = self.spec
        while self.capture_time(self._k) + sp.latency_s <= t + 1e-12:
            tc = self.capture_time(self._k)
            self._k += 1
            if tc >= sp.failure_at_s and sp.failure == "stop":
                continue
            if tc >= sp.failure_at_s and sp.failure == "freeze" and self._last is not None:
                last = self._last
                out.append(SkeletonFrame(self.sensor_id, tc, last.points, last.confidences))
                continue
            fr = self._frame(tc, motion.points(tc), occluders)
            if fr is not None:
                self._last = fr
                out.append(fr)
        return out


@dataclass
class SensorRig:
    """Several simulated sensors observing one or more motions (module docstring)."""

    specs: Sequence[DepthSensorSpec]
    seed: int = 0
    sensors: list[SimulatedDepthSensor] = field(init=False)

    def __post_init__(self) -> None:
        if len(self.specs) == 0:
            raise ConfigurationError("SensorRig needs at least one DepthSensorSpec")
        children = np.random.SeedSequence(int(self.seed)).spawn(len(self.specs))
        self.sensors = [
            SimulatedDepthSensor(s, i, np.random.default_rng(c)) for i, (s, c) in enumerate(zip(self.specs, children))
        ]

    def poll(
        self,
        t: float,
        motion: MotionSource | Sequence[MotionSource],
        occluders: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> list[SkeletonFrame]:
        """All frames arrived by time t, sorted by arrival time. With several motions (people),
        each sensor delivers one frame per person per capture (same sensor id and timestamp)."""
        motions = list(motion) if isinstance(motion, (list, tuple)) else [motion]
        out: list[tuple[float, int, SkeletonFrame]] = []
        if len(motions) == 1:
            for s in self.sensors:
                for fr in s.frames_until(t, motions[0], occluders):
                    out.append((fr.timestamp + s.spec.latency_s, s.sensor_id, fr))
        else:
            for s in self.sensors:
                k0 = s._k
                for j, m in enumerate(motions):
                    s._k = k0  # every person is seen at the same captures
                    for fr in s.frames_until(t, m, occluders):
                        out.append((fr.timestamp + s.spec.latency_s, s.sensor_id, fr))
        out.sort(key=lambda x: (x[0], x[1]))
        return [f for _, _, f in out]


def default_two_sensor_rig(seed: int = 0, target: Sequence[float] = (1.5, 0.0, 1.2), **kw: float) -> SensorRig:
    """Two sensors 90 degrees apart looking at ``target`` from 3 m, unsynchronised (phases 0 and
    17 ms), 30 Hz, 2 cm noise; keyword overrides apply to both specs."""
    tx, ty, tz = target
    a = looking_at((tx + 2.5, ty - 1.5, 2.0), target, phase_s=0.0, **kw)
    b = looking_at((tx + 0.0, ty + 3.0, 2.0), target, phase_s=0.017, **kw)
    return SensorRig([a, b], seed=seed)
