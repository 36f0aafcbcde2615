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

import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import (
    LinkShapes,
    VolumeCollisionCache,
    capsule_volume_distance,
    segment_segment_distance,
    segment_transform,
)
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.model import RobotData, RobotModel


@dataclass(frozen=True)
class SafetyParameters:
    """``braking_time`` T_s (s, eq. 70), ``safety_margin`` (m) added to the clearance Δ."""

    braking_time: float = 0.377
    safety_margin: float = 0.02
    #: "auto": closed-form distances for balls/capsules, coal for hulls; "coal": coal for all.
    distance_backend: str = "auto"

    def __post_init__(self) -> None:
        if self.distance_backend not in ("auto", "coal"):
            raise ConfigurationError(f"SafetyParameters.distance_backend must be 'auto' or 'coal', got {self.distance_backend!r}")
        if not (np.isfinite(self.braking_time) and self.braking_time > 0):
            raise ConfigurationError(f"SafetyParameters.braking_time must be > 0 s, got {self.braking_time!r}")
        if not (np.isfinite(self.safety_margin) and self.safety_margin >= 0):
            raise ConfigurationError(f"SafetyParameters.safety_margin must be >= 0 m, got {self.safety_margin!r}")


@dataclass
class SafetyRows:
    """Rows ``C w <= f`` (w = qdot + Δt u) of one tick.

    Ordering: first every kept s = 0 row (eq. 11, first line) by (link, vertex), then every
    kept s = 1 row (second line) in the same order; ``link`` and ``volume`` name each row's pair.
    """

    C: np.ndarray  # (N, n), m² per (rad/s)
    f: np.ndarray  # (N,), m²
    link: np.ndarray  # (N,) link capsule index of each row
    volume: np.ndarray  # (N,) index into the tick's volume list
    rows_before: int = 0  # rows without any pre-processing (all vertices, chosen alternatives)
    pairs_total: int = 0
    pairs_skipped: int = 0  # dropped at pair level (no distance query)
    distance_queries: int = 0
    #: smallest separation (m) between a robot link capsule and the occupancy (radii included):
    #: exact for mandatory volumes; for an alternatives group the largest member distance
    #: (a lower bound on the distance to the true occupancy, which lies in every member).
    min_distance: float = float("inf")
    min_distance_link: int = -1
    min_distance_volume: int = -1
    #: wall time (ms) spent in distance queries (coal + closed form) inside the build
    distance_ms: float = 0.0

    @property
    def n_rows(self) -> int:
        return int(self.f.shape[0])


@dataclass
class SafetyWorkspace:
    """Per-controller data of the builder: the coal shapes cached across ticks."""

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

    def create_workspace(self) -> SafetyWorkspace:
        return SafetyWorkspace()

    def link_shapes(self) -> LinkShapes:
        return LinkShapes(self._radii, self._lengths)

    def build(self, ws: SafetyWorkspace, links: LinkShapes, data: RobotData, volumes: Sequence[SweptVolume],
              w_lo: np.ndarray, w_hi: np.ndarray, preprocess: bool = True) -> SafetyRows:
        """Rows for every moving link and every volume (chosen alternatives), see module doc.

        ``w_lo, w_hi`` (rad/s) bound the next joint velocity implied by the QP's box; they are
        only used by the (exact) pre-processing. With ``preprocess=False`` every row of every
        pair is returned (the reference for the exactness tests).

        Vectorised over all (link, vertex) pairs at once: a handful of numpy calls per tick,
        plus one coal query per (link, hull) pair that pre-processing could not decide.
        """
        Ts = self.params.braking_time
        margin = self.params.safety_margin
        ws.cache.begin_tick()
        links_idx = self._moving
        nvol = len(volumes)
        if nvol == 0 or links_idx.size == 0:
            return SafetyRows(np.zeros((0, data.q.shape[0])), np.zeros(0), np.zeros(0, dtype=np.int64),
                              np.zeros(0, dtype=np.int64))
        L = links_idx.size
        A = data.r_a[links_idx]  # (L, 3)
        B = data.r_b[links_idx]
        Ja = data.J_a[links_idx]  # (L, 3, n)
        Jb = data.J_b[links_idx]
        AB = B - A
        L2 = np.einsum("ij,ij->i", AB, AB)
        r_link = self._radii[links_idx]

        # ---- per-volume data (vertices concatenated: K = total vertex count) ----------------
        nverts = np.fromiter((v.n_vertices for v in volumes), dtype=np.int64, count=nvol)
        vid = np.repeat(np.arange(nvol), nverts)  # volume of each vertex
        Vall = np.concatenate([v.vertices for v in volumes]) if nvol > 1 else volumes[0].vertices
        vol_r = np.fromiter((v.radius for v in volumes), dtype=float, count=nvol)
        starts = np.zeros(nvol, dtype=np.int64)
        np.cumsum(nverts[:-1], out=starts[1:])
        lo_v = np.minimum.reduceat(Vall, starts, axis=0)
        hi_v = np.maximum.reduceat(Vall, starts, axis=0)
        centres = 0.5 * (lo_v + hi_v)
        core_r = np.sqrt(np.maximum.reduceat(((Vall - centres[vid]) ** 2).sum(axis=1), starts))

        # ---- all rows, (L, K, n): eq. (12) evaluated at every vertex for every link -----------
        D = Vall[None, :, :] - A[:, None, :]  # (L, K, 3)
        R1 = D @ Ja  # (L, K, n): (r - r_a)^T J_a
        R2 = D @ Jb
        R2 -= AB[:, None, :] @ Ja  # - (r_b - r_a)^T J_a
        R1 *= Ts
        R2 *= Ts
        w_mid = 0.5 * (w_lo + w_hi)
        w_rad = 0.5 * (w_hi - w_lo)
        worst1 = R1 @ w_mid + np.abs(R1) @ w_rad  # (L, K): max of the row over the w box
        worst2 = R2 @ w_mid + np.abs(R2) @ w_rad

        # ---- lower bound on each pair's separation (bounding spheres) ------------------------
        AC = centres[None, :, :] - A[:, None, :]  # (L, V, 3)
        t = np.clip((AC @ AB[:, :, None])[:, :, 0] / np.where(L2 > 0, L2, 1.0)[:, None], 0.0, 1.0)
        dseg = np.linalg.norm(AC - t[:, :, None] * AB[:, None, :], axis=2)
        sep_lb = np.maximum(dseg - core_r[None, :], 0.0) - r_link[:, None] - vol_r[None, :]
        f_lb = np.maximum(sep_lb - margin, 0.0) ** 2
        # pair provably inactive if even its worst row is below the *lower bound* of f
        worst_pair = np.maximum.reduceat(np.maximum(worst1, worst2), starts, axis=1)
        provably_inactive = worst_pair <= f_lb  # decided the same way with or without pre-processing
        inactive = provably_inactive if preprocess else np.zeros((L, nvol), dtype=bool)

        # ---- exact separations where needed -----------------------------------------------
        sep = np.full((L, nvol), np.inf)
        need = ~inactive
        t_d = time.perf_counter()
        queries = self._separations(ws, links, data, volumes, links_idx, A, B, r_link, vol_r, nverts, need, sep)
        dist_s = time.perf_counter() - t_d

        # ---- exact f and the row-level test ------------------------------------------------
        f_pair = np.where(np.isfinite(sep), np.maximum(sep - margin, 0.0) ** 2, 0.0)  # (L, V)
        f_row = f_pair[:, vid]  # (L, K)
        live1 = worst1 > f_row  # rows that can be active over the box
        live2 = worst2 > f_row

        # ---- alternatives: per link and group keep the least restrictive member -------------
        # Rule (identical with and without pre-processing): fewest rows that can be active, then
        # the largest separation (its lower bound for members with no such row), then fewer
        # vertices. Any member is sound (each encloses the true occupancy).
        chosen = np.ones((L, nvol), dtype=bool)
        rows_before = 0
        groups: dict[str, list[int]] = {}
        for j, v in enumerate(volumes):
            if v.group:
                groups.setdefault(v.group, []).append(j)
        if groups:
            n_live = np.add.reduceat((live1 | live2).astype(np.int64), starts, axis=1)
            n_live[provably_inactive] = 0
        mandatory = np.ones(nvol, dtype=bool)
        for members in groups.values():
            mandatory[members] = False
            m = np.array(members)
            if m.size > 1:
                cnt = n_live[:, m]
                tie = np.where(cnt == 0, sep_lb[:, m], sep[:, m])
                best = np.lexsort((np.broadcast_to(nverts[m], cnt.shape), -tie, cnt), axis=1)[:, 0]
            else:
                best = np.zeros(L, dtype=int)
            chosen[:, m] = False
            chosen[np.arange(L), m[best]] = True
            rows_before += int(2 * nverts[m[best]].sum())
        rows_before += int(2 * L * nverts[mandatory].sum())

        active = chosen & ~inactive
        act_row = active[:, vid]
        if preprocess:
            keep1 = act_row & live1
            keep2 = act_row & live2
        else:
            keep1 = keep2 = act_row
        C = np.concatenate([R1[keep1], R2[keep2]])
        f = np.concatenate([f_row[keep1], f_row[keep2]])
        li1, ki1 = np.nonzero(keep1)
        li2, ki2 = np.nonzero(keep2)
        link = links_idx[np.concatenate([li1, li2])]
        volume = vid[np.concatenate([ki1, ki2])]

        # ---- smallest separation robot <-> occupancy -----------------------------------------
        # Mandatory volumes: exact (undecided pairs are queried in order of their lower bound,
        # stopping once the best found is below the next bound). Alternatives: the true
        # occupancy lies in every member, so a group's distance is the LARGEST member distance
        # (each member's exact value, or its lower bound where it was never queried).
        known = np.where(np.isfinite(sep), sep, sep_lb)  # exact or a lower bound
        per_vol = np.where(np.isfinite(sep), sep, np.inf)
        mand_cols = np.flatnonzero(mandatory)
        masked = np.full((L, nvol), np.inf)
        masked[:, mand_cols] = per_vol[:, mand_cols]
        for members in groups.values():
            m = np.array(members)
            gbest = known[:, m].max(axis=1)
            masked[:, m[0]] = gbest  # one column stands for the group
        flat = int(np.argmin(masked))
        min_d = float(masked.flat[flat])
        und = np.zeros((L, nvol), dtype=bool)
        und[:, mand_cols] = ~np.isfinite(sep[:, mand_cols])
        undecided = np.flatnonzero(und.ravel() & (sep_lb.ravel() < min_d))
        if undecided.size:
            t_d = time.perf_counter()
            order = undecided[np.argsort(sep_lb.ravel()[undecided])]
            one = np.zeros((L, nvol), dtype=bool)
            for idx in order:
                if sep_lb.flat[idx] >= min_d:
                    break
                li, j = divmod(int(idx), nvol)
                one[li, j] = True
                queries += self._separations(ws, links, data, volumes, links_idx, A, B, r_link, vol_r, nverts, one, sep)
                one[li, j] = False
                if sep[li, j] < min_d:
                    min_d, flat = float(sep[li, j]), int(idx)
            dist_s += time.perf_counter() - t_d
        li_min, vi_min = divmod(flat, nvol)
        return SafetyRows(C, f, link, volume, rows_before=rows_before, pairs_total=L * nvol,
                          pairs_skipped=int(inactive.sum()), distance_queries=queries, min_distance=min_d,
                          min_distance_link=int(links_idx[li_min]) if np.isfinite(min_d) else -1,
                          min_distance_volume=int(vi_min) if np.isfinite(min_d) else -1,
                          distance_ms=dist_s * 1e3)

    def _separations(self, ws: SafetyWorkspace, links: LinkShapes, data: RobotData, volumes: Sequence[SweptVolume],
                     links_idx: np.ndarray, A: np.ndarray, B: np.ndarray, r_link: np.ndarray, vol_r: np.ndarray,
                     nverts: np.ndarray, need: np.ndarray, sep: np.ndarray) -> int:
        """Fill ``sep[l, j]`` (m, radii included) for pairs where ``need``; returns coal queries.

        Balls and capsules (k <= 2) use the closed-form point/segment-segment distance,
        vectorised (identical to coal's Sphere/Capsule results, tested; with
        ``distance_backend="coal"`` coal is used for them too); hulls ask coal (GJK).
        """
        use_coal_for_all = self.params.distance_backend == "coal"
        queries = 0
        needed = need.any(axis=0)
        if not use_coal_for_all:
            cols = np.flatnonzero(needed & (nverts <= 2))
            if cols.size:
                # balls are zero-length segments: one closed-form call for every primitive
                P0 = np.array([volumes[j].vertices[0] for j in cols])
                P1 = np.array([volumes[j].vertices[-1] for j in cols])
                dd = segment_segment_distance(A[:, None, :], B[:, None, :], P0[None], P1[None])
                dd -= r_link[:, None]
                dd -= vol_r[cols][None, :]
                sub = need[:, cols]
                sep[:, cols] = np.where(sub, dd, sep[:, cols])
        hull_cols = np.flatnonzero(needed & ((nverts >= 3) | use_coal_for_all))
        if hull_cols.size == 0:
            return 0
        tfs: dict[int, object] = {}
        for j in hull_cols:
            shape = ws.cache.get(volumes[j])
            for li in np.flatnonzero(need[:, j]):
                l = int(links_idx[li])
                tf = tfs.get(l)
                if tf is None:
                    tf = tfs[l] = segment_transform(data.r_a[l], data.r_b[l])[0]
                sep[li, j] = capsule_volume_distance(links, l, tf, shape)
                queries += 1
        return queries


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


class SafetyConstraint:
    """Eq. (66i) for a given obstacle list as ``-inf <= G u <= upper`` (:mod:`.base` interface):
    with w = qdot + Δt u, ``C w <= f`` becomes ``Δt C u <= f - C qdot``. Pre-processing uses the
    joint box of ``limits`` (exact: it drops only rows that box makes inactive); set
    ``preprocess=False`` for every row. ``volumes`` may be replaced between ticks."""

    def __init__(self, model: RobotModel, params: SafetyParameters, volumes: Sequence[SweptVolume] = (),
                 preprocess: bool = True, lookahead: bool = True) -> None:
        self.model = model
        self.builder = SafetyConstraintBuilder(model, params)
        self._ws = self.builder.create_workspace()
        self._links = self.builder.link_shapes()
        self.volumes = list(volumes)
        self.preprocess = preprocess
        self.lookahead = lookahead
        self.last_rows: SafetyRows | None = None

    def compute_qp_inequalities(self, data: RobotData, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from safe_traj.robot.constraints.joint_limits import joint_box

        lo, hi = joint_box(self.model.limits, data.q, data.v, dt, self.lookahead)
        rows = self.builder.build(self._ws, self._links, data, self.volumes, data.v + dt * lo, data.v + dt * hi,
                                  preprocess=self.preprocess)
        self.last_rows = rows
        return dt * rows.C, np.full(rows.n_rows, -np.inf), rows.f - rows.C @ data.v
