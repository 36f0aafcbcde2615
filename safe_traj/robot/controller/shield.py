"""LEGACY ``qp+shield`` (superseded by :mod:`.verified`, kept importable until the simulation
switches): failsafe verification of every command (Pereira & Althoff section II, Fig. 1).

Differences from :class:`~safe_traj.robot.controller.verified.VerifiedStop`, which replaces it:
it passes the inner controller's own brakes through unverified (issue 8's defect), checks the
union of the volumes instead of time slices, and uses the eq. (67) brake only.

A tick's command is executed only if it is *verified*: the robot's occupancy while executing it
for one Δt and then running the failsafe manoeuvre (the brake of Ragaglia et al. eq. 67) until
standstill does not intersect the human occupancy. Otherwise the previously verified failsafe
continues: the brake from the current state (eq. 67 is memoryless, so "continue the verified
failsafe" and "brake from here" are the same command). Overrides are counted.

**Robot occupancy over time, conservative between steps.** The failsafe is simulated exactly in
discrete time (per joint ``v_k = sign(v) max(|v| - k a_max Δt, 0)``, ``q_{k+1} = q_k + Δt (v_k +
v_{k+1}) / 2``). The states are grouped into chunks of ``chunk_ticks`` steps; for each link and
chunk the volume ``conv(a_i, b_i, a_j, b_j) ⊕ B(r_link + ε)`` (capsule end points at the chunk's
first and last state) encloses the link over the whole chunk, where ε bounds how far any link
point strays from the chord of its path: ``ε = τ²/8 max‖p̈‖`` over a chunk of duration τ, with
``‖p̈‖ <= R (Σ|q̈_i|) + R (Σ|q̇_i|)²`` and R the robot's reach radius (every joint axis and
every link point lie within R of each other). Each chunk volume is checked against every human
volume (bounding-sphere pre-filter, then coal GJK); separation must exceed ``margin``.

**Time.** The human volumes passed to :meth:`ShieldedController.step` must enclose the human
over the whole interval from now until ``valid_for`` s later (a SweptVolume valid over a time
interval; the check uses their union over that interval, no time slicing). If the failsafe
would last longer than ``valid_for`` the command is not verified.

This module never imports ``safe_traj.human``: volumes are plain
:class:`~safe_traj.geometry.volume.SweptVolume`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Sequence

import coal
import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import COAL_DISTANCE_SLACK_M, VolumeCollisionCache, VolumeShape
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller.brake import brake_command
from safe_traj.robot.controller.base import Status, StepResult
from safe_traj.robot.controller.reference import TaskReference
from safe_traj.robot.model import RobotModel

SHIELD_OVERRIDE = Status.BRAKE_SHIELD_OVERRIDE


@dataclass(frozen=True)
class ShieldParameters:
    """dt: control period (s); chunk_ticks: failsafe steps per swept robot volume; margin:
    required separation (m) between robot and human occupancy; reach_radius: R of the module
    docstring (m; 1.6 m encloses the IRB 140's axes and links)."""

    dt: float = 0.004
    chunk_ticks: int = 8
    margin: float = 0.0
    reach_radius: float = 1.6

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigurationError(f"ShieldParameters.dt must be > 0 s, got {self.dt!r}")
        if not (isinstance(self.chunk_ticks, int) and self.chunk_ticks >= 1):
            raise ConfigurationError(f"ShieldParameters.chunk_ticks must be an int >= 1, got {self.chunk_ticks!r}")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise ConfigurationError(f"ShieldParameters.margin must be >= 0 m, got {self.margin!r}")
        if not (np.isfinite(self.reach_radius) and self.reach_radius > 0):
            raise ConfigurationError(f"ShieldParameters.reach_radius must be > 0 m, got {self.reach_radius!r}")


@dataclass
class Verification:
    """Outcome of one check: ``verified``, smallest separation found (m, inf if none computed),
    failsafe duration (s), number of robot chunk volumes and coal queries."""

    verified: bool
    min_separation: float
    failsafe_s: float
    chunks: int
    queries: int
    reason: str = ""


def brake_trajectory(q: np.ndarray, v: np.ndarray, accel_max: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """States ``(Q (K+1, n), V (K+1, n))`` of the eq. (67) brake from (q, v) until standstill (exact)."""
    dv = accel_max * dt
    n_ticks = int(np.max(np.ceil(np.abs(v) / dv - 1e-12))) if v.size else 0
    n_ticks = max(n_ticks, 0)
    k = np.arange(n_ticks + 1)[:, None]
    V = np.sign(v) * np.maximum(np.abs(v) - k * dv, 0.0)
    Q = np.empty_like(V)
    Q[0] = q
    if n_ticks:
        Q[1:] = q + dt * np.cumsum(0.5 * (V[:-1] + V[1:]), axis=0)
    return Q, V


class FailsafeShield:
    """Verifies a (command, failsafe) pair against human volumes (module docstring)."""

    def __init__(self, model: RobotModel, params: ShieldParameters | None = None) -> None:
        self.model = model
        self.params = params or ShieldParameters()
        self.data = model.create_data()
        self._cache = VolumeCollisionCache()
        self._req = coal.DistanceRequest()
        self._res = coal.DistanceResult()

    def _segments(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.model.forward(self.data, q, np.zeros(self.model.nq))
        return self.data.r_a.copy(), self.data.r_b.copy()

    def verify(self, q: np.ndarray, qdot: np.ndarray, u: np.ndarray, volumes: Sequence[SweptVolume],
               valid_for: float = math.inf) -> Verification:
        """Is executing ``u`` for one Δt from (q, qdot) and then braking to standstill safe?"""
        p, m = self.params, self.model
        dt = p.dt
        amax = m.limits.accel_max
        q1 = q + dt * qdot + 0.5 * dt * dt * u
        v1 = qdot + dt * u
        Qb, Vb = brake_trajectory(q1, v1, amax, dt)
        duration = dt * len(Qb)  # the command's step + the brake's steps
        if duration > valid_for + 1e-12:
            return Verification(False, -math.inf, duration, 0, 0, f"failsafe lasts {duration:.3f} s > volumes valid for {valid_for:.3f} s")
        if not volumes:
            return Verification(True, math.inf, duration, 0, 0)
        # chunk boundaries: the current state, the commanded state, then every chunk_ticks brake steps
        Q = [q, q1]
        vel_max = [np.abs(qdot) + np.abs(v1)]  # bound on |qdot| over each chunk (per joint)
        acc_max = [np.abs(u)]
        K = len(Qb) - 1
        for s0 in range(0, K, p.chunk_ticks):
            s1 = min(s0 + p.chunk_ticks, K)
            Q.append(Qb[s1])
            vel_max.append(np.abs(Vb[s0]))  # the brake decreases |v| monotonically per joint
            acc_max.append(amax)
        durations = [dt] + [dt * (min(s0 + p.chunk_ticks, K) - s0) for s0 in range(0, K, p.chunk_ticks)]
        segs = [self._segments(qq) for qq in Q]
        R = p.reach_radius
        radii = m.capsule_radii
        chunk_vols: list[tuple[np.ndarray, float, int]] = []
        for c in range(len(Q) - 1):
            tau = durations[c]
            pdd = R * float(acc_max[c].sum()) + R * float(vel_max[c].sum()) ** 2
            eps = tau * tau / 8.0 * pdd
            a0, b0 = segs[c]
            a1, b1 = segs[c + 1]
            for l in m.moving_capsules:
                verts = np.vstack([a0[l], b0[l], a1[l], b1[l]])
                chunk_vols.append((verts, float(radii[l] + eps), int(l)))
        # bounding spheres: robot chunks vs human volumes, vectorised pre-filter
        self._cache.begin_tick()
        hv = [self._cache.get(v) for v in volumes]
        hc = np.array([s.centre for s in hv])
        hr = np.array([s.core_radius + v.radius for s, v in zip(hv, volumes)])
        rc = np.array([0.5 * (cv[0].min(axis=0) + cv[0].max(axis=0)) for cv in chunk_vols])
        rr = np.array([float(np.sqrt(((cv[0] - c) ** 2).sum(axis=1).max())) + cv[1] for cv, c in zip(chunk_vols, rc)])
        lb = np.linalg.norm(rc[:, None, :] - hc[None, :, :], axis=2) - rr[:, None] - hr[None, :]
        min_sep = float(lb.min())
        queries = 0
        close = np.argwhere(lb <= p.margin)
        shapes: dict[int, VolumeShape] = {}
        for i, j in close:
            i, j = int(i), int(j)
            shp = shapes.get(i)
            if shp is None:
                verts, r, _ = chunk_vols[i]
                shp = shapes[i] = VolumeShape(SweptVolume(verts, r))
            self._res.clear()
            d = float(coal.distance(shp.geometry, shp.transform, hv[j].geometry, hv[j].transform, self._req, self._res)) - COAL_DISTANCE_SLACK_M
            queries += 1
            if d <= p.margin:
                return Verification(False, d, duration, len(chunk_vols), queries,
                                    f"failsafe of link {m.capsule_names[chunk_vols[i][2]]} reaches {volumes[j].label}")
        return Verification(True, max(min_sep, p.margin), duration, len(chunk_vols), queries)


class ShieldedController:
    """The QP controller behind a failsafe shield (module docstring).

    :meth:`step` returns the executed command; :attr:`overrides` counts the ticks where the
    QP's command was replaced by the failsafe, :attr:`last_override` / :attr:`last_verification`
    describe the last tick.
    """

    def __init__(self, controller, params: ShieldParameters | None = None) -> None:
        self.controller = controller
        self.params = params or ShieldParameters(dt=controller.params.dt)
        if abs(self.params.dt - controller.params.dt) > 1e-15:
            raise ConfigurationError("ShieldParameters.dt must equal the controller's dt")
        self.shield = FailsafeShield(controller.model, self.params)
        self.overrides = 0
        self.last_override = False
        self.last_verification: Verification | None = None

    def step(self, q: np.ndarray, qdot: np.ndarray, volumes: Sequence[SweptVolume], reference: TaskReference,
             valid_for: float = math.inf) -> StepResult:
        t0 = time.perf_counter()
        res = self.controller.step(q, qdot, volumes, reference)
        self.last_override = False
        self.last_verification = None
        if res.diagnostics.brake:
            # the QP already runs the failsafe itself (eq. 67 from the current state)
            return res
        q = np.asarray(q, float)
        qdot = np.asarray(qdot, float)
        ver = self.shield.verify(q, qdot, res.u, volumes, valid_for)
        self.last_verification = ver
        if ver.verified:
            res.diagnostics.total_ms = (time.perf_counter() - t0) * 1e3
            return res
        self.overrides += 1
        self.last_override = True
        dt = self.params.dt
        u = brake_command(qdot, self.controller.model.limits.accel_max, dt)
        diag = replace(res.diagnostics, status=SHIELD_OVERRIDE, brake=True, reason=f"shield: {ver.reason}",
                       stages_ms=dict(res.diagnostics.stages_ms))
        diag.total_ms = (time.perf_counter() - t0) * 1e3
        return StepResult(u, q + dt * qdot + 0.5 * dt * dt * u, qdot + dt * u, diag)
