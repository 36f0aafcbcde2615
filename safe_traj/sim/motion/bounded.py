r"""Adversarial humans that never leave the model's bounds: admissible sampled accelerations with a verified brake.

An adversary is a closed-loop ground-truth motion source: at every tick :meth:`Adversary.advance`
receives the robot's link capsules (axes ``seg_a``-``seg_b``, radii) and the TCP, picks one joint
acceleration ``p''`` for the coming tick and integrates the 12-DOF joint state of
:mod:`safe_traj.human.model` exactly (constant acceleration over the tick)::

    p_{k+1} = p_k + dt p'_k + dt²/2 p''_k,      p'_{k+1} = p'_k + dt p''_k.

**The model's bounds** (Ragaglia et al. Table 1, coupled shoulder eq. (34), torso eq. (35)), in the
form the simulation checks them (``HumanAgent.out_of_bounds``, ``check_joint_motion``): at every
tick the positions are admissible (:meth:`HumanLimits.is_admissible`), the velocities and
accelerations of ``rho`` and the arms are within their boxes, ``theta'`` / ``theta''`` within the
``theta`` bounds, and the base velocity and acceleration, resolved in the body frame
(``Rz(theta)^T``, eq. 33), lie in the ``x`` (forward) / ``y`` (lateral) boxes. The base
acceleration is further restricted to the disc ``|p''_xy| <= a_walk = min |x, y acceleration
bounds|`` (inside the box for every heading, so the body-frame check holds whichever ``theta`` it
is resolved in: the stricter reading).

**Why the bounds are never left (failsafe induction, as Pereira & Althoff's verified stop).** Every
DOF group (walking ``x, y, theta``; ``rho``; each arm) has a deterministic *brake*: each revolute
DOF decelerates at ``b_j = min(|acc_min_j|, acc_max_j)`` with the exact discrete law
``p'' = clip(-p'/dt, -b_j, b_j)`` until it rests; the base decelerates along ``-p'_xy`` with
``min(a_walk, |p'_xy| / dt)`` (its direction is kept, so the body-frame speed only shrinks and the
heading's brake sweeps it monotonically). A candidate acceleration is accepted for a group only if
(i) it is within the acceleration bounds, (ii) the next velocity is within the velocity bounds,
(iii) the next position is admissible and (iv) the whole brake rollout from the next state (every
tick until rest, closed form) stays admissible; otherwise that group brakes. The brake of a state
whose brake was verified is the tail of the verified rollout, so by induction from a resting
admissible start every executed state is admissible, whatever the policy asks for. The check uses
limits shrunk by :data:`MARGIN` against rounding. :attr:`Adversary.out_of_bounds_ticks` counts, with
an independent check of the executed state against the true limits, ticks where this failed (it must
stay 0; the tests drive every adversary against random robots and assert it).

Policies only choose among admissible candidates: bang-bang corners (every DOF at a bound or 0),
the corner along the gradient of the objective, uniform random accelerations, coasting and braking,
each clipped so that the next velocity is within bounds. Randomness comes from the generator the
adversary is given (seeded from the run's seed), so a run stays a pure function of (scenario, seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import A1_MAX, A1_MIN, A4_MAX, A4_MIN, HumanLimits, alpha2_range, alpha3_range
from safe_traj.sim.motion.keyframe import neutral_pose
from safe_traj.human.model import (
    L1, L4, N_DOF, R1, R4, RHO, TABLE2_RADII, THETA, X, Y, HumanDimensions, HumanModel, PointIndex,
)

#: limits are shrunk by this much (rad, m/s, ...) in the acceptance checks (rounding of the closed forms)
MARGIN = 1e-7
#: groups of DOFs braked and verified together (index arrays into p)
WALK = np.array([X, Y, THETA])
ARMS = (np.arange(R1, R4 + 1), np.arange(L1, L4 + 1))
_GROUPS = (WALK, np.array([RHO]), ARMS[0], ARMS[1])
#: body sample points for distances: the 9 skeleton points + arm midpoints, with their Table 2 radii
_SEGMENTS = (("r_upper_arm", PointIndex.R_SHOULDER, PointIndex.R_ELBOW), ("r_forearm", PointIndex.R_ELBOW, PointIndex.R_WRIST),
             ("l_upper_arm", PointIndex.L_SHOULDER, PointIndex.L_ELBOW), ("l_forearm", PointIndex.L_ELBOW, PointIndex.L_WRIST),
             ("head", PointIndex.NECK, PointIndex.HEAD))


def _point_radii() -> np.ndarray:
    r = np.full(9, TABLE2_RADII["thorax"])
    r[PointIndex.HEAD] = TABLE2_RADII["head"]
    for p in (PointIndex.R_ELBOW, PointIndex.R_WRIST, PointIndex.L_ELBOW, PointIndex.L_WRIST):
        r[p] = TABLE2_RADII["r_forearm"]
    extra = [TABLE2_RADII[name] for name, _, _ in _SEGMENTS]
    return np.concatenate([r, extra])


POINT_RADII = _point_radii()


def body_samples(pts: np.ndarray) -> np.ndarray:
    """Sample points of the body ``(..., 14, 3)`` from skeleton points ``(..., 9, 3)`` (see :data:`POINT_RADII`)."""
    mids = [0.5 * (pts[..., a, :] + pts[..., b, :]) for _, a, b in _SEGMENTS]
    return np.concatenate([pts, np.stack(mids, axis=-2)], axis=-2)


def _kernels():
    """``safe_traj._core`` when it has the adversaries' kernels (src/sim_check.cpp), else None."""
    try:
        from safe_traj import _core
    except ImportError:
        return None
    return _core if hasattr(_core, "sim_adversary_accept") else None


#: the compiled kernels of :func:`points_to_capsules` and ``BoundedHumanDynamics._accept`` (the same
#: operations in the same order as the numpy code below, which stays the reference; None: numpy)
_CORE = _kernels()


def points_to_capsules(P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Distance (m) from points ``P (..., 3)`` to the nearest capsule surface, ``(...)`` (negative inside)."""
    if _CORE is not None and len(radii):
        P = np.ascontiguousarray(P, dtype=float)
        out = np.empty(P.shape[:-1])
        c = np.ascontiguousarray
        _CORE.sim_points_capsules_distance(P, c(seg_a, dtype=float), c(seg_b, dtype=float), c(radii, dtype=float), out)
        return out
    return points_to_capsules_reference(P, seg_a, seg_b, radii)


def points_to_capsules_reference(P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """:func:`points_to_capsules` in numpy (the reference)."""
    ab = seg_b - seg_a  # (m, 3)
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    ap = P[..., None, :] - seg_a  # (..., m, 3)
    s = np.clip(np.einsum("...mj,mj->...m", ap, ab) / L2, 0.0, 1.0)
    d = np.linalg.norm(ap - s[..., None] * ab, axis=-1) - radii
    return d.min(axis=-1)


@dataclass(frozen=True)
class AdversaryParams:
    """Common parameters (validated). ``start`` (m), ``heading`` (rad), ``speed`` (m/s, initial forward
    walking speed), ``t_start`` (s: before it the person stands where placed, at the initial speed zeroed),
    ``candidates`` (sampled accelerations per tick), ``lookahead`` (s, greedy prediction horizon)."""

    start: tuple[float, float] = (1.85, 0.0)
    heading: float = math.pi
    speed: float = 0.0
    t_start: float = 0.0
    stature: float = 1.75
    candidates: int = 24
    lookahead: float = 0.3

    def __post_init__(self) -> None:
        if not all(math.isfinite(float(x)) for x in (*self.start, self.heading, self.speed, self.t_start, self.lookahead)):
            raise ConfigurationError(f"AdversaryParams: non-finite value in {self!r}")
        if self.speed < 0 or self.t_start < 0 or self.lookahead <= 0:
            raise ConfigurationError(f"AdversaryParams: speed, t_start must be >= 0 and lookahead > 0, got "
                                     f"{self.speed}, {self.t_start}, {self.lookahead}")
        if not 4 <= int(self.candidates) <= 512:
            raise ConfigurationError(f"AdversaryParams.candidates must be within [4, 512], got {self.candidates}")


class BoundedHumanDynamics:
    """The 12-DOF joint state integrated under accelerations made admissible per DOF group (module docstring)."""

    def __init__(self, limits: HumanLimits, dt: float, p0: np.ndarray, v0: np.ndarray | None = None) -> None:
        if not dt > 0:
            raise ConfigurationError(f"dt must be > 0 s, got {dt!r}")
        self.limits = limits
        self.dt = float(dt)
        a = limits.arrays()
        self.acc_lo = np.array(a["acc_min"], float)
        self.acc_hi = np.array(a["acc_max"], float)
        self.vel_lo = np.array(a["vel_min"], float) + MARGIN
        self.vel_hi = np.array(a["vel_max"], float) - MARGIN
        self.vel_raw_lo = np.array(a["vel_min"], float)
        self.vel_raw_hi = np.array(a["vel_max"], float)
        self.pos_lo = np.array(a["pos_min"], float) + MARGIN
        self.pos_hi = np.array(a["pos_max"], float) - MARGIN
        self.brake_acc = np.minimum(-self.acc_lo, self.acc_hi)
        self.a_walk = float(min(-self.acc_lo[X], self.acc_hi[X], -self.acc_lo[Y], self.acc_hi[Y]))
        if np.any(self.brake_acc[2:] <= 0) or self.a_walk <= 0:
            raise ConfigurationError("adversaries need acceleration bounds with acc_min < 0 < acc_max on every DOF")
        # the compiled _accept's constants (src/sim_check.cpp, adversary_accept)
        self._lim = np.concatenate([self.vel_lo, self.vel_hi, self.pos_lo, self.pos_hi, self.brake_acc,
                                    [self.vel_raw_lo[X], self.vel_raw_hi[X], self.vel_raw_lo[Y], self.vel_raw_hi[Y],
                                     self.dt, MARGIN]])
        self.p = np.array(p0, float).reshape(N_DOF)
        self.v = np.zeros(N_DOF) if v0 is None else np.array(v0, float).reshape(N_DOF)
        self.a = np.zeros(N_DOF)
        if not limits.is_admissible(self.p, tol=0.0):
            raise ConfigurationError(f"adversary start posture is not admissible: {self.p.tolist()}")
        ok = self._accept(self.p[None], self.v[None])
        if not ok.all():
            raise ConfigurationError(f"adversary start state has no admissible brake (groups ok: {ok[0].tolist()}): "
                                     f"v = {self.v.tolist()}")

    # ------------------------------------------------------------ brakes
    def brake_acceleration(self, v: np.ndarray) -> np.ndarray:
        """The brake of every group at velocities ``v (..., 12)`` (module docstring)."""
        dt = self.dt
        a = np.clip(-v / dt, -self.brake_acc, self.brake_acc)
        s = np.linalg.norm(v[..., :2], axis=-1, keepdims=True)
        mag = np.minimum(self.a_walk, s / dt)
        a[..., :2] = -v[..., :2] / np.maximum(s, 1e-300) * mag
        return a

    def _stop_distance(self, u: np.ndarray, b: float | np.ndarray) -> np.ndarray:
        """Distance (>= 0) covered by the discrete brake ``p'' = clip(-p'/dt, -b, b)`` from speed ``u >= 0``:
        ``n = floor(u / (b dt))`` full steps, then one step removing the residual speed ``r``."""
        dt = self.dt
        n = np.floor(u / (b * dt))
        r = u - n * b * dt
        t = n * dt
        return u * t - 0.5 * b * t * t + 0.5 * dt * r

    def _brake_interval(self, p: np.ndarray, v: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every position of the brake from ``(p, v)`` lies in ``[lo, hi]`` (each DOF moves monotonically
        from ``p`` to its stop point)."""
        stop = p + np.sign(v) * self._stop_distance(np.abs(v), b)
        return np.minimum(p, stop), np.maximum(p, stop)

    def _accept(self, P: np.ndarray, V: np.ndarray) -> np.ndarray:
        """:meth:`_accept_reference` by the compiled kernel when it is built (same operations)."""
        if _CORE is None:
            return self._accept_reference(P, V)
        ok = np.empty((P.shape[0], 4), dtype=np.uint8)
        _CORE.sim_adversary_accept(np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(V, dtype=float),
                                   self._lim, ok)
        return ok.astype(bool)

    def _accept_reference(self, P: np.ndarray, V: np.ndarray) -> np.ndarray:
        """For states ``(C, 12)`` (next positions and velocities), whether each group's state and whole
        brake are admissible: ``(C, 4)`` bools for (walking, rho, right arm, left arm).

        Sufficient checks (conservative): each braking DOF moves monotonically, so its positions lie
        in the interval between its position and its stop point; the box bounds are checked on it,
        and eq. (34b)/(34c) on the whole box of the three shoulder intervals (34b is linear, 34c
        bilinear: their extremes over a box are at its corners). The velocities only shrink."""
        C = P.shape[0]
        ok = np.ones((C, 4), bool)
        vin = (V >= self.vel_lo) & (V <= self.vel_hi)
        ok[:, 0] &= vin[:, THETA]
        ok[:, 1] &= vin[:, RHO]
        ok[:, 2] &= vin[:, ARMS[0]].all(axis=1)
        ok[:, 3] &= vin[:, ARMS[1]].all(axis=1)
        lo, hi = self._brake_interval(P[:, 2:], V[:, 2:], self.brake_acc[2:])
        lo = np.concatenate([P[:, :2], lo], axis=1)
        hi = np.concatenate([P[:, :2], hi], axis=1)
        inbox = (lo >= self.pos_lo) & (hi <= self.pos_hi)
        ok[:, 1] &= inbox[:, RHO]
        m = MARGIN
        for g, idx in enumerate(ARMS):
            i1, i2, i3, _ = idx
            good = inbox[:, idx].all(axis=1)
            good &= (lo[:, i1] >= A1_MIN + m) & (hi[:, i1] <= A1_MAX - m)
            good &= (lo[:, idx[3]] >= A4_MIN + m) & (hi[:, idx[3]] <= A4_MAX - m)
            # (34b): alpha2 >= -43 deg + alpha1/3 (worst: alpha1 high), alpha2 <= 153 deg - alpha1/6 (worst: alpha1 high)
            l2, h2 = alpha2_range(hi[:, i1])
            good &= (lo[:, i2] >= l2 + m) & (hi[:, i2] <= h2 - m)
            # (34c) over the (alpha1, alpha2) box corners
            A1 = np.stack([lo[:, i1], lo[:, i1], hi[:, i1], hi[:, i1]])
            A2 = np.stack([lo[:, i2], hi[:, i2], lo[:, i2], hi[:, i2]])
            l3, h3 = alpha3_range(A1, A2)
            good &= (lo[:, i3] >= l3.max(axis=0) + m) & (hi[:, i3] <= h3.min(axis=0) - m)
            ok[:, 2 + g] &= good
        ok[:, 0] &= self._walk_ok(P[:, THETA], V[:, :2], V[:, THETA])
        return ok

    def _walk_ok(self, theta: np.ndarray, vxy: np.ndarray, om: np.ndarray) -> np.ndarray:
        """The base's body-frame velocity stays in the x/y boxes along the brake (sufficient check).

        The brake keeps the world direction ``phi`` of the base velocity and shrinks its speed from
        ``s``; the heading moves monotonically by its stop distance, so the body-frame direction
        ``psi = phi - theta`` sweeps an interval ``I`` and every body velocity is ``s' u(psi)`` with
        ``s' <= s``, ``psi`` in ``I``: inside the box if the arc ``s u(I)`` is (the box contains 0)."""
        s = np.linalg.norm(vxy, axis=1)
        dth = np.sign(om) * self._stop_distance(np.abs(om), self.brake_acc[THETA])
        psi0 = np.arctan2(vxy[:, 1], vxy[:, 0]) - theta
        a = np.minimum(psi0, psi0 - dth)
        b = np.maximum(psi0, psi0 - dth)
        cmin, cmax = self._cos_range(a, b)
        smin, smax = self._cos_range(a - 0.5 * math.pi, b - 0.5 * math.pi)  # sin(x) = cos(x - pi/2)
        # the arc check over-approximates the speed (s, not the shrinking s'), so the raw bounds are used
        # with a rounding allowance of 1e-12 m/s only (a forward bound of 0, no backward walking, stays exact)
        e = 1e-12
        ok = (s * cmin >= self.vel_raw_lo[X] - e) & (s * cmax <= self.vel_raw_hi[X] + e)
        ok &= (s * smin >= self.vel_raw_lo[Y] - e) & (s * smax <= self.vel_raw_hi[Y] + e)
        return ok | (s == 0.0)

    @staticmethod
    def _cos_range(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """min and max of cos over ``[a, b]`` (elementwise, ``a <= b``)."""
        ca, cb = np.cos(a), np.cos(b)
        lo, hi = np.minimum(ca, cb), np.maximum(ca, cb)
        has_max = np.floor(b / (2 * math.pi)) * 2 * math.pi >= a  # a multiple of 2 pi inside
        has_min = np.floor((b - math.pi) / (2 * math.pi)) * 2 * math.pi + math.pi >= a
        return np.where(has_min, -1.0, lo), np.where(has_max, 1.0, hi)

    # ------------------------------------------------------------ one tick
    def admissible_candidates(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Make candidate accelerations ``A (C, 12)`` admissible: clip to the acceleration bounds and to
        next velocities within bounds, then replace every group whose next state or brake is not
        admissible by that group's brake. Returns ``(A, P_next, V_next)``."""
        dt = self.dt
        p, v = self.p, self.v
        A = np.array(A, float)
        # revolute DOFs: acceleration box, then next velocity box
        A[:, 2:] = np.clip(A[:, 2:], self.acc_lo[2:], self.acc_hi[2:])
        A[:, 2:] = np.clip(A[:, 2:], (self.vel_lo[2:] - v[2:]) / dt, (self.vel_hi[2:] - v[2:]) / dt)
        A[:, 2:] = np.clip(A[:, 2:], self.acc_lo[2:], self.acc_hi[2:])
        # walking: the acceleration disc
        n = np.linalg.norm(A[:, :2], axis=1, keepdims=True)
        A[:, :2] *= np.minimum(1.0, self.a_walk / np.maximum(n, 1e-300))
        P = p + dt * v + 0.5 * dt * dt * A
        V = v + dt * A
        ok = self._accept(P, V)
        if not ok.all():  # every group whose state or brake is not admissible brakes instead
            brake = self.brake_acceleration(v)
            for g, idx in enumerate(_GROUPS):
                bad = ~ok[:, g]
                if bad.any():
                    A[np.ix_(bad, idx)] = brake[idx]
        # (a second _accept of the braked groups is not needed: each group is checked on its own DOFs
        # only, a group's brake continues the brake verified at the previous tick, and re-checking it
        # could only set the same brake again)
        P = p + dt * v + 0.5 * dt * dt * A
        V = v + dt * A
        return A, P, V

    def apply(self, a: np.ndarray) -> None:
        """Integrate one tick with the (already admissible) acceleration ``a``."""
        dt = self.dt
        self.p = self.p + dt * self.v + 0.5 * dt * dt * a
        self.v = self.v + dt * a
        self.a = np.array(a, float)

    def hold(self) -> None:
        """A tick at rest (before the start time): no motion (only from a resting state)."""
        self.a = np.zeros(N_DOF)

    def in_bounds(self) -> bool:
        """Independent check of the current state against the true limits (as ``HumanAgent.out_of_bounds``)."""
        return state_in_bounds(self.limits, self.p, self.v, self.a)


def state_in_bounds(limits: HumanLimits, p: np.ndarray, v: np.ndarray, a: np.ndarray, tol: float = 1e-9) -> bool:
    """Positions admissible (eq. 34, 35, Table 1), velocities and accelerations within Table 1 with the
    base's resolved in the body frame (eq. 33) — the same reading as the simulation's check."""
    arr = limits.arrays()
    if not limits.is_admissible(p, tol=tol):
        return False
    c, s = math.cos(p[THETA]), math.sin(p[THETA])
    for Xv, lo, hi in ((v, arr["vel_min"], arr["vel_max"]), (a, arr["acc_min"], arr["acc_max"])):
        Yv = np.concatenate([[c * Xv[0] + s * Xv[1], -s * Xv[0] + c * Xv[1]], Xv[2:]])
        if np.any(Yv < lo - tol) or np.any(Yv > hi + tol):
            return False
    return True


class Adversary:
    """Base of the sampled-acceleration adversaries (module docstring).

    Subclasses define :meth:`objective` (smaller is better, per candidate) and may override
    :meth:`active`. The interface is the simulation's motion source with feedback: ``state(t)``,
    ``points(t)``, ``advance(t, dt, seg_a, seg_b, gap, radii=None, tcp=None)``, ``out_of_bounds`` (this
    tick) and ``out_of_bounds_ticks`` (total).
    """

    name = "adversary"

    def __init__(self, params: AdversaryParams, limits: HumanLimits, dt: float, rng: np.random.Generator) -> None:
        self.params = params
        self.limits = limits
        self.model = HumanModel(HumanDimensions.from_stature(params.stature))
        self.rng = rng
        p0 = neutral_pose(params.start[0], params.start[1], params.heading)
        v0 = np.zeros(N_DOF)
        v0[0], v0[1] = params.speed * math.cos(params.heading), params.speed * math.sin(params.heading)
        self.dyn = BoundedHumanDynamics(limits, dt, p0, v0)
        self.out_of_bounds = False
        self.out_of_bounds_ticks = 0
        self.t_start = params.t_start
        self._pts_of: np.ndarray | None = None
        self._pts = np.zeros((9, 3))

    # ------------------------------------------------------------ motion-source interface
    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.dyn.p.copy(), self.dyn.v.copy(), self.dyn.a.copy()

    def points(self, t: float) -> np.ndarray:
        return self.current_points().copy()

    def current_points(self) -> np.ndarray:
        """Skeleton points (9, 3) of the current state (cached until the state changes)."""
        if self._pts_of is not self.dyn.p:
            self._pts = self.model.frames_single(self.dyn.p).points[0]
            self._pts_of = self.dyn.p
        return self._pts

    def active(self, t: float, seg_a: np.ndarray, seg_b: np.ndarray, tcp: np.ndarray) -> bool:
        return t >= self.t_start

    def objective(self, P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray,
                  tcp: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def target_direction(self, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray, tcp: np.ndarray) -> np.ndarray:
        """The gradient-sign corner: each DOF accelerates at its bound in the direction that moves the body
        point nearest to the target toward it (``sign(J^T e)``), the base along ``e``."""
        S = body_samples(self.current_points())
        aim = self.aim_points(seg_a, seg_b, tcp)
        d = np.linalg.norm(S[:, None, :] - aim[None], axis=-1)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        e = aim[j] - S[i]
        J = self.model.point_jacobians(self.dyn.p)
        Jp = J[i] if i < 9 else 0.5 * (J[_SEGMENTS[i - 9][1]] + J[_SEGMENTS[i - 9][2]])
        g = Jp.T @ e
        a = np.where(g > 0, self.dyn.acc_hi, np.where(g < 0, self.dyn.acc_lo, 0.0))
        nxy = float(np.linalg.norm(e[:2]))
        a[:2] = self.dyn.a_walk * e[:2] / nxy if nxy > 1e-9 else 0.0
        return a

    def aim_points(self, seg_a: np.ndarray, seg_b: np.ndarray, tcp: np.ndarray) -> np.ndarray:
        """Points the gradient corner aims at: the capsule axes sampled (default: the whole arm)."""
        s = np.linspace(0.0, 1.0, 5)[:, None, None]
        return (seg_a[None] + s * (seg_b - seg_a)[None]).reshape(-1, 3)

    def candidates(self, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray, tcp: np.ndarray) -> np.ndarray:
        dyn = self.dyn
        n = self.params.candidates
        C = np.zeros((n, N_DOF))
        C[0] = dyn.brake_acceleration(dyn.v)
        C[1] = 0.0
        C[2] = self.target_direction(seg_a, seg_b, radii, tcp)
        C[3] = C[2]
        C[3, :2] = 0.0  # reach without walking
        m = n - 4
        k = m // 2
        # bang-bang corners (each DOF at a bound or 0), the base at a random direction at full or no acceleration
        choice = self.rng.integers(0, 3, size=(k, N_DOF))
        C[4:4 + k] = np.where(choice == 0, dyn.acc_lo, np.where(choice == 1, dyn.acc_hi, 0.0))
        # mixed: the gradient corner with random DOFs flipped, and uniform random accelerations
        U = self.rng.uniform(dyn.acc_lo, dyn.acc_hi, size=(m - k, N_DOF))
        flip = self.rng.random((m - k, N_DOF)) < 0.3
        U = np.where(flip, U, C[2])
        C[4 + k:] = U
        ang = self.rng.uniform(-math.pi, math.pi, size=m)
        mag = dyn.a_walk * (self.rng.random(m) < 0.7)
        C[4:, 0], C[4:, 1] = mag * np.cos(ang), mag * np.sin(ang)
        C[4 + k:, :2] = np.where(flip[:, :1], C[4 + k:, :2], C[2, :2])
        return C

    def lookahead_poses(self, A: np.ndarray) -> np.ndarray:
        """Poses after holding each candidate for the look-ahead (velocities saturated, positions projected)."""
        dyn = self.dyn
        H = self.params.lookahead
        v = dyn.v
        Vh = v + H * A
        Vh[:, 2:] = np.clip(Vh[:, 2:], dyn.vel_lo[2:], dyn.vel_hi[2:])
        sp = np.linalg.norm(Vh[:, :2], axis=1, keepdims=True)
        vmax = float(np.hypot(dyn.vel_hi[X], dyn.vel_hi[Y]))
        Vh[:, :2] *= np.minimum(1.0, vmax / np.maximum(sp, 1e-300))
        Ph = dyn.p + 0.5 * H * (v + Vh)
        return np.asarray(self.limits.project_admissible(Ph))

    def advance(self, t: float, dt: float, seg_a: np.ndarray, seg_b: np.ndarray, gap: float,
                radii: np.ndarray | None = None, tcp: np.ndarray | None = None) -> None:
        """Choose and apply this tick's acceleration; ``seg_a, seg_b`` (m, (m, 3)) robot capsule axes,
        ``radii`` (m, (m,)) their radii (0 if not given), ``tcp`` (m) the tool point (default the last axis end),
        ``gap`` (m) the true separation (unused by the sampled policies, kept for the common interface)."""
        dyn = self.dyn
        if abs(dt - dyn.dt) > 1e-12:
            raise ConfigurationError(f"adversary built for dt = {dyn.dt} s, advanced with {dt} s")
        seg_a = np.asarray(seg_a, float)
        seg_b = np.asarray(seg_b, float)
        radii = np.zeros(seg_a.shape[0]) if radii is None else np.asarray(radii, float)
        tcp = seg_b[-1] if tcp is None else np.asarray(tcp, float)
        if not self.active(t, seg_a, seg_b, tcp):
            a = dyn.brake_acceleration(dyn.v)
            A, _, _ = dyn.admissible_candidates(a[None])
            dyn.apply(A[0])
        else:
            A, _, _ = dyn.admissible_candidates(self.candidates(seg_a, seg_b, radii, tcp))
            score = self.objective(self.model.points(self.lookahead_poses(A)), seg_a, seg_b, radii, tcp)
            dyn.apply(A[int(np.argmin(score))])
        self.out_of_bounds = not dyn.in_bounds()
        self.out_of_bounds_ticks += self.out_of_bounds


def body_distance(P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Per pose ``P (C, 9, 3)``: the smallest sampled body-surface to robot-capsule-surface distance (m)."""
    S = body_samples(P)  # (C, 14, 3)
    return (points_to_capsules(S, seg_a, seg_b, radii) - POINT_RADII).min(axis=-1)


def body_to_point(P: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Per pose: smallest sampled body-surface distance (m) to the point ``x``."""
    S = body_samples(P)
    return (np.linalg.norm(S - x, axis=-1) - POINT_RADII).min(axis=-1)
