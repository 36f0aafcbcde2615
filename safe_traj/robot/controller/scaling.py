"""Kinematic speed scaling: the baseline of Ragaglia et al.'s references [24]-[26].

The robot keeps the *geometry* of its pre-programmed path and only scales the timing law: the
path time advances at rate ``k`` in [0, 1] of real time (k = 1 nominal speed, k = 0 stop), and
``k`` is chosen every tick as large as the safety constraints allow. Per tick:

1. the nominal joint velocity of the path at path time s,
   ``w_path = J⁺ [ẋ_nom(s) + K_p (x_nom(s) - x);  K_o log(R_nom Rᵀ)]`` (damped least squares;
   the feedback terms keep the TCP on the path; they are scaled by k too, so k = 0 is w = 0);
2. the executed next velocity is ``w = k w_path``, i.e. ``u = (k w_path - qdot) / Δt``, affine in k;
3. every constraint is then an interval of k: the joint box (66d-f, with the braking look-ahead)
   and the safety rows ``C w <= f`` of eq. (66i) (the same exact rows the QP uses:
   :class:`~safe_traj.robot.constraints.safety.SafetyConstraintBuilder`); k is the largest value in
   their intersection with [0, 1]; the path time advances by ``k Δt``;
4. if the intersection is empty (the robot cannot follow the path's direction within its
   acceleration limits, e.g. it must slow down faster than a path-preserving stop allows), the
   command is the box-clipped u nearest to the family, accepted only if it satisfies every
   safety row; otherwise the brake of eq. (67) (``status = brake_*``, like the QP).

The command never violates a safety row while not braking, by construction of step 3 (and the
check in step 4). Conservative in the same sense as the rows: ``w = 0`` always satisfies them
(f >= 0), so slowing down is always allowed by the rows themselves.

This module depends only on robot-side code: the path is any object with ``position_velocity(t)``
(m, m/s), ``rotation`` (3x3 tool orientation) and ``duration`` (s).

**Interface** (:class:`~safe_traj.robot.controller.base.Controller`): ``step(q, qdot, occupancy,
reference=None)``. The controller keeps its path internally (the path is what it scales), so
``reference`` is accepted for the common signature and ignored; ``occupancy`` is a TimedOccupancy
(rows from its union ``volumes``) or a sequence of volumes. Its brakes are not verified; for
that put it behind :class:`~safe_traj.robot.controller.verified.VerifiedStop` (if a proposal is
rejected there, the path clock has still advanced by ``k Δt``: the position feedback pulls the
TCP back onto the path once motion resumes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.constraints.joint_limits import joint_box
from safe_traj.robot.constraints.safety import SafetyConstraintBuilder, SafetyParameters
from safe_traj.robot.controller.base import Occupancy, Status, StepResult, TickDiagnostics, union_volumes, volumes_problem
from safe_traj.robot.controller.brake import brake_command
from safe_traj.robot.controller.stop import check_braking_time
from safe_traj.robot.model import RobotModel

BRAKE_EXCEPTION = Status.BRAKE_EXCEPTION
BRAKE_INFEASIBLE = Status.BRAKE_INFEASIBLE
BRAKE_INVALID_INPUT = Status.BRAKE_INVALID_INPUT
SOLVED = Status.SOLVED


class TimedPath(Protocol):
    """What the scaling controller needs from a pre-programmed path."""

    rotation: np.ndarray

    @property
    def duration(self) -> float: ...

    def position_velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class ScalingParameters:
    """Parameters of :class:`ScalingController` (SI units).

    dt: control period, s. safety: T_s and margin of the safety rows. position_gain,
    orientation_gain: K_p, K_o (1/s) of the path feedback. damping: λ² of the damped
    least-squares inverse (m² per rad²). verify_tolerance: accepted row excess (m², normalised).
    """

    dt: float = 0.004
    safety: SafetyParameters = field(default_factory=SafetyParameters)
    position_gain: float = 8.0
    orientation_gain: float = 8.0
    damping: float = 1e-4
    verify_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("dt", "damping", "verify_tolerance"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigurationError(f"ScalingParameters.{name} must be finite and > 0, got {v!r}")
        for name in ("position_gain", "orientation_gain"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigurationError(f"ScalingParameters.{name} must be finite and >= 0, got {v!r}")


class ScalingController:
    """Speed scaling along a fixed path (module docstring). ``path_time`` is the scaled clock,
    ``scale`` the last tick's k."""

    def __init__(self, model: RobotModel, path: TimedPath, params: ScalingParameters | None = None) -> None:
        self.model = model
        self.path = path
        self.params = params or ScalingParameters()
        check_braking_time(model.limits, self.params.safety.braking_time, "ScalingParameters.safety.braking_time")
        self.builder = SafetyConstraintBuilder(model, self.params.safety)
        self._ws = self.builder.create_workspace()
        self._links = self.builder.link_shapes()
        self.data = model.create_data()
        self.path_time = 0.0
        self.scale = 0.0
        self.last_rows = None

    @property
    def done(self) -> bool:
        return self.path_time >= self.path.duration

    @property
    def dt(self) -> float:
        """Control period Δt (s)."""
        return self.params.dt

    def reset(self) -> None:
        """Back to the start of the path, at rest."""
        self.path_time = 0.0
        self.scale = 0.0
        self.last_rows = None

    def step(self, q: np.ndarray, qdot: np.ndarray, occupancy: Occupancy, reference: Any = None) -> StepResult:
        """One tick; never raises (brakes with the reason instead). ``reference`` is ignored
        (module docstring)."""
        t0 = time.perf_counter()
        diag = TickDiagnostics()
        try:
            res = self._step(np.asarray(q, float), np.asarray(qdot, float), union_volumes(occupancy), diag)
        # The tick boundary of ScalingController (its Controller.step, the same role as
        # QPController.step): a failure inside the tick becomes the brake with the reason.
        except Exception as exc:  # noqa: BLE001 - a tick never raises
            res = self._brake(np.asarray(q, float), np.asarray(qdot, float), diag, BRAKE_EXCEPTION, f"{type(exc).__name__}: {exc}")
        diag.total_ms = (time.perf_counter() - t0) * 1e3
        return res

    def _step(self, q: np.ndarray, qdot: np.ndarray, volumes: list[SweptVolume], diag: TickDiagnostics) -> StepResult:
        p, model, dt = self.params, self.model, self.params.dt
        problem = model.check_state(q, qdot) or volumes_problem(volumes)
        if problem is not None:
            return self._brake(q, qdot, diag, BRAKE_INVALID_INPUT, problem)
        d = self.data
        model.forward(d, q, qdot)
        lo, hi = joint_box(model.limits, q, qdot, dt, True)
        if np.any(lo > hi):
            return self._brake(q, qdot, diag, BRAKE_INFEASIBLE, "joint limits infeasible")
        rows = self.builder.build(self._ws, self._links, d, volumes, qdot + dt * lo, qdot + dt * hi)
        self.last_rows = rows
        diag.rows_before, diag.rows_after = rows.rows_before, rows.n_rows
        diag.min_distance = rows.min_distance

        # 1. nominal joint velocity of the path (k = 1)
        s = min(self.path_time, self.path.duration)
        x_ref, v_ref = self.path.position_velocity(s)
        e_p = x_ref - d.tcp_position
        e_R = pin.log3(self.path.rotation @ d.tcp_rotation.T)
        xdot = np.concatenate([v_ref + p.position_gain * e_p, p.orientation_gain * e_R])
        J = d.tcp_jacobian
        w_path = J.T @ np.linalg.solve(J @ J.T + p.damping * np.eye(6), xdot)

        # 2-3. k-interval from the box and the rows: u(k) = k a + b
        a = w_path / dt
        b = -qdot / dt
        k_lo, k_hi = 0.0, 1.0
        for ai, bi, l, h in zip(a, b, lo, hi):
            if abs(ai) < 1e-15:
                if bi < l - 1e-12 or bi > h + 1e-12:
                    k_lo, k_hi = 1.0, 0.0  # this joint cannot reach the family at all
                continue
            r1, r2 = (l - bi) / ai, (h - bi) / ai
            k_lo, k_hi = max(k_lo, min(r1, r2)), min(k_hi, max(r1, r2))
        if rows.n_rows:
            c = rows.C @ w_path
            pos = c > 1e-15
            if pos.any():
                k_hi = min(k_hi, float(np.min(rows.f[pos] / c[pos])))
        if k_lo <= k_hi:
            k = k_hi
            u = np.clip(k * a + b, lo, hi)  # exact up to rounding
        else:
            # 4. nearest box-feasible command to the family, accepted only if the rows hold
            k = float(np.clip(k_hi, 0.0, 1.0))
            u = np.clip(k * a + b, lo, hi)
        w = qdot + dt * u
        if rows.n_rows:
            excess = rows.C @ w - rows.f
            norms = np.maximum(np.linalg.norm(rows.C, axis=1), 1e-300)
            viol = float(np.max(excess / norms))
            diag.max_violation = max(viol, 0.0)
            if viol > p.verify_tolerance:
                return self._brake(q, qdot, diag, BRAKE_INFEASIBLE,
                                   f"no path-preserving scaling satisfies the safety rows (excess {viol:.3g})")
        diag.status = SOLVED
        self.scale = float(k) if k_lo <= k_hi else float(np.clip(np.dot(w, w_path) / max(np.dot(w_path, w_path), 1e-300), 0.0, 1.0))
        self.path_time = s + self.scale * dt
        return StepResult(u, q + dt * qdot + 0.5 * dt * dt * u, w, diag)

    def _brake(self, q: np.ndarray, qdot: np.ndarray, diag: TickDiagnostics, status: str, reason: str) -> StepResult:
        diag.status, diag.brake, diag.reason = status, True, reason
        dt = self.params.dt
        self.scale = 0.0
        n = self.model.nq
        if q.shape != (n,) or qdot.shape != (n,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(qdot))):
            z = np.zeros(n)
            return StepResult(z, q if q.shape == (n,) else z, z.copy(), diag)
        u = brake_command(qdot, self.model.limits.accel_max, dt)
        return StepResult(u, q + dt * qdot + 0.5 * dt * dt * u, qdot + dt * u, diag)
