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


# eq. (34b, 34c) in radians, the same coefficients as safe_traj.human.limits.alpha2_range /
# alpha3_range (tests/fusion/test_saturation.py checks the equality)
_DEG = math.pi / 180.0
_A2_LO0, _A2_HI0 = -43.0 * _DEG, 153.0 * _DEG
_A3_LO0, _A3_HI0 = -90.0 * _DEG, 60.0 * _DEG
_A3_LO_K, _A3_HI_K = 2.0 / (810.0 * _DEG), 5.0 / (810.0 * _DEG)


def _boxes(b: SaturationBounds) -> tuple[np.ndarray, ...]:
    """Cached (12,) boxes: positions shrunk by eps (theta free if periodic), joint velocity and
    acceleration boxes with x, y free (they are saturated in the body frame instead)."""
    cached = b.__dict__.get("_boxes_cache")
    if cached is not None:
        return cached
    plo = np.where(np.isfinite(b.pos_min), b.pos_min + _EPS, b.pos_min)
    phi = np.where(np.isfinite(b.pos_max), b.pos_max - _EPS, b.pos_max)
    if b.theta_periodic:
        plo[2], phi[2] = -math.inf, math.inf
    vlo, vhi = b.vel_min.copy(), b.vel_max.copy()
    alo, ahi = b.acc_min.copy(), b.acc_max.copy()
    for arr, val in ((vlo, -math.inf), (vhi, math.inf), (alo, -math.inf), (ahi, math.inf)):
        arr[:2] = val
    cached = (plo, phi, vlo, vhi, alo, ahi)
    object.__setattr__(b, "_boxes_cache", cached)
    return cached


def saturate_positions(b: SaturationBounds, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (62) in place on p (12,), with coupled shoulders (eq. 34, both arms at once) and
    periodic theta. Returns the (lo, hi) position bounds used (for eqs. 63-64)."""
    plo, phi = _boxes(b)[:2]
    if b.theta_periodic:
        th = float(p[2])
        if not (-math.pi <= th < math.pi):
            p[2] = (th + math.pi) % (2.0 * math.pi) - math.pi
    np.minimum(np.maximum(p, plo, out=p), phi, out=p)
    lo, hi = plo.copy(), phi.copy()
    if b.coupled_shoulder:
        # two arms: plain floats are much faster than numpy on 2-element arrays
        for s in ARM_STARTS:
            a1 = float(p[s])
            lo2 = max(float(plo[s + 1]), _A2_LO0 + a1 / 3.0 + _EPS)  # eq. (34b)
            hi2 = max(min(float(phi[s + 1]), _A2_HI0 - a1 / 6.0 - _EPS), lo2)  # never empty on (34a)
            a2 = min(max(float(p[s + 1]), lo2), hi2)
            p[s + 1] = a2
            lo3 = max(float(plo[s + 2]), _A3_LO0 + 7.0 * a1 / 9.0 - a2 / 9.0 + _A3_LO_K * a1 * a2 + _EPS)  # (34c)
            hi3 = max(min(float(phi[s + 2]), _A3_HI0 + 4.0 * a1 / 9.0 - 5.0 * a2 / 9.0 + _A3_HI_K * a1 * a2 - _EPS), lo3)
            p[s + 2] = min(max(float(p[s + 2]), lo3), hi3)
            lo[s + 1], hi[s + 1], lo[s + 2], hi[s + 2] = lo2, hi2, lo3, hi3
    return lo, hi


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


def _margin_boxes(b: SaturationBounds, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(18, 3) lower/upper boxes on S[:, :3] inside which eqs. (62)-(65) change nothing: positions
    at least one velocity step from their bounds, velocities at least one acceleration step from
    theirs (so the step rules of eqs. 63-64 do not bind); lengths in their range."""
    cache = b.__dict__.setdefault("_margin_cache", {})
    got = cache.get(dt)
    if got is not None:
        return got
    plo, phi, vlo, vhi, alo, ahi = _boxes(b)
    lo = np.full((N_DOF + 6, 3), -math.inf)
    hi = np.full((N_DOF + 6, 3), math.inf)
    with np.errstate(invalid="ignore"):
        lo[:N_DOF, 0] = plo - np.minimum(vlo, 0.0) * dt
        hi[:N_DOF, 0] = phi - np.maximum(vhi, 0.0) * dt
        lo[:N_DOF, 1] = vlo - np.minimum(alo, 0.0) * dt
        hi[:N_DOF, 1] = vhi - np.maximum(ahi, 0.0) * dt
    lo[:N_DOF, 2], hi[:N_DOF, 2] = alo, ahi
    lo[N_DOF:, 0], hi[N_DOF:, 0] = b.lengths_min, b.lengths_max
    lo[N_DOF:, 1:], hi[N_DOF:, 1:] = 0.0, 0.0  # the length channels carry no derivatives
    lo[np.isnan(lo)] = -math.inf
    hi[np.isnan(hi)] = math.inf
    cache[dt] = (lo, hi)
    return lo, hi


def _fast_level(b: SaturationBounds, S: np.ndarray, dt: float) -> int:
    """Fast-path classification: 2 if :func:`saturate` would leave ``S`` exactly as it is; 1 if
    positions and velocities are far enough inside their bounds that the step rules of eqs. (63)-(64)
    do not bind and only the accelerations may need clipping to their box; 0 otherwise."""
    lo, hi = _margin_boxes(b, dt)
    X = S[:, :2]
    if not ((X >= lo[:, :2]) & (X <= hi[:, :2])).all():
        return 0
    th = float(S[2, 0])
    if b.theta_periodic and not (-math.pi <= th < math.pi):
        return 0
    c, s = math.cos(th), math.sin(th)
    lim = b.walk_vel
    x, y = float(S[0, 1]), float(S[1, 1])
    f, lat = c * x + s * y, -s * x + c * y
    if not (lim[0] <= f <= lim[1] and lim[2] <= lat <= lim[3]):
        return 0
    if b.coupled_shoulder:
        plo, phi, vlo, vhi = _boxes(b)[:4]
        for k in ARM_STARTS:
            a1, a2, a3 = float(S[k, 0]), float(S[k + 1, 0]), float(S[k + 2, 0])
            lo2 = max(float(plo[k + 1]), _A2_LO0 + a1 / 3.0 + _EPS)
            hi2 = min(float(phi[k + 1]), _A2_HI0 - a1 / 6.0 - _EPS)
            if not (lo2 - min(float(vlo[k + 1]), 0.0) * dt <= a2 <= hi2 - max(float(vhi[k + 1]), 0.0) * dt):
                return 0
            lo3 = max(float(plo[k + 2]), _A3_LO0 + 7.0 * a1 / 9.0 - a2 / 9.0 + _A3_LO_K * a1 * a2 + _EPS)
            hi3 = min(float(phi[k + 2]), _A3_HI0 + 4.0 * a1 / 9.0 - 5.0 * a2 / 9.0 + _A3_HI_K * a1 * a2 - _EPS)
            if not (lo3 - min(float(vlo[k + 2]), 0.0) * dt <= a3 <= hi3 - max(float(vhi[k + 2]), 0.0) * dt):
                return 0
    A = S[:, 2]
    if not ((A >= lo[:, 2]) & (A <= hi[:, 2])).all():
        return 1
    lim = b.walk_acc
    x, y = float(S[0, 2]), float(S[1, 2])
    f, lat = c * x + s * y, -s * x + c * y
    if not (lim[0] <= f <= lim[1] and lim[2] <= lat <= lim[3]):
        return 1
    return 2


def _unchanged(b: SaturationBounds, S: np.ndarray, dt: float) -> bool:
    """True only if :func:`saturate` would leave ``S`` exactly as it is."""
    return _fast_level(b, S, dt) == 2


def saturate(b: SaturationBounds, S: np.ndarray, dt: float) -> int:
    """Algorithm 3 lines 8-10 in place on the filter state ``S`` (18, 4) (columns: position,
    velocity, acceleration, jerk; rows 12 DOFs then 6 lengths). Returns how many values were
    changed (diagnostics).

    Two exact shortcuts of the full computation (:func:`_saturate_full`): nothing to do, or only the
    acceleration box of step 3 binding (positions and velocities inside with a one-step margin, so
    the step rules of eqs. 63-64 give the plain boxes)."""
    level = _fast_level(b, S, dt)
    if level == 2:
        return 0
    if level == 1:
        a = S[:N_DOF, 2]
        before = a.copy()
        alo_box, ahi_box = _boxes(b)[4:]
        a[0], a[1] = _walk_clip(float(a[0]), float(a[1]), float(S[2, 0]), b.walk_acc)
        np.minimum(np.maximum(a, alo_box, out=a), ahi_box, out=a)
        return int(np.count_nonzero(a != before))
    return _saturate_full(b, S, dt)


def _saturate_full(b: SaturationBounds, S: np.ndarray, dt: float) -> int:
    """The saturation of :func:`saturate` without the fast path."""
    _, _, vlo_box, vhi_box, alo_box, ahi_box = _boxes(b)
    before = S[:, :3].copy()
    p = S[:N_DOF, 0]
    v = S[:N_DOF, 1]
    a = S[:N_DOF, 2]
    inv_dt = 1.0 / dt
    # 1. positions (eq. 62)
    lo, hi = saturate_positions(b, p)
    lengths = S[N_DOF:, 0]
    np.minimum(np.maximum(lengths, b.lengths_min, out=lengths), b.lengths_max, out=lengths)
    th = float(p[2])
    # 2. velocities (eqs. 63-65); walking DOFs in the body frame (eq. 33)
    v[0], v[1] = _walk_clip(float(v[0]), float(v[1]), th, b.walk_vel)
    v_lo = np.maximum(vlo_box, (lo - p) * inv_dt)
    v_hi = np.minimum(vhi_box, (hi - p) * inv_dt)
    np.maximum(v_hi, v_lo, out=v_hi)  # rounding when p sits on a bound
    np.minimum(np.maximum(v, v_lo, out=v), v_hi, out=v)
    # 3. accelerations, the same rule one order up
    a[0], a[1] = _walk_clip(float(a[0]), float(a[1]), th, b.walk_acc)
    a_lo = np.maximum(alo_box, (v_lo - v) * inv_dt)
    a_hi = np.minimum(ahi_box, (v_hi - v) * inv_dt)
    np.maximum(a_hi, a_lo, out=a_hi)
    np.minimum(np.maximum(a, a_lo, out=a), a_hi, out=a)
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
