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

2. **Verification**: the exact, vectorised numpy geometry of :mod:`safe_traj.geometry.exact`
   (point/segment/triangle/hull distances), independent of coal, re-exported here
   (:func:`point_hull_distance`, :func:`segment_point_distance`, ...) because callers ask
   "the distance module" for both.
"""

from __future__ import annotations

import numpy as np
import coal
from scipy.spatial import ConvexHull, QhullError

from safe_traj.geometry.exact import (
    point_hull_distance,
    point_triangle_distance,
    points_segments_distance,
    segment_point_distance,
    segment_segment_distance,
    segment_triangle_distance,
    segments_points_distance,
)
from safe_traj.geometry.volume import SweptVolume

__all__ = [
    "BRUTE_FORCE_SUPPORT_MAX_POINTS", "FLAT_THICKENING_M", "LinkShapes", "VolumeCollisionCache", "VolumeShape",
    "COAL_DISTANCE_SLACK_M", "capsule_volume_distance", "rotation_z_to", "segment_transform",
    # exact numpy geometry (safe_traj.geometry.exact)
    "point_hull_distance", "point_triangle_distance", "points_segments_distance", "segment_point_distance",
    "segment_segment_distance", "segment_triangle_distance", "segments_points_distance",
]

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


#: subtracted from every coal (GJK) distance so that it is a lower bound of the exact one (m).
#: coal stops GJK at its tolerance (1e-6 by default) and was measured returning distances up to
#: 1.2e-6 m above the exact segment-to-hull distance (the simulator's exact check,
#: ``src/sim_check.cpp``); 1e-5 m covers that with a factor of 8 and errs toward a smaller
#: separation, i.e. tighter safety rows and a stricter stop verification. The C++ tick and
#: verifier subtract the same constant (``kCoalDistanceSlack`` in ``src/tick.hpp``).
COAL_DISTANCE_SLACK_M = 1e-5


def capsule_volume_distance(links: LinkShapes, i: int, tf: coal.Transform3s, shape: VolumeShape,
                            lower_bound: bool = True) -> float:
    """Signed distance (m) between link capsule ``i`` at ``tf`` and a volume, radii included,
    minus :data:`COAL_DISTANCE_SLACK_M` (a lower bound of the exact distance; the controller's
    use). ``lower_bound=False``: coal's own estimate (the simulator's independent row check).

    Positive: separation of the two sphere-swept sets; <= 0: they touch or overlap (coal's
    penetration estimate; the safety rows only use ``max(0, ·)``).
    """
    res = links.result
    res.clear()
    d = float(coal.distance(links.geometries[i], tf, shape.geometry, shape.transform, links.request, res))
    return d - COAL_DISTANCE_SLACK_M if lower_bound else d
