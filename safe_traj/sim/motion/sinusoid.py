"""Analytic ground truth: one sinusoid per DOF, with exact derivatives, and presets.

:class:`SinusoidMotion` and the presets :func:`reach_and_turn`, :func:`walk_past`,
:func:`arm_waving` are analytic sums of one sinusoid per DOF, with exact derivatives, checked
against a :class:`~safe_traj.human.limits.HumanLimits` (positions incl. the coupled shoulder
eq. 34, velocities, accelerations, walking bounds in the body frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanModel
from safe_traj.sim.motion.base import JointState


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
