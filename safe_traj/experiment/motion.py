"""Ground-truth human motion sources for simulations and tests.

A motion source answers, for any time t (s): the skeleton points (9, 3) m (what a sensor
sees) and, when it has one, the model's joint state (p, p', p'') (what an estimate is compared
with). Three kinds:

- :class:`FunctionMotion`: any function of time giving (p, p', p'') (or just p, differentiated
  numerically with central differences);
- :class:`SinusoidMotion` and the presets :func:`reach_and_turn`, :func:`walk_past`,
  :func:`arm_waving`: analytic sums of one sinusoid per DOF, with exact derivatives, checked
  against a :class:`~safe_traj.human.limits.HumanLimits` (positions incl. the coupled shoulder
  eq. 34, velocities, accelerations, walking bounds in the body frame);
- :class:`ReplayMotion`: recorded skeleton points (times (T,), points (T, 9, 3), NaN where not
  tracked) replayed with linear interpolation; it has no joint state. Recorded glitches are kept
  on purpose (they are the real outliers a fusion filter must reject).
  :func:`replay_from_recording` is the hook to the recording readers of
  ``safe_traj.human.recordings``: it takes a ``Recording`` (``times``, ``points``; the raw points
  are replayed, glitched samples included, missing ones as NaN), any object with ``times``/``t``
  and ``points`` attributes, or a ``(times, points)`` tuple.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, N_POINTS, HumanModel

JointState = tuple[np.ndarray, np.ndarray, np.ndarray]


class MotionSource(Protocol):
    """Anything that gives skeleton points at time t."""

    def points(self, t: float) -> np.ndarray: ...


class JointMotionSource(MotionSource, Protocol):
    def state(self, t: float) -> JointState: ...


@dataclass(frozen=True, eq=False)
class FunctionMotion:
    """Ground truth from a function of time.

    ``fn(t)`` returns p (12,) or a tuple (p, p', p''). With p only, the derivatives are central
    differences with step ``fd_step_s``.
    """

    fn: Callable[[float], Any]
    model: HumanModel = field(default_factory=HumanModel)
    fd_step_s: float = 1e-4

    def state(self, t: float) -> JointState:
        out = self.fn(float(t))
        if isinstance(out, tuple):
            p, v, a = (np.asarray(x, dtype=float) for x in out)
            return p, v, a
        h = self.fd_step_s
        p = np.asarray(out, dtype=float)
        pp = np.asarray(self.fn(float(t) + h), dtype=float)
        pm = np.asarray(self.fn(float(t) - h), dtype=float)
        return p, (pp - pm) / (2 * h), (pp - 2 * p + pm) / (h * h)

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.model.points(self.state(t)[0]))


@dataclass(frozen=True, eq=False)
class SinusoidMotion:
    """p_j(t) = center_j + amplitude_j sin(omega_j t + phase_j) per DOF, exact derivatives.

    Arrays (12,) in DOF order: center (m / rad), amplitude (m / rad), omega (rad/s), phase (rad).
    """

    center: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    model: HumanModel = field(default_factory=HumanModel)

    def __post_init__(self) -> None:
        for name in ("center", "amplitude", "omega", "phase"):
            a = np.array(getattr(self, name), dtype=float).reshape(-1)
            if a.shape != (N_DOF,) or not np.all(np.isfinite(a)):
                raise ConfigurationError(f"SinusoidMotion.{name} must be 12 finite numbers, got {a!r}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def state(self, t: float) -> JointState:
        arg = self.omega * float(t) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        p = self.center + self.amplitude * s
        v = self.amplitude * self.omega * c
        a = -self.amplitude * self.omega**2 * s
        return p, v, a

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.model.points(self.state(t)[0]))

    def check_limits(self, limits: HumanLimits, duration_s: float = 30.0, n: int = 3000) -> None:
        """Raise ConfigurationError if the motion leaves the limits anywhere on a grid of n times
        in [0, duration_s] (positions incl. eq. 34, velocities, accelerations; walking in the body frame)."""
        arr = limits.arrays()
        ts = np.linspace(0.0, duration_s, n)
        P = np.empty((n, N_DOF))
        V = np.empty((n, N_DOF))
        A = np.empty((n, N_DOF))
        for k, t in enumerate(ts):
            P[k], V[k], A[k] = self.state(t)
        ok = np.asarray(limits.is_admissible(P))
        if not ok.all():
            raise ConfigurationError(f"motion leaves the position limits at t = {ts[~ok][0]:.3f} s")
        c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
        for X, lo, hi, name in ((V, arr["vel_min"], arr["vel_max"], "velocity"), (A, arr["acc_min"], arr["acc_max"], "acceleration")):
            fwd = c * X[:, 0] + s * X[:, 1]
            lat = -s * X[:, 0] + c * X[:, 1]
            m = max(abs(lo[0]), abs(hi[0]))  # backward walking allowed symmetric (see saturation docs)
            bad = (np.abs(fwd) > m + 1e-9) | (lat < lo[1] - 1e-9) | (lat > hi[1] + 1e-9)
            bad |= np.any((X[:, 2:] < lo[2:] - 1e-9) | (X[:, 2:] > hi[2:] + 1e-9), axis=1)
            if bad.any():
                raise ConfigurationError(f"motion exceeds the {name} limits at t = {ts[bad][0]:.3f} s")


def _neutral() -> np.ndarray:
    """A relaxed standing posture: arms slightly abducted, flexed and bent (away from singularities)."""
    p = np.zeros(N_DOF)
    p[3] = 0.1
    p[4:8] = (0.35, 0.4, 0.3, 1.9)
    p[8:12] = (0.35, 0.4, 0.3, 1.9)
    return p


def reach_and_turn(model: HumanModel | None = None, x0: float = 1.5, y0: float = 0.0, heading: float = math.pi) -> SinusoidMotion:
    """Standing person turning the torso slowly and reaching with both arms (within Table 1)."""
    c = _neutral()
    c[0], c[1], c[2] = x0, y0, heading
    amp = np.zeros(N_DOF)
    om = np.zeros(N_DOF)
    ph = np.zeros(N_DOF)
    amp[2], om[2] = 0.3, 0.6  # theta: vel 0.18 < pi/4, acc 0.108 < pi/8
    amp[3], om[3] = 0.1, 0.6  # rho: vel 0.06, acc 0.036 < pi/20
    amp[4:8], om[4:8], ph[4:8] = (0.25, 0.3, 0.2, 0.4), (1.2, 1.1, 1.0, 1.0), (0.0, 0.5, 1.0, 1.5)
    amp[8:12], om[8:12], ph[8:12] = (0.2, 0.35, 0.2, 0.35), (1.0, 1.3, 1.2, 0.9), (2.0, 0.3, 0.7, 0.2)
    return SinusoidMotion(c, amp, om, ph, model or HumanModel())


def walk_past(model: HumanModel | None = None, x0: float = 1.8, y0: float = 0.0) -> SinusoidMotion:
    """Person walking slowly back and forth sideways past the robot while moving the arms."""
    c = _neutral()
    c[0], c[1], c[2] = x0, y0, math.pi
    amp = np.zeros(N_DOF)
    om = np.zeros(N_DOF)
    ph = np.zeros(N_DOF)
    amp[1], om[1] = 1.0, 0.3  # lateral: vel 0.3, acc 0.09 < 0.1 m/s^2
    amp[0], om[0], ph[0] = 0.2, 0.5, 0.4  # fwd/back: vel 0.1, acc 0.05 (backward allowed: see docs)
    amp[2], om[2] = 0.15, 0.5
    amp[4:8], om[4:8], ph[4:8] = (0.2, 0.25, 0.15, 0.3), (1.0, 1.1, 0.9, 1.2), (0.3, 0.0, 0.6, 1.0)
    amp[8:12], om[8:12], ph[8:12] = (0.2, 0.25, 0.15, 0.3), (1.1, 0.9, 1.0, 1.0), (1.3, 2.0, 0.1, 0.5)
    return SinusoidMotion(c, amp, om, ph, model or HumanModel())


def arm_waving(model: HumanModel | None = None, x0: float = 1.4, y0: float = 0.3) -> SinusoidMotion:
    """Standing person moving both arms at the Table 1 acceleration limit (pi/4 rad/s^2)."""
    c = _neutral()
    c[0], c[1], c[2] = x0, y0, math.pi
    c[4:8] = (0.6, 0.6, 0.3, 1.6)
    c[8:12] = (0.6, 0.6, 0.3, 1.6)
    amp = np.zeros(N_DOF)
    om = np.zeros(N_DOF)
    ph = np.zeros(N_DOF)
    amp[4:8], om[4:8], ph[4:8] = (0.45, 0.45, 0.25, 0.45), (1.3, 1.3, 1.5, 0.55), (0.0, 1.0, 2.0, 0.5)
    amp[8:12], om[8:12], ph[8:12] = (0.45, 0.45, 0.25, 0.45), (1.25, 1.3, 1.4, 0.55), (1.5, 0.2, 0.9, 2.5)
    return SinusoidMotion(c, amp, om, ph, model or HumanModel())


@dataclass(frozen=True, eq=False)
class ReplayMotion:
    """Recorded skeleton points replayed by linear interpolation in time.

    times (T,) s strictly increasing; points (T, 9, 3) m, NaN where a point was not tracked
    (an interpolation touching a NaN sample gives NaN: the sensor then reports the point as lost).
    ``offset`` (3,) m is added to every point (place the person in the cell); ``t0`` shifts the
    clock so that ``points(0)`` is the first sample.
    """

    times: np.ndarray
    samples: np.ndarray
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        t = np.array(self.times, dtype=float).reshape(-1)
        x = np.array(self.samples, dtype=float)
        if x.shape != (t.size, N_POINTS, 3) or t.size < 2:
            raise InputError(f"ReplayMotion needs times (T,) and points (T, 9, 3) with T >= 2, got {t.shape}, {x.shape}")
        if not np.all(np.diff(t) > 0):
            raise InputError("ReplayMotion times must be strictly increasing")
        off = np.array(self.offset, dtype=float).reshape(3)
        t = t - t[0]
        for a in (t, x, off):
            a.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "samples", x)
        object.__setattr__(self, "offset", off)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def points(self, t: float) -> np.ndarray:
        t = min(max(float(t), 0.0), self.duration)
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        k = min(max(k, 0), self.times.size - 2)
        t0, t1 = self.times[k], self.times[k + 1]
        w = (t - t0) / (t1 - t0)
        if w <= 1e-12:
            return self.samples[k] + self.offset
        if w >= 1 - 1e-12:
            return self.samples[k + 1] + self.offset
        return (1 - w) * self.samples[k] + w * self.samples[k + 1] + self.offset


def replay_from_recording(recording: Any, offset: np.ndarray | None = None) -> ReplayMotion:
    """Hook for ``safe_traj.human.recordings``: adapt a ``Recording`` (or any object with attributes
    ``times`` or ``t`` (T,) s and ``points`` (T, 9, 3) m in ``POINTS`` order) or a ``(times, points)``
    tuple. The raw points are replayed (glitches kept: they are what a fusion filter must reject)."""
    if isinstance(recording, tuple) and len(recording) == 2:
        times, pts = recording
    else:
        times = getattr(recording, "times", None)
        if times is None:
            times = getattr(recording, "t", None)
        pts = getattr(recording, "points", None)
        if times is None or pts is None:
            raise InputError("replay_from_recording needs an object with times/t and points, or a (times, points) tuple")
        if callable(pts):
            raise InputError("replay_from_recording: recording.points must be an array (T, 9, 3)")
    return ReplayMotion(np.asarray(times), np.asarray(pts), np.zeros(3) if offset is None else np.asarray(offset))
