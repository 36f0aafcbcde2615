"""Volume of a union of sphere-swept volumes, with a stated error bound (Pereira Table II).

Monte Carlo over the union's axis-aligned bounding box ``B``: draw ``n`` uniform points, count
the fraction ``p̂`` inside at least one volume (exact point-in-volume tests: point-segment
distance for balls and capsules, point-hull distance for k >= 3 vertices), and report
``V̂ = p̂ · |B|``. Hoeffding's inequality gives ``P(|p̂ - p| >= ε) <= 2 exp(-2 n ε²)``, so

    |V̂ - V| <= ε |B|,   ε = sqrt(ln(2 / (1 - confidence)) / (2 n)),

holds with probability at least ``confidence`` (distribution-free; no normal approximation).
Single balls and capsules also have closed forms (:func:`exact_volume`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from safe_traj.errors import InputError
from scipy.spatial import ConvexHull, QhullError

from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume

__all__ = ["VolumeEstimate", "exact_volume", "points_in_volume", "union_volume", "union_volume_arrays"]


@dataclass(frozen=True)
class VolumeEstimate:
    """``volume`` (m³) with ``|volume - true| <= half_width`` (m³) with probability ``confidence``."""

    volume: float
    half_width: float
    confidence: float
    n_samples: int
    box_volume: float

    @property
    def interval(self) -> tuple[float, float]:
        return max(0.0, self.volume - self.half_width), self.volume + self.half_width


def exact_volume(vol: SweptVolume) -> float | None:
    """Closed-form volume (m³) of a ball (4/3 π r³) or capsule (π r² L + 4/3 π r³); None otherwise."""
    r = vol.radius
    if vol.n_vertices == 1:
        return 4.0 / 3.0 * math.pi * r**3
    if vol.n_vertices == 2:
        L = float(np.linalg.norm(vol.vertices[1] - vol.vertices[0]))
        return math.pi * r * r * L + 4.0 / 3.0 * math.pi * r**3
    return None


def hoeffding_half_width(n: int, confidence: float) -> float:
    """ε with ``P(|p̂ - p| >= ε) <= 1 - confidence`` for the mean of ``n`` Bernoulli samples."""
    return math.sqrt(math.log(2.0 / (1.0 - confidence)) / (2.0 * n))


def _inside_capsules(pts: np.ndarray, a: np.ndarray, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``(n,)`` any point-in-capsule over ``K`` capsules ``a, b (K, 3)``, ``r (K,)`` (balls: a == b)."""
    ab = b - a  # (K, 3)
    L2 = (ab * ab).sum(axis=1)
    ap = pts[:, None, :] - a[None]  # (n, K, 3)
    t = np.clip(np.einsum("nkj,kj->nk", ap, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return ((d * d).sum(axis=2) <= r * r).any(axis=1)


def points_in_volume(pts: np.ndarray, vertices: np.ndarray, radius: float) -> np.ndarray:
    """Exact ``(P,)`` test ``dist(p, conv(vertices)) <= radius`` (m), fast for many points.

    k <= 2 distinct vertices: point-segment distance. Otherwise ``conv ⊕ B(r)`` is the union of
    the polytope, a prism of height ``r`` on each facet, and a capsule of radius ``r`` on each
    edge (the closest point of the polytope lies inside a facet, on an edge or at a vertex), so
    a point is inside iff it is inside the polytope (all facet planes), or within ``r`` above a
    facet plane with its projection inside that facet (barycentric test), or within ``r`` of an
    edge. Degenerate (flat) vertex sets fall back to exact point-hull distances.
    """
    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    v = np.asarray(vertices, dtype=np.float64)
    first, last = v[0], v[-1]
    if np.all(np.all(np.abs(v - first) <= 1e-12, axis=1) | np.all(np.abs(v - last) <= 1e-12, axis=1)):
        return _inside_capsules(pts, first[None], last[None], np.array([radius]))
    try:
        hull = ConvexHull(v)
    except QhullError:  # flat or degenerate: exact distances for all
        return point_hull_distance(pts, v) <= radius
    eq = hull.equations  # (F, 4) unit outward normals, one per triangle of hull.simplices
    s = pts @ eq[:, :3].T + eq[:, 3]  # (P, F) signed distances to the facet planes
    smax = s.max(axis=1)
    inside = smax <= 0.0
    amb = np.flatnonzero((smax > 0.0) & (smax <= radius))
    if amb.size == 0:
        return inside
    p = pts[amb]
    tri = v[hull.simplices]  # (F, 3, 3)
    a, e0, e1 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    # (p - s n - a)·e = (p - a)·e because n ⊥ e: no projection needed
    d20 = p @ e0.T - (a * e0).sum(1)
    d21 = p @ e1.T - (a * e1).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        bv = (d11 * d20 - d01 * d21) / den
        bw = (d00 * d21 - d01 * d20) / den
    sa = s[amb]
    prism = (sa > 0.0) & (sa <= radius) & (bv >= -1e-12) & (bw >= -1e-12) & (bv + bw <= 1.0 + 1e-12) & (den > 0)
    ok = prism.any(axis=1)
    rest = np.flatnonzero(~ok)
    if rest.size:
        edges = np.unique(np.sort(np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]],
                                                  hull.simplices[:, [0, 2]]]), axis=1), axis=0)
        ok[rest] = _inside_capsules(p[rest], v[edges[:, 0]], v[edges[:, 1]], np.full(len(edges), radius))
    inside[amb] = ok
    return inside


def union_volume_arrays(
    vertices: np.ndarray,
    radii: np.ndarray,
    n_samples: int = 100_000,
    confidence: float = 0.99,
    rng: np.random.Generator | int | None = None,
    chunk: int = 20_000,
    subset: Sequence[int] | None = None,
) -> VolumeEstimate | tuple[VolumeEstimate, VolumeEstimate]:
    """Volume of ``∪_k conv(vertices[k]) ⊕ B(radii[k])`` for ``vertices (K, m, 3)`` (repeated
    vertices allowed, as in :meth:`CartesianPredictor.predict_arrays`), ``radii (K,)``.

    With ``subset`` (indices into K), also the union of that subset from the same samples
    (same box, same bound): returns ``(all, subset)``.
    """
    V = np.asarray(vertices, dtype=np.float64)
    R = np.asarray(radii, dtype=np.float64)
    if V.ndim != 3 or V.shape[2] != 3 or R.shape != (V.shape[0],) or V.shape[0] == 0:
        raise InputError(f"vertices must be (K, m, 3) with radii (K,), got {V.shape} and {R.shape}")
    if not (np.isfinite(V).all() and np.isfinite(R).all()) or np.any(R < 0):
        raise InputError("vertices/radii must be finite, radii >= 0")
    if not 0.0 < confidence < 1.0 or n_samples < 1:
        raise InputError(f"need 0 < confidence < 1 and n_samples >= 1, got {confidence}, {n_samples}")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    K = V.shape[0]
    sub = np.zeros(K, dtype=bool)
    if subset is not None:
        sub[np.asarray(subset, dtype=int)] = True
    lo = (V.min(axis=1) - R[:, None]).min(axis=0)
    hi = (V.max(axis=1) + R[:, None]).max(axis=0)
    box = float(np.prod(hi - lo))
    # capsule-like volumes: every vertex equals the first or the last one
    first, last = V[:, 0], V[:, -1]
    same1 = np.all(np.abs(V - first[:, None]) <= 1e-12, axis=2)  # (K, m) vertex == first
    same2 = np.all(np.abs(V - last[:, None]) <= 1e-12, axis=2)
    on_axis = np.all(same1 | same2, axis=1)
    hit = hit_sub = done = 0
    # subset members first so that the subset flag is complete when the rest is tested
    order = [np.flatnonzero(on_axis & sub), np.flatnonzero(~on_axis & sub),
             np.flatnonzero(on_axis & ~sub), np.flatnonzero(~on_axis & ~sub)]
    while done < n_samples:
        m = min(chunk, n_samples - done)
        pts = lo + gen.random((m, 3)) * (hi - lo)
        inside = np.zeros(m, dtype=bool)
        for stage, idx in enumerate(order):
            if stage == 2:
                hit_sub += int(inside.sum())
            if idx.size == 0:
                continue
            if stage % 2 == 0:
                inside |= _inside_capsules(pts, first[idx], last[idx], R[idx])
            else:
                for k in idx:
                    rest = np.flatnonzero(~inside)
                    if rest.size == 0:
                        break
                    inside[rest] = points_in_volume(pts[rest], V[k], R[k])
        hit += int(inside.sum())
        done += m
    eps = hoeffding_half_width(n_samples, confidence)
    full = VolumeEstimate(hit / n_samples * box, eps * box, confidence, n_samples, box)
    if subset is None:
        return full
    return full, VolumeEstimate(hit_sub / n_samples * box, eps * box, confidence, n_samples, box)


def union_volume(
    volumes: Sequence[SweptVolume],
    n_samples: int = 100_000,
    confidence: float = 0.99,
    rng: np.random.Generator | int | None = None,
    subset: Sequence[int] | None = None,
) -> VolumeEstimate | tuple[VolumeEstimate, VolumeEstimate]:
    """Volume (m³) of the union of ``volumes`` with a Hoeffding error bound (module docstring).

    A single ball or capsule is returned exactly (``half_width = 0``).
    """
    vols = list(volumes)
    if not vols:
        return VolumeEstimate(0.0, 0.0, confidence, 0, 0.0)
    if subset is None and len(vols) == 1 and (e := exact_volume(vols[0])) is not None:
        return VolumeEstimate(e, 0.0, 1.0, 0, 0.0)
    m = max(v.n_vertices for v in vols)
    V = np.stack([np.vstack([v.vertices, np.repeat(v.vertices[-1:], m - v.n_vertices, axis=0)]) for v in vols])
    return union_volume_arrays(V, np.array([v.radius for v in vols]), n_samples, confidence, rng, subset=subset)
