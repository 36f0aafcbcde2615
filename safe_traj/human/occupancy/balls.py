"""Ball operators of the Cartesian occupancy models: CE, BE and Minkowski sums of balls.

Pereira & Althoff (2017), section III-B.1. For two balls ``B(p1; r1)`` and ``B(p2; r2)``::

    i = indmax(r1, r2),   j = indmin(r1, r2)
    x = p_i - p_j,        alpha = max(r_i - r_j, ||x||),   beta = min(r_i - r_j, ||x||)
    p_k = p_j + x / ||x|| * beta

    CE(B1, B2) := segment(p_i, p_k) ⊕ B(0; r_i)                  (capsule enclosure)
    BE(B1, B2) := B((p_i + p_k) / 2; (r_i + r_j + alpha) / 2)     (ball enclosure)

``p_k`` is the point ``r_i - r_j`` from ``p_j`` towards ``p_i`` (so ``B(p_k; r_i)`` contains
``B(p_j; r_j)``), or ``p_i`` itself when the smaller ball lies inside the larger one.
BE is the smallest ball enclosing both balls (the diameter through both centres has
length ``||x|| + r_i + r_j``, or the larger ball when one contains the other); CE is a
capsule of radius ``r_i`` containing both balls and hence their convex hull.

Degenerate cases, defined so that the operators stay sound:
- equal centres (``||x|| = 0``): ``beta = 0`` and ``x / ||x|| * beta := 0``, so
  ``p_k = p_j = p_i`` and both operators return the larger ball;
- equal radii: ``indmax`` returns the first index (``i = 1``), as numpy's ``argmax``.

All functions are vectorised: centres ``(..., 3)`` (m), radii ``(...)`` (m), with numpy
broadcasting over the leading axes. Results are exact up to floating-point rounding.

Backends (``backend=`` of :func:`ce_be_terms`, :func:`capsule_enclose`, :func:`ball_enclose`):
``"compiled"`` runs the C++ loop of ``safe_traj._core`` (``src/human/balls.hpp``, the same
operations, numpy's NaN propagation) on the broadcast inputs, ``"reference"`` the numpy code
below, the oracle it is tested against (tests/human/test_compiled_balls.py). Default: compiled
when the extension is built.
"""

from __future__ import annotations

import numpy as np

from safe_traj.errors import ConfigurationError

try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import ce_be_terms as _ce_be_terms_compiled
except ImportError:  # pragma: no cover - depends on the build
    _ce_be_terms_compiled = None

__all__ = [
    "ce_be_terms",
    "capsule_enclose",
    "ball_enclose",
    "minkowski_ball",
    "minkowski_sum_balls",
]


def _use_compiled(backend: str | None) -> bool:
    if backend is None:
        return _ce_be_terms_compiled is not None
    if backend == "compiled":
        if _ce_be_terms_compiled is None:
            raise ConfigurationError("backend='compiled' needs the extension safe_traj._core (build the package)")
        return True
    if backend == "reference":
        return False
    raise ConfigurationError(f"unknown ball-operator backend {backend!r} (compiled, reference)")


def ce_be_terms(
    p1: np.ndarray, r1: np.ndarray, p2: np.ndarray, r2: np.ndarray, backend: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The shared terms of CE and BE (Pereira & Althoff, section III-B.1).

    Returns ``(p_i, p_k, r_i, r_j, alpha)`` with the shapes of the (broadcast) inputs.
    ``backend``: ``"compiled"``, ``"reference"`` or None (compiled if built).
    """
    if _use_compiled(backend):
        return _ce_be_terms_kernel(p1, r1, p2, r2)
    p1 = np.asarray(p1, dtype=np.float64)
    p2 = np.asarray(p2, dtype=np.float64)
    r1 = np.asarray(r1, dtype=np.float64)
    r2 = np.asarray(r2, dtype=np.float64)
    second = (r2 > r1)[..., None]  # indmax: ties pick the first ball
    p_i = np.where(second, p2, p1)
    p_j = np.where(second, p1, p2)
    r_i = np.maximum(r1, r2)
    r_j = np.minimum(r1, r2)
    x = p_i - p_j
    nx = np.sqrt(np.einsum("...k,...k->...", x, x))
    dr = r_i - r_j
    alpha = np.maximum(dr, nx)
    beta = np.minimum(dr, nx)
    # x/||x|| * beta, with 0/0 * 0 := 0 (equal centres)
    scale = np.divide(beta, nx, out=np.zeros_like(nx), where=nx > 0.0)
    p_k = p_j + x * scale[..., None]
    return p_i, p_k, r_i, r_j, alpha


def _ce_be_terms_kernel(p1, r1, p2, r2) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`ce_be_terms` through the compiled loop (inputs broadcast to one shape first)."""
    p1 = np.asarray(p1, dtype=np.float64)
    p2 = np.asarray(p2, dtype=np.float64)
    r1 = np.asarray(r1, dtype=np.float64)
    r2 = np.asarray(r2, dtype=np.float64)
    lead = np.broadcast_shapes(p1.shape[:-1], p2.shape[:-1], r1.shape, r2.shape)
    P1 = np.ascontiguousarray(np.broadcast_to(p1, lead + (3,)))
    P2 = np.ascontiguousarray(np.broadcast_to(p2, lead + (3,)))
    R1 = np.ascontiguousarray(np.broadcast_to(r1, lead))
    R2 = np.ascontiguousarray(np.broadcast_to(r2, lead))
    p_i, p_k = np.empty(lead + (3,)), np.empty(lead + (3,))
    r_i, r_j, alpha = np.empty(lead), np.empty(lead), np.empty(lead)
    _ce_be_terms_compiled(P1, R1, P2, R2, p_i, p_k, r_i, r_j, alpha)
    # r_i, r_j have the reference's shape broadcast(r1, r2) (constant along the other axes)
    rr = np.broadcast_shapes(r1.shape, r2.shape)
    if rr != lead:
        extra = len(lead) - len(rr)
        idx = (0,) * extra + tuple(slice(0, 1) if k == 1 else slice(None) for k in rr)
        r_i, r_j = r_i[idx].copy(), r_j[idx].copy()
    return p_i, p_k, r_i, r_j, alpha


def capsule_enclose(
    p1: np.ndarray, r1: np.ndarray, p2: np.ndarray, r2: np.ndarray, backend: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CE: the capsule ``segment(p_i, p_k) ⊕ B(0; r_i)`` enclosing both balls.

    Returns ``(a, b, r)``: segment endpoints ``(..., 3)`` (m) and radius ``(...)`` (m).
    Conservative: it contains both balls, hence (being convex) their convex hull, hence
    every segment from a point of one ball to a point of the other.
    """
    p_i, p_k, r_i, _, _ = ce_be_terms(p1, r1, p2, r2, backend)
    return p_i, p_k, r_i


def ball_enclose(
    p1: np.ndarray, r1: np.ndarray, p2: np.ndarray, r2: np.ndarray, backend: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """BE: the smallest ball ``B((p_i + p_k)/2; (r_i + r_j + alpha)/2)`` enclosing both balls.

    Returns ``(centre (..., 3), radius (...))`` in m. Contains both balls and their convex
    hull (a ball is convex).
    """
    p_i, p_k, r_i, r_j, alpha = ce_be_terms(p1, r1, p2, r2, backend)
    return 0.5 * (p_i + p_k), 0.5 * (r_i + r_j + alpha)


def minkowski_ball(centre: np.ndarray, radius: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``B(c; r) ⊕ B(0; extra) = B(c; r + extra)`` (exact)."""
    return np.asarray(centre, dtype=np.float64), np.asarray(radius, dtype=np.float64) + extra


def minkowski_sum_balls(
    c1: np.ndarray, r1: np.ndarray, c2: np.ndarray, r2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``B(c1; r1) ⊕ B(c2; r2) = B(c1 + c2; r1 + r2)`` (exact; used by eq. (1))."""
    return np.asarray(c1, dtype=np.float64) + c2, np.asarray(r1, dtype=np.float64) + r2
