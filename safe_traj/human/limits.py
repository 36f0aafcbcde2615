"""Joint limits of the human model: Ragaglia et al. Table 1, coupled shoulder eq. (34), torso eq. (35).

Angles follow the conventions of :mod:`safe_traj.human.model` (alpha1 abduction, alpha2
flexion, alpha3 humeral rotation, alpha4 interior elbow angle; same values for both arms).
Eq. (34) is given in degrees in the paper; here it is evaluated in radians: with
``k = 180/pi`` the bilinear term ``2 a1 a2 / 810`` (deg) becomes ``(2 k / 810) a1 a2`` (rad).

Walking bounds (``x``, ``y``) are *body-frame* bounds of the unicycle with lateral walking
(eqs. 17-33): ``x`` bounds the forward speed ``v`` and its rate, ``y`` the lateral speed
``v_perp`` and its rate; the base *positions* are unbounded. The state ``p`` stores world
coordinates (eq. 37: ``pdot[X], pdot[Y]`` are ``v_x, v_y`` of eq. 31); a world-frame filter
converts with eq. (33), ``(v, v_perp) = Rz(theta)^T (v_x, v_y)``, before comparing with these
bounds (the reachability code does this). ``theta`` is periodic: its position bounds
``+-pi`` describe the wrap-around, not a limit, and are never used for clipping.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.model import DOF_NAMES, N_DOF, HumanDof, L1, L2, L3, R1, R2, R3, THETA

_K = 180.0 / np.pi
_D = np.pi / 180.0

# eq. (34) coefficients in radians
A1_MIN, A1_MAX = -9.0 * _D, 160.0 * _D                  # (34a)
A4_MIN, A4_MAX = 20.0 * _D, 180.0 * _D                  # (34d)
RHO_MIN, RHO_MAX = -30.0 * _D, 90.0 * _D                # (35)


def alpha2_range(alpha1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """eq. (34b): admissible alpha2 (rad) given alpha1 (rad)."""
    a1 = np.asarray(alpha1, dtype=np.float64)
    return -43.0 * _D + a1 / 3.0, 153.0 * _D - a1 / 6.0


def alpha3_range(alpha1: np.ndarray, alpha2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """eq. (34c): admissible alpha3 (rad) given alpha1, alpha2 (rad)."""
    a1 = np.asarray(alpha1, dtype=np.float64)
    a2 = np.asarray(alpha2, dtype=np.float64)
    lo = -90.0 * _D + 7.0 * a1 / 9.0 - a2 / 9.0 + (2.0 * _K / 810.0) * a1 * a2
    hi = 60.0 * _D + 4.0 * a1 / 9.0 - 5.0 * a2 / 9.0 + (5.0 * _K / 810.0) * a1 * a2
    return lo, hi


def shoulder_bounds(alpha1: np.ndarray, alpha2: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """eq. (34b, 34c): ``((a2_lo, a2_hi), (a3_lo, a3_hi))`` given alpha1 and alpha2 (rad)."""
    return alpha2_range(alpha1), alpha3_range(alpha1, alpha2)


def _bilinear_range_on_box(f, a_lo, a_hi, b_lo, b_hi) -> tuple[np.ndarray, np.ndarray]:
    # a bilinear function attains its extremes over a box at the corners
    vals = np.stack([f(a_lo, b_lo), f(a_lo, b_hi), f(a_hi, b_lo), f(a_hi, b_hi)])
    return vals.min(axis=0), vals.max(axis=0)


def shoulder_interval_bounds(
    a1_lo: np.ndarray, a1_hi: np.ndarray, a2_lo: np.ndarray, a2_hi: np.ndarray
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Outer bounds of alpha2 and alpha3 over an alpha1 x alpha2 box (eq. 34b/34c).

    Returns ``((a2_min, a2_max), (a3_min, a3_max))``: every admissible alpha2 for some alpha1
    in ``[a1_lo, a1_hi]``, and every admissible alpha3 for some (alpha1, alpha2) in the box,
    lies inside. Exact for the box (34b is linear, 34c bilinear: extremes at corners);
    conservative (larger) for the admissible region inside it.
    """
    a1_lo, a1_hi = np.asarray(a1_lo, float), np.asarray(a1_hi, float)
    # (34b): lower bound increasing, upper bound decreasing in alpha1
    a2_min = -43.0 * _D + np.minimum(a1_lo, a1_hi) / 3.0
    a2_max = 153.0 * _D - np.minimum(a1_lo, a1_hi) / 6.0
    A1 = np.stack([a1_lo, a1_lo, a1_hi, a1_hi])
    A2 = np.stack([np.asarray(a2_lo, float), np.asarray(a2_hi, float)] * 2)
    lo3, hi3 = alpha3_range(A1, A2)
    return (a2_min, a2_max), (lo3.min(axis=0), hi3.max(axis=0))


def _admissible_polygon_range(f) -> tuple[float, float]:
    """min/max of a bilinear f(a1, a2) over the (34a, 34b) polygon: edges + parabola vertices."""
    a1 = np.array([A1_MIN, A1_MAX])
    lo2, hi2 = alpha2_range(a1)
    verts = [(A1_MIN, lo2[0]), (A1_MAX, lo2[1]), (A1_MAX, hi2[1]), (A1_MIN, hi2[0])]
    best_lo, best_hi = np.inf, -np.inf
    for (pa, pb), (qa, qb) in zip(verts, verts[1:] + verts[:1]):
        # f along the edge is a quadratic in t; sample endpoints and a dense grid (includes vertex)
        t = np.linspace(0.0, 1.0, 2001)
        v = f(pa + t * (qa - pa), pb + t * (qb - pb))
        best_lo, best_hi = min(best_lo, float(v.min())), max(best_hi, float(v.max()))
    return best_lo, best_hi


@dataclass(frozen=True)
class DofBounds:
    """Bounds of one DOF: position (m or rad), velocity (per s), acceleration (per s^2).

    Validated: all ``min <= max``; velocities and accelerations finite; positions may be
    infinite (walking); reachability (Algorithm 1) additionally needs
    ``acc_min <= 0 <= acc_max`` (a human can always stop accelerating), checked here.
    ``periodic`` marks an angle whose position bounds describe a wrap-around (theta), never
    used to clip a reachable interval.
    """

    pos_min: float
    pos_max: float
    vel_min: float
    vel_max: float
    acc_min: float
    acc_max: float
    periodic: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "periodic":
                continue
            v = getattr(self, f.name)
            try:
                fv = float(v)
            except (TypeError, ValueError) as exc:
                raise ConfigurationError(f"DofBounds.{f.name} must be a number, got {v!r}") from exc
            if np.isnan(fv) or (not f.name.startswith("pos") and not np.isfinite(fv)):
                raise ConfigurationError(f"DofBounds.{f.name} must be finite, got {v!r}")
            object.__setattr__(self, f.name, fv)
        for k in ("pos", "vel", "acc"):
            lo, hi = getattr(self, f"{k}_min"), getattr(self, f"{k}_max")
            if lo > hi:
                raise ConfigurationError(f"DofBounds: {k}_min={lo} > {k}_max={hi}")
        if not (self.acc_min <= 0.0 <= self.acc_max):
            raise ConfigurationError(
                f"DofBounds: need acc_min <= 0 <= acc_max for a sound reachable set, got [{self.acc_min}, {self.acc_max}]")
        object.__setattr__(self, "periodic", bool(self.periodic))


@dataclass(frozen=True)
class HumanLimits:
    """One :class:`DofBounds` per DOF of :mod:`safe_traj.human.model` (named fields).

    ``x``/``y`` are body-frame walking bounds (forward / lateral, see the module docstring).
    ``r2, r3, l2, l3`` position bounds are the outer box of eq. (34b/34c); with
    ``coupled_shoulder=True`` the coupled eq. (34) is applied on top (``is_admissible``,
    ``project_admissible``, and the reachable-interval clipping).
    """

    x: DofBounds
    y: DofBounds
    theta: DofBounds
    rho: DofBounds
    r1: DofBounds
    r2: DofBounds
    r3: DofBounds
    r4: DofBounds
    l1: DofBounds
    l2: DofBounds
    l3: DofBounds
    l4: DofBounds
    coupled_shoulder: bool = True

    def __post_init__(self) -> None:
        for n in DOF_NAMES:
            if not isinstance(getattr(self, n), DofBounds):
                raise ConfigurationError(f"HumanLimits.{n} must be DofBounds, got {type(getattr(self, n)).__name__}")

    def __getitem__(self, dof: int | HumanDof) -> DofBounds:
        return getattr(self, DOF_NAMES[int(dof)])

    def arrays(self) -> dict[str, np.ndarray]:
        """``pos_min, pos_max, vel_min, vel_max, acc_min, acc_max`` as ``(12,)`` read-only arrays
        (DOF order), plus ``periodic`` (bool). Computed once (the limits are immutable)."""
        return self._arrays

    @cached_property
    def _arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for key in ("pos_min", "pos_max", "vel_min", "vel_max", "acc_min", "acc_max"):
            a = np.array([getattr(getattr(self, n), key) for n in DOF_NAMES], dtype=np.float64)
            a.setflags(write=False)
            out[key] = a
        per = np.array([getattr(self, n).periodic for n in DOF_NAMES])
        per.setflags(write=False)
        out["periodic"] = per
        return out

    def replace(self, **changes: DofBounds) -> "HumanLimits":
        from dataclasses import replace as _replace

        return _replace(self, **changes)

    @classmethod
    def ragaglia2018(cls, backward_speed: float = 0.0) -> "HumanLimits":
        """Ragaglia et al. Table 1 (eqs. 34, 35 for the positions).

        ``backward_speed`` (m/s, >= 0): Table 1 (and eq. 18) forbid walking backward
        (``v >= 0``). That is a modelling assumption, not a conservative bound: people do
        step back. Pass e.g. 0.5 to allow it (``x.vel_min = -backward_speed``). Even with 0,
        a human *measured* moving backward stays covered, because every reachable interval
        contains the measured velocity (eq. 40 applied to velocities).
        """
        bs = float(backward_speed)
        if not np.isfinite(bs) or bs < 0.0:
            raise ConfigurationError(f"backward_speed must be >= 0 m/s, got {backward_speed!r}")
        pi = np.pi
        inf = np.inf
        a2lo, a2hi = float(alpha2_range(np.array([A1_MIN, A1_MAX]))[0].min()), float(alpha2_range(np.array([A1_MIN, A1_MAX]))[1].max())
        a3lo = _admissible_polygon_range(lambda a, b: alpha3_range(a, b)[0])[0]
        a3hi = _admissible_polygon_range(lambda a, b: alpha3_range(a, b)[1])[1]
        arm = dict(
            a1=DofBounds(-pi / 20, 8 * pi / 9, -pi / 2, pi / 2, -pi / 4, pi / 4),
            a2=DofBounds(a2lo, a2hi, -pi / 2, pi / 2, -pi / 4, pi / 4),
            a3=DofBounds(a3lo, a3hi, -pi / 2, pi / 2, -pi / 4, pi / 4),
            a4=DofBounds(pi / 9, pi, -3 * pi / 10, 3 * pi / 10, -3 * pi / 20, 3 * pi / 20),
        )
        return cls(
            x=DofBounds(-inf, inf, -bs, 0.8, -0.1, 0.1),
            y=DofBounds(-inf, inf, -0.8, 0.8, -0.1, 0.1),
            theta=DofBounds(-pi, pi, -pi / 4, pi / 4, -pi / 8, pi / 8, periodic=True),
            rho=DofBounds(-pi / 6, pi / 2, -pi / 10, pi / 10, -pi / 20, pi / 20),
            r1=arm["a1"], r2=arm["a2"], r3=arm["a3"], r4=arm["a4"],
            l1=arm["a1"], l2=arm["a2"], l3=arm["a3"], l4=arm["a4"],
        )

    # ---------------------------------------------------------------- admissibility
    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        a = self._arrays
        lo, hi = a["pos_min"].copy(), a["pos_max"].copy()
        lo[THETA], hi[THETA] = -np.inf, np.inf  # periodic
        return lo, hi

    def is_admissible(self, p: np.ndarray, tol: float = 1e-9) -> bool | np.ndarray:
        """Whether ``p`` ((12,) or (N, 12)) satisfies the box limits and eq. (34) (``tol`` rad/m)."""
        q = np.asarray(p, dtype=np.float64)
        single = q.ndim == 1
        q2 = np.atleast_2d(q)
        if q2.shape[1] != N_DOF:
            raise InputError(f"p must have 12 entries, got {q.shape}")
        lo, hi = self._box()
        ok = np.all((q2 >= lo - tol) & (q2 <= hi + tol), axis=1)
        if self.coupled_shoulder:
            for i1, i2, i3 in ((R1, R2, R3), (L1, L2, L3)):
                (l2, h2), (l3, h3) = shoulder_bounds(q2[:, i1], q2[:, i2])
                ok &= (q2[:, i2] >= l2 - tol) & (q2[:, i2] <= h2 + tol)
                ok &= (q2[:, i3] >= l3 - tol) & (q2[:, i3] <= h3 + tol)
        return bool(ok[0]) if single else ok

    def project_admissible(self, p: np.ndarray) -> np.ndarray:
        """Clip ``p`` into the admissible set: box first, then alpha2 by (34b) at the clipped
        alpha1, then alpha3 by (34c) at the clipped (alpha1, alpha2); theta wrapped to [-pi, pi).
        The result satisfies :meth:`is_admissible` (the (34b) range is never empty on 34a)."""
        q = np.array(p, dtype=np.float64)
        single = q.ndim == 1
        q2 = np.atleast_2d(q)
        lo, hi = self._box()
        q2 = np.clip(q2, lo, hi)
        q2[:, THETA] = (q2[:, THETA] + np.pi) % (2 * np.pi) - np.pi
        if self.coupled_shoulder:
            for i1, i2, i3 in ((R1, R2, R3), (L1, L2, L3)):
                l2, h2 = alpha2_range(q2[:, i1])
                q2[:, i2] = np.clip(q2[:, i2], l2, h2)
                l3, h3 = alpha3_range(q2[:, i1], q2[:, i2])
                q2[:, i3] = np.clip(q2[:, i3], l3, np.maximum(l3, h3))
        return q2[0] if single else q2
