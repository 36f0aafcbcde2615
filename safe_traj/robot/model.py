"""Robot kinematic model: Pinocchio model + link capsules (model) and per-tick buffers (data).

Model/data separation as in Pinocchio: :class:`RobotModel` is immutable and built once from a
URDF and a link-geometry TOML; :class:`RobotData` holds every per-tick buffer, allocated once.
:meth:`RobotModel.forward` fills a data object from (q, qdot) with ONE forward-kinematics pass:

- for every link capsule (the "rigid beam" of Ragaglia et al. Fig. 2) the world positions of its
  end points ``r_a, r_b`` (m) and their position Jacobians ``J_a, J_b`` (3 x n, the linear part of
  Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian of a frame placed at the point);
- for the TCP its pose, 6 x n Jacobian (``LOCAL_WORLD_ALIGNED``) and the drift term Jdot*qdot
  (Pinocchio's *classical* acceleration with zero joint acceleration; the spatial acceleration
  would miss the omega x v term).

The capsule-point Jacobians are computed in one vectorised numpy expression from the joint
Jacobians in the world frame, ``J_p = J_lin + J_ang x p`` (a column-wise cross product, masked to
the joints that support the point), which is identical to ``pin.getFrameJacobian(...,
LOCAL_WORLD_ALIGNED)[:3]`` (tested) but avoids one Python call per point.
"""

from __future__ import annotations

import importlib.resources
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError, ModelError

#: robot descriptions shipped inside the package (``safe_traj/robots``, package data).
ROBOTS_DIR = Path(str(importlib.resources.files("safe_traj") / "robots"))


@dataclass(frozen=True)
class CapsuleEndpoint:
    """A point fixed to a URDF frame: ``frame`` name and ``offset`` (m) in that frame's axes."""

    frame: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LinkCapsule:
    """A link enclosed in the capsule ``segment(a, b) ⊕ B(radius)``; ``radius`` in m."""

    name: str
    a: CapsuleEndpoint
    b: CapsuleEndpoint
    radius: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius >= 0.0):
            raise ConfigurationError(f"capsule {self.name!r}: radius must be finite and >= 0 m, got {self.radius!r}")


@dataclass(frozen=True)
class JointLimits:
    """Joint limits in the model's joint order (``names``): rad, rad/s, rad/s^2.

    Acceleration limits are symmetric: ``-accel_max <= u <= accel_max``.
    """

    names: tuple[str, ...]
    position_min: np.ndarray
    position_max: np.ndarray
    velocity_max: np.ndarray
    accel_max: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        for fname in ("position_min", "position_max", "velocity_max", "accel_max"):
            arr = np.array(getattr(self, fname), dtype=np.float64).reshape(-1)
            if arr.shape != (n,):
                raise ConfigurationError(f"JointLimits.{fname}: expected {n} values, got {arr.shape[0]}")
            arr.setflags(write=False)
            object.__setattr__(self, fname, arr)
        for i, name in enumerate(self.names):
            if not self.position_min[i] < self.position_max[i]:
                raise ConfigurationError(f"joint {name!r}: position_min {self.position_min[i]} >= position_max {self.position_max[i]}")
            for fname in ("velocity_max", "accel_max"):
                v = getattr(self, fname)[i]
                if not (np.isfinite(v) and v > 0.0):
                    raise ConfigurationError(f"joint {name!r}: {fname} must be finite and > 0, got {v}")

    @property
    def velocity_min(self) -> np.ndarray:
        return -self.velocity_max

    @property
    def accel_min(self) -> np.ndarray:
        return -self.accel_max


@dataclass
class RobotData:
    """Per-tick buffers filled by :meth:`RobotModel.forward` (allocated once, overwritten)."""

    pin_data: pin.Data
    q: np.ndarray
    v: np.ndarray
    points: np.ndarray  # (2m, 3) capsule end points, a's then b's, m
    point_jacobians: np.ndarray  # (2m, 3, n)
    tcp_position: np.ndarray  # (3,) m
    tcp_rotation: np.ndarray  # (3, 3)
    tcp_jacobian: np.ndarray  # (6, n) LOCAL_WORLD_ALIGNED, linear rows first
    tcp_velocity: np.ndarray  # (6,) m/s, rad/s
    tcp_drift: np.ndarray  # (6,) Jdot*qdot, m/s^2, rad/s^2
    _zero: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    _R: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3, 3)))
    _t: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    _p3: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3, 1)))

    @property
    def n_capsules(self) -> int:
        return self.points.shape[0] // 2

    @property
    def r_a(self) -> np.ndarray:
        return self.points[: self.n_capsules]

    @property
    def r_b(self) -> np.ndarray:
        return self.points[self.n_capsules :]

    @property
    def J_a(self) -> np.ndarray:
        return self.point_jacobians[: self.n_capsules]

    @property
    def J_b(self) -> np.ndarray:
        return self.point_jacobians[self.n_capsules :]


class RobotModel:
    """Immutable kinematic model of a serial robot with capsule link geometry.

    Build with :meth:`from_files` (any URDF + links TOML), :meth:`irb140` (the case-study robot)
    or :meth:`from_urdf` (capsules given in Python).
    """

    def __init__(
        self,
        pin_model: pin.Model,
        capsules: Sequence[LinkCapsule],
        tcp_frame: str,
        accel_max: np.ndarray | None = None,
        braking_time: float | None = None,
        name: str = "robot",
        urdf_path: Path | None = None,
        package_dirs: Sequence[str] = (),
    ) -> None:
        self.pin_model = pin_model
        self.name = name
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        if pin_model.nq != pin_model.nv:
            raise ModelError(f"{name}: only robots with nq == nv (revolute/prismatic joints) are supported, got nq={pin_model.nq}, nv={pin_model.nv}")
        self.nq = int(pin_model.nq)
        if not capsules:
            raise ConfigurationError(f"{name}: at least one link capsule is required")
        self.capsules = tuple(capsules)
        self.tcp_frame = tcp_frame
        self.tcp_frame_id = self._frame_id(tcp_frame, "tcp_frame")

        names = tuple(pin_model.names[1:])
        vmax = np.array(pin_model.velocityLimit, dtype=float)
        if accel_max is None:
            if braking_time is None:
                raise ConfigurationError(f"{name}: give accel_max (rad/s^2) or braking_time (s)")
            if not (np.isfinite(braking_time) and braking_time > 0):
                raise ConfigurationError(f"{name}: braking_time must be > 0 s, got {braking_time!r}")
            accel_max = vmax / braking_time  # the IRB 140 choice: full-speed stop takes T_s
        self.limits = JointLimits(
            names=names,
            position_min=np.array(pin_model.lowerPositionLimit, dtype=float),
            position_max=np.array(pin_model.upperPositionLimit, dtype=float),
            velocity_max=vmax,
            accel_max=np.asarray(accel_max, dtype=float),
        )

        # Resolve every capsule end point to (parent joint, point in joint frame) once.
        parents: list[int] = []
        local: list[np.ndarray] = []
        for end in ("a", "b"):
            for c in self.capsules:
                ep: CapsuleEndpoint = getattr(c, end)
                fid = self._frame_id(ep.frame, f"capsule {c.name!r} end {end}")
                frame = pin_model.frames[fid]
                parents.append(int(frame.parentJoint))
                local.append(frame.placement.act(np.asarray(ep.offset, dtype=float)))
        self._point_parent = np.array(parents, dtype=int)
        self._point_local = np.array(local, dtype=float)
        self._unique_parents = np.unique(self._point_parent)
        self._unique_parents_list = [int(j) for j in self._unique_parents]
        self._parent_slot = np.searchsorted(self._unique_parents, self._point_parent)
        # support[k, i] = joint velocity i moves point k (joint i is an ancestor of its parent).
        support = np.zeros((len(parents), self.nq), dtype=bool)
        for k, j in enumerate(parents):
            jj = j
            while jj > 0:
                jm = pin_model.joints[jj]
                support[k, jm.idx_v : jm.idx_v + jm.nv] = True
                jj = pin_model.parents[jj]
        self._support = support
        self._support_f = support.astype(float)
        self.capsule_radii = np.array([c.radius for c in self.capsules], dtype=float)
        self.capsule_radii.setflags(write=False)
        self.capsule_names = tuple(c.name for c in self.capsules)
        #: capsules that can move (some joint supports an end point); static ones yield zero rows.
        m = len(self.capsules)
        self.moving_capsules = np.flatnonzero(support[:m].any(axis=1) | support[m:].any(axis=1))
        self._check_rigid()

    def _check_rigid(self, samples: int = 20, tol: float = 1e-9) -> None:
        """Every capsule must be rigid (both ends on one body, or at least a constant length and
        (r_b - r_a)ᵀ(v_b - v_a) = 0): the safety rows drop the s² term of eq. (5) on that basis."""
        rng = np.random.default_rng(0)
        lo = np.maximum(self.limits.position_min, -np.pi)
        hi = np.minimum(self.limits.position_max, np.pi)
        d = self.create_data()
        lengths = None
        for _ in range(samples):
            q, v = rng.uniform(lo, hi), rng.normal(size=self.nq)
            self.forward(d, q, v)
            ab = d.r_b - d.r_a
            L = np.linalg.norm(ab, axis=1)
            if lengths is None:
                lengths = L
            rate = np.einsum("ij,ij->i", ab, (d.J_b - d.J_a) @ v)
            bad = np.flatnonzero((np.abs(L - lengths) > tol * (1 + lengths)) | (np.abs(rate) > 1e-7 * (1 + L)))
            if bad.size:
                c = self.capsules[int(bad[0])]
                raise ConfigurationError(f"{self.name}: capsule {c.name!r} is not rigid: its end points {c.a.frame!r} and "
                                         f"{c.b.frame!r} move relative to each other (eq. 5 assumes a rigid link)")

    # ------------------------------------------------------------------ construction helpers
    def _frame_id(self, frame: str, what: str) -> int:
        if not self.pin_model.existFrame(frame):
            known = ", ".join(f.name for f in self.pin_model.frames[1:])
            raise ModelError(f"{self.name}: {what} names unknown frame {frame!r} (known frames: {known})")
        return int(self.pin_model.getFrameId(frame))

    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        capsules: Sequence[LinkCapsule],
        tcp_frame: str,
        *,
        package_dirs: Sequence[str | Path] = (),
        accel_max: np.ndarray | None = None,
        braking_time: float | None = None,
    ) -> "RobotModel":
        """Load a URDF (kinematics only; ``package_dirs`` only matter for meshes)."""
        path = Path(urdf_path)
        if not path.is_file():
            raise ModelError(f"URDF not found: {str(path)!r}")
        try:
            pm = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:  # pinocchio: ValueError on a malformed URDF,
            # RuntimeError (std::runtime_error) from its other checks
            raise ModelError(f"URDF {str(path)!r} does not load: {exc}") from exc
        return cls(pm, capsules, tcp_frame, accel_max=accel_max, braking_time=braking_time,
                   name=pm.name, urdf_path=path, package_dirs=[str(p) for p in package_dirs])

    @classmethod
    def from_files(cls, links_toml: str | Path, *, urdf: str | Path | None = None,
                   package_dirs: Sequence[str | Path] = ()) -> "RobotModel":
        """Build from a links TOML (``[robot]``, ``[limits]``, ``[[capsule]]``) next to its URDF."""
        toml_path = Path(links_toml)
        try:
            cfg = tomllib.loads(toml_path.read_text())
        except FileNotFoundError as exc:
            raise ConfigurationError(f"link description not found: {str(toml_path)!r}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigurationError(f"{str(toml_path)!r}: invalid TOML: {exc}") from exc
        robot = _table(cfg, "robot", toml_path)
        urdf_path = Path(urdf) if urdf is not None else toml_path.parent / str(robot.get("urdf", ""))
        tcp = robot.get("tcp_frame")
        if not isinstance(tcp, str):
            raise ConfigurationError(f"{str(toml_path)!r}: robot.tcp_frame must be a frame name")
        limits = cfg.get("limits", {})
        unknown = set(limits) - {"braking_time", "acceleration"}
        if unknown:
            raise ConfigurationError(f"{str(toml_path)!r}: unknown key(s) in [limits]: {sorted(unknown)}")
        caps = [_capsule_from_toml(c, toml_path, i) for i, c in enumerate(cfg.get("capsule", []))]
        accel = limits.get("acceleration")
        return cls.from_urdf(urdf_path, caps, tcp, package_dirs=package_dirs,
                             accel_max=None if accel is None else np.asarray(accel, float),
                             braking_time=limits.get("braking_time"))

    @classmethod
    def irb140(cls) -> "RobotModel":
        """The ABB IRB 140 of Ragaglia et al.'s case study (``safe_traj/robots/abb_irb140``)."""
        return cls.from_files(ROBOTS_DIR / "abb_irb140" / "links.toml")

    # ------------------------------------------------------------------ per-tick API
    def create_data(self) -> RobotData:
        n, p = self.nq, 2 * len(self.capsules)
        return RobotData(
            pin_data=self.pin_model.createData(),
            q=np.zeros(n), v=np.zeros(n),
            points=np.zeros((p, 3)), point_jacobians=np.zeros((p, 3, n)),
            tcp_position=np.zeros(3), tcp_rotation=np.eye(3), tcp_jacobian=np.zeros((6, n)),
            tcp_velocity=np.zeros(6), tcp_drift=np.zeros(6), _zero=np.zeros(n),
            _R=np.zeros((len(self._unique_parents), 3, 3)), _t=np.zeros((len(self._unique_parents), 3)),
            _p3=np.zeros((p, 3, 1)),
        )

    def forward(self, data: RobotData, q: np.ndarray, v: np.ndarray) -> None:
        """Fill ``data`` from joint positions ``q`` (rad) and velocities ``v`` (rad/s).

        One ``forwardKinematics(q, v, 0)`` pass, then joint Jacobians from the stored
        placements; no quantity is computed twice. Inputs must already be validated.
        """
        m, d = self.pin_model, data.pin_data
        data.q[:] = q
        data.v[:] = v
        pin.forwardKinematics(m, d, data.q, data.v, data._zero)
        pin.computeJointJacobians(m, d)  # uses d.oMi from the pass above
        # Capsule end points: p = R_parent * local + t_parent, vectorised over points.
        R, t = data._R, data._t
        for s, j in enumerate(self._unique_parents_list):
            M = d.oMi[j]
            R[s] = M.rotation
            t[s] = M.translation
        slot = self._parent_slot
        np.matmul(R[slot], self._point_local[:, :, None], out=data._p3)
        np.add(data._p3[:, :, 0], t[slot], out=data.points)
        Jw = d.J  # (6, n) world-frame joint Jacobian columns (linear part at world origin)
        # J_p[:, c] = J_lin[:, c] + J_ang[:, c] x p, for supporting joints c only.
        # explicit components: np.cross on small arrays costs ~50 µs of Python overhead
        wx, wy, wz = Jw[3], Jw[4], Jw[5]  # (n,)
        px, py, pz = data.points[:, 0:1], data.points[:, 1:2], data.points[:, 2:3]  # (p, 1)
        Jp = data.point_jacobians
        np.multiply(wy, pz, out=Jp[:, 0]); Jp[:, 0] -= wz * py; Jp[:, 0] += Jw[0]
        np.multiply(wz, px, out=Jp[:, 1]); Jp[:, 1] -= wx * pz; Jp[:, 1] += Jw[1]
        np.multiply(wx, py, out=Jp[:, 2]); Jp[:, 2] -= wy * px; Jp[:, 2] += Jw[2]
        Jp *= self._support_f[:, None, :]
        # TCP
        fid = self.tcp_frame_id
        oMf = pin.updateFramePlacement(m, d, fid)
        data.tcp_position[:] = oMf.translation
        data.tcp_rotation[:] = oMf.rotation
        data.tcp_jacobian[:] = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        data.tcp_velocity[:] = data.tcp_jacobian @ data.v
        data.tcp_drift[:] = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED).vector

    def capsule_endpoints(self, data: RobotData, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World end points ``(r_a, r_b)`` (views into ``data.points``, m) at ``q``: positions only.

        One ``forwardKinematics(q)`` pass and no Jacobians (for stop verification, which needs
        many configurations per tick). Only ``data.q`` and ``data.points`` are meaningful after
        this call; use a data object of its own.
        """
        m, d = self.pin_model, data.pin_data
        data.q[:] = q
        pin.forwardKinematics(m, d, data.q)
        R, t = data._R, data._t
        for s, j in enumerate(self._unique_parents_list):
            M = d.oMi[j]
            R[s] = M.rotation
            t[s] = M.translation
        slot = self._parent_slot
        np.matmul(R[slot], self._point_local[:, :, None], out=data._p3)
        np.add(data._p3[:, :, 0], t[slot], out=data.points)
        return data.r_a, data.r_b

    def capsule_support(self) -> np.ndarray:
        """``(m, n)`` bool: joint i moves some point of capsule l (an ancestor of either end)."""
        m = len(self.capsules)
        return self._support[:m] | self._support[m:]

    def axis_reach(self) -> np.ndarray:
        """Per capsule, R_l (m): an upper bound, valid in EVERY configuration, on the distance
        from any point of the capsule's segment to the axis of any joint that moves it.

        Chain bound: the origin of joint j is fixed in its parent's frame, so the distance from
        an end point p to the origin o_i of an ancestor joint i is at most
        ``‖p - o_j‖ + Σ ‖o_m - o_parent(m)‖`` along the chain from i down to p's joint j, and the
        distance to the axis is at most the distance to ``o_i``. Points between the ends are
        convex combinations (distance to a line is convex): the ends' maximum bounds them.
        Raises :class:`ConfigurationError` for non-revolute joints (the bound is for rotations).
        """
        pm = self.pin_model
        for j in range(1, pm.njoints):
            if not pm.joints[j].shortname().startswith("JointModelR"):
                raise ConfigurationError(f"{self.name}: joint {pm.names[j]!r} ({pm.joints[j].shortname()}) is not "
                                         f"revolute; the stop verification bound assumes revolute joints")
        m = len(self.capsules)
        per_point = np.zeros(2 * m)
        for k, j in enumerate(self._point_parent):
            acc = float(np.linalg.norm(self._point_local[k]))
            best = 0.0
            jj = int(j)
            while jj > 0:
                best = max(best, acc)  # bound on the distance to joint jj's origin (on its axis)
                acc += float(np.linalg.norm(pm.jointPlacements[jj].translation))
                jj = int(pm.parents[jj])
            per_point[k] = best
        return np.maximum(per_point[:m], per_point[m:])

    def capsule_segments(self, q: np.ndarray, data: RobotData | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World end points ``(a (m,3), b (m,3))`` and radii ``(m,)`` of the link capsules at ``q``."""
        data = data or self.create_data()
        self.forward(data, q, np.zeros(self.nq))
        return data.r_a.copy(), data.r_b.copy(), self.capsule_radii.copy()

    def tcp_pose(self, q: np.ndarray) -> pin.SE3:
        """TCP placement in the world at ``q`` (convenience, allocates)."""
        d = self.pin_model.createData()
        pin.framesForwardKinematics(self.pin_model, d, np.asarray(q, float))
        return d.oMf[self.tcp_frame_id].copy()

    def check_state(self, q: np.ndarray, v: np.ndarray, position_tolerance: float = 1e-6) -> str | None:
        """``None`` if (q, v) is a usable state, else a one-line reason (for the tick's brake).

        A measured q up to ``position_tolerance`` (rad) outside a limit is usable: the joint box
        then only allows motion back inside (or brakes), so the robot is never stuck forever.
        """
        n = self.nq
        try:
            q = np.asarray(q, dtype=float)
            v = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return "q and qdot must be numeric arrays"
        if q.shape != (n,):
            return f"q has shape {q.shape}, expected ({n},)"
        if v.shape != (n,):
            return f"qdot has shape {v.shape}, expected ({n},)"
        if not np.all(np.isfinite(q)):
            return f"q is not finite: {q.tolist()}"
        if not np.all(np.isfinite(v)):
            return f"qdot is not finite: {v.tolist()}"
        lo = q < self.limits.position_min - position_tolerance
        hi = q > self.limits.position_max + position_tolerance
        if lo.any() or hi.any():
            i = int(np.flatnonzero(lo | hi)[0])
            return (f"q[{i}] ({self.limits.names[i]}) = {q[i]:.6g} rad outside "
                    f"[{self.limits.position_min[i]:.6g}, {self.limits.position_max[i]:.6g}]")
        return None


def _table(cfg: dict, key: str, path: Path) -> dict:
    t = cfg.get(key)
    if not isinstance(t, dict):
        raise ConfigurationError(f"{str(path)!r}: missing table [{key}]")
    return t


def _capsule_from_toml(c: dict, path: Path, i: int) -> LinkCapsule:
    where = f"{str(path)!r}: capsule[{i}]"
    unknown = set(c) - {"name", "a", "b", "radius"}
    if unknown:
        raise ConfigurationError(f"{where}: unknown key(s) {sorted(unknown)}")
    try:
        name = str(c["name"])
        ends = []
        for end in ("a", "b"):
            e = c[end]
            extra = set(e) - {"frame", "offset"}
            if extra:
                raise ConfigurationError(f"{where}.{end}: unknown key(s) {sorted(extra)}")
            off = tuple(float(x) for x in e.get("offset", (0.0, 0.0, 0.0)))
            if len(off) != 3:
                raise ConfigurationError(f"{where}.{end}.offset must have 3 values, got {len(off)}")
            ends.append(CapsuleEndpoint(str(e["frame"]), off))  # type: ignore[arg-type]
        return LinkCapsule(name, ends[0], ends[1], float(c["radius"]))
    except KeyError as exc:
        raise ConfigurationError(f"{where}: missing key {exc.args[0]!r}") from exc
