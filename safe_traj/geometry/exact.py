"""Exact, vectorised numpy geometry: distances between points, segments, triangles and hulls.

The one home of every point/segment/triangle/hull distance in the package (the control loop's
coal distances are in :mod:`safe_traj.geometry.distance`). Used by the ground-truth safety
metrics, conformance checking, the simulated sensors' occlusion test and the tests; independent
of coal, so it can check it. All lengths in m. Nothing here is approximate: every function is
exact up to floating-point rounding (Ericson, *Real-Time Collision Detection*, ch. 5).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from safe_traj.errors import InputError


def points_segments_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (m) from points ``p (..., 3)`` to segments ``a, b (..., 3)``, broadcast, exact.

    The one point-segment distance of the package. The closest point is ``a + t (b - a)`` with
    ``t = clip((p - a)·(b - a) / |b - a|², 0, 1)``; a zero-length segment is its point (t = 0).
    """
    ab = b - a
    ap = p - a
    L2 = np.einsum("...i,...i->...", ab, ab)
    t = np.where(L2 > 0, np.einsum("...i,...i->...", ap, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)


def segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances (m) from points ``p`` (..., 3) to one segment a-b (3,), exact."""
    return points_segments_distance(np.asarray(p, dtype=float), np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def segments_points_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances (m) between m segments (a, b: (m,3)) and points p (m,3), row-wise, exact."""
    return points_segments_distance(p, a, b)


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


def segment_triangle_distance(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact distances (m) between segments p-q ``(m, 3)`` and one triangle a, b, c ``(3,)`` -> ``(m,)``.

    min of: the segment end points to the triangle, the segment to the three edges, and 0 when
    the segment crosses the triangle's interior.
    """
    d = np.minimum(point_triangle_distance(p, a[None], b[None], c[None])[:, 0],
                   point_triangle_distance(q, a[None], b[None], c[None])[:, 0])
    for e0, e1 in ((a, b), (b, c), (c, a)):
        d = np.minimum(d, segment_segment_distance(p, q, e0[None], e1[None]))
    n = np.cross(b - a, c - a)
    nn = float(np.linalg.norm(n))
    if nn > 1e-12:
        n = n / nn
        sp, sq = (p - a) @ n, (q - a) @ n
        cross = (sp * sq) <= 0
        denom = np.where(np.abs(sp - sq) > 1e-15, sp - sq, 1.0)
        x = p + (sp / denom)[:, None] * (q - p)
        # barycentric inside test of the crossing point
        v0, v1, v2 = b - a, c - a, x - a
        d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
        d20, d21 = v2 @ v0, v2 @ v1
        den = d00 * d11 - d01 * d01
        bv = (d11 * d20 - d01 * d21) / den
        bw = (d00 * d21 - d01 * d20) / den
        inside = cross & (bv >= 0) & (bw >= 0) & (bv + bw <= 1)
        d = np.where(inside, 0.0, d)
    return d


def segments_flat_hull_distance(p: np.ndarray, q: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Exact distances (m) between segments p-q ``(m, 3)`` and a small flat hull ``vertices (k, 3)``.

    ``k`` = 1 (a point), 2 (a segment) or 3-4 coplanar vertices forming a convex polygon (a
    triangle or a quad in any vertex order: both diagonals' fans are covered), e.g. the Table 2
    body parts. Result ``(m,)``; radii are not included.
    """
    V = vertices
    if V.shape[0] <= 2:
        return segment_segment_distance(p, q, V[0][None], V[-1][None])
    # every triangle of 3 of the k <= 4 vertices (= both diagonals' fans) in one vectorised pass:
    # end points to the triangles, the segments to every vertex pair, interior crossings
    k = V.shape[0]
    tri = np.array([(i, j, l) for i in range(k) for j in range(i + 1, k) for l in range(j + 1, k)])
    A, B, C = V[tri[:, 0]], V[tri[:, 1]], V[tri[:, 2]]
    m = p.shape[0]
    d = point_triangle_distance(np.concatenate([p, q]), A, B, C).min(axis=1)
    d = np.minimum(d[:m], d[m:])
    pairs = np.array([(i, j) for i in range(k) for j in range(i + 1, k)])
    e = segment_segment_distance(p[:, None], q[:, None], V[pairs[:, 0]][None], V[pairs[:, 1]][None])
    d = np.minimum(d, e.min(axis=1))
    n = np.cross(B - A, C - A)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 1e-12
    if ok.any():
        n, A, B, C = n[ok] / nn[ok, None], A[ok], B[ok], C[ok]
        off = np.einsum("tj,tj->t", A, n)
        sp = p @ n.T - off
        sq = q @ n.T - off
        cross = (sp * sq) <= 0
        denom = np.where(np.abs(sp - sq) > 1e-15, sp - sq, 1.0)
        x = p[:, None] + (sp / denom)[..., None] * (q - p)[:, None]  # crossing points (m, T, 3)
        v0, v1, v2 = B - A, C - A, x - A
        d00, d01, d11 = (v0 * v0).sum(-1), (v0 * v1).sum(-1), (v1 * v1).sum(-1)
        d20, d21 = (v2 * v0).sum(-1), (v2 * v1).sum(-1)
        den = d00 * d11 - d01 * d01
        bv = (d11 * d20 - d01 * d21) / den
        bw = (d00 * d21 - d01 * d20) / den
        inside = cross & (bv >= 0) & (bw >= 0) & (bv + bw <= 1)
        d = np.where(inside.any(axis=1), 0.0, d)
    return d


def sight_lines_blocked(origin: np.ndarray, targets: np.ndarray, segments: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: the sight line ``origin -> targets[k]`` passes through a capsule (axis
    ``segments[j]`` (m, 2, 3), radius ``radii[j]`` (m,)); a capsule containing the target itself
    also counts. Exact segment-segment distance (:func:`segment_segment_distance`), strict ``<``.
    """
    targets = np.asarray(targets, dtype=float)
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 3)
    rad = np.asarray(radii, dtype=float).reshape(-1)
    if seg.shape[0] != rad.shape[0]:
        raise InputError(f"occluders: {seg.shape[0]} segments but {rad.shape[0]} radii")
    if seg.shape[0] == 0:
        return np.zeros(targets.shape[0], dtype=bool)
    o = np.asarray(origin, dtype=float).reshape(1, 1, 3)
    dist = segment_segment_distance(o, targets[:, None, :], seg[None, :, 0, :], seg[None, :, 1, :])  # (n, m)
    return np.any(dist < rad[None, :], axis=1)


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
