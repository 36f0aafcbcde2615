r"""Human kinematic model of Ragaglia et al. section 3 (Figs. 4 and 6): FK, Jacobians, IK.

The model is a kinematic tree with ``N_DOF = 12`` joints (Ragaglia et al. eq. 37)::

    p = [x, y, theta, rho, R1, R2, R3, R4, L1, L2, L3, L4]

- ``x, y`` (m): position of the hip's ground projection in the world (prismatic, world axes),
- ``theta`` (rad): heading about the world vertical ``z`` (unicycle, eqs. 17-33),
- ``rho`` (rad): lumped torso flexion/extension about the body's lateral axis (eq. 35),
- ``R1..R4`` / ``L1..L4`` (rad): right / left arm ``alpha_1..alpha_4``.

Frames and angle conventions (the paper's Fig. 6 is not in the text; these are ours and
eq. (34) of :mod:`safe_traj.human.limits` is written for them). World: ``z`` up. Body
frame ``B = Rz(theta)``: ``x_B`` forward, ``y_B`` to the human's left, ``z_B`` up. Torso
frame ``T = B * Ry(rho)``: ``z_T`` along the spine (hip -> neck), ``rho > 0`` bends forward::

    side view from the human's right (x_B forward = right of the page, z up, y_B into the page)

                     o head          rho > 0: the spine (hip -> neck) tilts towards +x_B
                     |
        neck, r_sh.  o---> x_B       alpha2 > 0: flexion, the arm swings forward and up
                    /|\
      alpha2 = 0:  | | \  alpha2 ~ pi/4
      (hanging)    | |  o elbow      alpha4: interior elbow angle (pi = straight arm)
                   o |   \
             elbow | |    o wrist
                   o o hip (x, y, hip_height)
             wrist   |
      ===================== floor (z = 0)

    seen from behind the human (y_B = human's left = left of the page, z up)

        l_shoulder      neck      r_shoulder
             o------------o------------o      alpha1 > 0: abduction, each arm raised
            /             |             \     sideways away from the body
     elbow o              |              o elbow
                          o hip

Right arm rotation from the torso frame to the upper arm (upper arm along ``-z`` locally)::

    R_U = R_T * Rx(-alpha1) * Ry(-alpha2) * Rz(+alpha3)      (left: Rx(+alpha1), Rz(-alpha3))
    elbow = shoulder + upper_arm_length * R_U (0, 0, -1)
    wrist = elbow + forearm_length * R_U (sin alpha4, 0, cos alpha4)

- ``alpha1``: abduction, rotation of the arm about the torso's forward axis, arm raised
  sideways *away from the body* for ``alpha1 > 0`` (0 = hanging, pi/2 = horizontal sideways);
- ``alpha2``: flexion, forward elevation (0 = hanging, pi/2 = pointing forward, < 0 = extension
  backwards), applied after (inside) ``alpha1``;
- ``alpha3``: humeral rotation about the upper-arm axis; ``alpha3 > 0`` turns the forearm
  (elbow bent) towards the body midline (internal rotation);
- ``alpha4``: interior elbow angle, ``pi`` = fully extended, ``pi/2`` = forearm forward at a
  right angle with ``alpha3 = 0`` (elbow flexion is a rotation of ``alpha4 - pi`` about ``y_U``).

The left arm is the mirror image of the right arm through the sagittal plane, with the same
angle values giving mirrored postures, so eq. (34) applies to both arms unchanged.

Skeleton points (``POINTS``): hip = (x, y, hip_height); neck = hip + torso_length z_T;
head (centre) = neck + head_length z_T (fixed head); shoulders = neck -/+ shoulder_half_width y_T.

Singularities (inherent to a 3-angle shoulder): ``alpha2 = +-pi/2`` (arm along the torso's
forward axis: ``alpha1`` and ``alpha3`` not separable) and ``alpha4 = pi`` (straight elbow:
``alpha3`` undefined). FK and Jacobians are valid everywhere; IK returns *a* valid
configuration there (``alpha3 = 0`` at a straight elbow) that reproduces the points.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from enum import IntEnum

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human import kinematics_compiled as _kc


class HumanDof(IntEnum):
    """Joint order of Ragaglia et al. eq. (37)."""

    X = 0
    Y = 1
    THETA = 2
    RHO = 3
    R1 = 4
    R2 = 5
    R3 = 6
    R4 = 7
    L1 = 8
    L2 = 9
    L3 = 10
    L4 = 11


X, Y, THETA, RHO = 0, 1, 2, 3
R1, R2, R3, R4 = 4, 5, 6, 7
L1, L2, L3, L4 = 8, 9, 10, 11
N_DOF = 12
DOF_NAMES: tuple[str, ...] = ("x", "y", "theta", "rho", "r1", "r2", "r3", "r4", "l1", "l2", "l3", "l4")
#: prismatic DOFs (m); all others are revolute (rad).
PRISMATIC_DOFS: tuple[int, ...] = (X, Y)

POINTS: tuple[str, ...] = (
    "head", "neck", "hip", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist",
)
N_POINTS = 9


class PointIndex(IntEnum):
    """Row of each skeleton point in ``HumanModel.points`` (order of ``POINTS``)."""

    HEAD = 0
    NECK = 1
    HIP = 2
    R_SHOULDER = 3
    R_ELBOW = 4
    R_WRIST = 5
    L_SHOULDER = 6
    L_ELBOW = 7
    L_WRIST = 8


#: Body parts (Ragaglia et al. Alg. 2 limbs HD, THX, URA, LRA, ULA, LLA) -> indices (into
#: :class:`PointIndex`) of the skeleton points spanning them, and Table 2 radii (m).  (The
#: Cartesian predictor's 8 parts, with hands, are named point pairs:
#: :data:`safe_traj.human.occupancy.cartesian.CARTESIAN_PART_POINT_NAMES`.)
BODY_PARTS: tuple[str, ...] = ("head", "thorax", "r_upper_arm", "r_forearm", "l_upper_arm", "l_forearm")
BODY_PART_POINT_INDICES: dict[str, tuple[int, ...]] = {
    "head": (PointIndex.NECK, PointIndex.HEAD),
    "thorax": (PointIndex.HIP, PointIndex.NECK, PointIndex.R_SHOULDER, PointIndex.L_SHOULDER),
    "r_upper_arm": (PointIndex.R_SHOULDER, PointIndex.R_ELBOW),
    "r_forearm": (PointIndex.R_ELBOW, PointIndex.R_WRIST),
    "l_upper_arm": (PointIndex.L_SHOULDER, PointIndex.L_ELBOW),
    "l_forearm": (PointIndex.L_ELBOW, PointIndex.L_WRIST),
}
#: Ragaglia et al. Table 2 (m).
TABLE2_RADII: dict[str, float] = {
    "head": 0.12, "thorax": 0.15,
    "r_upper_arm": 0.07, "r_forearm": 0.07, "l_upper_arm": 0.07, "l_forearm": 0.07,
}

DIMENSION_NAMES: tuple[str, ...] = (
    "hip_height", "torso_length", "head_length", "shoulder_half_width", "upper_arm_length", "forearm_length",
)

# Which DOFs move which point (chain from the world to the point), and for each revolute DOF
# the skeleton point its axis passes through.
_DEPENDS = np.zeros((N_POINTS, N_DOF), dtype=bool)
_DEPENDS[:, [X, Y]] = True
for _pt in (PointIndex.HEAD, PointIndex.NECK, PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST,
            PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST):
    _DEPENDS[_pt, THETA] = _DEPENDS[_pt, RHO] = True
for _pt in (PointIndex.R_ELBOW, PointIndex.R_WRIST):
    _DEPENDS[_pt, [R1, R2, R3]] = True
_DEPENDS[PointIndex.R_WRIST, R4] = True
for _pt in (PointIndex.L_ELBOW, PointIndex.L_WRIST):
    _DEPENDS[_pt, [L1, L2, L3]] = True
_DEPENDS[PointIndex.L_WRIST, L4] = True
_DEPENDS.setflags(write=False)
#: point each revolute axis passes through (X, Y prismatic: unused, set to hip)
AXIS_ORIGIN_POINT: tuple[int, ...] = (
    PointIndex.HIP, PointIndex.HIP, PointIndex.HIP, PointIndex.HIP,
    PointIndex.R_SHOULDER, PointIndex.R_SHOULDER, PointIndex.R_SHOULDER, PointIndex.R_ELBOW,
    PointIndex.L_SHOULDER, PointIndex.L_SHOULDER, PointIndex.L_SHOULDER, PointIndex.L_ELBOW,
)
#: revolute parent in the chain (the DOF whose axis moves this DOF's axis); -1 = world-fixed axis.
_CHAIN_PARENT: tuple[int, ...] = (-1, -1, -1, THETA, RHO, R1, R2, R3, RHO, L1, L2, L3)


@dataclass(frozen=True)
class HumanDimensions:
    """Kinematic parameters of one human (all m, all > 0).

    Fields
    ------
    hip_height: height of the hip point above the floor.
    torso_length: hip -> neck (base of the neck, between the shoulders).
    head_length: neck -> head centre (along the spine axis).
    shoulder_half_width: neck -> each shoulder joint centre.
    upper_arm_length: shoulder -> elbow joint centre.
    forearm_length: elbow -> wrist joint centre.
    """

    hip_height: float
    torso_length: float
    head_length: float
    shoulder_half_width: float
    upper_arm_length: float
    forearm_length: float

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                fv = float(v)
            except (TypeError, ValueError) as exc:
                raise ConfigurationError(f"HumanDimensions.{f.name} must be a number in m, got {v!r}") from exc
            if not np.isfinite(fv) or fv <= 0.0 or fv > 3.0:
                raise ConfigurationError(f"HumanDimensions.{f.name} must be finite, > 0 and <= 3 m, got {v!r}")
            object.__setattr__(self, f.name, fv)

    @classmethod
    def from_stature(cls, stature: float = 1.75) -> "HumanDimensions":
        """Segment lengths as fractions of body height (Drillis & Contini 1966 proportions).

        hip 0.530 H, hip -> shoulder height 0.288 H, neck -> head centre 0.118 H, biacromial
        half-width 0.1295 H, upper arm 0.186 H, forearm 0.146 H.
        """
        h = float(stature)
        if not np.isfinite(h) or not 0.5 <= h <= 2.6:
            raise ConfigurationError(f"stature must be within 0.5..2.6 m, got {stature!r}")
        return cls(0.530 * h, 0.288 * h, 0.118 * h, 0.1295 * h, 0.186 * h, 0.146 * h)

    @classmethod
    def default(cls) -> "HumanDimensions":
        """A 50th-percentile adult of stature 1.75 m (``from_stature(1.75)``)."""
        return cls.from_stature(1.75)

    def as_vector(self) -> np.ndarray:
        """``(6,)`` array in ``DIMENSION_NAMES`` order (m)."""
        return np.array([getattr(self, n) for n in DIMENSION_NAMES], dtype=np.float64)

    @classmethod
    def from_vector(cls, v: np.ndarray) -> "HumanDimensions":
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        if v.shape != (len(DIMENSION_NAMES),):
            raise InputError(f"dimension vector must have {len(DIMENSION_NAMES)} entries {DIMENSION_NAMES}, got {v.shape}")
        return cls(**dict(zip(DIMENSION_NAMES, v.tolist())))

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @property
    def arm_length(self) -> float:
        """shoulder -> wrist when straight (m)."""
        return self.upper_arm_length + self.forearm_length


# --------------------------------------------------------------------------- rotations (batched)

def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _as_config(p: np.ndarray, name: str = "p") -> tuple[np.ndarray, bool]:
    a = np.asarray(p, dtype=np.float64)
    single = a.ndim == 1
    a2 = a.reshape(1, -1) if single else a
    if a2.ndim != 2 or a2.shape[1] != N_DOF:
        raise InputError(f"{name} must have shape (12,) or (N, 12), got {np.shape(p)}")
    if not np.all(np.isfinite(a2)):
        raise InputError(f"{name} contains non-finite values")
    return a2, single


@dataclass(frozen=True)
class JointFrames:
    """World-frame quantities of one configuration batch (N leading axis).

    ``points (N, 9, 3)``; ``axes (N, 12, 3)``: unit joint axes, signed so that increasing the
    DOF translates along (prismatic) / rotates positively about (revolute) the axis;
    ``origins (N, 12, 3)``: a point on each revolute axis; ``R_torso (N, 3, 3)``.
    """

    points: np.ndarray
    axes: np.ndarray
    origins: np.ndarray
    R_torso: np.ndarray


class HumanModel:
    """Immutable kinematics of the 12-DOF human of Ragaglia et al. section 3.

    See the module docstring for frames, angle conventions and the diagram. All methods accept
    one configuration ``(12,)`` or a batch ``(N, 12)`` and are vectorised over the batch.
    """

    __slots__ = ("_dims", "_d", "_compiled")

    def __init__(self, dimensions: HumanDimensions | None = None, backend: str | None = None) -> None:
        """``backend``: ``"compiled"`` (safe_traj._core), ``"reference"`` (this numpy code) or None
        (compiled when built); see :mod:`safe_traj.human.kinematics_compiled`."""
        if dimensions is None:
            dimensions = HumanDimensions.default()
        if not isinstance(dimensions, HumanDimensions):
            raise ConfigurationError(f"HumanModel needs HumanDimensions, got {type(dimensions).__name__}")
        object.__setattr__(self, "_dims", dimensions)
        object.__setattr__(self, "_d", dimensions.as_vector())
        object.__setattr__(self, "_compiled", _kc.use_compiled(backend))

    def __setattr__(self, key: str, value: object) -> None:  # immutable
        raise AttributeError("HumanModel is immutable")

    @property
    def dimensions(self) -> HumanDimensions:
        return self._dims

    # ------------------------------------------------------------------ forward kinematics
    def frames(self, p: np.ndarray) -> JointFrames:
        """Points, joint axes and axis origins in the world for a batch ``(N, 12)``."""
        q, _ = _as_config(p)
        if self._compiled:
            return JointFrames(*_kc.frames(self._d, q))
        h, lt, lh, w, lu, lf = self._d
        n = q.shape[0]
        RB = _rz(q[:, THETA])
        RT = RB @ _ry(q[:, RHO])
        hip = np.stack([q[:, X], q[:, Y], np.full(n, h)], -1)
        zT, yT, xT = RT[:, :, 2], RT[:, :, 1], RT[:, :, 0]
        neck = hip + lt * zT
        head = neck + lh * zT
        pts = np.empty((n, N_POINTS, 3))
        axes = np.zeros((n, N_DOF, 3))
        origins = np.empty((n, N_DOF, 3))
        pts[:, PointIndex.HEAD], pts[:, PointIndex.NECK], pts[:, PointIndex.HIP] = head, neck, hip
        axes[:, X, 0] = 1.0
        axes[:, Y, 1] = 1.0
        axes[:, THETA, 2] = 1.0
        axes[:, RHO] = yT
        origins[:, X] = origins[:, Y] = origins[:, THETA] = origins[:, RHO] = hip
        for side, s, (i1, i2, i3, i4), (ish, iel, iwr) in (
            ("r", -1.0, (R1, R2, R3, R4), (PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST)),
            ("l", 1.0, (L1, L2, L3, L4), (PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST)),
        ):
            sh = neck + s * w * yT
            R1m = RT @ _rx(s * q[:, i1])
            R2m = R1m @ _ry(-q[:, i2])
            RU = R2m @ _rz(-s * q[:, i3])
            elbow = sh - lu * RU[:, :, 2]
            a4 = q[:, i4]
            fdir = np.einsum("nij,nj->ni", RU, np.stack([np.sin(a4), np.zeros(n), np.cos(a4)], -1))
            wrist = elbow + lf * fdir
            pts[:, ish], pts[:, iel], pts[:, iwr] = sh, elbow, wrist
            axes[:, i1] = s * xT
            axes[:, i2] = -R1m[:, :, 1]
            axes[:, i3] = -s * R2m[:, :, 2]
            axes[:, i4] = RU[:, :, 1]
            origins[:, i1] = origins[:, i2] = origins[:, i3] = sh
            origins[:, i4] = elbow
        return JointFrames(pts, axes, origins, RT)

    def frames_single(self, p: np.ndarray) -> JointFrames:
        """:meth:`frames` for one configuration ``(12,)`` (leading axis of size 1), with scalar
        trigonometry: ~5x faster than the batched path for the per-tick predictors."""
        q = np.asarray(p, dtype=np.float64).reshape(N_DOF)
        if self._compiled:
            return JointFrames(*_kc.frames(self._d, q.reshape(1, N_DOF)))
        h, lt, lh, w, lu, lf = self._d
        ct, st_ = math.cos(q[THETA]), math.sin(q[THETA])
        cr, sr = math.cos(q[RHO]), math.sin(q[RHO])
        # R_T = Rz(theta) Ry(rho): columns x_T, y_T, z_T
        xT = np.array([ct * cr, st_ * cr, -sr])
        yT = np.array([-st_, ct, 0.0])
        zT = np.array([ct * sr, st_ * sr, cr])
        RT = np.column_stack([xT, yT, zT])
        hip = np.array([q[X], q[Y], h])
        neck = hip + lt * zT
        pts = np.empty((N_POINTS, 3))
        axes = np.zeros((N_DOF, 3))
        origins = np.empty((N_DOF, 3))
        pts[PointIndex.HEAD], pts[PointIndex.NECK], pts[PointIndex.HIP] = neck + lh * zT, neck, hip
        axes[X, 0] = axes[Y, 1] = axes[THETA, 2] = 1.0
        axes[RHO] = yT
        origins[:RHO + 1] = hip
        for s, (i1, i2, i3, i4), (ish, iel, iwr) in (
            (-1.0, (R1, R2, R3, R4), (PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST)),
            (1.0, (L1, L2, L3, L4), (PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST)),
        ):
            sh = neck + s * w * yT
            c1, s1 = math.cos(s * q[i1]), math.sin(s * q[i1])
            c2, s2 = math.cos(q[i2]), math.sin(q[i2])
            c3, s3 = math.cos(-s * q[i3]), math.sin(-s * q[i3])
            R1m = RT @ np.array([[1.0, 0.0, 0.0], [0.0, c1, -s1], [0.0, s1, c1]])
            R2m = R1m @ np.array([[c2, 0.0, -s2], [0.0, 1.0, 0.0], [s2, 0.0, c2]])  # Ry(-alpha2)
            RU = R2m @ np.array([[c3, -s3, 0.0], [s3, c3, 0.0], [0.0, 0.0, 1.0]])
            elbow = sh - lu * RU[:, 2]
            a4 = q[i4]
            wrist = elbow + lf * (RU @ np.array([math.sin(a4), 0.0, math.cos(a4)]))
            pts[ish], pts[iel], pts[iwr] = sh, elbow, wrist
            axes[i1] = s * xT
            axes[i2] = -R1m[:, 1]
            axes[i3] = -s * R2m[:, 2]
            axes[i4] = RU[:, 1]
            origins[i1] = origins[i2] = origins[i3] = sh
            origins[i4] = elbow
        return JointFrames(pts[None], axes[None], origins[None], RT[None])

    def points(self, p: np.ndarray) -> np.ndarray:
        """World positions (m) of the skeleton points, ``(9, 3)`` or ``(N, 9, 3)``."""
        q, single = _as_config(p)
        pts = self.frames(q).points
        return pts[0] if single else pts

    def _jacobians(self, fr: JointFrames) -> np.ndarray:
        # column j of point i: axis_j (prismatic) or axis_j x (point_i - origin_j) (revolute)
        if self._compiled:
            return _kc.jacobians_from_frames(fr.points, fr.axes, fr.origins)
        pts, axes, orig = fr.points, fr.axes, fr.origins
        rel = pts[:, :, None, :] - orig[:, None, :, :]  # (N, 9, 12, 3)
        J = np.cross(axes[:, None, :, :], rel)
        J[:, :, X, :] = axes[:, None, X, :]
        J[:, :, Y, :] = axes[:, None, Y, :]
        J *= _DEPENDS[None, :, :, None]
        return np.swapaxes(J, 2, 3)  # (N, 9, 3, 12)

    def point_jacobians(self, p: np.ndarray) -> np.ndarray:
        """``d points / d p``: ``(9, 3, 12)`` or ``(N, 9, 3, 12)`` (m per m or m per rad)."""
        q, single = _as_config(p)
        J = _kc.jacobians(self._d, q) if self._compiled else self._jacobians(self.frames(q))
        return J[0] if single else J

    def point_kinematics(
        self, p: np.ndarray, pdot: np.ndarray, pddot: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (m), velocities (m/s) and accelerations (m/s^2) of the skeleton points.

        ``vel = J pdot``, ``acc = J pddot + Jdot pdot``. The drift ``Jdot pdot`` is exact: the
        time derivative of a revolute column ``a_j x (r_i - o_j)`` is
        ``(w_j x a_j) x (r_i - o_j) + a_j x (v_i - v_oj)`` where ``w_j`` is the angular velocity
        of the body carrying axis ``j`` (sum of ``pdot_k a_k`` over its revolute ancestors).
        """
        q, single = _as_config(p)
        qd, _ = _as_config(pdot, "pdot")
        qdd = np.zeros_like(qd) if pddot is None else _as_config(pddot, "pddot")[0]
        if qd.shape != q.shape or qdd.shape != q.shape:
            raise InputError(f"p, pdot, pddot must have matching shapes, got {q.shape}, {qd.shape}, {qdd.shape}")
        if self._compiled:
            pos, vel, acc = _kc.point_kinematics(self._d, q, qd, qdd)
            return (pos[0], vel[0], acc[0]) if single else (pos, vel, acc)
        fr = self.frames(q)
        J = self._jacobians(fr)
        vel = np.einsum("npij,nj->npi", J, qd)
        acc = np.einsum("npij,nj->npi", J, qdd)
        # angular velocity of the body carrying each axis
        wa = fr.axes * qd[:, :, None]  # pdot_k a_k (prismatic entries unused)
        w_body = np.zeros_like(fr.axes)
        for j in range(N_DOF):
            par = _CHAIN_PARENT[j]
            if par >= 0:
                w_body[:, j] = w_body[:, par] + wa[:, par]
        adot = np.cross(w_body, fr.axes)
        adot[:, [X, Y]] = 0.0
        v_orig = vel[:, list(AXIS_ORIGIN_POINT)]  # (N, 12, 3)
        rel = fr.points[:, :, None, :] - fr.origins[:, None, :, :]
        dv = vel[:, :, None, :] - v_orig[:, None, :, :]
        dcol = np.cross(adot[:, None], rel) + np.cross(fr.axes[:, None], dv)  # (N, 9, 12, 3)
        dcol[:, :, [X, Y]] = 0.0
        dcol *= _DEPENDS[None, :, :, None]
        acc += np.einsum("npjc,nj->npc", dcol, qd)
        if single:
            return fr.points[0], vel[0], acc[0]
        return fr.points, vel, acc

    # ------------------------------------------------------------------ body geometry
    def body_capsules(self, p: np.ndarray, human_id: int = 0) -> list[SweptVolume]:
        """The ground-truth body as six sphere-swept volumes with Table 2 radii (model "body").

        head: neck-head capsule (0.12 m); thorax: conv(hip, neck, shoulders) (0.15 m); each
        upper arm shoulder-elbow and forearm elbow-wrist (0.07 m).
        """
        pts = self.points(np.asarray(p, dtype=np.float64).reshape(N_DOF))
        return [
            SweptVolume(pts[list(BODY_PART_POINT_INDICES[part])], TABLE2_RADII[part], part=part, model="body",
                        group=f"h{human_id}/{part}")
            for part in BODY_PARTS
        ]

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics(self, points: np.ndarray) -> tuple[np.ndarray, HumanDimensions]:
        """See :func:`inverse_kinematics`."""
        return inverse_kinematics(points)


#: IK chart for alpha1: the admissible range of eq. (34a) is [-9 deg, 160 deg] (169 deg < 180),
#: so alpha1 is unique modulo pi inside a chart of width pi centred on it.
_ALPHA1_CHART_LO = np.deg2rad(-9.0) - 0.5 * (np.pi - np.deg2rad(169.0))
#: public name of the chart's lower end (rad), for the compiled kernels that run the IK themselves
ALPHA1_CHART_LO: float = float(_ALPHA1_CHART_LO)


def inverse_kinematics(points: np.ndarray, backend: str | None = None) -> tuple[np.ndarray, HumanDimensions]:
    """Closed-form IK: skeleton points ``(9, 3)`` (m) -> ``(p (12,), HumanDimensions)``.

    Heading ``theta`` from the horizontal projection of the shoulder line (r -> l is ``y_B``),
    ``(x, y)`` and ``hip_height`` from the hip, ``rho`` from the hip -> neck direction in the
    body's sagittal plane, arm angles by inverting ``u = (sin a2, -+sin a1 cos a2, -cos a1 cos a2)``
    (upper-arm direction in the torso frame) with ``alpha1`` taken in the chart
    ``[-14.5 deg, 165.5 deg)`` that contains the admissible range of eq. (34a), then ``alpha4``,
    ``alpha3`` from the forearm direction. Segment lengths are distances between points
    (left/right averaged). Inverse of :meth:`HumanModel.points` for admissible configurations
    away from the singularities listed in the module docstring. ``backend`` as ``HumanModel``'s.
    """
    if _kc.use_compiled(backend) and (out := _kc.inverse_kinematics(points, _ALPHA1_CHART_LO)) is not None:
        return out[0], HumanDimensions(*out[1].tolist())
    P = np.asarray(points, dtype=np.float64)
    if P.shape != (N_POINTS, 3) or not np.all(np.isfinite(P)):
        raise InputError(f"IK needs finite points of shape (9, 3) in POINTS order, got {np.shape(points)}")
    hip, neck, head = P[PointIndex.HIP], P[PointIndex.NECK], P[PointIndex.HEAD]
    rs, ls = P[PointIndex.R_SHOULDER], P[PointIndex.L_SHOULDER]
    yb = ls - rs
    yb[2] = 0.0
    nyb = np.linalg.norm(yb)
    if nyb < 1e-9:
        raise InputError("IK: shoulder line is vertical or shoulders coincide; heading undefined")
    yb /= nyb
    theta = float(np.arctan2(-yb[0], yb[1]))
    xb = np.array([yb[1], -yb[0], 0.0])
    spine = neck - hip
    lt = float(np.linalg.norm(spine))
    if lt < 1e-9:
        raise InputError("IK: hip and neck coincide")
    rho = float(np.arctan2(spine @ xb, spine[2]))
    RT = _rz(np.array(theta)) @ _ry(np.array(rho))
    lh = float(np.linalg.norm(head - neck))
    w = 0.5 * float(np.linalg.norm(rs - neck) + np.linalg.norm(ls - neck))
    q = np.zeros(N_DOF)
    q[X], q[Y], q[THETA], q[RHO] = hip[0], hip[1], theta, rho
    lus, lfs = [], []
    for s, (i1, i2, i3, i4), (ish, iel, iwr) in (
        (-1.0, (R1, R2, R3, R4), (PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST)),
        (1.0, (L1, L2, L3, L4), (PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST)),
    ):
        ua = P[iel] - P[ish]
        fa = P[iwr] - P[iel]
        lu, lf = float(np.linalg.norm(ua)), float(np.linalg.norm(fa))
        if lu < 1e-9 or lf < 1e-9:
            raise InputError("IK: zero-length arm segment")
        lus.append(lu)
        lfs.append(lf)
        u = RT.T @ (ua / lu)
        phi = np.arctan2(s * u[1], -u[2])
        a1 = float((phi - _ALPHA1_CHART_LO) % np.pi + _ALPHA1_CHART_LO)
        c2 = s * u[1] * np.sin(a1) - u[2] * np.cos(a1)
        a2 = float(np.arctan2(u[0], c2))
        R2m = RT @ _rx(np.array(s * a1)) @ _ry(np.array(-a2))
        f = R2m.T @ (fa / lf)
        a4 = float(np.arccos(np.clip(f[2], -1.0, 1.0)))
        # f = Rz(-s a3) (sin a4, 0, cos a4)  ->  -s a3 = atan2(f_y, f_x)
        a3 = float(-s * np.arctan2(f[1], f[0])) if np.hypot(f[0], f[1]) > 1e-12 else 0.0
        q[i1], q[i2], q[i3], q[i4] = a1, a2, a3, a4
    dims = HumanDimensions(float(hip[2]), lt, lh, w, float(np.mean(lus)), float(np.mean(lfs)))
    return q, dims
