"""Independent oracle of the safety rows (Ragaglia et al. eqs. 1-5, 12-16), for the tests.

Shares no code with :mod:`safe_traj.robot.constraints.safety` nor with
:meth:`RobotModel.forward`: link end points come from Pinocchio frame placements plus the
capsule's own frame/offset description, velocities from central finite differences of those
positions along w, separations from sampled-and-refined numpy point-to-hull distances (no coal,
no closed-form segment distance). For every link (segment r_a-r_b, radius r_l), every vertex r of
every volume (radius ρ) and the next joint velocity w:

    row s=0:  T_s v_aᵀ (r - r_a),   row s=1:  T_s v_bᵀ (r - r_b)       (eq. 2 at the link ends)
    bound:    f = max(0, sep - margin)²,  sep = dist(segment, conv(vertices)) - r_l - ρ

and eq. (12) says ``row <= f``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safe_traj.geometry.distance import point_hull_distance


def endpoints(model, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Capsule end points (m, 3) from Pinocchio frame placements (independent path)."""
    pm = model.pin_model
    d = pm.createData()
    pin.framesForwardKinematics(pm, d, np.asarray(q, float))
    out = []
    for end in ("a", "b"):
        pts = []
        for c in model.capsules:
            ep = getattr(c, end)
            M = d.oMf[pm.getFrameId(ep.frame)]
            pts.append(M.rotation @ np.asarray(ep.offset, float) + M.translation)
        out.append(np.array(pts))
    return out[0], out[1]


def endpoint_velocities(model, q: np.ndarray, w: np.ndarray, h: float = 1e-6):
    """End-point velocities (m/s) for joint velocity w: central differences of positions."""
    ap, bp = endpoints(model, q + h * w)
    am, bm = endpoints(model, q - h * w)
    return (ap - am) / (2 * h), (bp - bm) / (2 * h)


def segment_hull_distance(a: np.ndarray, b: np.ndarray, vertices: np.ndarray) -> float:
    """dist(segment a-b, conv(vertices)) (m): convex in the segment parameter, so a coarse grid
    then four 10x bracket refinements (resolution ~1e-5 of the segment length)."""
    lo, hi = 0.0, 1.0
    best = np.inf
    for _ in range(5):
        s = np.linspace(lo, hi, 21)
        d = point_hull_distance(a + s[:, None] * (b - a), vertices)
        i = int(np.argmin(d))
        best = min(best, float(d[i]))
        step = (hi - lo) / 20
        lo, hi = max(0.0, s[i] - step), min(1.0, s[i] + step)
    return best


def rows_and_bounds(model, q: np.ndarray, w: np.ndarray, volumes, braking_time: float, margin: float):
    """Per (link, volume, vertex): (row s=0, row s=1, f) as arrays, links in ``model.moving_capsules``
    order, volumes in order, vertices in order."""
    A, B = endpoints(model, q)
    VA, VB = endpoint_velocities(model, q, w)
    r0, r1, f = [], [], []
    for l in model.moving_capsules:
        for vol in volumes:
            sep = segment_hull_distance(A[l], B[l], vol.vertices) - model.capsule_radii[l] - vol.radius
            fv = max(0.0, sep - margin) ** 2
            for r in vol.vertices:
                r0.append(braking_time * float(VA[l] @ (r - A[l])))
                r1.append(braking_time * float(VB[l] @ (r - B[l])))
                f.append(fv)
    return np.array(r0), np.array(r1), np.array(f)
