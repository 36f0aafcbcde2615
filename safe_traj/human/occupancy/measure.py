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
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume

__all__ = ["VolumeEstimate", "exact_volume", "union_volume", "union_volume_arrays"]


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


def union_volume_arrays(
    vertices: np.ndarray,
    radii: np.ndarray,
    n_samples: int = 100_000,
    confidence: float = 0.99,
    rng: np.random.Generator | int | None = None,
    chunk: int = 20_000,
) -> VolumeEstimate:
    """Volume of ``∪_k conv(vertices[k]) ⊕ B(radii[k])`` for ``vertices (K, m, 3)`` (repeated
    vertices allowed, as in :meth:`CartesianPredictor.predict_arrays`), ``radii (K,)``."""
    V = np.asarray(vertices, dtype=np.float64)
    R = np.asarray(radii, dtype=np.float64)
    if V.ndim != 3 or V.shape[2] != 3 or R.shape != (V.shape[0],) or V.shape[0] == 0:
        raise InputError(f"vertices must be (K, m, 3) with radii (K,), got {V.shape} and {R.shape}")
    if not (np.isfinite(V).all() and np.isfinite(R).all()) or np.any(R < 0):
        raise InputError("vertices/radii must be finite, radii >= 0")
    if not 0.0 < confidence < 1.0 or n_samples < 1:
        raise InputError(f"need 0 < confidence < 1 and n_samples >= 1, got {confidence}, {n_samples}")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo = (V.min(axis=1) - R[:, None]).min(axis=0)
    hi = (V.max(axis=1) + R[:, None]).max(axis=0)
    box = float(np.prod(hi - lo))
    # capsule-like volumes: every vertex equals the first or the second distinct one
    first, second = V[:, 0], V[:, -1]
    same1 = np.all(np.abs(V - first[:, None]) <= 1e-12, axis=2)  # (K, m) vertex == first
    same2 = np.all(np.abs(V - second[:, None]) <= 1e-12, axis=2)
    on_axis = np.all(same1 | same2, axis=1)
    caps = np.flatnonzero(on_axis)
    hulls = np.flatnonzero(~on_axis)
    hit = 0
    done = 0
    while done < n_samples:
        m = min(chunk, n_samples - done)
        pts = lo + gen.random((m, 3)) * (hi - lo)
        inside = np.zeros(m, dtype=bool)
        if caps.size:
            inside |= _inside_capsules(pts, first[caps], second[caps], R[caps])
        for k in hulls:
            rest = ~inside
            if not rest.any():
                break
            inside[rest] = point_hull_distance(pts[rest], V[k]) <= R[k]
        hit += int(inside.sum())
        done += m
    eps = hoeffding_half_width(n_samples, confidence)
    return VolumeEstimate(hit / n_samples * box, eps * box, confidence, n_samples, box)


def union_volume(
    volumes: Sequence[SweptVolume],
    n_samples: int = 100_000,
    confidence: float = 0.99,
    rng: np.random.Generator | int | None = None,
) -> VolumeEstimate:
    """Volume (m³) of the union of ``volumes`` with a Hoeffding error bound (module docstring).

    A single ball or capsule is returned exactly (``half_width = 0``).
    """
    vols = list(volumes)
    if not vols:
        return VolumeEstimate(0.0, 0.0, confidence, 0, 0.0)
    if len(vols) == 1 and (e := exact_volume(vols[0])) is not None:
        return VolumeEstimate(e, 0.0, 1.0, 0, 0.0)
    m = max(v.n_vertices for v in vols)
    V = np.stack([np.vstack([v.vertices, np.repeat(v.vertices[-1:], m - v.n_vertices, axis=0)]) for v in vols])
    return union_volume_arrays(V, np.array([v.radius for v in vols]), n_samples, confidence, rng)
