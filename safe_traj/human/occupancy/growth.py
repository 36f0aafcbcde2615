"""How much an occupancy prediction grows from one prediction to the next (issue 12 metric).

The controller's safety rows absorb a change of the obstacle of about v_max * dt per tick; an
occupancy whose front jumps by centimetres between two predictions forces a brake. For
sphere-swept hulls V = conv(P) (+) B(r) the *growth* of a new volume over the old one is the
largest distance from a point of the new volume to the old one, exactly

    growth(V_new, V_old) = max(0, max_{p in P_new} d(p, conv(P_old)) + r_new - r_old),

because d(., V_old) = max(0, d(., conv(P_old)) - r_old) and the convex function d(., conv(P_old))
attains its maximum over conv(P_new) (+) B(r_new) at a vertex, plus r_new.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume

try:  # compiled max point-hull distance (src/human/ragaglia.hpp HullDistance), optional
    from safe_traj._core import HullDistance as _HullDistance
    from safe_traj.geometry import sweep as _sweep

    _HD = _HullDistance(_sweep.jitter_offsets())
except ImportError:  # pragma: no cover - depends on the build
    _HD = None


def volume_growth(new: SweptVolume, old: SweptVolume) -> float:
    """Largest distance (m) from a point of ``new`` to ``old`` (module docstring), >= 0.

    With ``safe_traj._core`` built the max distance comes from the compiled hull of ``old``'s
    vertices moved by the hull jitter (within 2 sqrt(3) 2e-10 m < 1e-9 m of the exact value,
    ~30x faster: it runs at every prediction of the loop); sets it does not take (fewer than 4
    vertices, flat) use the exact numpy path."""
    d = _HD.max_distance(new.vertices, old.vertices) if _HD is not None else -1.0
    if d < 0.0:
        d = float(np.max(point_hull_distance(new.vertices, old.vertices)))
    return max(0.0, d + float(new.radius) - float(old.radius))


def occupancy_growth(new: Sequence[SweptVolume], old: Sequence[SweptVolume]) -> float:
    """Largest growth (m) over the volumes of ``new`` that have a counterpart in ``old`` (same
    ``group`` and ``model``, e.g. one body part of one person by one predictor); volumes without
    one (a person who just appeared) are not counted. 0 when nothing matches."""
    by_key = {(v.group, v.model, v.part): v for v in old}
    g = 0.0
    for v in new:
        o = by_key.get((v.group, v.model, v.part))
        if o is not None:
            g = max(g, volume_growth(v, o))
    return g
