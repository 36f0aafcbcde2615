"""Distances between link capsules and sphere-swept convex volumes.

Two jobs:

1. **Control loop** (:class:`VolumeCollisionCache`, :func:`capsule_volume_distance`): coal
   shapes for each obstacle volume are built once per volume (and reused across ticks while
   the same immutable :class:`~safe_traj.geometry.volume.SweptVolume` object is passed), never
   once per link: a ball is a ``coal.Sphere``, a capsule a ``coal.Capsule``, anything with
   ``k >= 3`` vertices a convex set with the volume's radius as coal's swept-sphere radius.
   For ``k <= 32`` the convex set is a ``coal.Convex`` of the raw vertices without faces: GJK
   only needs the support function, which coal evaluates by brute force over at most 32 points,
   so the result equals the distance to the convex hull (tested against ``convexHull``) at a
   fraction of qhull's cost (~1.5 µs instead of ~50 µs). Above 32 points coal's hill-climbing
   support needs vertex neighbours, so we build the hull with ``ConvexBase.convexHull``.

2. **Verification** (:func:`point_hull_distance`, :func:`segment_point_distance`): exact,
   vectorised numpy geometry (point-to-triangle distances over a qhull triangulation) used by
   tests, conformance checking and ground-truth safety metrics, independent of coal.
"""

from __future__ import annotations

import numpy as np
import coal
from scipy.spatial import ConvexHull, QhullError

from safe_traj.geometry.volume import SweptVolume

#: coal's brute-force support function is used up to this many points (see module docstring).
BRUTE_FORCE_SUPPORT_MAX_POINTS = 32

_EZ = np.array([0.0, 0.0, 1.0])


def rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z column is the unit vector along ``direction`` (non-zero)."""
    zx, zy, zz = (float(c) for c in direction)
    n = (zx * zx + zy * zy + zz * zz) ** 0.5
    zx, zy, zz = zx / n, zy / n, zz / n
    # helper axis least aligned with z for a well-conditioned cross product (np.cross is slow)
    if abs(zx) < 0.9:  # x = e_x × z
        xx, xy, xz = 0.0, -zz, zy
    else:  # x = e_y × z
        xx, xy, xz = zz, 0.0, -zx
    m = (xx * xx + xy * xy + xz * xz) ** 0.5
    xx, xy, xz = xx / m, xy / m, xz / m
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    return np.array(((xx, yx, zx), (xy, yy, zy), (xz, yz, zz)))


def segment_transform(a: np.ndarray, b: np.ndarray) -> tuple[coal.Transform3s, float]:
    """coal placement of a capsule whose axis is segment a-b (m), and the segment length (m)."""
    d = b - a
    length = float(np.linalg.norm(d))
    R = rotation_z_to(d) if length > 1e-12 else np.eye(3)
    return coal.Transform3s(R, 0.5 * (a + b)), length


class VolumeShape:
    """coal geometry + placement of one :class:`SweptVolume` (built once per volume)."""

    __slots__ = ("volume", "geometry", "transform", "centre", "core_radius")

    def __init__(self, volume: SweptVolume) -> None:
        self.volume = volume
        v = volume.vertices
        k = v.shape[0]
        lo, hi = v.min(axis=0), v.max(axis=0)
        self.centre = 0.5 * (lo + hi)
        #: radius of a ball around ``centre`` containing every vertex (core only), m
        self.core_radius = float(np.sqrt(((v - self.centre) ** 2).sum(axis=1).max()))
        if k == 1:
            self.geometry = coal.Sphere(volume.radius)
            self.transform = coal.Transform3s(np.eye(3), v[0].copy())
        elif k == 2:
            tf, length = segment_transform(v[0], v[1])
            self.geometry = coal.Capsule(volume.radius, length)
            self.transform = tf
        else:
            geom = _convex_geometry(v - self.centre)  # local coordinates: better GJK numerics
            geom.setSweptSphereRadius(volume.radius)
            self.geometry = geom
            self.transform = coal.Transform3s(np.eye(3), self.centre.copy())


#: outward thickening (m) of flat point sets so qhull can build a 3-D hull; it only enlarges
#: the obstacle (conservative) and is far below any clearance.
FLAT_THICKENING_M = 1e-7


def _convex_geometry(local: np.ndarray):
    """coal convex set equal to conv(local) (or a superset larger by FLAT_THICKENING_M).

    coal's own ``ConvexBase.convexHull`` crashes (segfault) on flat or collinear input, so the
    hull comes from scipy, which raises instead; flat sets are thickened outward.
    """
    k = local.shape[0]
    if k <= BRUTE_FORCE_SUPPORT_MAX_POINTS:
        return coal.Convex(_vec3s(local), coal.StdVec_Triangle())
    try:
        hull = ConvexHull(local)
        pts = local
    except QhullError:
        pts = _thicken(local)
        hull = ConvexHull(pts)
    idx = hull.vertices
    if idx.size <= BRUTE_FORCE_SUPPORT_MAX_POINTS:
        return coal.Convex(_vec3s(pts[idx]), coal.StdVec_Triangle())
    remap = np.full(pts.shape[0], -1, dtype=int)
    remap[idx] = np.arange(idx.size)
    tris = coal.StdVec_Triangle()
    for a, b, c in remap[hull.simplices]:
        tris.append(coal.Triangle(int(a), int(b), int(c)))
    return coal.Convex(_vec3s(pts[idx]), tris)  # faces give coal the neighbours it needs


def _vec3s(points: np.ndarray) -> coal.StdVec_Vec3s:
    out = coal.StdVec_Vec3s()
    out.extend(list(points))
    return out


def _thicken(v: np.ndarray) -> np.ndarray:
    """Copies of a flat set shifted by ±FLAT_THICKENING_M along every degenerate direction."""
    c = v.mean(axis=0)
    _, s, vt = np.linalg.svd(v - c, full_matrices=True)
    scale = max(float(s[0]) if s.size else 0.0, 1e-300)
    out = v
    for i in range(3):
        if i >= s.size or s[i] <= 1e-9 * scale:
            n = vt[i] * FLAT_THICKENING_M
            out = np.vstack([out + n, out - n])
    return out


class VolumeCollisionCache:
    """Reuses :class:`VolumeShape` objects across ticks for volume objects that did not change.

    Keyed by object identity (volumes are immutable); entries not used in a tick are dropped
    at the next :meth:`begin_tick`, so memory stays bounded by the live obstacle set.
    """

    def __init__(self) -> None:
        self._shapes: dict[int, VolumeShape] = {}
        self._used: set[int] = set()

    def begin_tick(self) -> None:
        if len(self._shapes) > len(self._used):
            for key in [k for k in self._shapes if k not in self._used]:
                del self._shapes[key]
        self._used = set()

    def get(self, volume: SweptVolume) -> VolumeShape:
        key = id(volume)
        shape = self._shapes.get(key)
        if shape is None or shape.volume is not volume:
            shape = VolumeShape(volume)
            self._shapes[key] = shape
        self._used.add(key)
        return shape


class LinkShapes:
    """One ``coal.Capsule`` per robot link capsule, created once (lengths are rigid)."""

    def __init__(self, radii: np.ndarray, lengths: np.ndarray) -> None:
        self.geometries = [coal.Capsule(float(r), float(max(L, 0.0))) for r, L in zip(radii, lengths)]
        self.lengths = np.asarray(lengths, dtype=float)
        self.request = coal.DistanceRequest()
        self.result = coal.DistanceResult()


def capsule_volume_distance(links: LinkShapes, i: int, tf: coal.Transform3s, shape: VolumeShape) -> float:
    """Signed distance (m) between link capsule ``i`` at ``tf`` and a volume, radii included.

    Positive: separation of the two sphere-swept sets; <= 0: they touch or overlap (coal's
    penetration estimate; the safety rows only use ``max(0, ·)``).
    """
    res = links.result
    res.clear()
    return float(coal.distance(links.geometries[i], tf, shape.geometry, shape.transform, links.request, res))


# --------------------------------------------------------------------------- exact numpy geometry
def segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances (m) from points ``p`` (..., 3) to segment a-b (3,), exact."""
    ab = b - a
    L2 = float(ab @ ab)
    ap = p - a
    if L2 <= 0.0:
        return np.linalg.norm(ap, axis=-1)
    t = np.clip((ap @ ab) / L2, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)


def segments_points_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances (m) between m segments (a, b: (m,3)) and points p (m,3), row-wise, exact."""
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    ap = p - a
    t = np.where(L2 > 0, np.einsum("ij,ij->i", ap, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(ap - t[:, None] * ab, axis=1)


def segment_segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Exact distances (m) between segments p1-q1 and p2-q2, broadcast over leading axes.

    Ericson, *Real-Time Collision Detection*, sec. 5.1.9, in its branch-free form: the
    unconstrained s, then t optimal for the clamped s, then s optimal for the clamped t (for
    this convex problem the last step reproduces Ericson's case analysis, including
    degenerate segments). Points are segments of zero length.
    """
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    eps = 1e-15
    denom = a * e - b * b
    # parallel test relative to the lengths (an absolute threshold overestimates short segments)
    par = denom <= 1e-12 * a * e + eps
    s = np.clip((b * f - c * e) / np.where(par, np.inf, denom), 0.0, 1.0)  # 0 if parallel
    t = np.clip((b * s + f) / np.where(e > eps, e, np.inf), 0.0, 1.0)
    s = np.clip((b * t - c) / np.where(a > eps, a, np.inf), 0.0, 1.0)
    diff = r + s[..., None] * d1 - t[..., None] * d2
    return np.sqrt(np.sum(diff * diff, axis=-1))


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact distances from points p (P,3) to triangles (a, b, c: (T,3)) -> (P, T), m.

    Ericson's closest-point-on-triangle by Voronoi regions, vectorised over P x T.
    """
    p = p[:, None, :]
    ab, ac = b - a, c - a
    ap = p - a
    d1 = np.sum(ab * ap, -1)
    d2 = np.sum(ac * ap, -1)
    bp = p - b
    d3 = np.sum(ab * bp, -1)
    d4 = np.sum(ac * bp, -1)
    cp = p - c
    d5 = np.sum(ab * cp, -1)
    d6 = np.sum(ac * cp, -1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        closest = a + v[..., None] * ab + w[..., None] * ac  # interior
        # edge regions
        t_ab = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        t_ac = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        t_bc = np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0)
    on_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    closest = np.where(on_bc[..., None], b + t_bc[..., None] * (c - b), closest)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    closest = np.where(on_ac[..., None], a + t_ac[..., None] * ac, closest)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    closest = np.where(on_ab[..., None], a + t_ab[..., None] * ab, closest)
    in_c = (d6 >= 0) & (d5 <= d6)
    closest = np.where(in_c[..., None], np.broadcast_to(c, closest.shape), closest)
    in_b = (d3 >= 0) & (d4 <= d3)
    closest = np.where(in_b[..., None], np.broadcast_to(b, closest.shape), closest)
    in_a = (d1 <= 0) & (d2 <= 0)
    closest = np.where(in_a[..., None], np.broadcast_to(a, closest.shape), closest)
    return np.linalg.norm(p - closest, axis=-1)


def point_hull_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (m) from each point (m,3) to conv(vertices) (k,3); 0 inside.

    Handles every degenerate case: one point, two points, collinear and coplanar sets.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    v = np.asarray(vertices, dtype=np.float64)
    if v.shape[0] == 1:
        return np.linalg.norm(pts - v[0], axis=1)
    if v.shape[0] == 2:
        return segment_point_distance(v[0], v[1], pts)
    c = v.mean(axis=0)
    _, s, vt = np.linalg.svd(v - c, full_matrices=False)
    if s[0] <= 1e-12:  # all vertices within ~1e-12 m of their mean: a point
        return np.linalg.norm(pts - c, axis=1)
    scale = float(s[0])
    if s[1] <= 1e-10 * scale:  # collinear
        return _line_distance(pts, v, c, vt[0])
    if s[2] > 1e-10 * scale:
        try:
            hull = ConvexHull(v)
        except QhullError:  # a sliver qhull cannot resolve: treat it as planar (error ~ its thickness)
            hull = None
        if hull is not None:
            inside = np.all(pts @ hull.equations[:, :3].T + hull.equations[:, 3] <= 1e-12, axis=1)
            tri = v[hull.simplices]
            d = point_triangle_distance(pts, tri[:, 0], tri[:, 1], tri[:, 2]).min(axis=1)
            return np.where(inside, 0.0, d)
    # coplanar: triangulate the 2-D hull as a fan
    uv = (v - c) @ vt[:2].T
    try:
        ring = v[ConvexHull(uv).vertices]
    except QhullError:  # numerically collinear in the plane
        return _line_distance(pts, v, c, vt[0])
    tri_a = np.repeat(ring[:1], len(ring) - 2, axis=0)
    return point_triangle_distance(pts, tri_a, ring[1:-1], ring[2:]).min(axis=1)


def _line_distance(pts: np.ndarray, v: np.ndarray, c: np.ndarray, axis: np.ndarray) -> np.ndarray:
    t = (v - c) @ axis
    return segment_point_distance(v[int(np.argmin(t))], v[int(np.argmax(t))], pts)
