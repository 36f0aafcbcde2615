"""Failsafe verification: is a motion to standstill clear of the human occupancy over time?

Pereira & Althoff (seed 001, section I and Fig. 1): a command is executed only if the stop that
would follow it is verified against the human occupancy valid over the time the stop takes.
:meth:`StopVerifier.verify` checks one such motion: optionally one Δt of a command ``u`` from
(q, q̇), then a :class:`~.stop.StopPlan` to rest.

**Robot occupancy, sound between ticks.** The motion is cut into chunks: the command tick
alone, then ``chunk_ticks`` stop ticks at a time. Over a chunk of duration τ every point p of a
link follows a C¹ piecewise-quadratic-in-q path; its deviation from the chord between its
chunk-boundary positions (linear in time) is at most ``τ²/8 · max‖p̈‖`` (linear-interpolation
error bound), and the chord of a link point lies in ``conv(a_0, b_0, a_1, b_1)`` (end points at
the chunk's first and last state: a link point is a fixed convex combination of its ends). So
the link is inside ``conv(a_0, b_0, a_1, b_1) ⊕ B(r_l + ε_l)`` throughout the chunk, with

    ε_l = τ²/8 · R_l · (Σ_i |q̈_i|max + (Σ_i |q̇_i|max)²),     i over the joints moving link l,

R_l bounding the distance of the link's points from those joints' axes in every configuration
(:meth:`~safe_traj.robot.model.RobotModel.axis_reach`). Derivation for revolute joints: with
unit axes z_i through o_i and r_i = p − o_i, ``ṗ = Σ q̇_i z_i × r_i`` and

    p̈ = Σ q̈_i z_i × r_i + Σ q̇_i [Ω_{i−1} × (z_i × r_i) + z_i × Σ_{j≥i} q̇_j z_j × r_j]

(Jacobi identity on ``ż_i × r_i + z_i × ṙ_i``, Ω_{i−1} = Σ_{j<i} q̇_j z_j the angular velocity
of the body carrying axis i), so ``‖p̈‖ <= R Σ|q̈_i| + R Σ_i |q̇_i| (Σ_{j<i}|q̇_j| + Σ_{j≥i}|q̇_j|)
= R (Σ|q̈_i| + (Σ|q̇_i|)²)``. Per joint, |q̇| over a chunk is at most its largest value at the
chunk's tick boundaries (q̇ is linear within a tick) and |q̈| is the largest |u| of its ticks.

**Human occupancy per chunk.** Chunk ``[τ_c, τ_{c+1}]`` (s from now) is checked against
``occupancy.during(τ_c, τ_{c+1})``, the slices overlapping it (not the union over the whole
horizon). A motion that lasts beyond the occupancy's horizon is not verified (nothing is known
there).

**Executable.** A stop that takes a joint past its position limit is not verified (the
synchronised stop decelerates the faster joints less than eq. (67), so it travels further than
the QP's braking look-ahead of eq. (66d) provides for).

**Check.** Bounding spheres first (robot chunk volume vs each human volume, vectorised over all
chunks), then coal GJK on the pairs the spheres cannot separate; verified iff every separation
exceeds ``margin``. Static capsules (moved by no joint) are not checked: they cannot approach.

Conservative under: rigid capsules enclosing the links (the model's), ideal tracking of the
piecewise-constant-acceleration motion (eqs. 68-69), occupancy slices that enclose the humans
over their intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import COAL_DISTANCE_SLACK_M, VolumeCollisionCache, VolumeShape
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller.stop import StopPlan
from safe_traj.robot.model import RobotModel


#: how far (rad) a stop may pass a joint position limit (the state check's tolerance)
JOINT_LIMIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class VerificationParameters:
    """``chunk_ticks``: stop ticks per swept robot volume (>= 1; fewer = tighter, more queries);
    ``margin``: separation (m) the robot's swept volumes must keep from the occupancy (>= 0)."""

    chunk_ticks: int = 8
    margin: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.chunk_ticks, int) and self.chunk_ticks >= 1):
            raise ConfigurationError(f"VerificationParameters.chunk_ticks must be an int >= 1, got {self.chunk_ticks!r}")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise ConfigurationError(f"VerificationParameters.margin must be finite and >= 0 m, got {self.margin!r}")


@dataclass
class Verification:
    """Outcome of one check: ``verified``; ``min_separation`` (m), a lower bound on the smallest
    separation robot <-> occupancy over the motion (inf when nothing was near, -inf/the
    offending distance when not verified); ``duration`` (s) of the motion; ``chunks`` robot
    chunk volumes per link; ``queries`` coal calls; ``reason`` when not verified."""

    verified: bool
    min_separation: float
    duration: float
    chunks: int
    queries: int
    reason: str = ""


class StopVerifier:
    """Checks motions to standstill against a :class:`TimedOccupancy` (module docstring).

    Holds per-verifier buffers and a coal shape cache; call :meth:`begin_tick` once per control
    tick (cache housekeeping), then :meth:`verify` as often as needed.
    """

    def __init__(self, model: RobotModel, dt: float, params: VerificationParameters | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"StopVerifier: dt must be finite and > 0 s, got {dt!r}")
        self.model = model
        self.dt = float(dt)
        self.params = params or VerificationParameters()
        self._links = np.asarray(model.moving_capsules, dtype=int)
        self._reach = model.axis_reach()[self._links]  # (L,)
        self._support = model.capsule_support()[self._links].astype(float)  # (L, n)
        self._radii = model.capsule_radii[self._links]
        self._data = model.create_data()
        self._cache = VolumeCollisionCache()
        self._req = coal.DistanceRequest()
        self._res = coal.DistanceResult()

    def begin_tick(self) -> None:
        self._cache.begin_tick()

    # ------------------------------------------------------------------ the check
    def verify(self, q: np.ndarray, qdot: np.ndarray, u: np.ndarray | None, plan: StopPlan,
               occupancy: TimedOccupancy) -> Verification:
        """Is ``[one Δt of u from (q, qdot)] + plan`` clear of ``occupancy``? (module docstring)

        With ``u`` given, ``plan`` must start at the state the command reaches; with ``u=None``
        the plan starts now from (q, qdot). Times are s from now, as the occupancy's.
        A plan of zero ticks (at rest) is checked as the robot standing still for one Δt.
        """
        p, dt = self.params, self.dt
        K = plan.ticks
        # ---- chunk boundaries: states, times, per-joint |q̇| and |q̈| bounds ------------------
        b = np.arange(0, K, p.chunk_ticks)
        b = np.append(b, K) if K else np.zeros(1, dtype=int)
        absV = np.abs(plan.V)
        if K:
            vel = np.maximum(np.maximum.reduceat(absV[:-1], b[:-1], axis=0), absV[b[1:]])  # (C, n)
            acc = np.maximum.reduceat(np.abs(plan.U), b[:-1], axis=0)
            states = [plan.Q[i] for i in b]
            t_edges = dt * b.astype(float)
        else:  # at rest: the robot standing still over one tick
            vel = np.zeros((1, plan.V.shape[1]))
            acc = np.zeros((1, plan.V.shape[1]))
            states = [plan.Q[0], plan.Q[0]]
            t_edges = np.array([0.0, dt])
        if u is not None:
            q = np.asarray(q, float)
            qdot = np.asarray(qdot, float)
            vel = np.vstack([np.maximum(np.abs(qdot), absV[0]), vel]) if K else np.maximum(np.abs(qdot), absV[0])[None]
            acc = np.vstack([np.abs(u), acc]) if K else np.abs(np.asarray(u, float))[None]
            states = [q] + (states if K else [plan.Q[0]])
            t_edges = np.concatenate([[0.0], dt + t_edges]) if K else np.array([0.0, dt])
        duration = float(t_edges[-1])
        C = len(states) - 1
        # ---- the stop must be executable: every joint stays within its position limits ---------
        lim = self.model.limits
        out = (plan.Q > lim.position_max + JOINT_LIMIT_TOLERANCE) | (plan.Q < lim.position_min - JOINT_LIMIT_TOLERANCE)
        if out.any():
            i = int(np.flatnonzero(out.any(axis=0))[0])
            return Verification(False, -math.inf, duration, C, 0, f"{plan.kind} stop crosses the limit of joint {lim.names[i]}")
        # ---- human volumes per chunk (time slices) -------------------------------------------
        if duration > occupancy.horizon + 1e-12:
            return Verification(False, -math.inf, duration, C, 0,
                                f"stop lasts {duration:.3f} s > occupancy horizon {occupancy.horizon:.3f} s")
        uniq: dict[int, int] = {}
        vols: list[SweptVolume] = []
        members: list[list[int]] = []
        for c in range(C):
            during = occupancy.during(float(t_edges[c]), float(t_edges[c + 1]))
            if during is None:  # pragma: no cover - excluded by the horizon test above
                return Verification(False, -math.inf, duration, C, 0, "stop outlasts the occupancy")
            idx = []
            for v in during:
                j = uniq.get(id(v))
                if j is None:
                    j = uniq[id(v)] = len(vols)
                    vols.append(v)
                idx.append(j)
            members.append(idx)
        if not vols:
            return Verification(True, math.inf, duration, C, 0)
        mask = np.zeros((C, len(vols)), dtype=bool)
        for c, idx in enumerate(members):
            mask[c, idx] = True
        shapes = [self._cache.get(v) for v in vols]
        hc = np.array([s.centre for s in shapes])  # (U, 3)
        hr = np.array([s.core_radius + v.radius for s, v in zip(shapes, vols)])
        # ---- robot chunk volumes ---------------------------------------------------------------
        A = np.empty((C + 1, self._links.size, 3))
        B = np.empty_like(A)
        for i, s in enumerate(states):
            ra, rb = self.model.capsule_endpoints(self._data, s)
            A[i] = ra[self._links]
            B[i] = rb[self._links]
        tau = np.diff(t_edges)  # (C,)
        S_acc = acc @ self._support.T  # (C, L)
        S_vel = vel @ self._support.T
        eps = (tau * tau / 8.0)[:, None] * self._reach[None, :] * (S_acc + S_vel * S_vel)  # (C, L)
        rad = self._radii[None, :] + eps  # (C, L)
        corners = np.stack([A[:-1], B[:-1], A[1:], B[1:]], axis=2)  # (C, L, 4, 3)
        rc = 0.5 * (corners.min(axis=2) + corners.max(axis=2))  # (C, L, 3)
        rr = np.sqrt(((corners - rc[:, :, None, :]) ** 2).sum(axis=3).max(axis=2)) + rad  # (C, L)
        lb = np.linalg.norm(rc[:, :, None, :] - hc[None, None], axis=3) - rr[:, :, None] - hr[None, None, :]
        lb[~np.broadcast_to(mask[:, None, :], lb.shape)] = np.inf
        close = np.argwhere(lb <= p.margin)  # row-major: in time order
        min_sep = float(lb.min())
        queries = 0
        robot_shapes: dict[tuple[int, int], VolumeShape] = {}
        for c, li, j in close:
            c, li, j = int(c), int(li), int(j)
            shp = robot_shapes.get((c, li))
            if shp is None:
                shp = robot_shapes[(c, li)] = VolumeShape(SweptVolume(corners[c, li], float(rad[c, li])))
            h = shapes[j]
            self._res.clear()
            d = float(coal.distance(shp.geometry, shp.transform, h.geometry, h.transform, self._req, self._res)) - COAL_DISTANCE_SLACK_M
            queries += 1
            if d <= p.margin:
                link = self.model.capsule_names[int(self._links[li])]
                return Verification(False, d, duration, C, queries,
                                    f"link {link} during [{t_edges[c]:.3f}, {t_edges[c + 1]:.3f}] s reaches "
                                    f"{vols[j].label} (separation {d:.4f} m)")
            lb[c, li, j] = d
        if close.size:
            min_sep = float(lb.min())
        return Verification(True, min_sep, duration, C, queries)
