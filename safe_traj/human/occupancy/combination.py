"""Intersection of occupancy models: per body part, the alternatives and the tightest distance.

Pereira & Althoff (2017), section III: the exact reachable occupancy Γ^e satisfies every
model's limits at once, so it lies in the *intersection* of the models' sets
(``Γ^e ⊆ Γ_ACC ∩ Γ_VEL ∩ Γ_POS``). The intersection of sphere-swept volumes is not one, so it is
never formed. Instead, per body part ``P`` (``group = f"h{human_id}/{part}"``, shared by all
models) and per robot link ``L``:

    Γ^e_P ⊆ V_m  for every model m   =>   d(L, Γ^e_P) >= d(L, V_m) for every m
                                     =>   d(L, Γ^e_P) >= max_m d(L, V_m)

so the largest per-model distance is still a lower bound on the distance to the true body
part: the controller may use, per (link, part) pair, whichever alternative is farthest.
(The paper verifies each model separately and accepts a plan if *any* model verifies it;
this is the same argument applied per part and per link, which is never less permissive.)

Conservative under the assumption that every model is individually sound (true body part
inside each model's volume); a single unsound model makes the maximum unsound, which is why
the conformance command checks each model separately.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Iterable, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.distance import point_hull_distance, segment_segment_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.state import HumanEstimate

__all__ = ["CombinedPredictor", "alternatives", "segment_volume_distance", "tightest_distances"]


class CombinedPredictor:
    """All alternatives of several predictors for the same human (predictor name ``"combined"``).

    ``predict`` returns the concatenation of every predictor's volumes; volumes of one body
    part share ``group`` across predictors, so :func:`alternatives` / the controller see them
    as alternatives. Predictors are called in the given order.
    """

    name = "combined"

    def __init__(self, predictors: Sequence[object]) -> None:
        preds = list(predictors)
        if not preds:
            raise ConfigurationError("CombinedPredictor needs at least one predictor")
        for p in preds:
            if not callable(getattr(p, "predict", None)):
                raise ConfigurationError(f"{p!r} is not an occupancy predictor (no predict method)")
        self.predictors = tuple(preds)

    def predict(self, estimate: HumanEstimate, t_a: float, t_b: float) -> list[SweptVolume]:
        out: list[SweptVolume] = []
        for p in self.predictors:
            out.extend(p.predict(estimate, t_a, t_b))
        return out


def alternatives(volumes: Iterable[SweptVolume]) -> dict[str, list[SweptVolume]]:
    """Group volumes by ``group``; ungrouped (mandatory) volumes get their own key ``"#i"``."""
    groups: dict[str, list[SweptVolume]] = defaultdict(list)
    for i, v in enumerate(volumes):
        groups[v.group if v.group else f"#{i}"].append(v)
    return dict(groups)


def segment_volume_distance(a: np.ndarray, b: np.ndarray, volume: SweptVolume) -> float:
    """Exact distance (m) from segment ``a``-``b`` to ``volume`` (0 when they intersect).

    k <= 2 vertices: closed-form segment-segment distance. k >= 3: the distance from the point
    ``a + s (b - a)`` to the convex hull is convex in ``s``; minimised by golden-section search
    on exact point-hull distances to 1e-12 in ``s`` (a reference for tests and metrics, not for
    the control loop, which uses coal).
    """
    a = np.asarray(a, dtype=np.float64).reshape(3)
    b = np.asarray(b, dtype=np.float64).reshape(3)
    v = volume.vertices
    if v.shape[0] == 1:
        d = float(segment_segment_distance(a, b, v[0], v[0]))
    elif v.shape[0] == 2:
        d = float(segment_segment_distance(a, b, v[0], v[1]))
    else:
        f = lambda s: float(point_hull_distance((a + s * (b - a))[None], v)[0])  # noqa: E731
        lo, hi = 0.0, 1.0
        g = (np.sqrt(5.0) - 1.0) / 2.0
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(x1), f(x2)
        while hi - lo > 1e-12:
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = f(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = f(x2)
        d = min(f1, f2, f(0.0), f(1.0))
    return max(0.0, d - volume.radius)


def tightest_distances(
    volumes: Iterable[SweptVolume], segments: np.ndarray, radii: np.ndarray | float = 0.0
) -> dict[str, tuple[np.ndarray, list[SweptVolume]]]:
    """Per group, the safe distance to each robot link capsule and the alternative achieving it.

    ``segments``: ``(L, 2, 3)`` link axes (m); ``radii``: ``(L,)`` or scalar link radii (m).
    Returns ``{group: (distances (L,) m, [the farthest alternative per link])}`` where the
    distance is ``max over the group's members of d(link capsule, member)`` (clamped at 0).
    By the argument in the module docstring it lower-bounds the distance from each link to
    the true body part whenever every member encloses it.
    """
    seg = np.asarray(segments, dtype=np.float64)
    if seg.ndim != 3 or seg.shape[1:] != (2, 3):
        raise InputError(f"segments must be (L, 2, 3), got {seg.shape}")
    rad = np.broadcast_to(np.asarray(radii, dtype=np.float64), (seg.shape[0],))
    out: dict[str, tuple[np.ndarray, list[SweptVolume]]] = {}
    for key, members in alternatives(volumes).items():
        d = np.array([[segment_volume_distance(s[0], s[1], m) for m in members] for s in seg])  # (L, m)
        d = np.maximum(d - rad[:, None], 0.0)
        best = d.argmax(axis=1)
        out[key] = (d[np.arange(len(seg)), best], [members[i] for i in best])
    return out
