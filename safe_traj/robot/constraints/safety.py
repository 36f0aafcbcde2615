"""Safety constraints between link capsules and obstacle volumes (Ragaglia et al. eqs. 1-16).

For a link with end points r_a, r_b (position Jacobians J_a, J_b) and an obstacle point r, the
minimum-separation criterion (eq. 1) holds along the whole link if (eqs. 7-12)

    T_s (r - r_a)^T J_a w                       <= f           (row at s = 0)
    T_s [(r - r_a)^T J_b - (r_b - r_a)^T J_a] w <= f           (row at s = 1)

with w = qdot + Δt u the next joint velocity (eq. 66i). The left side is in m² (an approach
velocity times T_s times a distance); so is the right side,

    f = max(0, d - Δ)²                                          (eqs. 8-10, 14)

where d is the distance between the link *segment* and the obstacle's *core* polytope and
Δ = link radius + volume radius + safety margin is the clearance. Because the left side is
linear in r, the constraint for every point of a convex obstacle reduces to its vertices
(eqs. 13-16). ``d - Δ`` is exactly the separation between the two sphere-swept sets minus the
margin, which is what coal returns for a link ``Capsule`` against a volume with a swept-sphere
radius.

Why it is conservative: eq. (6) replaces the exact right side by a smaller one; eq. (9) bounds a
linear function of s by its end values; eq. (14) uses the smallest distance for every vertex;
a rigid link makes the s² term of eq. (5) vanish exactly.

**Pre-processing (exact).** Let the QP's box ``lo <= u <= hi`` (joint limits) confine
``w ∈ [w_lo, w_hi]``. A row c·w <= f can never be active if ``max_{w in box} c·w <= f`` (the
box is itself a constraint of the QP, so dropping such a row leaves the feasible set, hence
the solution, unchanged). Two levels, cheapest first:

1. *Pair level*, before any distance query: from bounding spheres, a lower bound on f and an
   upper bound on |c·w| over all the pair's rows (``|c·w| <= ‖r - r_a‖ ‖J_a w‖ ...``). Pairs
   far beyond what the robot can reach within T_s are dropped without calling coal.
2. *Row level*: ``Σ_i max(c_i w_lo,i, c_i w_hi,i) <= f`` for each remaining row.

**Alternatives** (volumes sharing a ``group``): each encloses the same true occupancy, so the
rows of any one member suffice; per link we keep the member with the largest separation
(a member dropped at pair level has no active row and is chosen outright).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import (
    LinkShapes,
    VolumeCollisionCache,
    VolumeShape,
    capsule_volume_distance,
    segment_transform,
)
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.model import RobotData, RobotModel


@dataclass(frozen=True)
class SafetyParameters:
    """``braking_time`` T_s (s, eq. 70) and ``safety_margin`` (m) added to the clearance Δ."""

    braking_time: float = 0.377
    safety_margin: float = 0.02

    def __post_init__(self) -> None:
        if not (np.isfinite(self.braking_time) and self.braking_time > 0):
            raise ConfigurationError(f"SafetyParameters.braking_time must be > 0 s, got {self.braking_time!r}")
        if not (np.isfinite(self.safety_margin) and self.safety_margin >= 0):
            raise ConfigurationError(f"SafetyParameters.safety_margin must be >= 0 m, got {self.safety_margin!r}")


@dataclass
class SafetyRows:
    """Rows ``C w <= f`` (w = qdot + Δt u) of one tick: views into the builder's buffers."""

    C: np.ndarray  # (N, n), m² per (rad/s)
    f: np.ndarray  # (N,), m²
    link: np.ndarray  # (N,) link capsule index of each row
    volume: np.ndarray  # (N,) index into the tick's volume list
    rows_before: int = 0  # rows without any pre-processing (all vertices, chosen alternatives)
    pairs_total: int = 0
    pairs_skipped: int = 0  # dropped at pair level (no distance query)
    distance_queries: int = 0
    #: smallest separation (m) between a robot link capsule and an obstacle volume (both with
    #: radii); exact whenever it is below the lower bounds of every skipped pair.
    min_distance: float = float("inf")
    min_distance_link: int = -1
    min_distance_volume: int = -1

    @property
    def n_rows(self) -> int:
        return int(self.f.shape[0])


@dataclass
class _Buffers:
    C: np.ndarray
    f: np.ndarray
    link: np.ndarray
    volume: np.ndarray
    count: int = 0

    def ensure(self, extra: int) -> None:
        need = self.count + extra
        cap = self.f.shape[0]
        if need <= cap:
            return
        new = max(need, 2 * cap)
        n = self.C.shape[1]
        for name, shape in (("C", (new, n)), ("f", (new,)), ("link", (new,)), ("volume", (new,))):
            old = getattr(self, name)
            arr = np.empty(shape, dtype=old.dtype)
            arr[: self.count] = old[: self.count]
            setattr(self, name, arr)


@dataclass
class SafetyWorkspace:
    """Per-controller data of the builder (allocated once, grows only when needed)."""

    buffers: _Buffers
    cache: VolumeCollisionCache = field(default_factory=VolumeCollisionCache)


class SafetyConstraintBuilder:
    """Builds the safety rows of eq. (66i) for a robot model (immutable; state in a workspace)."""

    def __init__(self, model: RobotModel, params: SafetyParameters) -> None:
        self.model = model
        self.params = params
        d = model.create_data()
        model.forward(d, np.zeros(model.nq), np.zeros(model.nq))
        self._lengths = np.linalg.norm(d.r_b - d.r_a, axis=1)
        self._moving = model.moving_capsules
        self._radii = model.capsule_radii

    def create_workspace(self, capacity: int = 512) -> SafetyWorkspace:
        n = self.model.nq
        return SafetyWorkspace(_Buffers(np.empty((capacity, n)), np.empty(capacity),
                                        np.empty(capacity, dtype=np.int32), np.empty(capacity, dtype=np.int32)))

    def link_shapes(self) -> LinkShapes:
        return LinkShapes(self._radii, self._lengths)

    def build(self, ws: SafetyWorkspace, links: LinkShapes, data: RobotData, volumes: Sequence[SweptVolume],
              w_lo: np.ndarray, w_hi: np.ndarray, preprocess: bool = True) -> SafetyRows:
        """Rows for every moving link and every volume (chosen alternatives), see module doc.

        ``w_lo, w_hi`` (rad/s) bound the next joint velocity implied by the QP's box; they are
        only used by the (exact) pre-processing. With ``preprocess=False`` every row of every
        pair is returned (the reference for the exactness tests).
        """
        Ts = self.params.braking_time
        margin = self.params.safety_margin
        buf = ws.buffers
        buf.count = 0
        ws.cache.begin_tick()
        out = SafetyRows(buf.C[:0], buf.f[:0], buf.link[:0], buf.volume[:0])
        nvol = len(volumes)
        links_idx = self._moving
        if nvol == 0 or links_idx.size == 0:
            return out

        ra, rb = data.r_a, data.r_b
        Ja, Jb = data.J_a, data.J_b
        shapes = [ws.cache.get(v) for v in volumes]
        centres = np.array([s.centre for s in shapes])
        core_r = np.array([s.core_radius for s in shapes])
        vol_r = np.array([v.radius for v in volumes])
        nverts = np.array([v.n_vertices for v in volumes])

        # ---- pair-level bounds, vectorised over (links x volumes) --------------------------
        A = ra[links_idx]  # (L, 3)
        B = rb[links_idx]
        AB = B - A
        L2 = np.einsum("ij,ij->i", AB, AB)
        AC = centres[None, :, :] - A[:, None, :]  # (L, V, 3)
        t = np.clip(np.einsum("lvj,lj->lv", AC, AB) / np.where(L2 > 0, L2, 1.0)[:, None], 0.0, 1.0)
        dseg = np.linalg.norm(AC - t[:, :, None] * AB[:, None, :], axis=2)
        sep_lb = np.maximum(dseg - core_r[None, :], 0.0) - self._radii[links_idx][:, None] - vol_r[None, :]
        f_lb = np.maximum(sep_lb - margin, 0.0) ** 2
        wabs = np.maximum(np.abs(w_lo), np.abs(w_hi))
        sa = np.linalg.norm(Ja[links_idx], axis=1) @ wabs  # (L,) bound on ‖J_a w‖
        sb = np.linalg.norm(Jb[links_idx], axis=1) @ wabs
        rho = np.linalg.norm(AC, axis=2) + core_r[None, :]  # bound on ‖r - r_a‖
        lhs_ub = Ts * np.maximum(rho * sa[:, None], rho * sb[:, None] + np.sqrt(L2)[:, None] * sa[:, None])
        skip = (lhs_ub <= f_lb) if preprocess else np.zeros_like(f_lb, dtype=bool)

        # ---- which volumes are alternatives of which group ---------------------------------
        groups: dict[str, list[int]] = {}
        mandatory: list[int] = []
        for j, v in enumerate(volumes):
            if v.group:
                groups.setdefault(v.group, []).append(j)
            else:
                mandatory.append(j)

        w_mid = 0.5 * (w_lo + w_hi)
        w_rad = 0.5 * (w_hi - w_lo)
        min_d, min_l, min_v = np.inf, -1, -1
        queries = 0
        rows_before = 0
        tfs = {}

        def separation(li: int, l: int, j: int) -> float:
            nonlocal queries
            tf = tfs.get(l)
            if tf is None:
                tf = segment_transform(ra[l], rb[l])[0]
                tfs[l] = tf
            queries += 1
            return capsule_volume_distance(links, l, tf, shapes[j])

        for li, l in enumerate(links_idx):
            chosen: list[tuple[int, float]] = []
            for j in mandatory:
                rows_before += 2 * int(nverts[j])
                if skip[li, j]:
                    continue
                chosen.append((j, separation(li, l, j)))
            for members in groups.values():
                best_j, best_d = -1, -np.inf
                for j in members:
                    if skip[li, j]:
                        best_j, best_d = j, np.inf
                        break
                    dj = separation(li, l, j)
                    if dj > best_d or (dj == best_d and nverts[j] < nverts[best_j]):
                        best_j, best_d = j, dj
                rows_before += 2 * int(nverts[best_j])
                if np.isfinite(best_d):
                    chosen.append((best_j, best_d))
            for j, dsep in chosen:
                if dsep < min_d:
                    min_d, min_l, min_v = dsep, int(l), j
                f = max(dsep - margin, 0.0) ** 2
                V = volumes[j].vertices
                D = V - ra[l]  # (k, 3)
                k = V.shape[0]
                buf.ensure(2 * k)
                c0 = buf.count
                rows = buf.C[c0 : c0 + 2 * k]
                np.matmul(D, Ja[l], out=rows[:k])  # (r - r_a)^T J_a
                np.matmul(D, Jb[l], out=rows[k:])  # (r - r_a)^T J_b
                rows[k:] -= AB[li] @ Ja[l]  # - (r_b - r_a)^T J_a
                rows *= Ts
                if preprocess:
                    keep = rows @ w_mid + np.abs(rows) @ w_rad > f  # row-level exact test
                    nk = int(keep.sum())
                    if nk < 2 * k:
                        rows[:nk] = rows[keep]
                else:
                    nk = 2 * k
                buf.f[c0 : c0 + nk] = f
                buf.link[c0 : c0 + nk] = l
                buf.volume[c0 : c0 + nk] = j
                buf.count += nk

        # exact min distance: query skipped pairs that could still be closer than the minimum
        if preprocess:
            cand = np.argwhere(skip & (sep_lb < min_d))
            for li, j in cand:
                if sep_lb[li, j] >= min_d:
                    continue
                l = int(links_idx[li])
                dj = separation(int(li), l, int(j))
                if dj < min_d:
                    min_d, min_l, min_v = dj, l, int(j)

        n = buf.count
        out = SafetyRows(buf.C[:n], buf.f[:n], buf.link[:n], buf.volume[:n], rows_before=rows_before,
                         pairs_total=int(skip.size), pairs_skipped=int(skip.sum()), distance_queries=queries,
                         min_distance=float(min_d), min_distance_link=min_l, min_distance_volume=min_v)
        return out


def direct_row_values(model: RobotModel, data: RobotData, link: int, point: np.ndarray, qdot: np.ndarray,
                      braking_time: float) -> tuple[float, float]:
    """Independent evaluation of eqs. (2)-(5): T_s v_s^T (r - r_s) at s = 0 and s = 1.

    Uses the end-point velocities v_a = J_a qdot, v_b = J_b qdot directly (no E matrix); a test
    oracle for the rows above.
    """
    va = data.J_a[link] @ qdot
    vb = data.J_b[link] @ qdot
    return (braking_time * float(va @ (point - data.r_a[link])),
            braking_time * float(vb @ (point - data.r_b[link])))
