"""The one obstacle type: a sphere-swept convex volume.

Every occupancy predictor (human side) produces these and the controller (robot side)
consumes them. A volume is the Minkowski sum of the convex hull of ``k >= 1`` vertices
and a ball of ``radius``:

    V* = conv(vertices) ⊕ B(0, radius)           (Ragaglia et al. eq. 41)

A ball is one vertex, a capsule two, a convex swept volume many. The safety constraints
(Ragaglia et al. eqs. 13-16) are linear in the obstacle point, so only the vertices enter
the rows and the radius goes into the clearance Δ (the remark after eq. 41).

``group`` marks alternatives: volumes sharing a non-empty group each enclose the same true
occupancy (e.g. one body part predicted by several models). The true occupancy lies in
their intersection, so a constraint built from *any one* member is sufficient; the
controller may pick the least restrictive member per robot link (tightest-of-models).
Volumes with ``group=None`` are all mandatory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safe_traj.errors import InputError
from safe_traj.geometry.exact import point_hull_distance
from safe_traj.validation import check_positive

#: vertices closer than this (m) are merged: they are the same point for a 4 ms controller.
MERGE_TOLERANCE_M = 1e-9


@dataclass(frozen=True, eq=False)
class SweptVolume:
    """A sphere-swept convex volume ``conv(vertices) ⊕ B(radius)``.

    Parameters
    ----------
    vertices:
        ``(k, 3)`` array of points in the world frame, m, ``k >= 1``. Stored read-only.
        Interior points and duplicates are allowed (they only cost rows); coincident
        vertices are merged at construction.
    radius:
        Radius of the swept sphere, m, ``>= 0``. Zero is a point set (still valid).
    part:
        Which body part this encloses (``"head"``, ``"right_forearm"``, ...).
    model:
        Which predictor produced it (``"ragaglia"``, ``"acc"``, ``"iso"``, ...).
    group:
        Alternatives key, see the module docstring; ``None`` means mandatory.

    Raises
    ------
    InputError
        Non-finite or wrongly shaped vertices, empty vertex set, negative or non-finite
        radius. The message names the offending value.
    """

    vertices: np.ndarray
    radius: float
    part: str = ""
    model: str = ""
    group: str | None = None
    _checked: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # an owned copy: the caller may reuse its buffer, and shape caches key on identity
        v = np.array(self.vertices, dtype=np.float64, copy=True)
        if v.ndim == 1 and v.shape[0] == 3:
            v = v.reshape(1, 3)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"SweptVolume {self.label!r}: vertices must have shape (k, 3), got {np.shape(self.vertices)}")
        if v.shape[0] == 0:
            raise InputError(f"SweptVolume {self.label!r}: empty vertex set")
        if not np.all(np.isfinite(v)):
            raise InputError(f"SweptVolume {self.label!r}: non-finite vertex {v[~np.isfinite(v).all(axis=1)][0].tolist()}")
        r = check_positive(f"SweptVolume {self.label!r}", "radius", self.radius, allow_zero=True, unit="m",
                           error=InputError)
        if v.shape[0] > 1:
            v = _merge_coincident(v)
        v = np.ascontiguousarray(v)
        v.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "radius", r)

    @property
    def label(self) -> str:
        """``model/part`` (or whichever is set)."""
        return "/".join(s for s in (self.model, self.part) if s) or "volume"

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @classmethod
    def ball(cls, centre: np.ndarray, radius: float, **kw: str | None) -> "SweptVolume":
        """A ball of ``radius`` (m) around ``centre`` (m)."""
        return cls(np.asarray(centre, dtype=np.float64).reshape(1, 3), radius, **kw)

    @classmethod
    def capsule(cls, a: np.ndarray, b: np.ndarray, radius: float, **kw: str | None) -> "SweptVolume":
        """The capsule of segment ``a``-``b`` (m) and ``radius`` (m)."""
        return cls(np.vstack([np.asarray(a, float).reshape(3), np.asarray(b, float).reshape(3)]), radius, **kw)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """A ball (centre, radius in m) enclosing the whole volume (not the smallest one)."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        c = 0.5 * (lo + hi)
        return c, float(np.sqrt(((self.vertices - c) ** 2).sum(axis=1).max()) + self.radius)

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Whether each point (``(m, 3)``, m) lies in the volume, up to ``tol`` (m).

        Exact for k <= 2 (distance to point/segment); for k >= 3 it solves the
        point-to-hull distance with a small QP per point (for tests and conformance
        checking, not for the control loop).
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        d = point_hull_distance(pts, self.vertices)
        return d <= self.radius + tol


def _merge_coincident(v: np.ndarray) -> np.ndarray:
    """Drop repeated vertices (equal on a MERGE_TOLERANCE_M grid); keeps the hull unchanged.

    Vectorised (sort + adjacent difference): volumes are built every tick by the predictors.
    Two points closer than the tolerance but on either side of a grid line stay separate,
    which only costs a redundant row.
    """
    key = np.round(v / MERGE_TOLERANCE_M)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    first = np.ones(len(v), dtype=bool)
    first[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    if first.all():
        return v
    return v[np.sort(order[first])]
