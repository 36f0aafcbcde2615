"""Stopping manoeuvres: how the robot comes to rest from a state, tick by tick.

A stop is a sequence of K constant-acceleration ticks of length Δt (what the axis controller
executes under eqs. (68)-(69) with ideal tracking):

    q_{k+1} = q_k + Δt v_k + Δt²/2 u_k,   v_{k+1} = v_k + Δt u_k,   v_K = 0.

Two manoeuvres (:data:`MANOEUVRES`), both within the acceleration limits ``|u_i| <= a_max,i``:

- ``"eq67"``, the per-joint brake of Ragaglia et al. eq. (67),
  ``u_i = clip(-v_i/Δt, ±a_max,i)``: each joint stops in its own minimum time
  ``|v_i|/a_max,i``. Joints stop at different times, so the joint-space (and Cartesian) path
  curves away from the current tangent: a link passing an obstacle tangentially can swing into
  it while braking (issue 8's counterexample).
- ``"synchronised"``: every joint stops at the same tick K = ceil(t_stop/Δt),
  ``t_stop = max_i |v_i|/a_max,i``, with the constant deceleration ``u = -v_0/(K Δt)``
  (``|u_i| = |v_i|/(K Δt) <= a_max,i``). Then ``q(t) = q_0 + v_0 (t - t²/(2KΔt))``: the joint
  path stays on the segment ``[q_0, q_0 + v_0 KΔt/2]`` of the current tangent, the robot keeps
  its current direction of motion (the TCP still curves in Cartesian space by the arm's
  kinematics, but far less than under eq. 67). It takes as long as the slowest eq. (67) joint.

**Both are memoryless**: the manoeuvre recomputed from any state on it is its own remainder. For
eq. (67) ``u`` depends on the current ``v`` only. For the synchronised stop from tick k,
``v_k = v_0 (1 - k/K)``, so ``t_stop' = (1-k/K) t_stop`` and, since ``(K-1)Δt < t_stop <= KΔt``,
``ceil(t_stop'/Δt) = K - k`` and ``u' = -v_k/((K-k)Δt) = -v_0/(KΔt)``. Hence "continue the stop
verified earlier" and "recompute that manoeuvre from the current state" are the same command
under ideal tracking (:mod:`.verified` relies on it only when the state left the plan).

**Configuration audit** (:func:`check_braking_time`): the safety rows of eqs. (12)/(15)-(16) and
the occupancy horizon assume the robot stops within T_s = ``braking_time``. From full speed
either manoeuvre needs ``max_i v_max,i / a_max,i``; a T_s shorter than that is a contradiction
and is rejected at construction (a longer T_s is only conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.robot.model import JointLimits

#: relative slack of the braking-time audit (rounding of v_max / T_s in the model files)
BRAKING_TIME_RTOL = 1e-9


@dataclass(frozen=True)
class StopPlan:
    """A stop as executed: states ``Q, V`` (K+1, n) at the tick boundaries, accelerations ``U``
    (K, n) per tick (rad, rad/s, rad/s²), ``V[K] == 0``; ``kind`` names the manoeuvre.

    ``U[k]`` is constant over ``[kΔt, (k+1)Δt]``; a plan with K = 0 is a robot at rest.
    """

    kind: str
    dt: float
    Q: np.ndarray
    V: np.ndarray
    U: np.ndarray

    @property
    def ticks(self) -> int:
        return int(self.U.shape[0])

    @property
    def duration(self) -> float:
        """Time to standstill, s."""
        return self.ticks * self.dt

    def remainder(self, k: int) -> "StopPlan":
        """The same stop from its tick ``k`` on (a view; the plan is immutable)."""
        k = min(max(int(k), 0), self.ticks)
        return StopPlan(self.kind, self.dt, self.Q[k:], self.V[k:], self.U[k:])


def _integrate(q: np.ndarray, V: np.ndarray, U: np.ndarray, dt: float) -> np.ndarray:
    Q = np.empty_like(V)
    Q[0] = q
    if U.shape[0]:
        np.cumsum(dt * V[:-1] + (0.5 * dt * dt) * U, axis=0, out=Q[1:])
        Q[1:] += q
    return Q


def eq67_stop(q: np.ndarray, v: np.ndarray, accel_max: np.ndarray, dt: float) -> StopPlan:
    """Ragaglia et al. eq. (67) applied every tick until standstill (closed form per joint:
    ``|v_k,i| = max(|v_i| - k a_max,i Δt, 0)``)."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    dv = accel_max * dt
    K = int(np.max(np.ceil(np.abs(v) / dv - 1e-12))) if v.size else 0
    K = max(K, 0)
    k = np.arange(K + 1)[:, None]
    V = np.sign(v) * np.maximum(np.abs(v) - k * dv, 0.0)
    V[-1] = 0.0
    U = (V[1:] - V[:-1]) / dt
    return StopPlan("eq67", dt, _integrate(q, V, U, dt), V, U)


def synchronised_stop(q: np.ndarray, v: np.ndarray, accel_max: np.ndarray, dt: float) -> StopPlan:
    """All joints decelerate uniformly and stop together at tick K = ceil(max_i |v_i|/a_max,i / Δt):
    the joint path stays on the current tangent (module docstring)."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    t_stop = float(np.max(np.abs(v) / accel_max)) if v.size else 0.0
    K = max(int(math.ceil(t_stop / dt - 1e-12)), 0)
    if K == 0 and np.any(v != 0.0):
        K = 1
    frac = 1.0 - np.arange(K + 1)[:, None] / max(K, 1)
    V = v[None, :] * frac
    V[-1] = 0.0
    U = np.broadcast_to(-v / (K * dt), (K, v.size)).copy() if K else np.zeros((0, v.size))
    return StopPlan("synchronised", dt, _integrate(q, V, U, dt), V, U)


#: the manoeuvres by name, each ``(q, v, accel_max, dt) -> StopPlan``
MANOEUVRES: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray, float], StopPlan]] = {
    "synchronised": synchronised_stop,
    "eq67": eq67_stop,
}


def required_braking_time(limits: JointLimits) -> float:
    """Time (s) either manoeuvre needs from full speed: ``max_i v_max,i / a_max,i``."""
    return float(np.max(limits.velocity_max / limits.accel_max))


def check_braking_time(limits: JointLimits, braking_time: float, what: str = "braking_time") -> None:
    """Raise :class:`ConfigurationError` if ``braking_time`` (the T_s the rows and the occupancy
    assume) is shorter than the stop the acceleration limits allow (module docstring)."""
    need = required_braking_time(limits)
    if not braking_time >= need * (1.0 - BRAKING_TIME_RTOL):
        i = int(np.argmax(limits.velocity_max / limits.accel_max))
        raise ConfigurationError(
            f"{what} = {braking_time!r} s contradicts the robot's acceleration limits: stopping joint "
            f"{limits.names[i]!r} from full speed ({limits.velocity_max[i]:.4g} rad/s at {limits.accel_max[i]:.4g} "
            f"rad/s^2) takes {need:.4g} s; use braking_time >= {need:.4g} s or raise the acceleration limits")
