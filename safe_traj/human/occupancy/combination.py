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

**Parts only some models have.** The Cartesian models add a hand ball (``r_hand``, ``l_hand``) that
the Ragaglia and joint-space models do not have (their forearm is the last part). Kept as its own
group it would be *mandatory* in the combination (no alternative), so the combination could never
do better than the Cartesian model near the hands. :class:`CombinedPredictor` therefore merges such a
part into the part every member has (:data:`MERGE_INTO`: a hand into its forearm) as one volume
``conv(V_forearm ∪ V_hand) ⊕ B(max r)``, a superset of both: every alternative of the forearm group
then encloses what that model claims for the forearm and the hand.

**One member per group for the verified controller** (:func:`one_per_group`): the failsafe check of a
stop has no per-link alternatives (every volume it gets must be clear), so the occupancy stage
(:mod:`safe_traj.sim.occupancy`) hands the controller, per group, one member -- the one with the
smallest bounding box over the horizon, and the same model's volume in every time slice, so the QP
rows and the stop check see the same model per part (with per-link alternatives in the rows and
their union in the stop check, the QP's commands failed the check: hundreds of stop overrides).
Any single member encloses the part (the assumption above), so this is sound, and where one model
is the smallest for every part the combination behaves exactly as that model.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Iterable, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.distance import point_hull_distance, segment_segment_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.state import HumanEstimate

__all__ = ["MERGE_INTO", "CombinedPredictor", "alternatives", "one_per_group", "segment_volume_distance",
           "tightest_distances"]

#: a part some models lack -> the part it is merged into (module docstring)
MERGE_INTO: dict[str, str] = {"r_hand": "r_forearm", "l_hand": "l_forearm"}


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
        per = [list(p.predict(estimate, t_a, t_b)) for p in self.predictors]
        common = set.intersection(*({v.part for v in vols} for vols in per))
        out: list[SweptVolume] = []
        for vols in per:
            out.extend(_merge_parts(vols, common))
        return out


def _merge_parts(vols: list[SweptVolume], common: set[str]) -> list[SweptVolume]:
    """One predictor's volumes with every part outside ``common`` that :data:`MERGE_INTO` maps into
    ``common`` merged into that part's volume of the same model and person (module docstring)."""
    extra = {}
    for v in vols:
        parent = MERGE_INTO.get(v.part)
        if v.part not in common and parent in common and v.group:
            extra.setdefault((v.model, v.group.rsplit("/", 1)[0], parent), []).append(v)
    if not extra:
        return vols
    merged = {id(e) for es in extra.values() for e in es}
    out: list[SweptVolume] = []
    for v in vols:
        if id(v) in merged:
            continue
        key = (v.model, v.group.rsplit("/", 1)[0], v.part) if v.group else None
        es = extra.get(key) if key is not None else None
        if es:  # the first volume of that model, person and part takes them
            v = SweptVolume(np.vstack([v.vertices, *(e.vertices for e in es)]), max(v.radius, *(e.radius for e in es)),
                            part=v.part, model=v.model, group=v.group)
            del extra[key]
        out.append(v)
    for es in extra.values():  # no volume to merge into (not expected): kept as they were
        out.extend(es)
    return out


def one_per_group(volumes: Iterable[SweptVolume], models: dict[str, str] | None = None) -> list[SweptVolume]:
    """Per alternatives group, one member: the one of model ``models[group]`` when given and
    present, else the one with the smallest axis-aligned bounding box of ``conv(V) ⊕ B(r)``;
    ungrouped (mandatory) volumes are all kept, order preserved (module docstring: sound when
    every member encloses its part)."""
    vols = list(volumes)
    best: dict[str, tuple[float, int]] = {}
    for i, v in enumerate(vols):
        if v.group:
            if models is not None and models.get(v.group) == v.model:
                size = -math.inf  # the model chosen for this group
            else:
                ext = v.vertices.max(axis=0) - v.vertices.min(axis=0) + 2.0 * v.radius
                size = float(np.prod(ext))
            if v.group not in best or size < best[v.group][0]:
                best[v.group] = (size, i)
    keep = {i for _, i in best.values()}
    return [v for i, v in enumerate(vols) if not v.group or i in keep]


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
