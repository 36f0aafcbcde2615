"""Swept volumes of point sets: ``sweepLin`` / ``sweepRot`` of Ragaglia et al. Algorithm 2.

A convex object is represented by a vertex set ``V`` (its convex hull) plus an optional
slack radius. Every sweep returns a vertex set whose convex hull *contains* the exact swept
volume of ``conv(V)``:

- :func:`sweep_lin` (prismatic DOF, Ragaglia Fig. 7): ``conv(V) (+) [lo, hi] d`` is exactly the
  hull of ``V + lo d`` and ``V + hi d``; :func:`sweep_translate` generalises this to a convex
  polygon of translations (Minkowski sum with its vertices, exact).
- :func:`sweep_rot` (revolute DOF, Ragaglia Fig. 8 with the triangle of their ref. [16],
  Fig. 3c): every point's arc ``{R(phi) v : phi in [lo, hi]}`` is split into ``n`` sub-arcs of
  angle ``2h <= max_arc < pi``; each sub-arc lies in the triangle formed by its two endpoints and
  the intersection of the end tangents, ``o + par + R(phi_mid) perp / cos(h)``. The triangle
  encloses the arc only because ``2h < pi`` (at ``pi`` the apex goes to infinity; beyond, the
  tangents meet on the wrong side), hence the split. Since ``R(phi) conv(V) = conv(R(phi) V)``,
  the hull of all triangles contains the rotational swept volume of ``conv(V)``.
- :func:`hull_vertices` keeps the vertex count small after each sweep (scipy/Qhull), and handles
  flat (coplanar / collinear / repeated) point sets by projecting onto their affine hull; the
  discarded out-of-plane deviation is returned as a slack radius to add, so the result stays
  an enclosure.

- :func:`rotation_levels` gives the same enclosure of one revolute sweep as a stack of linear
  maps about a point of the axis (arc points, triangle apexes, or chords + a sagitta ball), so
  a chain of sweeps is a product of small matrices (used by the Ragaglia predictors and the
  arm chain of ``js``); :func:`hull_vertices` with ``jitter=True`` runs Qhull without facet
  merging on a copy moved by at most ``JITTER_M`` (proven slack ``2 sqrt(3) JITTER_M`` < 1 nm;
  ~40 % faster on these co-circular sets: 96 vs 167 us median over 200 real forearm/upper-arm
  sets of ~180 points, ``scipy.spatial._qhull`` called directly, thread CPU time).

Sweeping order (Alg. 2, product of exponentials): with every joint axis taken in the world
frame at the *current* configuration ``q0``, FK is ``x(q) = e^{xi_1 d_1} ... e^{xi_n d_n} x(q0)``
with ``d_i = q_i - q0_i``. Sweeping the innermost joint (closest to the limb) first and the
base last with ``d_i in [lo_i - q0_i, hi_i - q0_i]`` therefore encloses every configuration in
the joint box, without the frame transforms ``A_{i-1}^i`` of Alg. 2.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

try:  # scipy's low-level Qhull wrapper (private): see _qhull_vertex_indices
    from scipy.spatial._qhull import _Qhull as _QHULL
except ImportError:  # pragma: no cover - depends on the scipy build
    _QHULL = None

from safe_traj.errors import InputError

#: largest sub-arc (rad) enclosed by one triangle; the apex overshoots the arc radius by
#: ``1/cos(max_arc/2) - 1`` = 8.2 % at pi/4. Must be < pi.
DEFAULT_MAX_ARC = np.pi / 4
#: point sets thinner than this (m) in some direction are treated as flat.
FLAT_TOLERANCE_M = 1e-9
#: Qhull merges facets within its floating-point precision, so a point can end up ~1e-12 m
#: outside the returned hull of nearly flat sets; this slack (m) covers it.
QHULL_SLACK_M = 1e-10
#: largest per-coordinate move (m) of :func:`hull_vertices`' ``jitter`` mode, and the slack it
#: costs (2 sqrt(3) JITTER_M, see there). Deterministic offsets (fixed seed): results repeat.
JITTER_M = 2e-10
_JITTER_SLACK_M = 2.0 * math.sqrt(3.0) * JITTER_M
_JITTER = np.random.default_rng(20181).uniform(-1.0, 1.0, size=(8192, 3))
#: slack (m) the jittered hull adds to an enclosure (see :func:`hull_vertices`)
JITTER_SLACK_M = _JITTER_SLACK_M


def jitter_offsets() -> list[float]:
    """The deterministic offsets (m, flattened ``(8192, 3)``) by which :func:`hull_vertices`
    moves a point set before its hull: the compiled kernels replay exactly these so their
    hulls are the reference's."""
    return (JITTER_M * _JITTER).ravel().tolist()
#: squared distance (m^2) below which a point is on a rotation axis (it does not move).
_ON_AXIS2 = 1e-24


def _cross_axis(u: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``u x v`` for each row ``v`` of ``V`` (one axis; a 3x3 matmul beats np.cross here)."""
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return V @ K.T


def arc_subdivision(span: float, max_arc: float = DEFAULT_MAX_ARC) -> int:
    """Number of sub-arcs (>= 1) so that each is at most ``max_arc`` (rad, 0 < max_arc < pi)."""
    if not 0.0 < max_arc < np.pi:
        raise InputError(f"max_arc must be in (0, pi) rad for the triangle enclosure, got {max_arc!r}")
    return max(1, int(np.ceil(abs(span) / max_arc - 1e-12)))


def sweep_lin(points: np.ndarray, direction: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``sweepLin``: vertices of ``conv(points) (+) {s d : s in [lo, hi]}`` (exact), before hull."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    if hi - lo <= 0.0:
        return P + lo * d
    return np.concatenate([P + lo * d, P + hi * d])


def sweep_translate(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Vertices of ``conv(points) (+) conv(offsets)`` (exact Minkowski sum), before hull."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    D = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    return (P[:, None, :] + D[None, :, :]).reshape(-1, 3)


def sweep_rot(
    points: np.ndarray,
    axis: np.ndarray,
    origin: np.ndarray,
    lo: float,
    hi: float,
    max_arc: float = DEFAULT_MAX_ARC,
) -> np.ndarray:
    """``sweepRot``: vertices whose hull contains ``{R(axis, phi) v : v in conv(points), phi in [lo, hi]}``.

    ``axis`` (unit, any sign convention: positive angles rotate right-handed about it) passes
    through ``origin``; ``lo <= hi`` in rad, any span (split into sub-arcs <= ``max_arc``).
    Conservative because each sub-arc of angle < pi lies in its tangent triangle (module doc).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    u = np.asarray(axis, dtype=np.float64).reshape(3)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    span = float(hi) - float(lo)
    if span < 0.0:
        raise InputError(f"sweep_rot needs lo <= hi, got [{lo}, {hi}]")
    r = P - o
    par = np.outer(r @ u, u)
    perp = r - par
    cr = _cross_axis(u, perp)
    if span == 0.0:
        return o + par + np.cos(lo) * perp + np.sin(lo) * cr
    on_axis = np.einsum("ij,ij->i", perp, perp) <= _ON_AXIS2
    if np.any(on_axis):  # points on the axis do not move: one copy each
        rest = sweep_rot(P[~on_axis], u, o, lo, hi, max_arc) if not np.all(on_axis) else np.empty((0, 3))
        return np.concatenate([P[on_axis], rest])
    n = arc_subdivision(span, max_arc)
    h = 0.5 * span / n
    phi = lo + 2.0 * h * np.arange(n + 1)
    mid = lo + 2.0 * h * (np.arange(n) + 0.5)
    scale = np.concatenate([np.ones(n + 1), np.full(n, 1.0 / np.cos(h))])
    ang = np.concatenate([phi, mid])
    c = (np.cos(ang) * scale)[None, :, None]
    s = (np.sin(ang) * scale)[None, :, None]
    out = (o + par)[:, None, :] + c * perp[:, None, :] + s * cr[:, None, :]
    return out.reshape(-1, 3)


def sweep_rot_enclosure(
    points: np.ndarray,
    axis: np.ndarray,
    origin: np.ndarray,
    lo: float,
    hi: float,
    max_arc: float = DEFAULT_MAX_ARC,
    sagitta_tol: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Rotational sweep as ``(vertices, extra_radius)``: ``conv(vertices) (+) B(extra_radius)``
    contains the swept volume of ``conv(points)``.

    Uses whichever of two enclosures of each point's arc needs fewer vertices:

    - the tangent triangles of ref. [16] (:func:`sweep_rot`, ``2n + 1`` points per arc, no
      extra radius; exact-or-larger because each sub-arc is < pi);
    - ``m`` chords (``m + 1`` points per arc) plus a ball of the largest sagitta
      ``r_perp (1 - cos(h))``, ``h`` the half angle of a sub-arc: every arc point is within the
      sagitta of its chord. Chosen only when that ball is ``<= sagitta_tol`` (m) with at most as
      many points as the triangles. ``sagitta_tol = 0`` reproduces the paper (triangles only).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    span = float(hi) - float(lo)
    if span < 0.0:
        raise InputError(f"sweep_rot needs lo <= hi, got [{lo}, {hi}]")
    if span == 0.0 or sagitta_tol <= 0.0:
        return sweep_rot(P, axis, origin, lo, hi, max_arc), 0.0
    u = np.asarray(axis, dtype=np.float64).reshape(3)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    r = P - o
    par = np.outer(r @ u, u)
    perp = r - par
    rr = np.einsum("ij,ij->i", perp, perp)
    on_axis = rr <= _ON_AXIS2
    if np.all(on_axis):
        return P.copy(), 0.0
    rmax = float(np.sqrt(rr.max()))
    n_tri = arc_subdivision(span, max_arc)
    if rmax <= sagitta_tol:
        m = 1
    else:
        h_max = float(np.arccos(1.0 - sagitta_tol / rmax))
        m = max(1, int(np.ceil(0.5 * span / h_max - 1e-12)))
    if m > 2 * n_tri:
        return sweep_rot(P, axis, origin, lo, hi, max_arc), 0.0
    h = 0.5 * span / m
    phi = lo + 2.0 * h * np.arange(m + 1)
    cr = _cross_axis(u, perp)
    base, perp, cr = (o + par), perp, cr
    if np.any(on_axis):  # points on the axis do not move: one copy each
        moving = ~on_axis
        fixed = P[on_axis]
        base, perp, cr = base[moving], perp[moving], cr[moving]
    else:
        fixed = None
    out = base[:, None, :] + np.cos(phi)[None, :, None] * perp[:, None, :] + np.sin(phi)[None, :, None] * cr[:, None, :]
    out = out.reshape(-1, 3)
    if fixed is not None:
        out = np.concatenate([fixed, out])
    return out, rmax * (1.0 - np.cos(h))


def sweep_rot_labeled(
    points: np.ndarray,
    labels: np.ndarray,
    n_labels: int,
    axis: np.ndarray,
    origin: np.ndarray,
    lo: float,
    hi: float,
    max_arc: float = DEFAULT_MAX_ARC,
    sagitta_tol: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`sweep_rot_enclosure` of several point sets at once (one numpy pass).

    ``labels`` (k,) in ``0..n_labels-1`` says which set each point belongs to; the sweep of each
    set is the same as sweeping it alone with the arc count chosen for the union. Returns the new
    points, their labels and the extra radius per set (``(n_labels,)``, m).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lab = np.asarray(labels)
    span = float(hi) - float(lo)
    extra = np.zeros(n_labels)
    if span < 0.0:
        raise InputError(f"sweep_rot needs lo <= hi, got [{lo}, {hi}]")
    u = np.asarray(axis, dtype=np.float64).reshape(3)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    r = P - o
    par = np.outer(r @ u, u)
    perp = r - par
    rr = np.einsum("ij,ij->i", perp, perp)
    moving = rr > _ON_AXIS2
    if span == 0.0 and lo == 0.0 or not np.any(moving):
        return P, lab, extra
    cr = _cross_axis(u, perp)
    rmax = float(np.sqrt(rr.max()))
    n_tri = arc_subdivision(span, max_arc)
    chords = sagitta_tol > 0.0
    if chords:
        if rmax <= sagitta_tol:
            m = 1
        else:
            m = max(1, int(np.ceil(0.5 * span / float(np.arccos(1.0 - sagitta_tol / rmax)) - 1e-12)))
        chords = m <= 2 * n_tri
    if span == 0.0:
        ang, scale = np.array([lo]), np.ones(1)
    elif chords:
        h = 0.5 * span / m
        ang, scale = lo + 2.0 * h * np.arange(m + 1), np.ones(m + 1)
        np.maximum.at(extra, lab[moving], np.sqrt(rr[moving]) * (1.0 - np.cos(h)))
    else:
        h = 0.5 * span / n_tri
        ang = np.concatenate([lo + 2.0 * h * np.arange(n_tri + 1), lo + 2.0 * h * (np.arange(n_tri) + 0.5)])
        scale = np.concatenate([np.ones(n_tri + 1), np.full(n_tri, 1.0 / np.cos(h))])
    c = (np.cos(ang) * scale)[None, :, None]
    sn = (np.sin(ang) * scale)[None, :, None]
    b, pp, cc = (o + par)[moving], perp[moving], cr[moving]
    out = (b[:, None, :] + c * pp[:, None, :] + sn * cc[:, None, :]).reshape(-1, 3)
    out_lab = np.repeat(lab[moving], len(ang))
    fixed = ~moving
    if np.any(fixed):
        out = np.concatenate([P[fixed], out])
        out_lab = np.concatenate([lab[fixed], out_lab])
    return out, out_lab, extra


def rotation_levels(
    axis: np.ndarray,
    lo: float,
    hi: float,
    r_max: float,
    max_arc: float = DEFAULT_MAX_ARC,
    sagitta_tol: float = 0.0,
) -> tuple[np.ndarray, float]:
    """The linear maps ``A (L, 3, 3)`` of one revolute sweep, as used by :func:`sweep_rot_labeled`.

    For every vector ``x`` (relative to a point on the axis) at most ``r_max`` (m) from the axis,
    ``{R(axis, phi) x : phi in [lo, hi]}`` lies in ``conv{A_l x} (+) B(r_perp(x) * f)`` with the
    returned sagitta factor ``f`` (0 for triangles). The levels are the arc points
    ``R(phi_k)`` and, for tangent triangles, the apex maps ``u u^T + R(phi_mid) (I - u u^T) / cos h``
    (linear in ``x``: the apex of module-doc triangle). Because every map is linear, the sweep of
    ``conv(V)`` is enclosed by ``conv{A_l v}`` for the vertices ``v`` (same argument as
    :func:`sweep_rot`), and a chain of sweeps is the product of the level maps (product of
    exponentials, module docstring). Same choice of chords / triangles as :func:`sweep_rot_labeled`.
    """
    u = np.asarray(axis, dtype=np.float64).reshape(3)
    lo = float(lo)
    span = float(hi) - lo
    if span < 0.0:
        raise InputError(f"sweep_rot needs lo <= hi, got [{lo}, {hi}]")
    f = 0.0
    if span == 0.0 or r_max * r_max <= _ON_AXIS2:
        ang, scale = [lo], [1.0]
    else:
        n_tri = arc_subdivision(span, max_arc)
        m = 0
        if sagitta_tol > 0.0:
            m = 1 if r_max <= sagitta_tol else max(1, math.ceil(0.5 * span / math.acos(1.0 - sagitta_tol / r_max) - 1e-12))
        if 0 < m <= 2 * n_tri:  # chords + sagitta ball
            h = 0.5 * span / m
            ang, scale = [lo + 2.0 * h * k for k in range(m + 1)], [1.0] * (m + 1)
            f = 1.0 - math.cos(h)
        else:  # tangent triangles
            h = 0.5 * span / n_tri
            ang = [lo + 2.0 * h * k for k in range(n_tri + 1)] + [lo + 2.0 * h * (k + 0.5) for k in range(n_tri)]
            scale = [1.0] * (n_tri + 1) + [1.0 / math.cos(h)] * n_tri
    # A_l = u u^T + c_l (I - u u^T) + s_l [u]x as one (L, 3) @ (3, 9) product (few numpy calls:
    # this runs ~10 times per prediction)
    x, y, z = u.tolist()
    B = np.array([[x * x, x * y, x * z, x * y, y * y, y * z, x * z, y * z, z * z],
                  [1.0 - x * x, -x * y, -x * z, -x * y, 1.0 - y * y, -y * z, -x * z, -y * z, 1.0 - z * z],
                  [0.0, -z, y, z, 0.0, -x, -y, x, 0.0]])
    C = np.array([[1.0, math.cos(a) * sc, math.sin(a) * sc] for a, sc in zip(ang, scale)])
    return (C @ B).reshape(-1, 3, 3), f


def segment_enclosure(points2d: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A segment ``(a, b)`` and radius ``r`` with ``conv(points) ⊂ [a, b] (+) B(r)`` (points ``(k, 3)``).

    The segment runs along the principal direction of the points between their extreme
    projections; ``r`` is the largest distance from that line (exact bound, no approximation).
    """
    P = np.asarray(points2d, dtype=np.float64).reshape(-1, 3)
    c = P.mean(axis=0)
    X = P - c
    if len(P) == 1 or not np.any(X):
        return c, c, 0.0
    _, _, Vt = np.linalg.svd(X, full_matrices=False)
    e = Vt[0]
    t = X @ e
    perp = X - np.outer(t, e)
    r = float(np.sqrt((perp**2).sum(axis=1)).max())
    return c + t.min() * e, c + t.max() * e, r


def hull_vertices(points: np.ndarray, jitter: bool = False) -> tuple[np.ndarray, float]:
    """Vertices of ``conv(points)`` and a slack radius (m) such that
    ``conv(points) ⊂ conv(vertices) (+) B(slack)``.

    Full-dimensional sets go through Qhull (slack ``QHULL_SLACK_M``, its precision); flat sets (Qhull's "initial simplex is
    flat") are projected onto their affine hull found by SVD, hulled there, and the slack is
    twice the largest discarded singular value (a bound on every point's distance to the plane).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) <= 4:
        return _unique_rows(P), 0.0
    if jitter and len(P) <= len(_JITTER):
        # Swept point sets are highly structured (co-circular, coplanar): Qhull spends most of
        # its time merging facets. Moving every point by at most JITTER_M per coordinate puts
        # the set in general position, so Qhull can run without merging ("Q0"; ~40 % faster).
        # The returned vertices are the ORIGINAL points at the selected indices: every original
        # point p is within sqrt(3) JITTER_M of its moved copy, which is in the hull of the moved
        # selection, which is within sqrt(3) JITTER_M of the hull of the original selection, so
        # the slack 2 sqrt(3) JITTER_M (+ Qhull's precision) keeps the enclosure. Flat sets come
        # back with extra (harmless) vertices; a precision error falls back to the normal path.
        try:
            idx = _qhull_vertex_indices(P - P[0] + JITTER_M * _JITTER[: len(P)], b"Qt Q0")
            return P[idx], QHULL_SLACK_M + _JITTER_SLACK_M
        except QhullError:
            pass
    try:
        return P[_qhull_vertex_indices(P)], QHULL_SLACK_M
    except QhullError:
        pass
    c = P.mean(axis=0)
    X = P - c
    _, sv, Vt = np.linalg.svd(X, full_matrices=False)
    scale = max(float(sv[0]), 1.0)
    rank = int(np.sum(sv > FLAT_TOLERANCE_M * scale))
    if rank >= 3:  # thin but 3-D and Qhull refused it: joggle; vertices are original points
        hull = ConvexHull(P, qhull_options="QJ")
        return P[hull.vertices], 1e-9 * (1.0 + float(np.abs(X).max()))
    slack = 2.0 * float(sv[rank:].max()) if rank < 3 else 0.0
    if rank == 0:
        return P[:1], float(np.sqrt((X**2).sum(axis=1)).max())
    if rank == 1:
        t = X @ Vt[0]
        return P[[int(np.argmin(t)), int(np.argmax(t))]], slack
    Y = X @ Vt[:2].T
    try:
        h2 = ConvexHull(Y)
        return P[h2.vertices], slack
    except QhullError:  # pragma: no cover - rank test makes this unreachable in practice
        return P, slack


def _qhull_vertex_indices(P: np.ndarray, options: bytes = b"Qt") -> np.ndarray:
    """Indices of the hull vertices of a full-dimensional ``(k, 3)`` set (raises ``QhullError``).

    Calls scipy's Qhull wrapper directly with "Qt" (no Qc/Qz bookkeeping of coplanar points):
    the same vertices as ``ConvexHull(P, qhull_options="Qt").vertices`` without building the
    ``ConvexHull`` object (neighbours, equations, area): ~25 us instead of ~45 us for our small
    sets. Falls back to ``ConvexHull`` if the private wrapper is not there (other scipy).
    """
    if _QHULL is None:  # pragma: no cover - depends on the scipy build
        return ConvexHull(P, qhull_options=options.decode()).vertices
    h = _QHULL(b"i", np.ascontiguousarray(P), options, required_options=None, incremental=False)
    try:
        simplices = h.get_simplex_facet_array()[0]
    finally:
        h.close()
    return np.unique(simplices)


def _unique_rows(P: np.ndarray) -> np.ndarray:
    if len(P) <= 1:
        return P
    d2 = ((P[:, None, :] - P[None, :, :]) ** 2).sum(axis=2)
    keep = np.ones(len(P), dtype=bool)
    for i in range(1, len(P)):
        if np.any(d2[i, :i][keep[:i]] <= 1e-24):
            keep[i] = False
    return P[keep]


class SweptSet:
    """A convex set under construction: ``conv(vertices) (+) B(slack)`` (m).

    ``hull_threshold``: the hull is recomputed only when the vertex count exceeds it (hull
    calls dominate the cost; interior points are harmless, they only cost rows).
    """

    __slots__ = ("vertices", "slack", "hull_threshold", "_is_hull")

    def __init__(self, vertices: np.ndarray, slack: float = 0.0, hull_threshold: int = 24) -> None:
        self.vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        self.slack = float(slack)
        self.hull_threshold = int(hull_threshold)
        self._is_hull = False

    def _reduce(self, force: bool = False) -> "SweptSet":
        if (force and not self._is_hull) or len(self.vertices) > self.hull_threshold:
            v, s = hull_vertices(self.vertices, jitter=True)
            self.vertices = v
            self.slack += s
            self._is_hull = True
        return self

    def rot(self, axis: np.ndarray, origin: np.ndarray, lo: float, hi: float, max_arc: float = DEFAULT_MAX_ARC,
            sagitta_tol: float = 0.0) -> "SweptSet":
        """In-place ``sweepRot`` by ``[lo, hi]`` rad (the slack ball is rotation invariant, so the
        sweep of ``conv(V) (+) B(s)`` is inside ``sweep(conv V) (+) B(s)``)."""
        if hi > lo or lo != 0.0:
            self.vertices, extra = sweep_rot_enclosure(self.vertices, axis, origin, lo, hi, max_arc, sagitta_tol)
            self.slack += extra
            self._is_hull = False
        return self._reduce()

    def lin(self, direction: np.ndarray, lo: float, hi: float) -> "SweptSet":
        self.vertices = sweep_lin(self.vertices, direction, lo, hi)
        self._is_hull = False
        return self._reduce()

    def translate(self, offsets: np.ndarray) -> "SweptSet":
        """Minkowski sum with ``conv(offsets)`` (exact)."""
        self.vertices = sweep_translate(self.vertices, offsets)
        self._is_hull = False
        return self._reduce()

    def translate_enclosed(self, offsets: np.ndarray, max_radius: float,
                           enclosure: tuple[np.ndarray, np.ndarray, float] | None = None) -> "SweptSet":
        """Minkowski sum with ``conv(offsets)``, replaced by its enclosing segment + ball
        (:func:`segment_enclosure`, or the precomputed ``enclosure``) when that ball is
        ``<= max_radius`` (m): 2x the vertices instead of ``len(offsets)`` x."""
        a, b, r = segment_enclosure(offsets) if enclosure is None else enclosure
        if r <= max_radius:
            self.vertices = sweep_translate(self.vertices, np.stack([a, b]))
            self.slack += r
            self._is_hull = False
            return self._reduce()
        return self.translate(offsets)

    def finish(self) -> tuple[np.ndarray, float]:
        """Final hull: ``(vertices, slack)``."""
        self._reduce(force=True)
        return self.vertices, self.slack
