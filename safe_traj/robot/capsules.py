"""Fit one enclosing capsule per rigid body of a URDF from its collision (or visual) geometry.

A *rigid body* is the set of URDF links joined by fixed joints: Pinocchio merges them into one
joint body, so every geometry object's ``parentJoint`` names the body it moves with. For each
body the fit gathers every geometry as points in that joint's frame plus an inflation radius

- mesh (STL/DAE/OBJ, loaded by coal through assimp into a ``BVHModel``): its vertices (scaled);
- box: its 8 corners; cylinder / cone: the 8 corners of its bounding box; sphere: its centre with
  inflation = radius; capsule: its two end centres with inflation = radius; convex: its vertices;

so that the capsule encloses the geometry whenever it encloses every point's ball (a capsule is
convex, and each listed shape lies in the convex hull of its points' balls: conservative).

The capsule is ``segment(a, b) ⊕ B(r)`` (Ragaglia et al. Fig. 2, the "rigid beam" of the
safety rows, eq. 5). The axis is the principal axis of the points (largest eigenvalue of their
covariance about the centroid); ``r`` is the largest distance of a point's ball from that axis
line; the ends are then pulled in as far as the points allow,

    a = min_i (t_i + h_i),  b = max_i (t_i - h_i),  h_i = sqrt((r - ρ_i)² - d_i²),

(t_i the axial coordinate, d_i the distance to the axis, ρ_i the ball radius of point i), and finally ``r`` is enlarged
until every point's ball is inside: ``r = max_i (dist(p_i, [a, b]) + ρ_i) + margin``, so the
enclosure holds by construction, whatever the axis. Bodies without geometry get no capsule.

The result is written in the ``links.toml`` format :meth:`safe_traj.robot.model.RobotModel.from_files`
reads: capsule ends are offsets in the axes of the body's first URDF link frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError, ModelError
from safe_traj.robot.model import CapsuleEndpoint, LinkCapsule


@dataclass(frozen=True)
class BodyPoints:
    """Every geometry point of one rigid body: ``points`` (k, 3) m in the frame ``frame`` (a URDF
    link frame of the body), ``inflation`` (k,) m (a ball of that radius around each point)."""

    joint: int
    frame: str
    points: np.ndarray
    inflation: np.ndarray
    geometries: tuple[str, ...]


def geometry_points(geom: object) -> tuple[np.ndarray, np.ndarray]:
    """Points (k, 3) and inflation radii (k,) in the geometry's own frame whose balls' convex hull
    encloses the coal shape ``geom`` (module docstring; meshes are already scaled by the URDF's
    ``scale`` when Pinocchio loads them). ModelError for an unsupported shape."""
    import coal

    if isinstance(geom, coal.BVHModelBase):
        v = np.asarray(geom.vertices(), dtype=float).reshape(-1, 3)
        return v, np.zeros(len(v))
    if isinstance(geom, coal.ConvexBase):
        v = np.asarray(geom.points(), dtype=float).reshape(-1, 3)
        return v, np.zeros(len(v))
    if isinstance(geom, coal.Box):
        h = np.asarray(geom.halfSide, float)
        return _corners(h), np.zeros(8)
    if isinstance(geom, coal.Sphere):
        return np.zeros((1, 3)), np.array([float(geom.radius)])
    if isinstance(geom, coal.Capsule):
        hl = float(geom.halfLength)
        return np.array([[0.0, 0.0, -hl], [0.0, 0.0, hl]]), np.full(2, float(geom.radius))
    if isinstance(geom, (coal.Cylinder, coal.Cone)):
        r, hl = float(geom.radius), float(geom.halfLength)
        return _corners(np.array([r, r, hl])), np.zeros(8)
    raise ModelError(f"capsule fit: unsupported geometry type {type(geom).__name__}")


def _corners(half: np.ndarray) -> np.ndarray:
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    return s * half


def body_frame(pin_model: pin.Model, joint: int) -> str:
    """The first URDF link (BODY) frame carried by ``joint`` (the body's reference frame)."""
    for f in pin_model.frames:
        if f.parentJoint == joint and f.type == pin.FrameType.BODY:
            return str(f.name)
    raise ModelError(f"capsule fit: joint {pin_model.names[joint]!r} carries no link frame")


def collect_body_points(pin_model: pin.Model, geom_model: pin.GeometryModel) -> list[BodyPoints]:
    """Group every geometry by its rigid body and express its points in the body frame."""
    per_joint: dict[int, list[tuple[str, np.ndarray, np.ndarray]]] = {}
    for go in geom_model.geometryObjects:
        pts, infl = geometry_points(go.geometry)
        pj = _apply(go.placement, pts)  # geometry placement is relative to its parent joint frame
        per_joint.setdefault(int(go.parentJoint), []).append((str(go.name), pj, infl))
    out = []
    for j in sorted(per_joint):
        fname = body_frame(pin_model, j)
        fM = pin_model.frames[pin_model.getFrameId(fname)].placement  # frame in joint
        items = per_joint[j]
        P = np.concatenate([p for _, p, _ in items])
        I = np.concatenate([r for _, _, r in items])
        P = _apply(fM.inverse(), P)
        out.append(BodyPoints(j, fname, P, I, tuple(n for n, _, _ in items)))
    return out


def _apply(M: pin.SE3, P: np.ndarray) -> np.ndarray:
    return P @ np.asarray(M.rotation).T + np.asarray(M.translation)


def fit_capsule(points: np.ndarray, inflation: np.ndarray | None = None, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule ``(a, b, r)`` (m) enclosing every ball ``B(points[i], inflation[i])``, plus ``margin``
    (module docstring: principal axis, tightest radius about it, ends pulled in, then r enlarged
    until the enclosure is verified)."""
    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) == 0:
        raise ModelError("capsule fit: no points")
    rho = np.zeros(len(P)) if inflation is None else np.asarray(inflation, float).reshape(-1)
    if not (np.isfinite(margin) and margin >= 0):
        raise ConfigurationError(f"capsule fit: margin must be >= 0 m, got {margin!r}")
    c = P.mean(axis=0)
    X = P - c
    if len(P) >= 2 and np.ptp(P, axis=0).max() > 0:
        w, V = np.linalg.eigh(X.T @ X)
        u = V[:, -1]
    else:
        u = np.array([0.0, 0.0, 1.0])
    t = X @ u
    d = np.linalg.norm(X - np.outer(t, u), axis=1)
    r = float(np.max(d + rho))
    h = np.sqrt(np.maximum((r - rho) ** 2 - d**2, 0.0))  # the axial room of point i's ball
    ta, tb = float(np.min(t + h)), float(np.max(t - h))
    if ta > tb:  # short body: a single centre point (sphere)
        ta = tb = 0.5 * (float(t.min()) + float(t.max()))
    a, b = c + ta * u, c + tb * u
    r_needed = float(np.max(point_segment_distance(P, a, b) + rho))
    r = max(r, r_needed)
    # round-off: make the verified enclosure strict by a few nanometres
    return a, b, r * (1.0 + 1e-9) + 1e-9 + margin


def point_segment_distance(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) of each point of ``P`` (k, 3) to the segment [a, b]."""
    ab = b - a
    L2 = float(ab @ ab)
    s = np.zeros(len(P)) if L2 == 0 else np.clip((P - a) @ ab / L2, 0.0, 1.0)
    return np.linalg.norm(P - (a + s[:, None] * ab), axis=1)


def fit_link_capsules(pin_model: pin.Model, geom_model: pin.GeometryModel, margin: float = 0.0,
                      skip: Sequence[str] = ()) -> list[LinkCapsule]:
    """One :class:`LinkCapsule` per rigid body with geometry (named after its body frame)."""
    caps = []
    for bp in collect_body_points(pin_model, geom_model):
        if bp.frame in skip:
            continue
        a, b, r = fit_capsule(bp.points, bp.inflation, margin)
        caps.append(LinkCapsule(bp.frame, CapsuleEndpoint(bp.frame, tuple(float(x) for x in a)),  # type: ignore[arg-type]
                                CapsuleEndpoint(bp.frame, tuple(float(x) for x in b)), float(r)))  # type: ignore[arg-type]
    if not caps:
        raise ModelError("capsule fit: the URDF has no collision or visual geometry")
    return caps


def load_geometry(urdf: str | Path, package_dirs: Sequence[str | Path] = (), kind: str = "auto",
                  pin_model: pin.Model | None = None) -> tuple[pin.Model, pin.GeometryModel, str]:
    """The URDF's kinematic model and its ``collision`` (or ``visual``) geometry model, meshes
    loaded with coal. ``kind``: collision | visual | auto (collision, else visual) | display
    (visual, else collision)."""
    path = Path(urdf)
    if not path.is_file():
        raise ModelError(f"URDF not found: {str(path)!r}")
    dirs = [str(p) for p in package_dirs] or [str(p) for p in _default_package_dirs(path)]
    try:
        pm = pin_model if pin_model is not None else pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        raise ModelError(f"URDF {str(path)!r} does not load: {exc}") from exc
    kinds = {"collision": [pin.COLLISION], "visual": [pin.VISUAL], "auto": [pin.COLLISION, pin.VISUAL],
             "display": [pin.VISUAL, pin.COLLISION]}
    if kind not in kinds:
        raise ConfigurationError(f"geometry kind must be one of {', '.join(kinds)}, got {kind!r}")
    for gt in kinds[kind]:
        try:
            gm = pin.buildGeomFromUrdf(pm, str(path), gt, dirs)
        except (ValueError, RuntimeError) as exc:
            raise ModelError(f"URDF {str(path)!r}: its {str(gt).split('.')[-1].lower()} meshes do not load "
                             f"(package dirs {dirs}): {exc}") from exc
        if len(gm.geometryObjects):
            return pm, gm, "collision" if gt == pin.COLLISION else "visual"
    raise ModelError(f"URDF {str(path)!r} has no {kind if kind in ('collision', 'visual') else 'collision or visual'} geometry")


def _default_package_dirs(urdf: Path) -> list[Path]:
    """Folders that resolve ``package://NAME/...`` for a URDF: its ancestors (a ``package://x``
    path is looked up as ``<dir>/x/...``)."""
    return list(urdf.resolve().parents)


def links_toml(capsules: Sequence[LinkCapsule], urdf: str, tcp_frame: str, braking_time: float | None = 0.377,
               header: str = "") -> str:
    """The ``links.toml`` text (:meth:`RobotModel.from_files` format) for ``capsules``."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += ["", "[robot]", f"urdf = {_q(urdf)}", f"tcp_frame = {_q(tcp_frame)}", ""]
    if braking_time is not None:
        lines += ["[limits]", "# u_max,i = qdot_max,i / T_s (Ragaglia et al. eq. 70): a full-speed stop takes T_s",
                  f"braking_time = {braking_time!r}", ""]
    for c in capsules:
        lines += ["[[capsule]]", f"name = {_q(c.name)}",
                  f"a = {{ frame = {_q(c.a.frame)}, offset = [{', '.join(f'{x:.6f}' for x in c.a.offset)}] }}",
                  f"b = {{ frame = {_q(c.b.frame)}, offset = [{', '.join(f'{x:.6f}' for x in c.b.offset)}] }}",
                  f"radius = {_ceil6(c.radius):.6f}", ""]
    return "\n".join(lines)


def _ceil6(x: float) -> float:
    """Round a radius UP to the written precision (µm), so the file's capsule still encloses."""
    return float(np.ceil(x * 1e6 - 1e-9) / 1e6) + 1e-6


def _q(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
