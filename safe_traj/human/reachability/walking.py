"""Reachable set of the walking base (Ragaglia et al. section 3.1, eqs. 17-33).

Two versions:

- :func:`paper_base_set`: eqs. (20)-(24) and (27)-(30) as printed. The base moves along the
  *initial* heading ``theta0`` by ``[0, v_max T]`` and along the initial lateral direction by
  ``[v_perp_min T, v_perp_max T]``; the heading interval of eq. (24) is applied as a rotation of
  the body about the base. **Not conservative**: a unicycle that turns while walking leaves the
  ``theta0`` line (the dashed set of Fig. 5 is a circular sector, the printed eqs. 22-23 only its
  radius along ``theta0``), and lateral walking is integrated along the initial lateral axis
  only. Kept for comparison (and tests show a counter-example).
- :func:`base_displacement_polygon`: the sound version used by the predictors. The world-frame
  base velocity is ``w(s) = Rz(theta(s)) (v(s), v_perp(s))`` with ``(v, v_perp)`` in the body
  velocity box ``B`` reachable over ``[0, t_b]`` (Alg.-1 style: ``v0 + [a_min, a_max] t``,
  saturated, always containing the measured velocity) and ``theta(s)`` in the heading interval
  ``Theta`` over ``[0, t_b]``. So ``w(s)`` lies in ``W = U_{phi in Theta} Rz(phi) B`` and the
  displacement ``int_0^t w`` lies in ``t conv(W)``; over ``t in [t_a, t_b]`` in
  ``conv(t_a W U t_b W)``. ``conv(W)`` is enclosed with the same arc triangles as ``sweepRot``
  (exact-or-larger for sub-arcs < pi). This contains the circular sector of Fig. 5 (and its
  lateral-walking extension); it is larger than the printed eqs. 22-30.

Conservative if: forward / lateral speed and their rates stay within the ``x`` / ``y`` bounds of
:class:`~safe_traj.human.limits.HumanLimits` (body frame), heading rate within the ``theta``
bounds, and the measured ``theta0, v0, omega0`` are exact. The Table 1 preset forbids walking
backward (``v >= 0``, eq. 18); see ``HumanLimits.ragaglia2018(backward_speed=...)``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from safe_traj.human.limits import HumanLimits
from safe_traj.geometry.sweep import DEFAULT_MAX_ARC, hull_vertices, sweep_rot
from safe_traj.human.reachability.joint import check_time_interval, extreme_position

_EZ = np.array([0.0, 0.0, 1.0])
_ZERO3 = np.zeros(3)


def body_velocity(theta: float, vx: float, vy: float) -> tuple[float, float]:
    """eq. (33): world ``(v_x, v_y)`` -> body ``(v, v_perp)`` (forward, lateral to the left)."""
    c, s = np.cos(theta), np.sin(theta)
    return c * vx + s * vy, -s * vx + c * vy


def velocity_interval(v0: float, vel_min: float, vel_max: float, acc_min: float, acc_max: float, t: float) -> tuple[float, float]:
    """Velocities reachable over ``[0, t]`` from ``v0`` (eqs. 27-28 style), always containing ``v0``."""
    hi = max(v0, min(vel_max, v0 + acc_max * t))
    lo = min(v0, max(vel_min, v0 + acc_min * t))
    return lo, hi


def _extreme_scalar(q0: float, v0: float, t: float, acc: float, vel_limit: float) -> float:
    """:func:`~safe_traj.human.reachability.joint.extreme_position` for one DOF in scalar
    arithmetic (same formula, ~20x cheaper than the numpy version for one value)."""
    sign = -1.0 if acc < 0.0 else 1.0
    a = abs(acc)
    sv0 = sign * v0
    vlim = max(sign * vel_limit, sv0)
    tstar = min(max((vlim - sv0) / a, 0.0), t) if a > 0.0 else t
    return float(q0 + sign * (sv0 * tstar + 0.5 * a * tstar * tstar + vlim * (t - tstar)))


def heading_interval(theta0: float, omega0: float, limits: HumanLimits, t_a: float, t_b: float) -> tuple[float, float]:
    """Heading over ``[t_a, t_b]`` by Algorithm 1 applied to ``theta`` (never clipped: periodic)."""
    b = limits.theta
    hi = max(_extreme_scalar(theta0, omega0, t, b.acc_max, b.vel_max) for t in (t_a, t_b))
    lo = min(_extreme_scalar(theta0, omega0, t, b.acc_min, b.vel_min) for t in (t_a, t_b))
    if t_a == 0.0:
        lo, hi = min(lo, theta0), max(hi, theta0)
    return lo, hi


def base_displacement_polygon(
    theta0: float,
    vx0: float,
    vy0: float,
    omega0: float,
    limits: HumanLimits,
    t_a: float,
    t_b: float,
    max_arc: float = DEFAULT_MAX_ARC,
    velocity_only: bool = False,
    hull: bool = True,
) -> np.ndarray:
    """Vertices ``(k, 3)`` (z = 0) of a convex polygon containing the base displacement
    ``(x(t), y(t)) - (x0, y0)`` for every ``t in [t_a, t_b]`` (sound version, module docstring).

    ``vx0, vy0``: world-frame base velocity (m/s); ``omega0`` heading rate (rad/s).
    ``velocity_only``: the positions-only variant of ref. [26] -- the whole speed box of the
    bounds and the heading interval ``theta0 + [w_min, w_max] t_b`` (no velocity estimate used).
    ``hull=False`` returns the generating points without the 2-D hull (same convex hull).
    """
    t_a, t_b = check_time_interval(t_a, t_b)
    if t_b == 0.0:
        return np.zeros((1, 3))
    bx, by, bt = limits.x, limits.y, limits.theta
    if velocity_only:
        f_lo, f_hi = bx.vel_min, bx.vel_max
        l_lo, l_hi = by.vel_min, by.vel_max
        th_lo, th_hi = theta0 + min(0.0, bt.vel_min * t_b), theta0 + max(0.0, bt.vel_max * t_b)
    else:
        c, s = math.cos(theta0), math.sin(theta0)  # eq. (33), scalar (body_velocity takes arrays)
        v, vp = c * vx0 + s * vy0, -s * vx0 + c * vy0
        f_lo, f_hi = velocity_interval(v, bx.vel_min, bx.vel_max, bx.acc_min, bx.acc_max, t_b)
        l_lo, l_hi = velocity_interval(vp, by.vel_min, by.vel_max, by.acc_min, by.acc_max, t_b)
        th_lo, th_hi = heading_interval(theta0, omega0, limits, 0.0, t_b)
    c, s = math.cos(theta0), math.sin(theta0)
    corners = np.array([[f * c - l * s, f * s + l * c, 0.0] for f in (f_lo, f_hi) for l in (l_lo, l_hi)])
    W = sweep_rot(corners, _EZ, _ZERO3, th_lo - theta0, th_hi - theta0, max_arc)
    pts = np.concatenate([t_a * W, t_b * W]) if t_a > 0.0 else np.concatenate([np.zeros((1, 3)), t_b * W])
    if not hull:
        return pts
    try:  # 2-D hull in the ground plane (the polygon is flat by construction)
        return pts[ConvexHull(pts[:, :2]).vertices]
    except QhullError:  # collinear / repeated: keep the extreme points exactly
        v2, slack = hull_vertices(pts)
        return v2 if slack == 0.0 else pts


def paper_base_set(
    x0: float, y0: float, theta0: float, v0: float, omega0: float, vperp0: float, limits: HumanLimits, t_s: float
) -> dict[str, tuple[float, float]]:
    """Eqs. (20)-(24), (27)-(30) as printed (NOT conservative, module docstring).

    Returns the intervals ``x``, ``y``, ``theta`` (rad) and ``beta`` = ``(beta_min, beta_max)``.
    ``beta`` of eqs. (20)-(21) simplifies to ``omega * T_s`` for ``0 < omega T_s < 2 pi``; the
    printed form is 0/0 at ``omega = 0`` and is replaced by its limit 0 there.
    """
    bx, by, bt = limits.x, limits.y, limits.theta
    vmax = min(v0 + bx.acc_max * t_s, bx.vel_max)
    wmin = max(omega0 + bt.acc_min * t_s, bt.vel_min)
    wmax = min(omega0 + bt.acc_max * t_s, bt.vel_max)

    def beta(w: float) -> float:
        phi = w * t_s
        den = np.sqrt(max(2.0 - 2.0 * np.cos(phi), 0.0))
        if den < 1e-12:
            return 0.0
        return float(np.sign(phi) * 2.0 * np.arccos(np.clip(np.sin(abs(phi)) / den, -1, 1)))

    c, s = np.cos(theta0), np.sin(theta0)
    x = (x0, x0 + vmax * t_s * c)
    y = (y0, y0 + vmax * t_s * s)
    vp_min = max(vperp0 + by.acc_min * t_s, by.vel_min)
    vp_max = min(vperp0 + by.acc_max * t_s, by.vel_max)
    x = (x[0] - vp_min * t_s * s, x[1] - vp_max * t_s * s)   # (29)
    y = (y[0] + vp_min * t_s * c, y[1] + vp_max * t_s * c)   # (30)
    bmin, bmax = beta(wmin), beta(wmax)
    return {"x": x, "y": y, "theta": (theta0 + bmin, theta0 + bmax), "beta": (bmin, bmax)}
