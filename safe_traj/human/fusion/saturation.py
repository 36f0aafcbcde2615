"""Bounded kinematic state estimate (Ragaglia et al. section 4.2, eqs. 59-65).

The Kalman estimate need not satisfy the model's joint limits. The projection of eq. (59)
onto box constraints is the element-wise saturation of eq. (61); it is applied in the order
of Algorithm 3, lines 8-10:

1. positions (eq. 62): p <- clip(p, p_inf, p_sup);
2. velocities (eqs. 63-65): p' <- clip(p', max(p'_inf, (p_inf - p)/dt), min(p'_sup, (p_sup - p)/dt)),
   so that one step of the filter cannot leave the position box;
3. accelerations, the same rule one order up: p'' <- clip(p'', max(p''_inf, (v_lo - p')/dt),
   min(p''_sup, (v_hi - p')/dt)) with v_lo, v_hi the effective velocity bounds of step 2.

The saturated state is written back into the filter state (the caller passes the filter's own
arrays), as the paper prescribes. Jerks are not bounded by the model and are left alone.

Coupled shoulder limits (eq. 34, degrees in the paper, radians here). For each arm, alpha_1 is
clipped first, then alpha_2 to its range given the clipped alpha_1 (eq. 34b), then alpha_3 to its
range given both (eq. 34c); the velocity bounds of alpha_2 and alpha_3 use these
configuration-dependent position bounds. The result always satisfies eq. (34) exactly (the
sequential clipping is a feasible point, not necessarily the Euclidean projection of eq. 59 onto
the non-box set; that is the conservative side: the output is admissible).

Heading theta: when its position limits span a full turn (Table 1: +-pi) it is a periodic DOF
and is *wrapped* to [-pi, pi) instead of clipped (clipping would freeze a person turning through
pi). Walking (x, y): the filter estimates world-frame velocities (model eq. 31); Table 1's walking
bounds are body-frame (forward v, lateral v_perp, eq. 32-33), so velocities and accelerations of
x, y are rotated into the body frame with the estimated theta, clipped there and rotated back.
Backward walking: Table 1 forbids it (v >= 0) for the *prediction*; an estimator that clipped a
person stepping back to "standing" would under-report motion, so by default the forward bound is
made symmetric (``allow_backward_walking=True``), the conservative choice for the estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits, alpha2_range, alpha3_range
from safe_traj.human.model import N_DOF

#: first DOF index of each arm (alpha_1..alpha_4 follow), Ragaglia eq. (37) order
ARM_STARTS = (4, 8)
_EPS = 1e-9  # keep strictly inside the closed bounds against rounding in is_admissible()


def shoulder_alpha2_range(alpha1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ragaglia et al. eq. (34b) in rad (``safe_traj.human.limits.alpha2_range``)."""
    return alpha2_range(alpha1)


def shoulder_alpha3_range(alpha1: np.ndarray, alpha2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ragaglia et al. eq. (34c) in rad (``safe_traj.human.limits.alpha3_range``)."""
    return alpha3_range(alpha1, alpha2)


@dataclass(frozen=True, eq=False)
class SaturationBounds:
    """The box limits as (12,) arrays plus the walking/heading treatment (see module docstring).

    Build with :meth:`from_limits`. ``lengths_min``/``lengths_max`` (6,) keep the estimated
    segment lengths plausible (default 0.5x..1.5x of the model's dimensions).
    """

    pos_min: np.ndarray
    pos_max: np.ndarray
    vel_min: np.ndarray
    vel_max: np.ndarray
    acc_min: np.ndarray
    acc_max: np.ndarray
    theta_periodic: bool
    walk_vel: tuple[float, float, float, float]  # forward min, max, lateral min, max (m/s)
    walk_acc: tuple[float, float, float, float]
    lengths_min: np.ndarray
    lengths_max: np.ndarray
    coupled_shoulder: bool = True

    @classmethod
    def from_limits(
        cls,
        limits: HumanLimits,
        nominal_lengths: np.ndarray,
        allow_backward_walking: bool = True,
        length_range: tuple[float, float] = (0.5, 1.5),
        coupled_shoulder: bool | None = None,
    ) -> "SaturationBounds":
        """Arrays from ``limits.arrays()``; ``coupled_shoulder=None`` follows ``limits.coupled_shoulder``."""
        if coupled_shoulder is None:
            coupled_shoulder = bool(getattr(limits, "coupled_shoulder", True))
        arr = limits.arrays()
        a = {k: np.array(arr[k], dtype=float).reshape(N_DOF) for k in ("pos_min", "pos_max", "vel_min", "vel_max", "acc_min", "acc_max")}
        for k in ("min", "max"):
            for kind in ("vel", "acc"):
                if not np.all(np.isfinite(a[f"{kind}_{k}"])):
                    raise ConfigurationError(f"limits {kind}_{k} must be finite for saturation")
        theta_periodic = bool(limits.theta.periodic) or a["pos_max"][2] - a["pos_min"][2] >= 2.0 * math.pi - 1e-9
        vx_lo, vx_hi = float(a["vel_min"][0]), float(a["vel_max"][0])
        ax_lo, ax_hi = float(a["acc_min"][0]), float(a["acc_max"][0])
        if allow_backward_walking:
            m = max(abs(vx_lo), abs(vx_hi))
            vx_lo, vx_hi = -m, m
            m = max(abs(ax_lo), abs(ax_hi))
            ax_lo, ax_hi = -m, m
        walk_vel = (vx_lo, vx_hi, float(a["vel_min"][1]), float(a["vel_max"][1]))
        walk_acc = (ax_lo, ax_hi, float(a["acc_min"][1]), float(a["acc_max"][1]))
        nl = np.asarray(nominal_lengths, dtype=float)
        if length_range[0] <= 0 or length_range[1] < length_range[0]:
            raise ConfigurationError(f"length_range must be 0 < lo <= hi, got {length_range!r}")
        return cls(
            pos_min=a["pos_min"],
            pos_max=a["pos_max"],
            vel_min=a["vel_min"],
            vel_max=a["vel_max"],
            acc_min=a["acc_min"],
            acc_max=a["acc_max"],
            theta_periodic=bool(theta_periodic),
            walk_vel=walk_vel,
            walk_acc=walk_acc,
            lengths_min=nl * length_range[0],
            lengths_max=nl * length_range[1],
            coupled_shoulder=coupled_shoulder,
        )

    def position_bounds(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(12,) lower/upper position bounds at configuration p, with the coupled shoulder
        ranges of eq. (34) evaluated at p's alpha_1 (and alpha_2). Theta is unbounded if periodic."""
        lo = self.pos_min.copy()
        hi = self.pos_max.copy()
        if self.theta_periodic:
            lo[2], hi[2] = -math.inf, math.inf
        if self.coupled_shoulder:
            for s in ARM_STARTS:
                l2, h2 = shoulder_alpha2_range(p[s])
                lo[s + 1] = max(lo[s + 1], l2)
                hi[s + 1] = min(hi[s + 1], h2)
                l3, h3 = shoulder_alpha3_range(p[s], p[s + 1])
                lo[s + 2] = max(lo[s + 2], l3)
                hi[s + 2] = min(hi[s + 2], h3)
        return lo, hi


def _clip_inside(x: float, lo: float, hi: float) -> float:
    if lo > hi:  # empty coupled range (should not happen for eq. 34): take the middle
        return 0.5 * (lo + hi)
    lo_s = lo + _EPS if math.isfinite(lo) else lo
    hi_s = hi - _EPS if math.isfinite(hi) else hi
    if lo_s > hi_s:
        return 0.5 * (lo + hi)
    return min(max(x, lo_s), hi_s)


def saturate_positions(b: SaturationBounds, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (62) in place on p (12,), with coupled shoulders and periodic theta.
    Returns the (lo, hi) position bounds used (for eqs. 63-64)."""
    if b.theta_periodic:
        p[2] = (p[2] + math.pi) % (2.0 * math.pi) - math.pi
    lo = b.pos_min.copy()
    hi = b.pos_max.copy()
    if b.theta_periodic:
        lo[2], hi[2] = -math.inf, math.inf
    # independent DOFs first (vectorised), then the coupled chain per arm
    np.clip(p, np.where(np.isfinite(lo), lo + _EPS, lo), np.where(np.isfinite(hi), hi - _EPS, hi), out=p)
    if b.coupled_shoulder:
        for s in ARM_STARTS:
            l2, h2 = shoulder_alpha2_range(p[s])
            lo[s + 1] = max(lo[s + 1], float(l2))
            hi[s + 1] = min(hi[s + 1], float(h2))
            p[s + 1] = _clip_inside(p[s + 1], lo[s + 1], hi[s + 1])
            l3, h3 = shoulder_alpha3_range(p[s], p[s + 1])
            lo[s + 2] = max(lo[s + 2], float(l3))
            hi[s + 2] = min(hi[s + 2], float(h3))
            p[s + 2] = _clip_inside(p[s + 2], lo[s + 2], hi[s + 2])
    return lo, hi


def _box_step(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Effective bounds of eqs. (63)-(64): derivative bounds tightened so one step stays in [lo, hi]."""
    with np.errstate(invalid="ignore"):
        e_lo = np.maximum(x_lo, (lo - x) / dt)
        e_hi = np.minimum(x_hi, (hi - x) / dt)
    # rounding can make them cross by ~1e-16 when x sits on a bound
    e_hi = np.maximum(e_hi, e_lo)
    return e_lo, e_hi


def _walk_clip(vx: float, vy: float, theta: float, lim: tuple[float, float, float, float]) -> tuple[float, float]:
    """Clip a world-frame planar vector in the body frame (eqs. 32-33) and rotate back."""
    c, s = math.cos(theta), math.sin(theta)
    v = c * vx + s * vy
    vp = -s * vx + c * vy
    if lim[0] <= v <= lim[1] and lim[2] <= vp <= lim[3]:
        return vx, vy  # inside: untouched (no rounding from the rotation round trip)
    v = min(max(v, lim[0]), lim[1])
    vp = min(max(vp, lim[2]), lim[3])
    return c * v - s * vp, s * v + c * vp


def saturate(b: SaturationBounds, S: np.ndarray, dt: float) -> int:
    """Algorithm 3 lines 8-10 in place on the filter state ``S`` (18, 4) (columns p, p', p'', p''';
    rows 12 DOFs then 6 lengths). Returns how many values were changed (diagnostics)."""
    before = S[:, :3].copy()
    p = S[:N_DOF, 0]
    v = S[:N_DOF, 1]
    a = S[:N_DOF, 2]
    # 1. positions (eq. 62)
    lo, hi = saturate_positions(b, p)
    S[N_DOF:, 0] = np.clip(S[N_DOF:, 0], b.lengths_min, b.lengths_max)
    # 2. velocities (eqs. 63-65); walking DOFs in the body frame (eq. 33)
    vx, vy = _walk_clip(float(v[0]), float(v[1]), float(p[2]), b.walk_vel)
    v[0], v[1] = vx, vy
    v_lo, v_hi = _box_step(p, lo, hi, b.vel_min, b.vel_max, dt)
    v_lo[:2], v_hi[:2] = -math.inf, math.inf  # x, y handled above (their position box is +-inf)
    if b.theta_periodic:
        v_lo[2], v_hi[2] = b.vel_min[2], b.vel_max[2]
    np.clip(v, v_lo, v_hi, out=v)
    # 3. accelerations, same rule one order up
    ax, ay = _walk_clip(float(a[0]), float(a[1]), float(p[2]), b.walk_acc)
    a[0], a[1] = ax, ay
    a_lo, a_hi = _box_step(v, v_lo, v_hi, b.acc_min, b.acc_max, dt)
    a_lo[:2], a_hi[:2] = -math.inf, math.inf
    np.clip(a, a_lo, a_hi, out=a)
    return int(np.count_nonzero(S[:, :3] != before))


def satisfies_limits(b: SaturationBounds, p: np.ndarray, v: np.ndarray, a: np.ndarray, tol: float = 1e-7) -> bool:
    """True when (p, v, a) satisfy the bounds that :func:`saturate` enforces (test helper):
    positions incl. eq. (34), joint velocity/acceleration boxes, body-frame walking boxes."""
    p = np.asarray(p, dtype=float)
    lo, hi = b.position_bounds(p)
    if np.any(p < lo - tol) or np.any(p > hi + tol):
        return False
    if b.theta_periodic and not (-math.pi - tol <= p[2] <= math.pi + tol):
        return False
    for x, xlo, xhi, walk in ((v, b.vel_min, b.vel_max, b.walk_vel), (a, b.acc_min, b.acc_max, b.walk_acc)):
        x = np.asarray(x, dtype=float)
        if np.any(x[2:] < xlo[2:] - tol) or np.any(x[2:] > xhi[2:] + tol):
            return False
        c, s = math.cos(p[2]), math.sin(p[2])
        fwd, lat = c * x[0] + s * x[1], -s * x[0] + c * x[1]
        if not (walk[0] - tol <= fwd <= walk[1] + tol and walk[2] - tol <= lat <= walk[3] + tol):
            return False
    return True
