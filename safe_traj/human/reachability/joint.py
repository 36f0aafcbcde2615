"""Reachable joint intervals over an ABSOLUTE time interval ``[t_a, t_b]`` (s after the estimate).

Three interval models, all vectorised over DOFs:

- :func:`acceleration_bounded_intervals`: Ragaglia et al. Algorithm 1 (acceleration bound with
  velocity saturation), clipped to the position limits (eqs. 34, 35), widened to include the
  current value when ``t_a = 0`` (eq. 40).
- :func:`velocity_bounded_intervals`: the positions-only variant of Ragaglia's ref. [26]: joint
  intervals from the maximum velocities alone, ``q0 + [v_min, v_max] t_b``.
- :func:`pereira_intervals`: Pereira & Althoff III-C.3: position, velocity and acceleration
  interval models, each over ``[t_a, t_b]``, intersected.

Soundness assumption common to all: each DOF is bounded *independently* by its own
velocity/acceleration bounds (a box in joint space); coupled limits are only used to clip,
through outer bounds over the box (:func:`safe_traj.human.limits.shoulder_interval_bounds`).
"""

from __future__ import annotations

import numpy as np

from safe_traj.errors import InputError
from safe_traj.human.limits import HumanLimits, shoulder_interval_bounds
from safe_traj.human.model import L1, L2, L3, R1, R2, R3


def check_time_interval(t_a: float, t_b: float) -> tuple[float, float]:
    """``(t_a, t_b)`` as floats (s, absolute prediction times); :class:`InputError` unless
    ``0 <= t_a <= t_b`` and both finite.  Shared by the joint and walking reachable sets."""
    a, b = float(t_a), float(t_b)
    if not (np.isfinite(a) and np.isfinite(b)) or a < 0.0 or b < a:
        raise InputError(f"need 0 <= t_a <= t_b (absolute times, s), got [{t_a!r}, {t_b!r}]")
    return a, b


def extreme_position(q0: np.ndarray, v0: np.ndarray, t: float | np.ndarray, acc: np.ndarray, vel_limit: np.ndarray) -> np.ndarray:
    """Algorithm 1, lines 2-7 (``acc > 0``, upper extreme) or 8-13 (``acc < 0``, lower extreme).

    Apply ``acc`` until the velocity reaches ``vel_limit`` (instant ``T*``), then coast. If the
    current velocity already exceeds the limit in the direction of ``acc`` (a state the bounds
    call impossible, e.g. estimation noise) it is kept, never reduced: ``T* = 0`` and the
    coasting speed is ``v0`` -- conservative. Every admissible trajectory stays on the inner
    side of this extreme at every instant (its velocity is dominated pointwise).
    """
    q0, v0, acc, vel_limit, t = (np.asarray(a, dtype=np.float64) for a in (q0, v0, acc, vel_limit, t))
    sign = np.where(acc < 0.0, -1.0, 1.0)
    a = np.abs(acc)
    vlim = np.maximum(sign * vel_limit, sign * v0)  # in the direction of motion
    sv0 = sign * v0
    pos = a > 0.0
    tstar = np.where(pos, (vlim - sv0) / np.where(pos, a, 1.0), t)
    tstar = np.clip(tstar, 0.0, t)
    d = sv0 * tstar + 0.5 * a * tstar**2 + vlim * (t - tstar)
    return q0 + sign * d


def _clip_to_limits(lo: np.ndarray, hi: np.ndarray, pmin: np.ndarray, pmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Clip; where the dynamic interval lies entirely outside the limits (a state outside the model,
    # e.g. measurement error), keep it unclipped rather than returning an empty or wrong interval.
    clo, chi = np.maximum(lo, pmin), np.minimum(hi, pmax)
    bad = clo > chi
    return np.where(bad, lo, clo), np.where(bad, hi, chi)


_I1, _I2, _I3 = np.array([R1, L1]), np.array([R2, L2]), np.array([R3, L3])


def _clip_shoulders(lo: np.ndarray, hi: np.ndarray) -> None:
    """In-place: clip alpha2, alpha3 intervals (both arms) to the outer eq. (34b/c) range over the
    alpha1 x alpha2 box (:func:`~safe_traj.human.limits.shoulder_interval_bounds`)."""
    (m2, M2), _ = shoulder_interval_bounds(lo[_I1], hi[_I1], lo[_I2], hi[_I2])
    lo[_I2], hi[_I2] = _clip_to_limits(lo[_I2], hi[_I2], m2, M2)
    _, (m3, M3) = shoulder_interval_bounds(lo[_I1], hi[_I1], lo[_I2], hi[_I2])
    lo[_I3], hi[_I3] = _clip_to_limits(lo[_I3], hi[_I3], m3, M3)


def _finish(q0: np.ndarray, lo: np.ndarray, hi: np.ndarray, limits: HumanLimits | None, t_a: float,
            periodic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if limits is not None:
        a = limits.arrays()
        periodic = a["periodic"] if len(q0) == len(a["periodic"]) else periodic
        pmin = np.where(periodic, -np.inf, a["pos_min"])
        pmax = np.where(periodic, np.inf, a["pos_max"])
        lo, hi = _clip_to_limits(lo, hi, pmin, pmax)
        if limits.coupled_shoulder and len(q0) == 12:
            _clip_shoulders(lo, hi)
    if t_a == 0.0:  # eq. (40): all values from the start configuration on
        lo, hi = np.minimum(lo, q0), np.maximum(hi, q0)
    return lo, hi


def _periodic_mask(limits: HumanLimits | None, n: int) -> np.ndarray:
    if limits is None:
        return np.zeros(n, dtype=bool)
    return limits.arrays()["periodic"]


def acceleration_bounded_intervals(
    q0: np.ndarray, v0: np.ndarray, limits: HumanLimits, t_a: float, t_b: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ragaglia et al. Algorithm 1 + clipping + eq. (40), generalised to ``[t_a, t_b]``.

    ``q0, v0``: ``(12,)`` joint positions and velocities (only the body/arm DOFs are meaningful;
    the walking entries x, y are handled by :mod:`.walking`). Per DOF the upper extreme
    trajectory (max acceleration, then coasting at max velocity) is convex in time and the lower
    one concave, so over ``[t_a, t_b]`` the interval is
    ``[min(lower(t_a), lower(t_b)), max(upper(t_a), upper(t_b))]``; with ``t_a = 0`` this is
    exactly Alg. 1 followed by eq. (40). Then clipped to the position limits (periodic DOFs are
    not clipped) and to the coupled shoulder bounds.

    Conservative if: every DOF's acceleration and velocity stay within its own bounds
    (independently), positions within limits, and ``q0, v0`` are exact.
    """
    t_a, t_b = check_time_interval(t_a, t_b)
    q0 = np.asarray(q0, dtype=np.float64)
    v0 = np.asarray(v0, dtype=np.float64)
    a = limits.arrays()
    # the four extremes (upper/lower at t_a/t_b) in one vectorised call
    ext = extreme_position(q0, v0, np.array([[t_a], [t_b], [t_a], [t_b]]),
                           np.stack([a["acc_max"], a["acc_max"], a["acc_min"], a["acc_min"]]),
                           np.stack([a["vel_max"], a["vel_max"], a["vel_min"], a["vel_min"]]))
    lo = np.minimum(ext[2], ext[3])
    hi = np.maximum(ext[0], ext[1])
    return _finish(q0, lo, hi, limits, t_a, _periodic_mask(limits, len(q0)))


def velocity_bounded_intervals(q0: np.ndarray, limits: HumanLimits, t_a: float, t_b: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions-only intervals of Ragaglia's ref. [26]: ``q0 + [vel_min, vel_max] * t`` over ``[t_a, t_b]``.

    Uses no velocity estimate. The extremes of ``q0 + v t`` are at ``t_a`` or ``t_b``;
    ``vel_min <= 0 <= vel_max`` is not assumed. Conservative if every DOF's speed stays in its
    bounds. Clipped like :func:`acceleration_bounded_intervals`.
    """
    t_a, t_b = check_time_interval(t_a, t_b)
    q0 = np.asarray(q0, dtype=np.float64)
    a = limits.arrays()
    lo = q0 + np.minimum(a["vel_min"] * t_a, a["vel_min"] * t_b)
    hi = q0 + np.maximum(a["vel_max"] * t_a, a["vel_max"] * t_b)
    return _finish(q0, lo, hi, limits, t_a, _periodic_mask(limits, len(q0)))


def pereira_intervals(
    q0: np.ndarray,
    v0: np.ndarray,
    pos_min: np.ndarray,
    pos_max: np.ndarray,
    vel_min: np.ndarray,
    vel_max: np.ndarray,
    acc_min: np.ndarray,
    acc_max: np.ndarray,
    t_a: float,
    t_b: float,
    q_uncertainty: np.ndarray | float = 0.0,
    v_uncertainty: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pereira & Althoff III-C.3: ``R(0) ∩ R(1) ∩ R(2)`` over ``[t_a, t_b]`` (absolute times).

    - position model ``R(0) = [q_min, q_max]``;
    - velocity model ``R(1)(t) = Q0 (+) [v_min t, v_max t]``; over the interval ``R(1)(t_b)`` if
      ``v_min <= 0 <= v_max`` -- in general the hull of the ``t_a`` and ``t_b`` sets (used here);
    - acceleration model ``R(2)(t) = Q0 (+) Qdot0 t (+) [a_min, a_max] t^2/2``; over the interval
      the hull of ``R(2)(t_a)`` and ``R(2)(t_b)`` (the upper bound is convex in t since
      ``a_max >= 0``, the lower concave), per [19, Prop. V.2];

    with ``Q0 = q0 (+) [-dq, dq]``, ``Qdot0 = v0 (+) [-dv, dv]`` (measurement uncertainty).
    Returns ``(lo, hi, empty)``: where the intersection is empty (the state contradicts the
    bounds) the hull of the velocity and acceleration intervals is returned and ``empty`` is
    True -- larger, never smaller. Conservative if each joint independently respects its
    position, velocity and acceleration bounds and the true initial state lies in ``Q0 x Qdot0``.
    """
    t_a, t_b = check_time_interval(t_a, t_b)
    q0, v0 = np.asarray(q0, float), np.asarray(v0, float)
    dq = np.broadcast_to(np.asarray(q_uncertainty, float), q0.shape)
    dv = np.broadcast_to(np.asarray(v_uncertainty, float), q0.shape)
    if np.any(dq < 0) or np.any(dv < 0):
        raise InputError("uncertainties must be >= 0")
    # velocity model
    v_lo = q0 - dq + np.minimum(vel_min * t_a, vel_min * t_b)
    v_hi = q0 + dq + np.maximum(vel_max * t_a, vel_max * t_b)
    # acceleration model: initial-velocity term at each end, then hull over {t_a, t_b}
    def acc_model(t: float) -> tuple[np.ndarray, np.ndarray]:
        lo = q0 - dq + np.minimum((v0 - dv) * t, (v0 + dv) * t) + acc_min * t * t / 2
        hi = q0 + dq + np.maximum((v0 - dv) * t, (v0 + dv) * t) + acc_max * t * t / 2
        return lo, hi
    la, ha = acc_model(t_a)
    lb, hb = acc_model(t_b)
    a_lo, a_hi = np.minimum(la, lb), np.maximum(ha, hb)
    lo = np.maximum.reduce([np.asarray(pos_min, float) + 0 * q0, v_lo, a_lo])
    hi = np.minimum.reduce([np.asarray(pos_max, float) + 0 * q0, v_hi, a_hi])
    empty = lo > hi
    lo = np.where(empty, np.minimum(v_lo, a_lo), lo)
    hi = np.where(empty, np.maximum(v_hi, a_hi), hi)
    return lo, hi, empty
